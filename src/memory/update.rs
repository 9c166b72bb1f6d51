//! Dynamic scene adaptation (paper III-D): a set of new posed frames updates the map locally:
//! obsolete voxels go (Eq. 8-12), objects that lost most of their voxels are removed, the
//! frames are integrated with the scan's pipeline, objects that moved get their old id back,
//! and only the affected sub-graph is recomputed.
//!
//! Everything enters through [`update_map`] with frames whose poses are already known (tf in
//! a bag today; relocalisation goes in front of this one function later).

use super::absence::find_absent;
use super::articulation::{
    MotionFit, carry, estimate_front_motion, outward_after, rides_on, shifted,
};
use super::map::ObjectMap;
use super::mapping::{KeyframeInput, MapBuilder, MappingError, MappingStats};
use super::object::{MapObject, key_centre, normalized_cosine};
use super::obsolete::{ObsoleteReport, StoredVoxel, View, find_obsolete};
use super::scene_graph::{Relation, SceneGraph};
use crate::config::Config;
use crate::geometry::math::{Point3, Real};
use crate::geometry::voxel::{VoxelKey, VoxelSet, add_voxel};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Why an update was refused (each can be overridden with `force`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum UpdateRefusal {
    #[error("the new frames see none of the mapped space (wrong home, or a wrong pose?)")]
    SeesNothing,
    #[error(
        "the new depth contradicts {percent:.0} % of the mapped surfaces it sees (limit {limit:.0} %): a wrong pose or another home, not a change"
    )]
    Contradicts { percent: Real, limit: Real },
    #[error("the update would remove {percent:.0} % of the map's voxels (limit {limit:.0} %)")]
    RemovesTooMuch { percent: Real, limit: Real },
}

/// Why an update failed.
#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    #[error("update refused: {0} (use --force to apply it anyway)")]
    Refused(UpdateRefusal),
    #[error(transparent)]
    Mapping(#[from] MappingError),
}

/// What an update did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct UpdateReport {
    pub frames: usize,
    /// Stored voxels the new views saw (confirmed or contradicted).
    pub visible_voxels: usize,
    /// Stored voxels found obsolete (Eq. 8-12).
    pub obsolete_voxels: usize,
    /// Stored voxels found absent: in plain view without a detection of their object's class.
    pub absent_voxels: usize,
    pub contradicted_fraction: Real,
    /// Objects removed because they lost more than `update.remove_object_fraction`.
    pub removed: Vec<u32>,
    /// Objects that lost some voxels and stay.
    pub trimmed: Vec<u32>,
    /// New objects that took back the id of a removed object (moved objects).
    pub reidentified: Vec<u32>,
    /// Parts carried by their parent's opened front (or re-observed where it carried them).
    pub followed: Vec<u32>,
    /// Parents whose front (door, drawer) was found to have moved, with a part riding on it.
    pub opened: Vec<u32>,
    /// Objects that did not exist before.
    pub added: Vec<u32>,
    /// Objects whose edges were recomputed.
    pub affected: Vec<u32>,
    /// Children whose edge changed.
    pub changed_edges: Vec<u32>,
    pub mapping: MappingStats,
    /// A guard that was overridden with `force`.
    pub forced: Option<String>,
}

