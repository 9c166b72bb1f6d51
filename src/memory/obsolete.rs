//! Obsolete-voxel detection (paper III-D, Eq. 8-12): every stored voxel is projected into each
//! new view and judged by the depth and colour observed there.
//!
//! Each voxel is judged by its own depth, with a visibility test over the pixels its cube
//! covers: it is contradicted only when every valid pixel there sees a surface behind it. The
//! original code kept only the front-most voxel of each ray and deleted the voxels hidden
//! behind it; here a voxel behind an observed surface is occluded, which is no evidence at all.

use crate::config::UpdateConfig;
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, RgbImage};
use crate::geometry::math::{Iso3, Point3, Real, Vec3};
use std::collections::{BTreeMap, BTreeSet, HashSet};

use crate::geometry::voxel::VoxelKey;

/// One new view: an RGB-D image and where the camera was.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    pub camera: &'a Pinhole,
    pub map_from_camera: Iso3,
    pub depth: &'a DepthImage,
    pub rgb: &'a RgbImage,
}

/// A stored voxel to judge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredVoxel {
    pub object: u32,
    pub key: VoxelKey,
    /// Mean colour, RGB in [0, 1].
    pub color: [Real; 3],
}

/// What one view says of one voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Outside the image, behind the camera, without valid depth, or hidden behind a nearer
    /// surface: no evidence either way.
    Unseen,
    /// The observed surface is where the voxel is.
    Confirmed,
    /// The camera sees through the voxel's place (Eq. 12).
    Contradicted,
}

/// The verdicts of all views, per object.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObsoleteReport {
    /// Voxels judged obsolete, per object (sorted).
    pub obsolete: BTreeMap<u32, BTreeSet<VoxelKey>>,
    /// Voxels that at least one view saw (confirmed or contradicted), per object.
    pub visible: BTreeMap<u32, usize>,
    /// Voxels judged per object (all stored voxels, seen or not).
    pub total: BTreeMap<u32, usize>,
}

impl ObsoleteReport {
    /// Voxels seen by the views, all objects together.
    pub fn visible_voxels(&self) -> usize {
        self.visible.values().sum()
    }

    /// Voxels found obsolete, all objects together.
    pub fn obsolete_voxels(&self) -> usize {
        self.obsolete.values().map(BTreeSet::len).sum()
    }

    /// Share of the seen voxels that the views contradict (0 when none are seen).
    pub fn contradicted_fraction(&self) -> Real {
        let seen = self.visible_voxels();
        if seen == 0 {
            0.0
        } else {
            self.obsolete_voxels() as Real / seen as Real
        }
    }
}

/// What a view observes at a voxel's place: the voxel's own depth and the observed depth it
/// is compared with (Eq. 8-10), with the window they were read from.
struct Observation {
    p_cam: Point3,
    z: Real,
    observed: Real,
    /// The window's mean depth (in inverse depth) whether smooth or not: where the surface
    /// around the voxel's own pixel lies, unbiased by the window's nearest pixel.
    mean: Real,
    smooth: bool,
    /// The nearest depth over the voxel's own footprint (its projected cube, no margin), when
    /// every pixel there is valid.
    footprint_nearest: Option<Real>,
    u0: i64,
    v0: i64,
    radius: i64,
}

