//! Parts follow their parent (issue 11): when a cabinet's door swings open or its drawer slides
//! out, the handle riding on that front moves with it, but the robot often cannot see the
//! handle at its new place (an opened door shows its edge or its inside to the camera). What
//! the new views do show is the parent's own change: the front's old surface is contradicted
//! (free space now, Eq. 10-12) and the front's new surface is integrated into the parent. This
//! module recovers the front's rigid motion from those two voxel sets, so that the update can
//! carry the parts along and check the carried part against the views.
//!
//! Only the motions furniture fronts make are searched: a turn about a vertical hinge at one
//! end of the front (a door) and a slide along the front's horizontal normal (a drawer). A
//! general 6-DoF registration of two partial surfaces that share no points has no unique
//! answer; the articulated model does, and each hypothesis is scored by how much of the moved
//! old front lands on the newly seen surface.

use super::object::key_centre as centre;
use crate::config::UpdateConfig;
use crate::geometry::math::{Point3, Real};
use crate::geometry::voxel::VoxelKey;
use std::collections::HashSet;

/// Lost front voxels scored per hypothesis at most (an even subsample of the rest).
const MAX_SCORED: usize = 600;

/// A furniture front's motion, in the map frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrontMotion {
    /// A turn by `angle_rad` (counter-clockwise seen from above) about the vertical axis
    /// through `hinge` (x, y in metres).
    Revolute { hinge: [Real; 2], angle_rad: Real },
    /// A slide by `travel` (x, y in metres).
    Prismatic { travel: [Real; 2] },
}

impl FrontMotion {
    /// How a horizontal direction on the front turns.
    pub fn turn(&self, d: [Real; 2]) -> [Real; 2] {
        match *self {
            FrontMotion::Revolute { angle_rad, .. } => {
                let (s, c) = angle_rad.sin_cos();
                [c * d[0] - s * d[1], s * d[0] + c * d[1]]
            }
            FrontMotion::Prismatic { .. } => d,
        }
    }

    /// Where a point on the front goes.
    pub fn apply(&self, p: &Point3) -> Point3 {
        match *self {
            FrontMotion::Revolute { hinge, angle_rad } => {
                let (s, c) = angle_rad.sin_cos();
                let (dx, dy) = (p.x - hinge[0], p.y - hinge[1]);
                Point3::new(hinge[0] + c * dx - s * dy, hinge[1] + s * dx + c * dy, p.z)
            }
            FrontMotion::Prismatic { travel } => Point3::new(p.x + travel[0], p.y + travel[1], p.z),
        }
    }
}

/// The best motion found and the share of the lost front it puts on newly seen surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionFit {
    pub motion: FrontMotion,
    pub support: Real,
    /// The front's horizontal normal before the motion (unit x, y; either sign).
    pub normal: [Real; 2],
}

fn key_of(p: &Point3, s: Real) -> VoxelKey {
    [
        (p.x / s).round() as i32,
        (p.y / s).round() as i32,
        (p.z / s).round() as i32,
    ]
}

/// `keys` grown by `r` voxels in every direction (Chebyshev), for O(1) "near a key" tests.
fn dilated(keys: &[VoxelKey], r: i32) -> HashSet<VoxelKey> {
    let mut out = HashSet::with_capacity(keys.len() * ((2 * r + 1).pow(3) as usize).min(27));
    for k in keys {
        for dx in -r..=r {
            for dy in -r..=r {
                for dz in -r..=r {
                    out.insert([k[0] + dx, k[1] + dy, k[2] + dz]);
                }
            }
        }
    }
    out
}