/// Applies new frames to a map and its graph. On refusal nothing is changed (the caller still
/// holds the old map: this function takes its inputs by reference).
pub fn update_map(
    map: &ObjectMap,
    graph: &SceneGraph,
    frames: &[KeyframeInput<'_>],
    config: &Config,
    force: bool,
) -> Result<(ObjectMap, SceneGraph, UpdateReport), UpdateError> {
    let ucfg = &config.update;
    let s = map.voxel_size;
    let mut report = UpdateReport {
        frames: frames.len(),
        ..UpdateReport::default()
    };
    // Eq. 8-12 over every stored voxel and every new view.
    let views: Vec<View<'_>> = frames
        .iter()
        .map(|f| View {
            camera: f.camera,
            map_from_camera: f.map_from_camera,
            depth: f.depth,
            rgb: f.rgb,
        })
        .collect();
    let voxels = map.objects.values().flat_map(|o| {
        o.voxels.iter().map(move |(k, v)| StoredVoxel {
            object: o.id,
            key: *k,
            color: v.color(),
        })
    });
    let obsolete = find_obsolete(voxels, &views, s, ucfg);
    for (id, seen) in &obsolete.visible {
        let gone = obsolete.obsolete.get(id).map_or(0, BTreeSet::len);
        let total = obsolete.total.get(id).copied().unwrap_or(0);
        tracing::debug!(id, seen, gone, total, "seen by the new views");
    }
    report.visible_voxels = obsolete.visible_voxels();
    report.obsolete_voxels = obsolete.obsolete_voxels();
    report.contradicted_fraction = obsolete.contradicted_fraction();
    let mut forced = Vec::new();
    let mut refuse = |r: UpdateRefusal| -> Result<(), UpdateError> {
        if force {
            forced.push(r.to_string());
            Ok(())
        } else {
            Err(UpdateError::Refused(r))
        }
    };
    if !map.objects.is_empty() && report.visible_voxels == 0 {
        refuse(UpdateRefusal::SeesNothing)?;
    }
    if report.contradicted_fraction > ucfg.max_contradicted_fraction {
        refuse(UpdateRefusal::Contradicts {
            percent: 100.0 * report.contradicted_fraction,
            limit: 100.0 * ucfg.max_contradicted_fraction,
        })?;
    }
    // Flat objects that left: seen in plain view, detected by none of the views.
    let detections: Vec<&[crate::perception::Detection]> =
        frames.iter().map(|f| f.detections).collect();
    let mut obsolete = obsolete;
    for (id, keys) in find_absent(
        map.objects.values(),
        &views,
        &detections,
        s,
        config.detection.min_mask_area_px,
        ucfg,
    ) {
        tracing::debug!(id, voxels = keys.len(), "absent in plain view");
        report.absent_voxels += keys.len();
        obsolete.obsolete.entry(id).or_default().extend(keys);
    }
    // Which objects go, which lose voxels.
    let mut next = map.clone();
    let mut removed_objects: BTreeMap<u32, MapObject> = BTreeMap::new();
    let mut removed_voxels = 0usize;
    for (id, keys) in &obsolete.obsolete {
        let Some(obj) = next.objects.get_mut(id) else {
            continue;
        };
        let total = obj.voxels.len().max(1);
        let most_gone = keys.len() as Real / total as Real > ucfg.remove_object_fraction;
        // What remains may be too small to be the object even when it is the larger part
        // (a phone moved 5 cm along its width keeps the strip it still covers).
        let slack = (ucfg.remove_extent_slack_m / s).round() as i32;
        let shrunk = extent_kept(obj, keys, slack) < ucfg.remove_min_extent_share;
        if shrunk && !most_gone {
            tracing::debug!(
                id,
                gone = keys.len(),
                total,
                "what remains is too small to be the object"
            );
        }
        // An item that rests on another object (a cup on a table: the things people move)
        // and that the views contradict nearly wherever they see it has left as a whole,
        // even when its back half is hidden (by itself at its new place, a few cm on).
        let seen = obsolete.visible.get(id).copied().unwrap_or(0);
        let rests_on_object = graph
            .edges
            .get(id)
            .is_some_and(|e| e.parent.is_some() && e.relation != Relation::Belong);
        let seen_gone = rests_on_object
            && seen as Real >= ucfg.remove_seen_min_share * total as Real
            && keys.len() as Real >= ucfg.remove_seen_contradicted_fraction * seen as Real;
        if seen_gone && !most_gone && !shrunk {
            tracing::debug!(
                id,
                gone = keys.len(),
                seen,
                total,
                "gone wherever it is seen"
            );
        }
        if most_gone || shrunk || seen_gone {
            removed_voxels += obj.voxels.len();
            if let Some(o) = next.objects.remove(id) {
                removed_objects.insert(*id, o);
            }
        } else {
            removed_voxels += keys.len();
            for k in keys {
                obj.voxels.remove(k);
            }
            report.trimmed.push(*id);
        }
    }
    let total_voxels = map.voxel_count().max(1);
    let removed_share = removed_voxels as Real / total_voxels as Real;
    if removed_share > ucfg.max_removed_fraction {
        refuse(UpdateRefusal::RemovesTooMuch {
            percent: 100.0 * removed_share,
            limit: 100.0 * ucfg.max_removed_fraction,
        })?;
    }
    report.forced = (!forced.is_empty()).then(|| forced.join("; "));
    report.removed = removed_objects.keys().copied().collect();

    // Integrate the new frames with the scan's pipeline.
    let first_new_id = next.next_id;
    let mut builder = MapBuilder::resume(config, next);
    for f in frames {
        builder.integrate(f)?;
    }
    let finished = builder.finish()?;
    let mut next = finished.map;
    report.mapping = finished.stats;

    for (id, o) in next.objects.range(first_new_id..) {
        tracing::debug!(id, class = %o.class, voxels = o.voxels.len(), detections = o.n_detections, "new object");
    }
    // Parts follow their parent (a handle on a door that opened), before re-identification
    // can hand a part's id to a look-alike elsewhere.
    let parts = PartsInput {
        before: map,
        graph,
        obsolete: &obsolete,
        views: &views,
        detections: &detections,
        first_new_id,
    };
    (report.followed, report.opened) =
        follow_parts(&parts, &mut next, &mut removed_objects, config);
    // Moved objects: a new object that looks like a removed one of the same class takes its id.
    let reid = reidentify(&mut next, &removed_objects, first_new_id, config);
    let new_ids: BTreeSet<u32> = next
        .objects
        .keys()
        .copied()
        .filter(|id| !map.objects.contains_key(id))
        .collect();
    report.added = new_ids.iter().copied().collect();
    report.reidentified = reid.iter().copied().collect();
    report
        .removed
        .retain(|id| !reid.contains(id) && !report.followed.contains(id));

    // The affected sub-graph: changed, removed and new objects, their parents, those parents'
    // children, and the changed objects' own children.
    let mut changed: BTreeSet<u32> = finished.touched.iter().copied().collect();
    changed.extend(report.trimmed.iter().copied());
    changed.extend(removed_objects.keys().copied());
    changed.extend(new_ids.iter().copied());
    changed.extend(reid.iter().copied());
    // Objects whose content differs from before (voxel ownership, merges) are changed too.
    for (id, o) in &next.objects {
        if map.objects.get(id) != Some(o) {
            changed.insert(*id);
        }
    }
    let mut affected = changed.clone();
    for id in &changed {
        if let Some(p) = graph.edges.get(id).and_then(|e| e.parent) {
            affected.insert(p);
            affected.extend(graph.children_of(Some(p)));
        }
        affected.extend(graph.children_of(Some(*id)));
    }
    let mut next_graph = graph.clone();
    let keys = next.sorted_keys();
    let changed_edges =
        next_graph.recompute(&next.graph_input(&keys), &affected, s, &config.scene_graph);
    report.affected = affected.into_iter().collect();
    report.changed_edges = changed_edges.into_iter().collect();
    Ok((next, next_graph, report))
}

/// The smallest share, over the three axes, of an object's extent that its voxels outside
/// `gone` keep (1 when nothing goes, 0 when nothing remains). Extents are those of the largest
/// 26-connected piece, so that a few stray voxels at the old place (the odd one no view saw)
/// do not stand for the whole object. An axis that lost no more than `slack` voxels keeps its
/// whole share.
fn extent_kept(object: &MapObject, gone: &BTreeSet<VoxelKey>, slack: i32) -> Real {
    if gone.is_empty() {
        return 1.0;
    }
    let Some(before) = largest_piece_span(object.voxels.keys().copied()) else {
        return 1.0;
    };
    let Some(kept) =
        largest_piece_span(object.voxels.keys().filter(|k| !gone.contains(*k)).copied())
    else {
        return 0.0;
    };
    (0..3)
        .map(|a| {
            if before[a] - kept[a] <= slack {
                1.0
            } else {
                kept[a] as Real / before[a].max(1) as Real
            }
        })
        .fold(1.0, Real::min)
}

/// The extent in voxels, per axis, of the largest 26-connected piece of `keys`.
fn largest_piece_span(keys: impl Iterator<Item = VoxelKey>) -> Option<[i32; 3]> {
    // Ordered, so that a tie between two pieces is decided the same way every run.
    let mut left: BTreeSet<VoxelKey> = keys.collect();
    let mut best: Option<(usize, [i32; 3])> = None;
    while let Some(seed) = left.pop_first() {
        let (mut lo, mut hi, mut n) = (seed, seed, 0usize);
        let mut stack = vec![seed];
        while let Some(k) = stack.pop() {
            n += 1;
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let nb = [k[0] + dx, k[1] + dy, k[2] + dz];
                        if left.remove(&nb) {
                            stack.push(nb);
                        }
                    }
                }
            }
        }
        let span = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, span));
        }
    }
    best.map(|(_, span)| span)
}

