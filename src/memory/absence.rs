//! Absence in plain view (issue 11): a stored voxel that new views see unoccluded, but that no
//! detection of its object's class covers, is evidence that the object left.
//!
//! Eq. 10-12 delete a voxel when the camera sees *through* it. A flat object (a phone, keys, a
//! book) is thinner than δ_z: when it leaves a table, the table top lies a centimetre behind
//! its old voxels, which Eq. 12 reads as "still there". The views say otherwise: they show the
//! spot, and the detector, which found the phone at its new place, finds none there. A voxel is
//! absent when at least `update.absence_min_views` views see its place (the depth there is at
//! the voxel or behind it, never more than `update.absence_occlusion_m` in front) and each of them has detections, yet none of them
//! has a mask of the object's class over it. One view that covers it keeps it (a detector that
//! misses an object now and then must not erase it). A view counts only when what it sees of
//! the object covers at least `detection.min_mask_area_px` pixels: a smaller mask is dropped
//! before association, so no detection there is no evidence (a handle seen edge-on from afar).

use super::object::{MapObject, key_centre};
use super::obsolete::{View, in_plain_view};
use crate::config::UpdateConfig;
use crate::geometry::math::{Iso3, Point3, Real};
use crate::geometry::voxel::VoxelKey;
use crate::perception::Detection;
use std::collections::{BTreeMap, BTreeSet};

/// Voxels of `objects` that the views show without a detection of the object's class, per
/// object. `detections[i]` are the detections of `views[i]`.
pub fn find_absent<'o>(
    objects: impl IntoIterator<Item = &'o MapObject>,
    views: &[View<'_>],
    detections: &[&[Detection]],
    voxel_size: Real,
    min_mask_area_px: u32,
    cfg: &UpdateConfig,
) -> BTreeMap<u32, BTreeSet<VoxelKey>> {
    let mut out = BTreeMap::new();
    if cfg.absence_min_views == 0 {
        return out;
    }
    let camera_from_map: Vec<Iso3> = views.iter().map(|v| v.map_from_camera.inverse()).collect();
    for object in objects {
        // The classes this object has been detected as (a table sometimes read as a cabinet).
        let total_votes: u32 = object.class_votes.values().sum();
        let classes: BTreeSet<&str> = object
            .class_votes
            .iter()
            .filter(|(_, n)| 4 * **n >= total_votes)
            .map(|(c, _)| c.as_str())
            .chain(std::iter::once(object.class.as_str()))
            .collect();
        let masks: Vec<Vec<&Detection>> = detections
            .iter()
            .map(|ds| {
                ds.iter()
                    .filter(|d| classes.contains(d.class_name.as_str()))
                    .collect()
            })
            .collect();
        // Which views see the object, and whether what they see of it is large enough for a
        // detector to find: a detector drops masks under `detection.min_mask_area_px`, so a
        // view that shows a handle as a dozen pixels says nothing of whether it is there.
        let mut seen_by: Vec<Vec<(usize, bool)>> = Vec::with_capacity(object.voxels.len());
        let mut footprints: Vec<BTreeSet<(i64, i64)>> = vec![BTreeSet::new(); views.len()];
        for key in object.voxels.keys() {
            let centre = key_centre(key, voxel_size);
            let mut seen = Vec::new();
            for (i, view) in views.iter().enumerate() {
                if detections.get(i).is_none_or(|d| d.is_empty()) {
                    continue; // a view without detections says nothing of what is there
                }
                let cfm = &camera_from_map[i];
                if !in_plain_view(view, cfm, &centre, voxel_size, cfg.absence_occlusion_m, cfg) {
                    continue;
                }
                if footprints[i].len() < min_mask_area_px as usize {
                    add_footprint(&mut footprints[i], view, cfm, &centre, voxel_size);
                }
                seen.push((
                    i,
                    under_a_mask(view, cfm, &centre, voxel_size, cfg, &masks[i]),
                ));
            }
            seen_by.push(seen);
        }
        let detectable: Vec<bool> = footprints
            .iter()
            .map(|f| f.len() >= min_mask_area_px as usize)
            .collect();
        let mut gone = BTreeSet::new();
        for (key, seen) in object.voxels.keys().zip(&seen_by) {
            let (mut missing, mut covered) = (0u32, 0u32);
            for (i, under_mask) in seen {
                if !detectable[*i] {
                    continue;
                }
                if *under_mask {
                    covered += 1;
                } else {
                    missing += 1;
                }
            }
            if covered == 0 && missing >= cfg.absence_min_views {
                gone.insert(*key);
            }
        }
        if !gone.is_empty() {
            out.insert(object.id, gone);
        }
    }
    out
}

/// Adds the pixels a voxel's cube covers in a view (its projected square) to `pixels`.
fn add_footprint(
    pixels: &mut BTreeSet<(i64, i64)>,
    view: &View<'_>,
    camera_from_map: &Iso3,
    centre: &Point3,
    voxel_size: Real,
) {
    let p = camera_from_map.transform_point(centre);
    let Some(uv) = view.camera.project(&p) else {
        return;
    };
    let cam = view.camera;
    let (hu, hv) = (
        0.5 * cam.fx * voxel_size / p.z,
        0.5 * cam.fy * voxel_size / p.z,
    );
    let (w, h) = (cam.width as i64, cam.height as i64);
    let (u_lo, u_hi) = ((uv.x - hu).round() as i64, (uv.x + hu).round() as i64);
    let (v_lo, v_hi) = ((uv.y - hv).round() as i64, (uv.y + hv).round() as i64);
    for v in v_lo.max(0)..v_hi.max(v_lo + 1).min(h) {
        for u in u_lo.max(0)..u_hi.max(u_lo + 1).min(w) {
            pixels.insert((u, v));
        }
    }
}

/// Whether a mask covers any pixel of the voxel's footprint (plus the visibility margin: the
/// voxel's projection is off by a fraction of a pixel at a mask's border) where the surface
/// seen may be the voxel's own, not one behind it.
fn under_a_mask(
    view: &View<'_>,
    camera_from_map: &Iso3,
    centre: &Point3,
    voxel_size: Real,
    cfg: &UpdateConfig,
    masks: &[&Detection],
) -> bool {
    if masks.is_empty() {
        return false;
    }
    let p = camera_from_map.transform_point(centre);
    let Some(uv) = view.camera.project(&p) else {
        return false;
    };
    let cam = view.camera;
    let r =
        (cam.fx.max(cam.fy) * 0.5 * voxel_size / p.z).ceil() as i64 + cfg.window_margin_px as i64;
    let (u0, v0) = ((uv.x + 0.5).floor() as i64, (uv.y + 0.5).floor() as i64);
    for v in (v0 - r).max(0)..=(v0 + r).min(cam.height as i64 - 1) {
        for u in (u0 - r).max(0)..=(u0 + r).min(cam.width as i64 - 1) {
            if !masks.iter().any(|d| d.mask.contains(u as u32, v as u32)) {
                continue;
            }
            // A masked pixel whose surface lies beyond the voxel by more than Eq. 12's δ_z
            // shows an object of the class *behind* the voxel's place, seen through it (a pen
            // moved along its length, seen end on: the old tail's pixels show the pen's new
            // place behind it). It covers the voxel only when its surface may be the voxel's.
            let seen_through = view
                .depth
                .get(u as u32, v as u32)
                .is_some_and(|d| d > p.z + cfg.delta_z_m);
            if !seen_through {
                return true;
            }
        }
    }
    false
}