/// Eq. 8-10 for one voxel in one view; `None` when the view has nothing there (outside the
/// image, behind the camera, no valid depth).
fn observe(
    view: &View<'_>,
    camera_from_map: &Iso3,
    centre_map: &Point3,
    voxel_size: Real,
    cfg: &UpdateConfig,
) -> Option<Observation> {
    // Eq. 8-9: the voxel's pixel and its own depth in this view.
    let p_cam = camera_from_map.transform_point(centre_map);
    let z = p_cam.z;
    let uv = view.camera.project(&p_cam)?;
    let cam = view.camera;
    let (w, h) = (view.depth.width as i64, view.depth.height as i64);
    let (u0, v0) = ((uv.x + 0.5).floor() as i64, (uv.y + 0.5).floor() as i64);
    if u0 < 0 || v0 < 0 || u0 >= w || v0 >= h {
        return None;
    }
    // Visibility window: the pixels the voxel's cube covers, plus a margin.
    let half_px = cam.fx.max(cam.fy) * 0.5 * voxel_size / z;
    let radius = half_px.ceil() as i64 + cfg.window_margin_px as i64;
    // The voxel's own footprint: at least the 3 x 3 pixels around its centre.
    let core = (half_px.floor() as i64).max(1);
    let mut nearest = Real::INFINITY;
    let (mut core_nearest, mut core_complete) = (Real::INFINITY, true);
    let (mut n_valid, mut n_pixels, mut sum_inv) = (0usize, 0usize, 0.0 as Real);
    for v in (v0 - radius).max(0)..=(v0 + radius).min(h - 1) {
        for u in (u0 - radius).max(0)..=(u0 + radius).min(w - 1) {
            n_pixels += 1;
            let in_core = (u - u0).abs() <= core && (v - v0).abs() <= core;
            // Eq. 10: the observed depth there.
            match view.depth.get(u as u32, v as u32) {
                Some(d) => {
                    nearest = nearest.min(d);
                    sum_inv += 1.0 / d;
                    n_valid += 1;
                    if in_core {
                        core_nearest = core_nearest.min(d);
                    }
                }
                None if in_core => core_complete = false,
                None => {}
            }
        }
    }
    // A footprint cut by the image border is not the whole footprint.
    core_complete &= u0 - core >= 0 && v0 - core >= 0 && u0 + core < w && v0 + core < h;
    if n_valid == 0 {
        return None;
    }
    // The observed depth the voxel is compared with. Near a depth edge, the nearest depth in
    // the window: a silhouette voxel must not be deleted because its own pixel, off by a
    // fraction of a pixel, sees the wall behind. On a smooth surface, the window's mean (in
    // inverse depth, which is linear in the pixel coordinates over a plane): the surface at
    // the voxel's own pixel with the noise averaged. The nearest depth of an
    // oblique table top lies centimetres in front of the spot under the voxel and would
    // shield a flat object that left it (a phone, 1.5 cm tall, moved on a cabinet top).
    let smooth =
        n_valid == n_pixels && locally_planar(view, u0, v0, radius, cfg.delta_z_color_m * 0.5);
    let mean = n_valid as Real / sum_inv;
    let observed = if smooth { mean } else { nearest };
    Some(Observation {
        p_cam,
        z,
        observed,
        mean,
        smooth,
        footprint_nearest: core_complete.then_some(core_nearest),
        u0,
        v0,
        radius,
    })
}

/// Whether a view shows a voxel's place unhidden: the surface seen around it (the window's
/// mean depth) lies at the voxel (up to `occlusion_m` in front of it) or behind it. Tighter
/// than [`judge`]'s `delta_z_m`, which lets a surface 2 cm in front pass for the voxel itself:
/// a handle seen from behind its door is hidden, not in plain view. The mean, not the nearest
/// pixel: under depth noise the nearest pixel of an oblique table top lies in front of the
/// spot where a phone lay, and that spot is in plain view.
pub fn in_plain_view(
    view: &View<'_>,
    camera_from_map: &Iso3,
    centre_map: &Point3,
    voxel_size: Real,
    occlusion_m: Real,
    cfg: &UpdateConfig,
) -> bool {
    observe(view, camera_from_map, centre_map, voxel_size, cfg)
        .is_some_and(|o| o.mean >= o.z - occlusion_m)
}

