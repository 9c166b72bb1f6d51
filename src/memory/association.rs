//! Association of new detections with mapped objects (paper III-B, Eq. 3-6) and the merge pass
//! over objects that turned out to be one.

use super::free_space::FreeSpace;
use super::object::{MapObject, VoxelKey, VoxelSet, key_centre, normalized_cosine};
use crate::config::AssociationConfig;
use crate::geometry::math::Real;
use std::collections::BTreeMap;

/// The three similarities of a (detection, object) pair and their weighted sum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Eq. 3: share of the detection's voxels with an object voxel within δ_nn.
    pub geometric: Real,
    /// Eq. 4: normalised cosine of the image features.
    pub visual: Real,
    /// Eq. 5: normalised cosine of the text features.
    pub text: Real,
    /// Eq. 6: ω_g φ_geo + ω_v φ_vis + ω_t φ_text.
    pub total: Real,
}

/// Integer offsets of the voxels whose centres lie within `radius_m` of a voxel centre.
pub fn neighbour_offsets(radius_m: Real, voxel_size: Real) -> Vec<[i32; 3]> {
    let r = radius_m / voxel_size;
    // A radius a rounding error short of a whole number of voxels still reaches that voxel.
    let n = (r + 1e-4).floor() as i32;
    let r2 = r * r + 1e-4; // a neighbour exactly at δ_nn counts (δ_nn = one voxel by default)
    let mut out = Vec::new();
    for dx in -n..=n {
        for dy in -n..=n {
            for dz in -n..=n {
                if (dx * dx + dy * dy + dz * dz) as Real <= r2 {
                    out.push([dx, dy, dz]);
                }
            }
        }
    }
    // Nearest first: most overlapping voxels coincide, and the search stops at the first hit.
    out.sort_by_key(|o| (o[0] * o[0] + o[1] * o[1] + o[2] * o[2], *o));
    out
}

/// Inclusive key bounds, used to score only objects whose boxes overlap.
pub type KeyBox = (VoxelKey, VoxelKey);

/// True when two key boxes, one grown by `margin` voxels, overlap.
pub fn boxes_overlap(a: &KeyBox, b: &KeyBox, margin: i32) -> bool {
    (0..3).all(|i| a.0[i] - margin <= b.1[i] && b.0[i] <= a.1[i] + margin)
}

/// Eq. 3: the share of `detection`'s voxels that have a voxel of `object` within the offsets.
pub fn geometric_overlap(detection: &VoxelSet, object: &VoxelSet, offsets: &[[i32; 3]]) -> Real {
    if detection.is_empty() {
        return 0.0;
    }
    count_near(detection, object, offsets, usize::MAX) as Real / detection.len() as Real
}

/// How many of `detection`'s voxels have a voxel of `object` within the offsets, counting up
/// to `limit` (a caller that needs only "at least n" stops there).
fn count_near(
    detection: &VoxelSet,
    object: &VoxelSet,
    offsets: &[[i32; 3]],
    limit: usize,
) -> usize {
    detection
        .keys()
        .filter(|k| {
            offsets
                .iter()
                .any(|o| object.contains_key(&[k[0] + o[0], k[1] + o[1], k[2] + o[2]]))
        })
        .take(limit)
        .count()
}

/// Eq. 3-6 for one pair.
pub fn similarity(
    detection: &MapObject,
    object: &MapObject,
    offsets: &[[i32; 3]],
    cfg: &AssociationConfig,
) -> Similarity {
    let geometric = geometric_overlap(&detection.voxels, &object.voxels, offsets);
    let visual = normalized_cosine(&detection.image_feature, &object.image_feature);
    let text = normalized_cosine(&detection.text_feature, &object.text_feature);
    Similarity {
        geometric,
        visual,
        text,
        total: cfg.w_geo * geometric + cfg.w_vis * visual + cfg.w_text * text,
    }
}

/// For each detection, the best-scoring overlapping object if its score reaches δ_sim
/// (greedy per detection, as DovSG does); `None` makes a new object.
///
/// Parts (`part_classes`, e.g. handles) touch their owner, so geometry alone would fuse a
/// handle into its cabinet: a part is only ever associated with an object of its own class,
/// and a non-part never with a part.
pub fn associate(
    detections: &[MapObject],
    detection_boxes: &[Option<KeyBox>],
    objects: &BTreeMap<u32, MapObject>,
    object_boxes: &BTreeMap<u32, KeyBox>,
    voxel_size: Real,
    cfg: &AssociationConfig,
    part_classes: &[String],
) -> Vec<Option<(u32, Similarity)>> {
    let offsets = neighbour_offsets(cfg.delta_nn_m, voxel_size);
    let margin = (cfg.delta_nn_m / voxel_size).ceil() as i32;
    detections
        .iter()
        .zip(detection_boxes)
        .map(|(det, det_box)| {
            let det_box = det_box.as_ref()?;
            let mut best: Option<(u32, Similarity)> = None;
            for (id, obj) in objects {
                if !compatible(det, obj, part_classes) {
                    continue;
                }
                let Some(obj_box) = object_boxes.get(id) else {
                    continue;
                };
                if !boxes_overlap(det_box, obj_box, margin) {
                    continue;
                }
                let same_kind = same_kind_of_thing(det, obj, cfg);
                if !same_kind && !may_be_relabelled(det, obj, offsets.len(), false, cfg) {
                    continue;
                }
                let sim = similarity(det, obj, &offsets, cfg);
                if !same_kind && !seen_under_another_label(det, obj, sim.geometric, false, cfg) {
                    continue;
                }
                if best.is_none_or(|(_, b)| sim.total > b.total) {
                    best = Some((*id, sim));
                }
            }
            best.filter(|(_, s)| s.total >= cfg.delta_sim)
        })
        .collect()
}