/// What [`follow_parts`] reads of the update.
struct PartsInput<'a> {
    before: &'a ObjectMap,
    graph: &'a SceneGraph,
    obsolete: &'a ObsoleteReport,
    views: &'a [View<'a>],
    detections: &'a [&'a [crate::perception::Detection]],
    first_new_id: u32,
}

fn mean_point(points: impl Iterator<Item = Point3>) -> Option<Point3> {
    let (mut sum, mut n) = (nalgebra::Vector3::<Real>::zeros(), 0usize);
    for p in points {
        sum += p.coords;
        n += 1;
    }
    (n > 0).then(|| Point3::from(sum / n as Real))
}

/// Carries the parts (`scene_graph.part_classes`, `belong` to a parent) that ride on a front
/// that moved: the parent's contradicted voxels and its newly integrated ones give the door
/// turn or drawer slide ([`estimate_front_motion`]), the part's voxels are moved by it, and
/// then either a new detection of the part's class where it landed takes the part's id (the
/// part re-observed), or the carried voxels are kept unless the new views see through them.
/// Followed parts leave `removed` (they did not vanish). Returns their ids, and the parents
/// whose front moved.
fn follow_parts(
    input: &PartsInput<'_>,
    next: &mut ObjectMap,
    removed: &mut BTreeMap<u32, MapObject>,
    config: &Config,
) -> (Vec<u32>, Vec<u32>) {
    let ucfg = &config.update;
    let s = input.before.voxel_size;
    let mut fits = BTreeMap::new();
    let mut followed = Vec::new();
    for (id, part) in &input.before.objects {
        if !config.scene_graph.part_classes.contains(&part.class) {
            continue;
        }
        let Some(edge) = input.graph.edges.get(id) else {
            continue;
        };
        let (Some(parent), Relation::Belong) = (edge.parent, edge.relation) else {
            continue;
        };
        let (Some(lost), Some(old_parent)) = (
            input.obsolete.obsolete.get(&parent),
            input.before.objects.get(&parent),
        ) else {
            continue;
        };
        if !next.objects.contains_key(&parent) {
            continue;
        }
        let lost: Vec<VoxelKey> = lost.iter().copied().collect();
        let part_keys: Vec<VoxelKey> = part.voxels.keys().copied().collect();
        if !rides_on(&part_keys, &lost, s, ucfg) {
            continue;
        }
        if let std::collections::btree_map::Entry::Vacant(slot) = fits.entry(parent) {
            let outside = mean_point(part_keys.iter().map(|k| key_centre(k, s)))
                .map_or([0.0, 0.0], |p| [p.x, p.y]);
            let (fit, pieces) = front_fit(
                parent,
                old_parent,
                &lost,
                outside,
                next,
                input.first_new_id,
                config,
            );
            // The front seen at its new place may have become an object of its own (its mask
            // barely overlaps what the map held of the parent): the fit shows it is the parent's.
            if fit.is_some() {
                for piece in &pieces {
                    if let Some(o) = next.objects.remove(piece)
                        && let Some(p) = next.objects.get_mut(&parent)
                    {
                        tracing::debug!(parent, piece, "the moved front rejoins its parent");
                        p.fuse(&o);
                    }
                }
            }
            slot.insert(fit);
        }
        let fit = fits.get(&parent).copied().flatten();
        let Some(fit) = fit else {
            continue;
        };
        let carried = carry(&part_keys, &fit.motion, s);
        let Some(landing) = mean_point(carried.iter().map(|k| key_centre(k, s))) else {
            continue;
        };
        // Re-observed where it landed: the new detection is the part.
        let seen = next
            .objects
            .range(input.first_new_id..)
            .filter(|(_, o)| o.class == part.class)
            .filter_map(|(nid, o)| Some(((o.centroid(s)? - landing).norm(), *nid)))
            .filter(|(d, _)| *d <= ucfg.part_follow_match_m)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, nid)) = seen
            && let Some(mut o) = next.objects.remove(&nid)
        {
            tracing::debug!(
                part = id,
                detection = nid,
                "part re-observed where its front carried it"
            );
            o.id = *id;
            next.objects.insert(*id, o);
            removed.remove(id);
            followed.push(*id);
            continue;
        }
        // The views saw one face of the moved front (often its inside): the part sits on the
        // front's outer side, so it is pushed outwards until the views stop contradicting it
        // (depth through it, or its place in plain view without its detection).
        let lost_keys: Vec<VoxelKey> = input
            .obsolete
            .obsolete
            .get(&parent)
            .map(|l| l.iter().copied().collect())
            .unwrap_or_default();
        let out_dir = outward_after(&fit, &part_keys, &lost_keys, s);
        let steps = (ucfg.part_ride_distance_m / s).round() as i32;
        let mut placed = None;
        for k in 0..=steps {
            let keys = shifted(&carried, out_dir, k as Real * s, s);
            let mut voxels = VoxelSet::new();
            for (key, (_, v)) in keys.iter().zip(&part.voxels) {
                add_voxel(&mut voxels, *key, *v);
            }
            if consistent_with_views(*id, &part.class, &part.class_votes, &voxels, input, config) {
                placed = Some((k, voxels));
                break;
            }
        }
        let Some((pushed, voxels)) = placed else {
            tracing::debug!(
                part = id,
                "the views rule out every place the front could carry the part to"
            );
            continue;
        };
        tracing::debug!(part = id, pushed_voxels = pushed, "carried part placed");
        tracing::debug!(
            part = id,
            support = fit.support,
            "part carried by its front"
        );
        let mut moved = part.clone();
        moved.voxels = voxels;
        next.objects.insert(*id, moved);
        removed.remove(id);
        followed.push(*id);
    }
    let opened = fits
        .iter()
        .filter(|(_, f)| f.is_some())
        .map(|(p, _)| *p)
        .collect();
    (followed, opened)
}