/// Finds the door turn or drawer slide that carries the parent's `lost` voxels (contradicted by
/// the new views) onto its `gained` voxels (integrated from them). `None` when the lost set is
/// too small to be a front or no hypothesis reaches `update.part_follow_min_support`.
///
/// `outside` is a point (x, y) on the front's outer side, where its part sits: a front opens
/// outwards, so only motions that take it out of the body are tried. Without that, the body's
/// own inside, newly seen through the opened door, looks like the front slid into it (the
/// cabinet's back wall lies parallel to the door, one cabinet depth behind it).
pub fn estimate_front_motion(
    lost: &[VoxelKey],
    gained: &[VoxelKey],
    outside: [Real; 2],
    voxel_size: Real,
    cfg: &UpdateConfig,
) -> Option<MotionFit> {
    if lost.len() < cfg.part_follow_min_front_voxels as usize || gained.is_empty() {
        return None;
    }
    let s = voxel_size;
    let pts: Vec<Point3> = lost.iter().map(|k| centre(k, s)).collect();
    // The front's horizontal direction: the principal axis of its footprint.
    let n = pts.len() as Real;
    let (mx, my) = (
        pts.iter().map(|p| p.x).sum::<Real>() / n,
        pts.iter().map(|p| p.y).sum::<Real>() / n,
    );
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &pts {
        let (dx, dy) = (p.x - mx, p.y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = [theta.cos(), theta.sin()];
    let normal = [-dir[1], dir[0]];
    let side = (outside[0] - mx) * normal[0] + (outside[1] - my) * normal[1];
    let out = if side >= 0.0 {
        normal
    } else {
        [-normal[0], -normal[1]]
    };
    let centroid = Point3::new(mx, my, 0.0);
    let opens_outwards = |m: &FrontMotion| {
        let d = m.apply(&centroid) - centroid;
        d.x * out[0] + d.y * out[1] > 0.0
    };
    let along = |p: &Point3| (p.x - mx) * dir[0] + (p.y - my) * dir[1];
    let (lo, hi) = pts.iter().fold((Real::MAX, Real::MIN), |(lo, hi), p| {
        let a = along(p);
        (lo.min(a), hi.max(a))
    });

    let stride = pts.len().div_ceil(MAX_SCORED).max(1);
    let scored: Vec<Point3> = pts.iter().step_by(stride).copied().collect();
    let r = (cfg.part_follow_tolerance_m / s).round().max(1.0) as i32;
    let near_gained = dilated(gained, r);
    let support = |m: &FrontMotion| {
        let hits = scored
            .iter()
            .filter(|p| near_gained.contains(&key_of(&m.apply(p), s)))
            .count();
        hits as Real / scored.len() as Real
    };

    let mut hypotheses = Vec::new();
    for end in [lo, hi] {
        let hinge = [mx + end * dir[0], my + end * dir[1]];
        let max_deg = cfg.part_follow_max_angle_deg.round() as i32;
        for deg in 5..=max_deg {
            for sign in [1.0, -1.0] {
                hypotheses.push(FrontMotion::Revolute {
                    hinge,
                    angle_rad: sign * (deg as Real).to_radians(),
                });
            }
        }
    }
    let steps = (cfg.part_follow_max_travel_m / s).floor() as i32;
    for k in 2..=steps {
        for sign in [1.0, -1.0] {
            let t = sign * k as Real * s;
            hypotheses.push(FrontMotion::Prismatic {
                travel: [t * normal[0], t * normal[1]],
            });
        }
    }
    let mut best: Option<MotionFit> = None;
    for m in hypotheses.into_iter().filter(opens_outwards) {
        let sup = support(&m);
        if best.is_none_or(|b| sup > b.support) {
            best = Some(MotionFit {
                motion: m,
                support: sup,
                normal,
            });
        }
    }
    let best = best.filter(|b| b.support >= cfg.part_follow_min_support)?;
    // The grid search is as coarse as its steps and its tolerance (several hypotheses land the
    // whole front within 2 cm); a planar ICP from it puts the hinge where the surfaces agree.
    let gained_pts: Vec<Point3> = gained.iter().map(|k| centre(k, s)).collect();
    let refined = refine(
        &best.motion,
        &scored,
        &gained_pts,
        cfg.part_follow_tolerance_m,
    )
    .map(|m| {
        // ICP of a plane onto a plane slides freely along it, and the lost front is often
        // shorter than the door (near the hinge the open door still fills the old place): the
        // slide is fixed by asking that the moved front also cover the newly seen surface in
        // its own plane, not only land on it.
        let m = slide_to_cover(&m, &scored, gained, dir, normal, s, cfg);
        MotionFit {
            motion: m,
            support: support(&m),
            normal,
        }
    })
    .filter(|r| r.support >= best.support - 0.05 && opens_outwards(&r.motion));
    Some(refined.unwrap_or(best))
}

/// The motion followed by a slide of `by` metres along the moved front's direction.
fn slid(m: &FrontMotion, dir_after: [Real; 2], by: Real) -> FrontMotion {
    let mut p = Planar::of(m);
    p.t = [p.t[0] + by * dir_after[0], p.t[1] + by * dir_after[1]];
    p.motion()
}

/// Slides a door turn along the moved front so that the front's free end meets the end of the
/// newly seen surface in its plane. The lost front's free end is whole (the door left that
/// place entirely), its hinge end may not be (the open door still fills the corner at the
/// hinge), so the free end is the one to trust. A drawer slide keeps only its travel along the
/// front's normal (sideways, a plane slides on itself).
fn slide_to_cover(
    m: &FrontMotion,
    front: &[Point3],
    gained: &[VoxelKey],
    dir: [Real; 2],
    normal: [Real; 2],
    s: Real,
    cfg: &UpdateConfig,
) -> FrontMotion {
    let hinge = match *m {
        FrontMotion::Prismatic { travel } => {
            let along = travel[0] * normal[0] + travel[1] * normal[1];
            return FrontMotion::Prismatic {
                travel: [along * normal[0], along * normal[1]],
            };
        }
        FrontMotion::Revolute { hinge, .. } => hinge,
    };
    let tol = cfg.part_follow_tolerance_m;
    let moved: Vec<Point3> = front.iter().map(|p| m.apply(p)).collect();
    let d = m.turn(dir);
    let n_after = m.turn(normal);
    let along = |x: Real, y: Real| (x - hinge[0]) * d[0] + (y - hinge[1]) * d[1];
    let (lo, hi) = moved.iter().fold((Real::MAX, Real::MIN), |(lo, hi), p| {
        let a = along(p.x, p.y);
        (lo.min(a), hi.max(a))
    });
    // u points from the hinge to the free end.
    let (u, free) = if hi.abs() >= lo.abs() {
        (1.0, hi)
    } else {
        (-1.0, -lo)
    };
    let off0 = moved
        .iter()
        .map(|p| (p.x - hinge[0]) * n_after[0] + (p.y - hinge[1]) * n_after[1])
        .sum::<Real>()
        / moved.len().max(1) as Real;
    let (zlo, zhi) = moved.iter().fold((Real::MAX, Real::MIN), |(lo, hi), p| {
        (lo.min(p.z), hi.max(p.z))
    });
    let reach = 0.1 as Real;
    let bins = (2.0 * reach / s).round() as usize + 1;
    let mut filled = vec![false; bins];
    for k in gained {
        let g = centre(k, s);
        let off = (g.x - hinge[0]) * n_after[0] + (g.y - hinge[1]) * n_after[1];
        if (off - off0).abs() > tol || g.z < zlo - tol || g.z > zhi + tol {
            continue;
        }
        let a = u * along(g.x, g.y) - (free - reach);
        if a < -0.5 * s {
            continue;
        }
        let i = (a / s).round() as usize;
        if i < bins {
            filled[i] = true;
        }
    }
    // The newly seen surface runs from inside the door outwards; its end is the last filled
    // bin before a gap of two.
    if !filled.first().copied().unwrap_or(false) && !filled.get(1).copied().unwrap_or(false) {
        return *m;
    }
    let mut end = 0usize;
    let mut gap = 0;
    for (i, f) in filled.iter().enumerate() {
        if *f {
            end = i;
            gap = 0;
        } else {
            gap += 1;
            if gap >= 2 {
                break;
            }
        }
    }
    let by = (free - reach + end as Real * s) - free;
    slid(m, [u * d[0], u * d[1]], by)
}

/// A planar rigid motion `p -> R(angle) p + t` (x, y only).
#[derive(Clone, Copy, Debug)]
struct Planar {
    angle: Real,
    t: [Real; 2],
}

impl Planar {
    fn of(m: &FrontMotion) -> Self {
        match *m {
            FrontMotion::Revolute { hinge, angle_rad } => {
                // h + R (p - h) = R p + (h - R h)
                let (s, c) = angle_rad.sin_cos();
                Planar {
                    angle: angle_rad,
                    t: [
                        hinge[0] - (c * hinge[0] - s * hinge[1]),
                        hinge[1] - (s * hinge[0] + c * hinge[1]),
                    ],
                }
            }
            FrontMotion::Prismatic { travel } => Planar {
                angle: 0.0,
                t: travel,
            },
        }
    }

    /// The same motion as a door turn (about its fixed point) or, when it barely turns, a
    /// slide.
    fn motion(&self) -> FrontMotion {
        if self.angle.abs() < (0.5 as Real).to_radians() {
            return FrontMotion::Prismatic { travel: self.t };
        }
        // (I - R) h = t
        let (s, c) = self.angle.sin_cos();
        let (a, b, cc, d) = (1.0 - c, s, -s, 1.0 - c);
        let det = a * d - b * cc;
        FrontMotion::Revolute {
            hinge: [
                (d * self.t[0] - b * self.t[1]) / det,
                (-cc * self.t[0] + a * self.t[1]) / det,
            ],
            angle_rad: self.angle,
        }
    }
}

/// Planar point-to-point ICP of the front's lost points onto the gained surface, from `start`;
/// pairs farther than twice the tolerance are left out (the inside of an opened cabinet is
/// newly seen too). `None` when it finds too few pairs.
fn refine(
    start: &FrontMotion,
    lost: &[Point3],
    gained: &[Point3],
    tolerance_m: Real,
) -> Option<FrontMotion> {
    let tree = crate::geometry::kdtree::KdTree::new(gained).ok()?;
    let max_d2 = f64::from(2.0 * tolerance_m).powi(2);
    let mut cur = Planar::of(start);
    for _ in 0..30 {
        let m = cur.motion();
        let mut pairs: Vec<([Real; 2], [Real; 2])> = Vec::with_capacity(lost.len());
        for p in lost {
            let q = m.apply(p);
            if let Some(nb) = tree.nearest(&q)
                && nb.dist_sq <= max_d2
            {
                let g = gained[nb.index];
                pairs.push(([q.x, q.y], [g.x, g.y]));
            }
        }
        if pairs.len() < 3 || pairs.len() * 2 < lost.len() {
            return None;
        }
        let n = pairs.len() as Real;
        let ca = pairs
            .iter()
            .fold([0.0; 2], |s, (a, _)| [s[0] + a[0] / n, s[1] + a[1] / n]);
        let cb = pairs
            .iter()
            .fold([0.0; 2], |s, (_, b)| [s[0] + b[0] / n, s[1] + b[1] / n]);
        let (mut sin_sum, mut cos_sum) = (0.0, 0.0);
        for (a, b) in &pairs {
            let (ax, ay) = (a[0] - ca[0], a[1] - ca[1]);
            let (bx, by) = (b[0] - cb[0], b[1] - cb[1]);
            sin_sum += ax * by - ay * bx;
            cos_sum += ax * bx + ay * by;
        }
        let dtheta = sin_sum.atan2(cos_sum);
        let (s, c) = dtheta.sin_cos();
        // The increment maps a to R a + (cb - R ca); composed after the current motion.
        let dt = [
            cb[0] - (c * ca[0] - s * ca[1]),
            cb[1] - (s * ca[0] + c * ca[1]),
        ];
        let (s0, c0) = (s, c);
        cur = Planar {
            angle: cur.angle + dtheta,
            t: [
                c0 * cur.t[0] - s0 * cur.t[1] + dt[0],
                s0 * cur.t[0] + c0 * cur.t[1] + dt[1],
            ],
        };
        if dtheta.abs() < 1e-5 && dt[0].abs() < 1e-5 && dt[1].abs() < 1e-5 {
            break;
        }
    }
    Some(cur.motion())
}

/// Whether a part rides on the front: one of its voxels lies within `update.part_ride_distance_m`
/// of the front's lost voxels.
pub fn rides_on(
    part: &[VoxelKey],
    lost: &[VoxelKey],
    voxel_size: Real,
    cfg: &UpdateConfig,
) -> bool {
    let d2 = cfg.part_ride_distance_m * cfg.part_ride_distance_m;
    part.iter().any(|a| {
        let pa = centre(a, voxel_size);
        lost.iter()
            .any(|b| (centre(b, voxel_size) - pa).norm_squared() <= d2)
    })
}

/// A part's voxel keys carried by the front's motion.
pub fn carry(keys: &[VoxelKey], motion: &FrontMotion, voxel_size: Real) -> Vec<VoxelKey> {
    keys.iter()
        .map(|k| key_of(&motion.apply(&centre(k, voxel_size)), voxel_size))
        .collect()
}

/// The front's outward normal after the motion: the side of the front the part was on.
pub fn outward_after(
    fit: &MotionFit,
    part: &[VoxelKey],
    lost: &[VoxelKey],
    voxel_size: Real,
) -> [Real; 2] {
    let mean = |keys: &[VoxelKey]| {
        let n = keys.len().max(1) as Real;
        let (x, y) = keys
            .iter()
            .fold((0.0, 0.0), |(x, y), k| (x + k[0] as Real, y + k[1] as Real));
        [x * voxel_size / n, y * voxel_size / n]
    };
    let (p, l) = (mean(part), mean(lost));
    let side = (p[0] - l[0]) * fit.normal[0] + (p[1] - l[1]) * fit.normal[1];
    let n = if side >= 0.0 {
        fit.normal
    } else {
        [-fit.normal[0], -fit.normal[1]]
    };
    fit.motion.turn(n)
}

/// Keys shifted by `k` voxels' worth of metres along a horizontal direction.
pub fn shifted(keys: &[VoxelKey], dir: [Real; 2], metres: Real, voxel_size: Real) -> Vec<VoxelKey> {
    keys.iter()
        .map(|k| {
            let c = centre(k, voxel_size);
            key_of(
                &Point3::new(c.x + dir[0] * metres, c.y + dir[1] * metres, c.z),
                voxel_size,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Real = 0.01;

    /// A vertical slab of voxels: a front `w` voxels wide along +x from `x0`, at `y`, `h` high.
    fn front(x0: i32, y: i32, w: i32, h: i32) -> Vec<VoxelKey> {
        let mut v = Vec::new();
        for x in x0..x0 + w {
            for z in 0..h {
                v.push([x, y, z]);
            }
        }
        v
    }

    fn turned(keys: &[VoxelKey], m: &FrontMotion) -> Vec<VoxelKey> {
        carry(keys, m, S)
    }

    #[test]
    fn a_door_turned_about_its_hinge_is_found_and_carries_its_handle() {
        let cfg = UpdateConfig::default();
        // A 60 cm door at y = 0 hinged at x = 0; it opens by 90 degrees towards -y.
        let door = front(0, 0, 60, 70);
        let truth = FrontMotion::Revolute {
            hinge: [0.0, 0.0],
            angle_rad: (-90.0 as Real).to_radians(),
        };
        let mut gained = turned(&door, &truth);
        // The open cabinet's inside, newly seen too, must not mislead the fit.
        gained.extend(front(0, 30, 60, 70));
        let fit = estimate_front_motion(&door, &gained, [0.3, -0.1], S, &cfg).expect("a door turn");
        assert!(fit.support > 0.95, "support {}", fit.support);
        let handle = vec![[55, -2, 30], [55, -2, 31], [55, -2, 32]];
        assert!(rides_on(&handle, &door, S, &cfg));
        let moved = carry(&handle, &fit.motion, S);
        let expect = carry(&handle, &truth, S);
        for (a, b) in moved.iter().zip(&expect) {
            let d = (0..3).map(|i| (a[i] - b[i]).abs()).max().unwrap_or(0);
            assert!(d <= 2, "handle voxel {a:?} should be near {b:?}");
        }
        // The handle went from the door's free end (x = 0.55) to about (0, -0.55).
        assert!(
            moved
                .iter()
                .all(|k| k[0].abs() <= 3 && (k[1] + 55).abs() <= 3)
        );
    }

    #[test]
    fn the_inside_seen_through_an_opened_door_is_not_the_door_slid_in() {
        let cfg = UpdateConfig::default();
        // A 60 cm door at y = 0 on a cabinet 42 cm deep (its body towards +y), opened 90 degrees
        // outwards. The views see the whole back wall and 70 % of the open door.
        let door = front(0, 0, 60, 70);
        let truth = FrontMotion::Revolute {
            hinge: [0.0, 0.0],
            angle_rad: (-90.0 as Real).to_radians(),
        };
        let mut gained: Vec<VoxelKey> = turned(&door, &truth)
            .into_iter()
            .filter(|k| k[1] > -42)
            .collect();
        gained.extend(front(0, 42, 60, 70));
        // The handle is on the outer side (y < 0): the back wall is not the door slid inwards,
        // though it fits the lost door whole.
        let fit = estimate_front_motion(&door, &gained, [0.55, -0.02], S, &cfg).expect("a turn");
        assert!(
            matches!(fit.motion, FrontMotion::Revolute { .. }),
            "{:?}",
            fit.motion
        );
        let handle = vec![[55, -2, 30]];
        let (moved, expect) = (carry(&handle, &fit.motion, S), carry(&handle, &truth, S));
        let d = (0..3).map(|i| (moved[0][i] - expect[0][i]).abs()).max();
        assert!(d <= Some(2), "{moved:?} vs {expect:?}");
        // Told the other side is outside, the same surfaces read as a slide: the rule decides.
        let inwards = estimate_front_motion(&door, &gained, [0.55, 0.5], S, &cfg);
        assert!(
            inwards.is_some_and(|f| matches!(f.motion, FrontMotion::Prismatic { .. })),
            "{inwards:?}"
        );
    }

    #[test]
    fn a_drawer_slid_out_is_found() {
        let cfg = UpdateConfig::default();
        let drawer = front(0, 0, 50, 20);
        let truth = FrontMotion::Prismatic {
            travel: [0.0, -0.3],
        };
        let gained = turned(&drawer, &truth);
        let fit = estimate_front_motion(&drawer, &gained, [0.25, -0.1], S, &cfg).expect("a slide");
        match fit.motion {
            FrontMotion::Prismatic { travel } => {
                assert!(
                    travel[0].abs() < 0.015 && (travel[1] + 0.3).abs() < 0.015,
                    "{travel:?}"
                );
            }
            other => panic!("expected a slide, got {other:?}"),
        }
    }

    #[test]
    fn unrelated_new_surface_gives_no_motion() {
        let cfg = UpdateConfig::default();
        let door = front(0, 0, 60, 70);
        // What the views added lies far from anywhere the door could have gone.
        let gained = front(200, 200, 60, 70);
        assert_eq!(
            estimate_front_motion(&door, &gained, [0.3, -0.1], S, &cfg),
            None
        );
        // Too few lost voxels to be a front at all.
        let speck = front(0, 0, 3, 3);
        assert_eq!(
            estimate_front_motion(&speck, &speck, [0.0, -0.1], S, &cfg),
            None
        );
    }

    #[test]
    fn a_part_away_from_the_front_does_not_ride() {
        let cfg = UpdateConfig::default();
        let door = front(0, 0, 60, 70);
        let far = vec![[30, 40, 30]];
        assert!(!rides_on(&far, &door, S, &cfg));
    }
}