/// Whether two objects may be associated or merged: parts only with their own class.
fn compatible(a: &MapObject, b: &MapObject, part_classes: &[String]) -> bool {
    let part = |o: &MapObject| part_classes.iter().any(|c| c == &o.class);
    match (part(a), part(b)) {
        (false, false) => true,
        (true, true) => a.class == b.class,
        _ => false,
    }
}

/// The text gate (`association.min_text_cosine`): with normalised cosines, Eq. 6 reaches δ_sim
/// from full geometric overlap alone, so without it a pen lying on a table (every pen voxel
/// within δ_nn of the table top) joins the table and may relabel it by votes.
/// Objects without comparable text features (none recorded) are not gated.
fn same_kind_of_thing(a: &MapObject, b: &MapObject, cfg: &AssociationConfig) -> bool {
    let (ta, tb) = (&a.text_feature, &b.text_feature);
    cfg.min_text_cosine <= -1.0
        || ta.is_empty()
        || ta.len() != tb.len()
        || 2.0 * normalized_cosine(ta, tb) - 1.0 >= cfg.min_text_cosine
}

/// A cheap bound: whether `piece` can reach the label-history rule's overlap (and, outside
/// the merge pass, its share) on `object` at all, before Eq. 3 is computed for a pair the
/// text gate separates (a table detection against each pen on it). Each object voxel is near
/// at most `neighbours` piece voxels, and no more piece voxels are near than there are.
fn may_be_relabelled(
    piece: &MapObject,
    object: &MapObject,
    neighbours: usize,
    merging: bool,
    cfg: &AssociationConfig,
) -> bool {
    let (p, o) = (piece.voxels.len() as Real, object.voxels.len() as Real);
    cfg.relabel_min_overlap > 0.0
        && p * cfg.relabel_min_overlap <= neighbours as Real * o
        && (merging || p >= cfg.relabel_min_share * o)
}

/// The label-history rule (`association.relabel_min_overlap`, `relabel_min_share`): `piece`
/// lies on `object` (Eq. 3 share `geometric`) and covers enough of it to be the same thing
/// under another label. In the merge pass (`merging`) an object whose votes already hold the
/// piece's label needs no share: the detector was seen calling it that.
fn seen_under_another_label(
    piece: &MapObject,
    object: &MapObject,
    geometric: Real,
    merging: bool,
    cfg: &AssociationConfig,
) -> bool {
    if cfg.relabel_min_overlap <= 0.0 || geometric < cfg.relabel_min_overlap {
        return false;
    }
    let near = geometric * piece.voxels.len() as Real;
    let covers = near >= cfg.relabel_min_share * object.voxels.len() as Real
        || (merging
            && (object.class_votes.contains_key(&piece.class)
                || piece.class_votes.contains_key(&object.class)));
    covers && minority_votes_share(piece, object) <= cfg.relabel_max_vote_share
}

/// Of the votes the two would hold together, the share of the less voted of their two classes:
/// a detector that confuses a class now and then leaves few of them (5 % in the simulator);
/// two things fused by under-segmented masks each bring their own many.
fn minority_votes_share(a: &MapObject, b: &MapObject) -> Real {
    let votes = |class: &str| {
        a.class_votes.get(class).copied().unwrap_or(0)
            + b.class_votes.get(class).copied().unwrap_or(0)
    };
    let total: u32 = a.class_votes.values().chain(b.class_votes.values()).sum();
    votes(&a.class).min(votes(&b.class)) as Real / total.max(1) as Real
}

/// Pairs of objects that the merge pass should fuse: their similarity (geometric part taken
/// over the smaller object, so a fragment inside a larger object counts fully) exceeds
/// `merge_similarity`, best pairs first. Each object appears in at most one pair per pass, and
/// every pair has an object in `involving` (when given).
pub fn merge_candidates(
    objects: &BTreeMap<u32, MapObject>,
    boxes: &BTreeMap<u32, KeyBox>,
    voxel_size: Real,
    cfg: &AssociationConfig,
    involving: Option<&std::collections::BTreeSet<u32>>,
    part_classes: &[String],
    touch: Option<&TouchEvidence>,
) -> Vec<(u32, u32, Similarity)> {
    let offsets = neighbour_offsets(cfg.delta_nn_m, voxel_size);
    let touch_offsets = if touch.is_some() && cfg.merge_touch_m > 0.0 {
        neighbour_offsets(cfg.merge_touch_m, voxel_size)
    } else {
        Vec::new()
    };
    let margin = (cfg.delta_nn_m.max(cfg.merge_touch_m) / voxel_size).ceil() as i32;
    let ids: Vec<u32> = objects.keys().copied().collect();
    let mut pairs = Vec::new();
    for (i, a) in ids.iter().enumerate() {
        for b in &ids[i + 1..] {
            if involving.is_some_and(|set| !set.contains(a) && !set.contains(b)) {
                continue;
            }
            let (Some(ba), Some(bb)) = (boxes.get(a), boxes.get(b)) else {
                continue;
            };
            let (oa, ob) = (&objects[a], &objects[b]);
            if !boxes_overlap(ba, bb, margin) {
                // Pieces of one object stacked in a column, with a gap no view saw into.
                if let Some(ev) = touch
                    && compatible(oa, ob, part_classes)
                    && stacked_with_hidden_gap(oa, ob, (ba, bb), ev, voxel_size, cfg, part_classes)
                {
                    let mut sim = similarity(oa, ob, &offsets, cfg);
                    sim.total = cfg.merge_similarity.next_up();
                    pairs.push((*a, *b, sim));
                }
                continue;
            }
            if !compatible(oa, ob, part_classes) {
                continue;
            }
            let (small, large) = if oa.voxels.len() <= ob.voxels.len() {
                (oa, ob)
            } else {
                (ob, oa)
            };
            let same_kind = same_kind_of_thing(oa, ob, cfg);
            if !same_kind && !may_be_relabelled(small, large, offsets.len(), true, cfg) {
                continue;
            }
            let mut sim = similarity(small, large, &offsets, cfg);
            if !same_kind && !seen_under_another_label(small, large, sim.geometric, true, cfg) {
                continue;
            }
            // A piece of one object seen later from another side (a chair under a table shows
            // its far legs to a new view) shares no voxels with what the map held, but lies
            // inside its box: of one class, that is the same object. Either way round: the
            // object with fewer voxels may have the larger box (a chair seen once whole, as
            // its seat's edge under the table top and its back above it, holds fewer voxels
            // than its back seen close up from then on).
            if cfg.merge_nested_share > 0.0 && oa.class == ob.class && boxes_overlap(ba, bb, 1) {
                let inside = nested_share(oa, bb).max(nested_share(ob, ba));
                if inside >= cfg.merge_nested_share {
                    sim.total = sim.total.max(inside);
                }
            }
            if sim.total <= cfg.merge_similarity
                && let Some(ev) = touch
                && (touches(oa, ob, ev, &touch_offsets)
                    || stacked_with_hidden_gap(oa, ob, (ba, bb), ev, voxel_size, cfg, part_classes))
            {
                // Ranked below every pair that merges on similarity.
                sim.total = cfg.merge_similarity.next_up();
            }
            if sim.total > cfg.merge_similarity {
                pairs.push((*a, *b, sim));
            }
        }
    }
    pairs.sort_by(|x, y| {
        y.2.total
            .total_cmp(&x.2.total)
            .then(x.0.cmp(&y.0))
            .then(x.1.cmp(&y.1))
    });
    let mut used = std::collections::BTreeSet::new();
    pairs.retain(|(a, b, _)| {
        if used.contains(a) || used.contains(b) {
            return false;
        }
        used.insert(*a);
        used.insert(*b);
        true
    });
    pairs
}