/// The parent's front motion, from its `lost` voxels and what it gained: its own new voxels and
/// those of new objects of its class that touch it (returned, to be fused into it).
fn front_fit(
    parent: u32,
    old_parent: &MapObject,
    lost: &[VoxelKey],
    outside: [Real; 2],
    next: &ObjectMap,
    first_new_id: u32,
    config: &Config,
) -> (Option<MotionFit>, Vec<u32>) {
    let ucfg = &config.update;
    let s = next.voxel_size;
    let Some(new_parent) = next.objects.get(&parent) else {
        return (None, Vec::new());
    };
    let mut gained: Vec<VoxelKey> = new_parent
        .voxels
        .keys()
        .filter(|k| !old_parent.voxels.contains_key(*k))
        .copied()
        .collect();
    let touches = |o: &MapObject| {
        o.voxels.keys().any(|k| {
            (-1..=1).any(|dx| {
                (-1..=1).any(|dy| {
                    (-1..=1).any(|dz| {
                        new_parent
                            .voxels
                            .contains_key(&[k[0] + dx, k[1] + dy, k[2] + dz])
                    })
                })
            })
        })
    };
    let pieces: Vec<u32> = next
        .objects
        .range(first_new_id..)
        .filter(|(_, o)| o.class == new_parent.class && touches(o))
        .map(|(id, _)| *id)
        .collect();
    for id in &pieces {
        if let Some(o) = next.objects.get(id) {
            gained.extend(o.voxels.keys().copied());
        }
    }
    let fit = estimate_front_motion(lost, &gained, outside, s, ucfg);
    tracing::debug!(
        parent,
        lost = lost.len(),
        gained = gained.len(),
        ?pieces,
        ?fit,
        "front motion"
    );
    (fit, pieces)
}