/// Judges one voxel in one view (Eq. 8-12). `surface_normal` gives the unit normal of the
/// stored surface at the voxel (map frame), asked for only when the footprint rule would fire.
pub fn judge(
    view: &View<'_>,
    camera_from_map: &Iso3,
    centre_map: &Point3,
    color: &[Real; 3],
    voxel_size: Real,
    cfg: &UpdateConfig,
    surface_normal: &dyn Fn() -> Option<Vec3>,
) -> Verdict {
    let Some(Observation {
        p_cam,
        z,
        observed,
        smooth,
        mean: _,
        footprint_nearest,
        u0,
        v0,
        radius,
    }) = observe(view, camera_from_map, centre_map, voxel_size, cfg)
    else {
        return Verdict::Unseen;
    };
    let cam = view.camera;
    let half_diagonal = 0.5 * (3.0 as Real).sqrt() * voxel_size;
    // Eq. 12's first rule on the voxel's own pixels: at a depth edge the window's nearest
    // pixel may be another surface beside the voxel (the new place of the object it belonged
    // to); every pixel of its footprint seeing far behind it is seeing through it. Only where
    // the stored surface at the voxel (`surface_normal`, map frame) faces the camera: a face
    // seen edge on lies centimetres behind its own outer voxel layer along the ray, and a
    // ray that grazes it past its end sees what lies beyond.
    if cfg.footprint_see_through
        && !smooth
        && footprint_nearest.is_some_and(|d| d > z + cfg.delta_z_m)
        && surface_normal().is_some_and(|n| {
            let ray =
                (centre_map - Point3::from(view.map_from_camera.translation.vector)).normalize();
            ray.dot(&n).abs() >= cfg.footprint_max_incidence_deg.to_radians().cos()
        })
    {
        return Verdict::Contradicted;
    }
    if observed < z - cfg.delta_z_m {
        // A surface in front of the voxel hides it.
        return Verdict::Unseen;
    }
    let behind = observed - z;
    if behind <= cfg.delta_z_m.min(cfg.delta_z_color_m) {
        return Verdict::Confirmed; // neither rule of Eq. 12 can fire: skip the normal below
    }
    // Over a smooth surface, also ask that the voxel lies off it by more than a voxel centre
    // touching it can (half the diagonal): at a grazing view a few millimetres of offset
    // along the normal become centimetres of depth, and a table top's own voxels would go.
    let off_surface = !smooth || {
        let normal = window_normal(view, u0, v0, radius);
        // The window's mean is the surface at the centre pixel (not at the voxel's sub-pixel
        // projection: at a grazing view half a pixel is centimetres of depth).
        let on_surface = cam.back_project(u0 as Real, v0 as Real, observed);
        normal.is_none_or(|n| (n.dot(&(on_surface - p_cam))).abs() > half_diagonal)
    };
    if behind > cfg.delta_z_m && off_surface {
        return Verdict::Contradicted; // Eq. 12, first rule
    }
    if behind > cfg.delta_z_color_m && off_surface {
        // Eq. 11: colour difference at the voxel's own pixel.
        if let Some(rgb) = view.rgb.get(u0 as u32, v0 as u32) {
            let diff = (0..3)
                .map(|c| {
                    let d = rgb[c] as Real / 255.0 - color[c];
                    d * d
                })
                .sum::<Real>()
                .sqrt();
            if diff > cfg.delta_c {
                return Verdict::Contradicted; // Eq. 12, second rule
            }
        }
    }
    Verdict::Confirmed
}

/// The unit normal of the surface seen around (u0, v0), from the pixels `r` away along u and v
/// (all valid when the window is smooth).
fn window_normal(view: &View<'_>, u0: i64, v0: i64, r: i64) -> Option<Vec3> {
    let point = |u: i64, v: i64| -> Option<Point3> {
        if u < 0 || v < 0 {
            return None;
        }
        let d = view.depth.get(u as u32, v as u32)?;
        Some(view.camera.back_project(u as Real, v as Real, d))
    };
    let du = point(u0 + r, v0)? - point(u0 - r, v0)?;
    let dv = point(u0, v0 + r)? - point(u0, v0 - r)?;
    du.cross(&dv).try_normalize(1e-12)
}

/// Whether the depth around (u0, v0) is a plane to within `tol_m`: over a plane, inverse
/// depth is linear in the pixel coordinates, so along the four axes through the centre the
/// centre's inverse depth is the mean of the two pixels `r` away. A depth edge inside the
/// window breaks this along the axes that cross it.
fn locally_planar(view: &View<'_>, u0: i64, v0: i64, r: i64, tol_m: Real) -> bool {
    let at = |du: i64, dv: i64| -> Option<Real> {
        let (u, v) = (u0 + du, v0 + dv);
        if u < 0 || v < 0 {
            return None;
        }
        view.depth.get(u as u32, v as u32)
    };
    let Some(c) = at(0, 0) else {
        return false;
    };
    [(1, 0), (0, 1), (1, 1), (1, -1)].iter().all(|&(a, b)| {
        match (at(a * r, b * r), at(-a * r, -b * r)) {
            // The inverse-depth residual, back in metres at the centre's depth.
            (Some(p), Some(q)) => ((1.0 / c - 0.5 * (1.0 / p + 1.0 / q)) * c * c).abs() <= tol_m,
            _ => false,
        }
    })
}