/// What the merge pass knows beyond the voxels, for the contact rule
/// (`association.merge_touch_m`) and the column rule (`association.merge_column_gap_m`).
#[derive(Clone, Debug, Default)]
pub struct TouchEvidence {
    /// Pairs (lower id first) that one keyframe showed as two detections: two objects.
    pub distinct: std::collections::BTreeSet<(u32, u32)>,
    /// Objects mapped before this build (an update): two of them never fuse by contact.
    pub old: std::collections::BTreeSet<u32>,
    /// Where this build's keyframes saw through space.
    pub free_space: FreeSpace,
}

impl TouchEvidence {
    /// Records that one keyframe gave `a` and `b` a detection each.
    pub fn seen_apart(&mut self, a: u32, b: u32) {
        if a != b {
            self.distinct.insert((a.min(b), a.max(b)));
        }
    }

    /// `gone` was fused into `keep`: what was known of `gone` now holds for `keep`.
    pub fn absorbed(&mut self, keep: u32, gone: u32) {
        let renamed: Vec<(u32, u32)> = self
            .distinct
            .iter()
            .filter(|p| p.0 == gone || p.1 == gone)
            .copied()
            .collect();
        for p in renamed {
            self.distinct.remove(&p);
            let other = if p.0 == gone { p.1 } else { p.0 };
            self.seen_apart(keep, other);
        }
        if self.old.remove(&gone) {
            self.old.insert(keep);
        }
    }
}

/// Voxel pairs within `association.merge_touch_m` that make two pieces one object.
const MIN_TOUCH_VOXELS: usize = 3;

/// Two objects of one class with voxels within the `offsets` (`merge_touch_m`) of each other,
/// never seen as two detections at once, not both mapped before an update: pieces of one
/// object.
fn touches(a: &MapObject, b: &MapObject, ev: &TouchEvidence, offsets: &[[i32; 3]]) -> bool {
    if offsets.is_empty() || !may_be_pieces(a, b, ev) {
        return false;
    }
    let (small, large) = if a.voxels.len() <= b.voxels.len() {
        (a, b)
    } else {
        (b, a)
    };
    count_near(&small.voxels, &large.voxels, offsets, MIN_TOUCH_VOXELS) >= MIN_TOUCH_VOXELS
}

/// What both piece rules (touching, the column rule) ask first: one class, not both mapped
/// before an update, never seen as two detections in one keyframe.
fn may_be_pieces(a: &MapObject, b: &MapObject, ev: &TouchEvidence) -> bool {
    a.class == b.class
        && !(ev.old.contains(&a.id) && ev.old.contains(&b.id))
        && !ev.distinct.contains(&(a.id.min(b.id), a.id.max(b.id)))
}

/// Gap samples per column and columns per pair tried by the column rule: enough to see a
/// gap a view looked through, few enough that a pair costs a few thousand projections per
/// keyframe.
const COLUMN_SAMPLES_Z: i32 = 16;
const COLUMN_SAMPLES_XY: usize = 64;