/// Whether carried voxels of a part agree with the new views: not seen through (Eq. 12) by a
/// majority of the views that see them, and not in plain view without a detection of the part.
fn consistent_with_views(
    id: u32,
    class: &str,
    class_votes: &BTreeMap<String, u32>,
    voxels: &VoxelSet,
    input: &PartsInput<'_>,
    config: &Config,
) -> bool {
    let ucfg = &config.update;
    let s = input.before.voxel_size;
    let check = find_obsolete(
        voxels.iter().map(|(k, v)| StoredVoxel {
            object: id,
            key: *k,
            color: v.color(),
        }),
        input.views,
        s,
        ucfg,
    );
    if 2 * check.obsolete_voxels() > check.visible_voxels() && check.visible_voxels() > 0 {
        return false;
    }
    let probe = MapObject {
        id,
        class: class.to_string(),
        class_votes: class_votes.clone(),
        voxels: voxels.clone(),
        image_feature: Vec::new(),
        text_feature: Vec::new(),
        n_detections: 0,
        score_sum: 0.0,
    };
    let absent = find_absent(
        [&probe],
        input.views,
        input.detections,
        s,
        config.detection.min_mask_area_px,
        ucfg,
    );
    let gone = absent.get(&id).map_or(0, BTreeSet::len);
    2 * gone <= voxels.len()
}