/// The normal of the stored surface at a voxel: the direction of least spread of its
/// object's voxels within two voxels (keys, so unitless); `None` with fewer than 6 of them or
/// where they do not lie in one plane (spread across it over a quarter of the spread along).
fn stored_normal(stored: &HashSet<(u32, VoxelKey)>, voxel: &StoredVoxel) -> Option<Vec3> {
    let mut points = Vec::new();
    for dx in -2..=2 {
        for dy in -2..=2 {
            for dz in -2..=2 {
                let k = [voxel.key[0] + dx, voxel.key[1] + dy, voxel.key[2] + dz];
                if stored.contains(&(voxel.object, k)) {
                    points.push(Vec3::new(dx as Real, dy as Real, dz as Real));
                }
            }
        }
    }
    if points.len() < 6 {
        return None;
    }
    let mean = points.iter().sum::<Vec3>() / points.len() as Real;
    let cov = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<nalgebra::Matrix3<Real>>();
    let eigen = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    // A plane, not a corner or an edge where two faces meet (their normal is neither's).
    (eigen.eigenvalues[order[0]] <= 0.25 * eigen.eigenvalues[order[1]])
        .then(|| eigen.eigenvectors.column(order[0]).into_owned())
}

/// Judges every voxel in every view. A voxel is obsolete when more views contradict it than
/// confirm it, so one noisy view cannot delete a surface that others still see.
pub fn find_obsolete(
    voxels: impl IntoIterator<Item = StoredVoxel>,
    views: &[View<'_>],
    voxel_size: Real,
    cfg: &UpdateConfig,
) -> ObsoleteReport {
    let camera_from_map: Vec<Iso3> = views.iter().map(|v| v.map_from_camera.inverse()).collect();
    let mut report = ObsoleteReport::default();
    let voxels: Vec<StoredVoxel> = voxels.into_iter().collect();
    // Only the footprint rule asks for the stored surface: with it off, no set to build.
    let stored: HashSet<(u32, VoxelKey)> = if cfg.footprint_see_through {
        voxels.iter().map(|v| (v.object, v.key)).collect()
    } else {
        HashSet::new()
    };
    for voxel in &voxels {
        *report.total.entry(voxel.object).or_default() += 1;
        let centre = Point3::new(
            voxel.key[0] as Real * voxel_size,
            voxel.key[1] as Real * voxel_size,
            voxel.key[2] as Real * voxel_size,
        );
        let normal = std::cell::OnceCell::new();
        let surface_normal = || *normal.get_or_init(|| stored_normal(&stored, voxel));
        let (mut confirmed, mut contradicted) = (0u32, 0u32);
        for (view, cfm) in views.iter().zip(&camera_from_map) {
            match judge(
                view,
                cfm,
                &centre,
                &voxel.color,
                voxel_size,
                cfg,
                &surface_normal,
            ) {
                Verdict::Unseen => {}
                Verdict::Confirmed => confirmed += 1,
                Verdict::Contradicted => contradicted += 1,
            }
        }
        if confirmed + contradicted > 0 {
            *report.visible.entry(voxel.object).or_default() += 1;
        }
        if contradicted > confirmed {
            report
                .obsolete
                .entry(voxel.object)
                .or_default()
                .insert(voxel.key);
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::UnitQuat;

    const S: Real = 0.01;

    fn camera() -> Pinhole {
        Pinhole {
            fx: 385.0,
            fy: 385.0,
            cx: 159.5,
            cy: 119.5,
            width: 320,
            height: 240,
        }
    }

    /// A camera at the origin of the map looking along +x (optical z = map x).
    fn map_from_camera() -> Iso3 {
        // optical (x right, y down, z forward) -> map (x forward, y left, z up)
        let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
        Iso3::from_parts(Vec3::zeros().into(), UnitQuat::from_rotation_matrix(&rot))
    }

    /// Depth of a wall at map x = `wall_x` over the whole image (metres along the optical
    /// axis equal map x for this camera), with one rectangle of pixels nearer at `box_x`.
    fn depth_image(
        wall_x: Real,
        nearer: Option<(std::ops::Range<u32>, std::ops::Range<u32>, Real)>,
    ) -> DepthImage {
        let cam = camera();
        let mut d = DepthImage::new(cam.width, cam.height);
        for v in 0..cam.height {
            for u in 0..cam.width {
                let mut z = wall_x;
                if let Some((us, vs, bx)) = &nearer
                    && us.contains(&u)
                    && vs.contains(&v)
                {
                    z = *bx;
                }
                d.data[(v * cam.width + u) as usize] = z;
            }
        }
        d
    }

    /// Voxels of a small cube of side `n` voxels centred on map (x, 0, 0).
    fn cube(object: u32, x_cm: i32, n: i32, color: [Real; 3]) -> Vec<StoredVoxel> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in -n / 2..n - n / 2 {
                for k in -n / 2..n - n / 2 {
                    v.push(StoredVoxel {
                        object,
                        key: [x_cm + i, j, k],
                        color,
                    });
                }
            }
        }
        v
    }

    #[test]
    fn moved_object_is_obsolete_and_present_object_confirmed() {
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let cfg = UpdateConfig::default();
        // The new view sees only a wall at 3 m: a cube stored at 1.5 m has gone.
        let depth = depth_image(3.0, None);
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let gone = cube(1, 150, 6, [0.0; 3]);
        let report = find_obsolete(gone.clone(), &[view], S, &cfg);
        assert_eq!(report.obsolete_voxels(), gone.len());
        // The wall itself (stored at 3 m) is confirmed.
        let wall: Vec<StoredVoxel> = (-5..5)
            .map(|j| StoredVoxel {
                object: 2,
                key: [300, j, 0],
                color: [0.0; 3],
            })
            .collect();
        let report = find_obsolete(wall, &[view], S, &cfg);
        assert_eq!(report.obsolete_voxels(), 0);
        assert_eq!(report.visible.get(&2), Some(&10));
    }

    #[test]
    fn occluded_object_survives() {
        // A box at 1 m fills the middle of the image; an object stored at 2 m behind it is
        // hidden, not contradicted, even though the wall behind is at 3 m elsewhere.
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let depth = depth_image(3.0, Some((100..220, 60..180, 1.0)));
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let cfg = UpdateConfig::default();
        let hidden = cube(7, 200, 8, [0.2; 3]);
        let report = find_obsolete(hidden.clone(), &[view], S, &cfg);
        assert_eq!(
            report.obsolete_voxels(),
            0,
            "occluded voxels must never be deleted"
        );
        assert_eq!(report.visible.get(&7), None, "and they were not seen");
        assert_eq!(report.total.get(&7), Some(&hidden.len()));
    }

    #[test]
    fn colour_rule_needs_both_depth_gap_and_colour_change() {
        let cam = camera();
        let mut rgb = RgbImage::new(cam.width, cam.height);
        for px in rgb.data.chunks_mut(3) {
            px.copy_from_slice(&[255, 0, 0]);
        }
        let cfg = UpdateConfig::default();
        // The surface is observed 1.5 cm behind the voxel: between δ'_z and δ_z.
        let depth = depth_image(1.515, None);
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let red = StoredVoxel {
            object: 1,
            key: [150, 0, 0],
            color: [1.0, 0.0, 0.0],
        };
        let blue = StoredVoxel {
            object: 2,
            key: [150, 0, 0],
            color: [0.0, 0.0, 1.0],
        };
        let cfm = view.map_from_camera.inverse();
        let c = Point3::new(1.5, 0.0, 0.0);
        assert_eq!(
            judge(&view, &cfm, &c, &red.color, S, &cfg, &|| None),
            Verdict::Confirmed
        );
        assert_eq!(
            judge(&view, &cfm, &c, &blue.color, S, &cfg, &|| None),
            Verdict::Contradicted
        );
    }

    #[test]
    fn silhouette_voxels_are_not_deleted() {
        // The stored cube is still there (observed at 1.5 m over its own pixels, wall at 3 m
        // around it): voxels on its outline see the wall in part of their window, the cube in
        // the rest, and must stay.
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let cfg = UpdateConfig::default();
        let cube_voxels = cube(3, 150, 10, [0.0; 3]);
        // Pixel extent of the cube's front face at 1.5 m: +-5 cm -> +-12.8 px around centre.
        let depth = depth_image(3.0, Some((147..173, 107..133, 1.5)));
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let front: Vec<StoredVoxel> = cube_voxels
            .into_iter()
            .filter(|v| v.key[0] == 150)
            .collect();
        let report = find_obsolete(front.clone(), &[view], S, &cfg);
        assert_eq!(report.obsolete_voxels(), 0);
        assert_eq!(report.visible.get(&3), Some(&front.len()));
    }

    #[test]
    fn a_stale_voxel_beside_a_nearer_surface_is_judged_by_its_own_footprint() {
        // A surface at 1.5 m now fills the pixels from u = 160 rightwards, the wall at 3 m the
        // rest. A voxel stored at 1.5 m whose projection lies 3 px left of that edge (u 157)
        // has the surface in its window's margin, so the window's nearest pixel passes for it;
        // the 3 x 3 pixels of its own footprint all see the wall: it is seen through.
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let depth = depth_image(3.0, Some((160..200, 100..140, 1.5)));
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let cfm = view.map_from_camera.inverse();
        let cfg = UpdateConfig {
            footprint_see_through: true,
            ..UpdateConfig::default()
        };
        // The stored surface faces the camera (its normal along the view, map x).
        let facing = || Some(Vec3::x());
        // Map y = 1 cm projects to u = 159.5 - 385 x 0.01 / 1.5 = 156.9.
        let beside = Point3::new(1.5, 0.01, 0.0);
        assert_eq!(
            judge(&view, &cfm, &beside, &[0.0; 3], S, &cfg, &facing),
            Verdict::Contradicted
        );
        // On the edge (u 159.5) and on the surface (u 162) the footprint holds the surface.
        for y in [0.0, -0.01] {
            let on = Point3::new(1.5, y, 0.0);
            assert_eq!(
                judge(&view, &cfm, &on, &[0.0; 3], S, &cfg, &facing),
                Verdict::Confirmed,
                "y = {y}"
            );
        }
        // Seen edge on (the stored surface's normal across the ray), it is not read.
        assert_eq!(
            judge(
                &view,
                &cfm,
                &beside,
                &[0.0; 3],
                S,
                &cfg,
                &|| Some(Vec3::y())
            ),
            Verdict::Confirmed
        );
        // Nor without a stored surface to read.
        assert_eq!(
            judge(&view, &cfm, &beside, &[0.0; 3], S, &cfg, &|| None),
            Verdict::Confirmed
        );
        // Without the rule the margin's nearest pixel keeps the stale voxel.
        let margin_only = UpdateConfig {
            footprint_see_through: false,
            ..cfg
        };
        assert_eq!(
            judge(&view, &cfm, &beside, &[0.0; 3], S, &margin_only, &facing),
            Verdict::Confirmed
        );
    }

    #[test]
    fn the_stored_normal_is_a_planes_and_none_at_a_corner() {
        let at = |key: VoxelKey| StoredVoxel {
            object: 1,
            key,
            color: [0.0; 3],
        };
        // A face of two layers (z 0 and 1), 7 x 7 voxels: its normal is z.
        let mut stored: HashSet<(u32, VoxelKey)> = HashSet::new();
        for x in -3..=3 {
            for y in -3..=3 {
                for z in 0..2 {
                    stored.insert((1, [x, y, z]));
                }
            }
        }
        let n = stored_normal(&stored, &at([0, 0, 0])).expect("a plane");
        assert!(n.z.abs() > 0.99, "{n:?}");
        // Another object's voxels are not this one's surface.
        assert_eq!(
            stored_normal(
                &stored,
                &StoredVoxel {
                    object: 2,
                    ..at([0, 0, 0])
                }
            ),
            None
        );
        // Where a wall meets the face (x = 0 .. 1 up to z = 6), no one normal.
        for y in -3..=3 {
            for z in 0..7 {
                stored.insert((1, [0, y, z]));
                stored.insert((1, [1, y, z]));
            }
        }
        assert_eq!(stored_normal(&stored, &at([0, 0, 1])), None);
    }

    /// A table top 0.2 m below the camera, seen at about 7 degrees at 1.5 m: a phone that lay
    /// on it (voxels 1 and 2 cm above the top) has gone, the top's own voxels (0 to 0.5 cm
    /// off the plane, as rounding to voxel centres leaves them) are still there. The nearest
    /// depth of the window lies 9 cm in front of the spot under the phone and used to shield
    /// it; the top's voxels lie 4 cm in front of the surface along the ray and must stay.
    #[test]
    fn flat_object_leaving_an_oblique_surface_is_obsolete_and_the_surface_stays() {
        let cam = camera();
        let mut rgb = RgbImage::new(cam.width, cam.height);
        rgb.data.fill(200); // the table top is light; the phone was dark
        let cfg = UpdateConfig::default();
        let mut depth = DepthImage::new(cam.width, cam.height);
        for v in 0..cam.height {
            for u in 0..cam.width {
                let dy = (v as Real - cam.cy) / cam.fy;
                // Optical y is map -z: the plane z = -0.2 is met at depth 0.2 / dy.
                depth.data[(v * cam.width + u) as usize] = if dy > 0.05 { 0.2 / dy } else { 3.0 };
            }
        }
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let layer = |object: u32, z_key: i32, colour: Real| {
            let mut v = Vec::new();
            for x in 145..155 {
                for y in -3..3 {
                    v.push(StoredVoxel {
                        object,
                        key: [x, y, z_key],
                        color: [colour; 3],
                    });
                }
            }
            v
        };
        let mut phone = layer(1, -19, 0.1);
        phone.extend(layer(1, -18, 0.1));
        let report = find_obsolete(phone.clone(), std::slice::from_ref(&view), S, &cfg);
        assert_eq!(report.visible.get(&1), Some(&phone.len()));
        let gone = report.obsolete.get(&1).cloned().unwrap_or_default();
        let kept: Vec<_> = phone
            .iter()
            .filter(|v| !gone.contains(&v.key))
            .map(|v| v.key)
            .collect();
        assert_eq!(
            report.obsolete_voxels(),
            phone.len(),
            "the phone has gone: {kept:?}"
        );
        // The top's own voxels, centres on the plane (key -20)...
        let top = layer(2, -20, 200.0 / 255.0);
        let report = find_obsolete(top.clone(), std::slice::from_ref(&view), S, &cfg);
        assert_eq!(report.obsolete_voxels(), 0, "the table top stays");
        let mut lower = depth.clone();
        for d in &mut lower.data {
            if *d < 3.0 {
                // The same plane 0.5 cm lower: now the top's voxels sit 0.5 cm above it.
                *d *= 0.205 / 0.2;
            }
        }
        let view = View {
            depth: &lower,
            ..view
        };
        let report = find_obsolete(top, &[view], S, &cfg);
        assert_eq!(
            report.obsolete_voxels(),
            0,
            "half a voxel above the surface stays"
        );
    }

    #[test]
    fn invalid_depth_is_no_evidence() {
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let mut depth = DepthImage::new(cam.width, cam.height);
        for (i, d) in depth.data.iter_mut().enumerate() {
            *d = if i % 2 == 0 { Real::NAN } else { 0.0 };
        }
        let view = View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: &depth,
            rgb: &rgb,
        };
        let report = find_obsolete(
            cube(1, 150, 4, [0.0; 3]),
            &[view],
            S,
            &UpdateConfig::default(),
        );
        assert_eq!(report.visible_voxels(), 0);
        assert_eq!(report.contradicted_fraction(), 0.0);
        // No views at all: nothing seen, nothing deleted.
        let report = find_obsolete(cube(1, 150, 4, [0.0; 3]), &[], S, &UpdateConfig::default());
        assert_eq!(report.obsolete_voxels(), 0);
    }

    #[test]
    fn majority_of_views_decides() {
        let cam = camera();
        let rgb = RgbImage::new(cam.width, cam.height);
        let cfg = UpdateConfig::default();
        let empty = depth_image(3.0, None);
        let present = depth_image(1.495, None);
        let mk = |d| View {
            camera: &cam,
            map_from_camera: map_from_camera(),
            depth: d,
            rgb: &rgb,
        };
        let v = [StoredVoxel {
            object: 1,
            key: [150, 0, 0],
            color: [0.0; 3],
        }];
        // Two views confirm, one contradicts: kept.
        let r = find_obsolete(v, &[mk(&present), mk(&empty), mk(&present)], S, &cfg);
        assert_eq!(r.obsolete_voxels(), 0);
        // Two contradict, one confirms: obsolete.
        let r = find_obsolete(v, &[mk(&empty), mk(&empty), mk(&present)], S, &cfg);
        assert_eq!(r.obsolete_voxels(), 1);
    }
}