/// The column rule (`association.merge_column_gap_m`): two objects of one class, one above the
/// other, at most `merge_column_gap_m` apart up and across, never seen as two detections at
/// once and not both mapped before an update, are pieces of one object when the views saw
/// through at most `merge_column_max_free_share` of the gap between them (`FreeSpace`). A
/// chair whose back passes 15 cm from the camera's path shows the views only its top edge, the
/// rest never in a keyframe (seed 9); one shows its back 11 cm beside the part of its seat that shows
/// (seed 115); a wrist view finds a leg stub below a seat the scan saw (seed 13). Space that was
/// hidden is no evidence of two objects; space seen empty is. Parts never join this way (two
/// handles of a chest of drawers sit in one column).
fn stacked_with_hidden_gap(
    a: &MapObject,
    b: &MapObject,
    (ba, bb): (&KeyBox, &KeyBox),
    ev: &TouchEvidence,
    voxel_size: Real,
    cfg: &AssociationConfig,
    part_classes: &[String],
) -> bool {
    if cfg.merge_column_gap_m <= 0.0
        || !may_be_pieces(a, b, ev)
        || part_classes.iter().any(|c| c == &a.class)
        || ev.free_space.is_empty()
    {
        return false;
    }
    let ((lower, lower_box), (upper, upper_box)) = if ba.1[2] < bb.0[2] {
        ((a, ba), (b, bb))
    } else if bb.1[2] < ba.0[2] {
        ((b, bb), (a, ba))
    } else {
        return false;
    };
    // Empty layers between the two boxes.
    let (z0, z1) = (lower_box.1[2] + 1, upper_box.0[2] - 1);
    if z1 < z0 || (z1 - z0 + 1) as Real * voxel_size > cfg.merge_column_gap_m + 1e-4 {
        return false;
    }
    // The columns rise from the facing layer of the narrower piece (the back's edge over a
    // seat, a leg stub under it), where it lies over the other one's footprint grown by
    // merge_touch_m: beside the narrow piece, over the wide one, is open air (above a seat in
    // front of its back).
    let m = (cfg.merge_touch_m / voxel_size).ceil() as i32;
    let area = |b: &KeyBox| (b.1[0] - b.0[0] + 1) as i64 * (b.1[1] - b.0[1] + 1) as i64;
    let (narrow, face_z, wide_box) = if area(upper_box) <= area(lower_box) {
        (upper, upper_box.0[2], lower_box)
    } else {
        (lower, lower_box.1[2], upper_box)
    };
    let face: std::collections::BTreeSet<(i32, i32)> = narrow
        .voxels
        .keys()
        .filter(|k| {
            k[2] == face_z && (0..2).all(|i| wide_box.0[i] - m <= k[i] && k[i] <= wide_box.1[i] + m)
        })
        .map(|k| (k[0], k[1]))
        .collect();
    let columns: Vec<(i32, i32)> = if face.is_empty() {
        match offset_columns(lower_box, upper_box, voxel_size, cfg.merge_column_gap_m) {
            Some(c) => c,
            None => return false,
        }
    } else {
        face.into_iter().collect()
    };
    let stride_xy = columns.len().div_ceil(COLUMN_SAMPLES_XY).max(1);
    let stride_z = ((z1 - z0 + 1) / COLUMN_SAMPLES_Z).max(1);
    let (mut samples, mut free) = (0usize, 0usize);
    for (x, y) in columns.iter().step_by(stride_xy) {
        for z in (z0..=z1).step_by(stride_z as usize) {
            samples += 1;
            let p = key_centre(&[*x, *y, z], voxel_size);
            if ev.free_space.seen_free(&p, cfg.merge_column_free_margin_m) {
                free += 1;
            }
        }
    }
    tracing::debug!(
        lower = lower.id,
        upper = upper.id,
        class = %a.class,
        samples,
        free,
        "column rule"
    );
    samples > 0 && free as Real <= cfg.merge_column_max_free_share * samples as Real
}

/// The columns between two pieces one above the other whose footprints lie side by side (a
/// chair's back seen above the seat's hidden rear, 11 cm from the seat's front it does show:
/// seed 115): over each horizontal axis, the boxes' overlap where they overlap, else the gap
/// between them, at most `max_gap_m` wide. `None` when the pieces lie farther apart.
fn offset_columns(
    a: &KeyBox,
    b: &KeyBox,
    voxel_size: Real,
    max_gap_m: Real,
) -> Option<Vec<(i32, i32)>> {
    let mut span = [(0, 0); 2];
    for (i, s) in span.iter_mut().enumerate() {
        let (lo, hi) = (a.0[i].max(b.0[i]), a.1[i].min(b.1[i]));
        *s = if lo <= hi {
            (lo, hi)
        } else {
            // Disjoint: the empty cells between them.
            let (g0, g1) = (hi + 1, lo - 1);
            if (g1 - g0 + 1) as Real * voxel_size > max_gap_m + 1e-4 {
                return None;
            }
            (g0, g1.max(g0))
        };
    }
    let per_axis = (COLUMN_SAMPLES_XY as f64).sqrt() as i32;
    let step = |(lo, hi): (i32, i32)| ((hi - lo + 1) / per_axis).max(1) as usize;
    let (sx, sy) = (step(span[0]), step(span[1]));
    Some(
        (span[0].0..=span[0].1)
            .step_by(sx)
            .flat_map(|x| (span[1].0..=span[1].1).step_by(sy).map(move |y| (x, y)))
            .collect(),
    )
}