/// Gives removed objects' ids to new objects (ids >= `first_new_id`) of the same class that
/// look alike (visual + text similarity, Eq. 4-5 weighted as in Eq. 6 without geometry),
/// best pairs first. Returns the ids handed back.
fn reidentify(
    map: &mut ObjectMap,
    removed: &BTreeMap<u32, MapObject>,
    first_new_id: u32,
    config: &Config,
) -> BTreeSet<u32> {
    let a = &config.association;
    let wsum = (a.w_vis + a.w_text).max(1e-6);
    let mut pairs: Vec<(Real, u32, u32)> = Vec::new();
    for (new_id, obj) in map.objects.range(first_new_id..) {
        for (old_id, old) in removed.iter().filter(|(_, o)| o.class == obj.class) {
            let sim = (a.w_vis * normalized_cosine(&obj.image_feature, &old.image_feature)
                + a.w_text * normalized_cosine(&obj.text_feature, &old.text_feature))
                / wsum;
            tracing::debug!(new_id, old_id, class = %obj.class, sim, "re-identification candidate");
            if sim >= config.update.reidentify_similarity {
                pairs.push((sim, *new_id, *old_id));
            }
        }
    }
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let (mut used_new, mut used_old) = (BTreeSet::new(), BTreeSet::new());
    for (_, new_id, old_id) in pairs {
        if used_new.contains(&new_id) || used_old.contains(&old_id) {
            continue;
        }
        if let Some(mut obj) = map.objects.remove(&new_id) {
            obj.id = old_id;
            map.objects.insert(old_id, obj);
            used_new.insert(new_id);
            used_old.insert(old_id);
        }
    }
    used_old
}

#[cfg(test)]
#[path = "update_tests.rs"]
mod tests;