/// The share of `object`'s voxels inside `bounds` grown by one voxel.
fn nested_share(object: &MapObject, bounds: &KeyBox) -> Real {
    let inside = object
        .voxels
        .keys()
        .filter(|k| (0..3).all(|i| bounds.0[i] - 1 <= k[i] && k[i] <= bounds.1[i] + 1))
        .count();
    inside as Real / object.voxels.len().max(1) as Real
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::object::Voxel;

    fn obj(keys: impl IntoIterator<Item = VoxelKey>, feature: Vec<f32>) -> MapObject {
        MapObject {
            id: 0,
            class: "mug".into(),
            class_votes: BTreeMap::from([("mug".into(), 1)]),
            voxels: keys
                .into_iter()
                .map(|k| {
                    (
                        k,
                        Voxel {
                            rgb: [1, 2, 3],
                            count: 1,
                        },
                    )
                })
                .collect(),
            image_feature: feature.clone(),
            text_feature: feature,
            n_detections: 1,
            score_sum: 0.9,
        }
    }

    fn line(x0: i32, n: i32) -> Vec<VoxelKey> {
        (x0..x0 + n).map(|x| [x, 0, 0]).collect()
    }

    #[test]
    fn offsets_for_one_voxel_radius_are_the_six_faces_and_self() {
        let o = neighbour_offsets(0.01, 0.01);
        assert_eq!(o.len(), 7);
        assert_eq!(o[0], [0, 0, 0], "the voxel itself is tried first");
        assert_eq!(neighbour_offsets(0.005, 0.01), vec![[0, 0, 0]]);
        assert_eq!(neighbour_offsets(0.02, 0.01).len(), 33);
    }

    #[test]
    fn geometric_overlap_counts_neighbours_within_delta_nn() {
        let offsets = neighbour_offsets(0.01, 0.01);
        let object = obj(line(0, 10), vec![]).voxels;
        assert_eq!(
            geometric_overlap(&obj(line(5, 10), vec![]).voxels, &object, &offsets),
            0.6
        );
        assert_eq!(
            geometric_overlap(&obj(line(20, 4), vec![]).voxels, &object, &offsets),
            0.0
        );
        assert_eq!(geometric_overlap(&VoxelSet::new(), &object, &offsets), 0.0);
    }

    #[test]
    fn weighted_sum_follows_eq6() {
        let cfg = AssociationConfig::default();
        let offsets = neighbour_offsets(cfg.delta_nn_m, 0.01);
        let a = obj(line(0, 10), vec![1.0, 0.0]);
        let b = obj(line(0, 10), vec![0.0, 1.0]);
        let s = similarity(&a, &b, &offsets, &cfg);
        assert_eq!(s.geometric, 1.0);
        assert_eq!(s.visual, 0.5);
        assert!((s.total - (cfg.w_geo + 0.5 * cfg.w_vis + 0.5 * cfg.w_text)).abs() < 1e-6);
    }

    #[test]
    fn association_picks_best_overlapping_object_or_none() {
        let cfg = AssociationConfig::default();
        let mut objects = BTreeMap::new();
        objects.insert(1, obj(line(0, 10), vec![1.0, 0.0]));
        objects.insert(2, obj(line(4, 10), vec![0.0, 1.0]));
        objects.insert(3, obj(line(100, 10), vec![1.0, 0.0]));
        let boxes: BTreeMap<u32, KeyBox> = objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        let dets = vec![
            obj(line(2, 8), vec![1.0, 0.0]),    // overlaps 1 and 2, looks like 1
            obj(line(50, 8), vec![1.0, 0.0]),   // overlaps nothing: new object
            obj(line(100, 8), vec![-1.0, 0.0]), // overlaps 3 but looks opposite
        ];
        let det_boxes: Vec<Option<KeyBox>> = dets.iter().map(|d| d.key_bounds()).collect();
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        assert_eq!(out[0].map(|(id, _)| id), Some(1));
        assert_eq!(out[1], None);
        // geo 1, vis 0, text 0: 0.5 < δ_sim 0.75.
        assert_eq!(out[2], None);
    }

    #[test]
    fn merge_pass_pairs_each_object_once() {
        let cfg = AssociationConfig::default();
        let mut objects = BTreeMap::new();
        objects.insert(1, obj(line(0, 20), vec![1.0, 0.0]));
        objects.insert(2, obj(line(5, 5), vec![1.0, 0.0])); // a fragment of 1
        objects.insert(3, obj(line(8, 5), vec![1.0, 0.0])); // another fragment of 1
        objects.insert(4, obj(line(60, 5), vec![1.0, 0.0])); // far away
        let boxes: BTreeMap<u32, KeyBox> = objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        let pairs = merge_candidates(&objects, &boxes, 0.01, &cfg, None, &[], None);
        assert_eq!(
            pairs.len(),
            1,
            "object 1 takes part in one merge per pass: {pairs:?}"
        );
        assert_eq!((pairs[0].0, pairs[0].1), (1, 2));
    }

    /// A chair's far legs, first seen by a later view: no voxel near what the map held of the
    /// chair (its seat and near legs), but inside its box. Of one class they merge; a mug
    /// inside a bowl's box does not join the bowl.
    #[test]
    fn a_piece_inside_an_object_of_its_class_merges() {
        let cfg = AssociationConfig::default();
        let seat: Vec<VoxelKey> = (0..40)
            .flat_map(|x| (0..40).map(move |y| [x, y, 45]))
            .chain((0..45).map(|z| [0, 0, z]))
            .collect();
        let far_leg: Vec<VoxelKey> = (0..45).map(|z| [39, 39, z]).collect();
        let mut objects = BTreeMap::new();
        objects.insert(1, obj(seat, vec![1.0, 0.0]));
        // A different look (seen from behind, in shadow): Eq. 6 alone would not merge it.
        let mut leg = obj(far_leg.clone(), vec![0.0, 1.0]);
        leg.text_feature = vec![1.0, 0.0];
        objects.insert(2, leg.clone());
        let boxes = |objects: &BTreeMap<u32, MapObject>| -> BTreeMap<u32, KeyBox> {
            objects
                .iter()
                .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
                .collect()
        };
        let pairs = merge_candidates(&objects, &boxes(&objects), 0.01, &cfg, None, &[], None);
        assert_eq!(
            pairs.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(),
            vec![(1, 2)]
        );
        let off = AssociationConfig {
            merge_nested_share: 0.0,
            ..cfg.clone()
        };
        assert!(
            merge_candidates(&objects, &boxes(&objects), 0.01, &off, None, &[], None).is_empty()
        );
        let mut other = leg;
        other.class = "bowl".into();
        objects.insert(2, other);
        assert!(
            merge_candidates(&objects, &boxes(&objects), 0.01, &cfg, None, &[], None).is_empty()
        );
    }

    /// A chair seen once whole (its seat's edge under a table top and its back above it: few
    /// voxels, a tall box) and then its back alone, close up (many voxels inside that box):
    /// the piece with more voxels lies inside the box of the one with fewer, and they merge.
    #[test]
    fn a_piece_inside_the_box_of_an_object_with_fewer_voxels_merges() {
        let cfg = AssociationConfig::default();
        let back: Vec<VoxelKey> = (0..40)
            .flat_map(|x| (80..90).map(move |z| [x, 0, z]))
            .collect();
        let whole: Vec<VoxelKey> = (0..40)
            .map(|x| [x, 39, 45])
            .chain((0..40).map(|x| [x, 0, 89]))
            .collect();
        let mut objects = BTreeMap::new();
        objects.insert(1, obj(whole, vec![1.0, 0.0]));
        let mut close = obj(back, vec![0.0, 1.0]);
        close.text_feature = vec![1.0, 0.0];
        objects.insert(2, close);
        let boxes: BTreeMap<u32, KeyBox> = objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        assert!(objects[&1].voxels.len() < objects[&2].voxels.len());
        let pairs = merge_candidates(&objects, &boxes, 0.01, &cfg, None, &[], None);
        assert_eq!(
            pairs.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(),
            vec![(1, 2)]
        );
    }

    /// Two strips of one chair's back (a toy on the table hid the middle from the views that
    /// saw each): one empty voxel between them, of one class, never two detections in one
    /// view: one object. (`pair(gap)` leaves `gap` empty voxels: 4 is 5 cm centre to centre.)
    /// Seen apart by one keyframe, both mapped before an update, of two classes, farther than
    /// `merge_touch_m`, or with the rule off, they stay two.
    #[test]
    fn pieces_that_touch_merge_unless_a_view_saw_them_apart() {
        let cfg = AssociationConfig::default();
        let strip = |x0: i32, feature: Vec<f32>, id: u32| {
            let mut o = obj(
                (x0..x0 + 20).flat_map(|x| (0..4).map(move |z| [x, 0, z])),
                feature,
            );
            o.text_feature = vec![1.0, 0.0];
            o.id = id;
            o
        };
        let pair = |gap: i32, class_b: &str| {
            let mut b = strip(20 + gap, vec![0.0, 1.0], 2);
            b.class = class_b.into();
            BTreeMap::from([(1, strip(0, vec![1.0, 0.0], 1)), (2, b)])
        };
        let merged =
            |objects: &BTreeMap<u32, MapObject>, cfg: &AssociationConfig, ev: &TouchEvidence| {
                let boxes: BTreeMap<u32, KeyBox> = objects
                    .iter()
                    .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
                    .collect();
                merge_candidates(objects, &boxes, 0.01, cfg, None, &[], Some(ev))
                    .iter()
                    .map(|p| (p.0, p.1))
                    .collect::<Vec<_>>()
            };
        let none = TouchEvidence::default();
        let touching = pair(1, "mug");
        assert_eq!(merged(&touching, &cfg, &none), vec![(1, 2)]);
        // Without the evidence (a caller that has none) the rule does not apply.
        let boxes: BTreeMap<u32, KeyBox> = touching
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        assert!(merge_candidates(&touching, &boxes, 0.01, &cfg, None, &[], None).is_empty());
        let mut apart = TouchEvidence::default();
        apart.seen_apart(2, 1);
        assert!(merged(&touching, &cfg, &apart).is_empty());
        let old = TouchEvidence {
            old: [1, 2].into(),
            ..Default::default()
        };
        assert!(merged(&touching, &cfg, &old).is_empty());
        let one_old = TouchEvidence {
            old: [1].into(),
            ..Default::default()
        };
        assert_eq!(merged(&touching, &cfg, &one_old), vec![(1, 2)]);
        assert!(merged(&pair(1, "bowl"), &cfg, &none).is_empty());
        assert_eq!(merged(&pair(4, "mug"), &cfg, &none), vec![(1, 2)]);
        assert!(merged(&pair(6, "mug"), &cfg, &none).is_empty());
        let off = AssociationConfig {
            merge_touch_m: 0.0,
            ..cfg.clone()
        };
        assert!(merged(&touching, &off, &none).is_empty());
    }

    /// A chair's seat (30 x 30 x 5 voxels) and its back's top edge 25 cm above it, over its
    /// footprint, with a camera 1 m in front of them looking across the gap. When the view's
    /// nearest surface lies in front of the gap (hidden) they are one chair; when it looked
    /// through the gap at a wall behind (seen empty), two. Without keyframes, seen apart by one
    /// keyframe, both mapped before an update, too far apart up or across, a part class, or with
    /// the rule off, they stay two.
    #[test]
    fn pieces_stacked_over_a_gap_no_view_saw_into_merge() {
        use crate::geometry::image::DepthImage;
        use crate::geometry::math::{Iso3, Point3, UnitQuat, Vec3};
        let cfg = AssociationConfig::default();
        let piece =
            |id: u32, x: std::ops::Range<i32>, y: std::ops::Range<i32>, z: std::ops::Range<i32>| {
                let keys: Vec<VoxelKey> = x
                    .flat_map(|x| {
                        let (y, z) = (y.clone(), z.clone());
                        y.flat_map(move |y| z.clone().map(move |z| [x, y, z]))
                    })
                    .collect();
                let mut o = obj(keys, vec![1.0, 0.0]);
                o.id = id;
                o.class = "chair".into();
                o
            };
        let seat = || piece(1, 0..30, 0..30, 0..5);
        let chair = |back: MapObject| BTreeMap::from([(1, seat()), (2, back)]);
        let edge = || piece(2, 0..30, 27..30, 30..33);
        // Optical z along map +y, optical x along map +x, optical y down.
        let rot = UnitQuat::face_towards(&Vec3::new(0.0, 1.0, 0.0), &Vec3::new(0.0, 0.0, -1.0));
        let camera_pose = Iso3::from_parts(Vec3::new(0.15, -1.0, 0.17).into(), rot);
        let camera = crate::memory::free_space::tests::camera();
        // The pose is what the test says: the gap's middle lies 1.285 m ahead, in the image.
        let gap_mid = camera_pose
            .inverse()
            .transform_point(&Point3::new(0.15, 0.285, 0.17));
        assert!((gap_mid.coords - Vec3::new(0.0, 0.0, 1.285)).norm() < 1e-4);
        let view_of_plane_at = |depth_m: Real| {
            let mut fs = FreeSpace::new(cfg.merge_column_depth_pool_px, 0.1, 6.0);
            let mut d = DepthImage::new(80, 60);
            d.data.iter_mut().for_each(|z| *z = depth_m);
            fs.add(&camera, &camera_pose, &d);
            fs
        };
        let hidden = TouchEvidence {
            free_space: view_of_plane_at(0.95),
            ..Default::default()
        };
        let seen_empty = TouchEvidence {
            free_space: view_of_plane_at(3.0),
            ..Default::default()
        };
        let merged = |objects: &BTreeMap<u32, MapObject>,
                      cfg: &AssociationConfig,
                      ev: &TouchEvidence,
                      parts: &[String]| {
            let boxes: BTreeMap<u32, KeyBox> = objects
                .iter()
                .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
                .collect();
            merge_candidates(objects, &boxes, 0.01, cfg, None, parts, Some(ev))
                .iter()
                .map(|p| (p.0, p.1))
                .collect::<Vec<_>>()
        };
        assert_eq!(merged(&chair(edge()), &cfg, &hidden, &[]), vec![(1, 2)]);
        assert!(merged(&chair(edge()), &cfg, &seen_empty, &[]).is_empty());
        assert!(merged(&chair(edge()), &cfg, &TouchEvidence::default(), &[]).is_empty());
        let mut apart = TouchEvidence {
            free_space: view_of_plane_at(0.95),
            ..Default::default()
        };
        apart.seen_apart(1, 2);
        assert!(merged(&chair(edge()), &cfg, &apart, &[]).is_empty());
        let both_old = TouchEvidence {
            old: [1, 2].into(),
            free_space: view_of_plane_at(0.95),
            ..Default::default()
        };
        assert!(merged(&chair(edge()), &cfg, &both_old, &[]).is_empty());
        // 0.55 m of gap, over the 0.45 m bound.
        let high = chair(piece(2, 0..30, 27..30, 60..63));
        assert!(merged(&high, &cfg, &hidden, &[]).is_empty());
        // Half a metre to the side of the seat, beyond merge_column_gap_m: not one object.
        let beside = chair(piece(2, 80..110, 27..30, 30..33));
        assert!(merged(&beside, &cfg, &hidden, &[]).is_empty());
        // A leg stub under the seat (the nested piece is the lower one) joins it too.
        let leg = BTreeMap::from([
            (1, piece(1, 0..30, 0..30, 20..25)),
            (2, piece(2, 26..30, 26..30, 0..10)),
        ]);
        assert_eq!(merged(&leg, &cfg, &hidden, &[]), vec![(1, 2)]);
        assert!(merged(&leg, &cfg, &seen_empty, &[]).is_empty());
        // A back beside the seat's front part (the seat's rear, under the back, hidden): the
        // gap runs 7 cm across and 5 cm up.
        let offset = BTreeMap::from([
            (1, piece(1, 0..30, 11..30, 0..5)),
            (2, piece(2, 0..30, 0..4, 10..33)),
        ]);
        assert_eq!(merged(&offset, &cfg, &hidden, &[]), vec![(1, 2)]);
        assert!(merged(&offset, &cfg, &seen_empty, &[]).is_empty());
        assert!(merged(&chair(edge()), &cfg, &hidden, &["chair".to_string()]).is_empty());
        let off = AssociationConfig {
            merge_column_gap_m: 0.0,
            ..cfg.clone()
        };
        assert!(merged(&chair(edge()), &off, &hidden, &[]).is_empty());
    }

    /// What was known of an absorbed object holds for the one that took it in.
    #[test]
    fn touch_evidence_follows_merges() {
        let mut ev = TouchEvidence {
            old: [2].into(),
            ..Default::default()
        };
        ev.seen_apart(3, 2);
        ev.seen_apart(2, 5);
        ev.seen_apart(1, 1);
        ev.absorbed(1, 2);
        assert_eq!(ev.distinct, [(1, 3), (1, 5)].into());
        assert_eq!(ev.old, [1].into());
    }

    /// A pen lying on a table: every pen voxel is within δ_nn of the table top and the colours
    /// look alike, so Eq. 6 alone reaches δ_sim; the text gate keeps them apart, and lets a
    /// near-synonym through.
    #[test]
    fn text_gate_keeps_a_pen_off_the_table() {
        let mut cfg = AssociationConfig::default();
        let table_top: Vec<VoxelKey> = (0..20)
            .flat_map(|x| (0..20).map(move |y| [x, y, 0]))
            .collect();
        let mut table = obj(table_top, vec![1.0, 0.0]);
        table.text_feature = vec![1.0, 0.0, 0.0];
        let objects = BTreeMap::from([(1, table)]);
        let boxes: BTreeMap<u32, KeyBox> = objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        let mut pen = obj((5..15).map(|x| [x, 10, 1]), vec![1.0, 0.0]);
        pen.text_feature = vec![0.0, 1.0, 0.0];
        let mut table_again = obj((5..15).map(|x| [x, 10, 0]), vec![1.0, 0.0]);
        table_again.text_feature = vec![0.8, 0.6, 0.0]; // raw cosine 0.8 with "table"
        let dets = vec![pen, table_again];
        let det_boxes: Vec<Option<KeyBox>> = dets.iter().map(|d| d.key_bounds()).collect();
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        assert_eq!(out[0], None, "the pen starts its own object");
        assert_eq!(out[1].map(|(id, _)| id), Some(1));
        cfg.min_text_cosine = -1.0; // off: DovSG's behaviour
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        let s = out[0]
            .map(|(_, s)| s)
            .expect("Eq. 6 alone joins the pen to the table");
        assert_eq!(s.geometric, 1.0);
    }

    fn labelled(mut o: MapObject, class: &str, text: Vec<f32>) -> MapObject {
        o.class = class.into();
        o.class_votes = BTreeMap::from([(class.into(), 1)]);
        o.text_feature = text;
        o
    }

    fn table_top() -> MapObject {
        let top: Vec<VoxelKey> = (0..20)
            .flat_map(|x| (0..20).map(move |y| [x, y, 0]))
            .collect();
        let mut table = labelled(obj(top, vec![1.0, 0.0]), "table", vec![1.0, 0.0, 0.0]);
        table.class_votes.insert("table".into(), 20);
        table
    }

    /// Label history: a detector that calls half of a table top a cabinet saw the table; a
    /// pen on it, or a sliver of the top under another label, did not.
    #[test]
    fn a_table_called_a_cabinet_joins_the_table() {
        let mut cfg = AssociationConfig::default();
        let objects = BTreeMap::from([(1, table_top())]);
        let boxes: BTreeMap<u32, KeyBox> = objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect();
        let cabinet = |rows: i32| {
            let keys: Vec<VoxelKey> = (0..rows)
                .flat_map(|x| (0..20).map(move |y| [x, y, 0]))
                .collect();
            labelled(obj(keys, vec![1.0, 0.0]), "cabinet", vec![0.0, 0.0, 1.0])
        };
        let pen = labelled(
            obj((5..15).map(|x| [x, 10, 1]), vec![1.0, 0.0]),
            "pen",
            vec![0.0, 1.0, 0.0],
        );
        // Half the top (share 0.5), a fifth of it (0.2, below relabel_min_share 0.3), the pen.
        let dets = vec![cabinet(10), cabinet(4), pen];
        let det_boxes: Vec<Option<KeyBox>> = dets.iter().map(|d| d.key_bounds()).collect();
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        let s = out[0].map(|(_, s)| s).expect("half the top is the table");
        assert_eq!(s.geometric, 1.0);
        assert_eq!(
            out[1], None,
            "a fifth of the top under another label is not"
        );
        assert_eq!(out[2], None, "the pen keeps its own object");
        cfg.relabel_min_overlap = 0.0; // off
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        assert_eq!(
            out[0], None,
            "without the rule the text gate separates them"
        );
        // A detection that only half lies on the table is not the table either.
        cfg.relabel_min_overlap = 0.8;
        let half_off: Vec<VoxelKey> = (10..30)
            .flat_map(|x| (0..20).map(move |y| [x, y, 0]))
            .collect();
        let dets = vec![labelled(
            obj(half_off, vec![1.0, 0.0]),
            "cabinet",
            vec![0.0, 0.0, 1.0],
        )];
        let det_boxes: Vec<Option<KeyBox>> = dets.iter().map(|d| d.key_bounds()).collect();
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        assert_eq!(out[0], None);
        // A table that has been called a cabinet six times in 26 is two things: one more
        // "cabinet" would hold more than relabel_max_vote_share of the votes.
        let mut often_cabinet = table_top();
        often_cabinet.class_votes.insert("cabinet".into(), 6);
        let objects = BTreeMap::from([(1, often_cabinet)]);
        let dets = vec![cabinet(10)];
        let det_boxes: Vec<Option<KeyBox>> = dets.iter().map(|d| d.key_bounds()).collect();
        let out = associate(&dets, &det_boxes, &objects, &boxes, 0.01, &cfg, &[]);
        assert_eq!(out[0], None);
    }

    /// In the merge pass, a "cabinet" object lying on a table whose votes already say
    /// "cabinet" is that table, however small a share of it; without that history it needs
    /// the share.
    #[test]
    fn merge_pass_weighs_the_label_history() {
        let cfg = AssociationConfig::default();
        let sliver: Vec<VoxelKey> = (0..4)
            .flat_map(|x| (0..20).map(move |y| [x, y, 0]))
            .collect();
        let mut cabinet = labelled(obj(sliver, vec![1.0, 0.0]), "cabinet", vec![0.0, 0.0, 1.0]);
        cabinet.class_votes.insert("cabinet".into(), 3);
        cabinet.id = 2;
        let mut table = table_top();
        table.id = 1;
        let run = |table: &MapObject, cabinet: &MapObject| {
            let objects = BTreeMap::from([(1, table.clone()), (2, cabinet.clone())]);
            let boxes: BTreeMap<u32, KeyBox> = objects
                .iter()
                .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
                .collect();
            merge_candidates(&objects, &boxes, 0.01, &cfg, None, &[], None)
        };
        assert!(
            run(&table, &cabinet).is_empty(),
            "a fifth of the top, no history"
        );
        table.class_votes.insert("cabinet".into(), 2);
        let pairs = run(&table, &cabinet);
        assert_eq!(pairs.len(), 1);
        assert_eq!((pairs[0].0, pairs[0].1), (1, 2));
        // A "cabinet" with many votes of its own is its own object (2 + 10 of 32 votes).
        cabinet.class_votes.insert("cabinet".into(), 10);
        assert!(run(&table, &cabinet).is_empty(), "two things side by side");
    }
}
