//! The object map: every object of the memory, its id allocator, the floor alignment that was
//! applied to the input poses, and the map-wide passes (merge, filter, voxel ownership).

use super::association::{
    KeyBox, TouchEvidence, boxes_overlap, geometric_overlap, merge_candidates, neighbour_offsets,
};
use super::object::{MapObject, VoxelKey};
use super::scene_graph::ObjectGeometry;
use crate::config::AssociationConfig;
use crate::geometry::math::{Iso3, Real};
use std::collections::{BTreeMap, BTreeSet};

/// The object-centric voxel map.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectMap {
    /// Voxel edge, metres.
    pub voxel_size: Real,
    pub objects: BTreeMap<u32, MapObject>,
    /// The next id handed out; ids are never reused, so an id names one object for life.
    pub next_id: u32,
    /// `map_from_input`: the floor alignment applied to every input pose.
    pub floor_alignment: Iso3,
}

/// Why objects were dropped by the end-of-build filters.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FilterCounts {
    pub too_few_voxels: usize,
    pub too_few_detections: usize,
}

impl ObjectMap {
    /// Heap bytes the map holds, counted from its containers: per voxel the B-tree leaf slot
    /// (key + value) at the tree's worst steady fill of half its 11 slots, plus node headers;
    /// features, classes and votes by length. The resident-set delta of loading a map is no
    /// measure (the allocator reuses freed pages), and this is the figure a robot's budget
    /// needs: what the map costs while it lives.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        // A B-tree leaf: 11 keys, 11 values, parent pointer, index and length; half full.
        let per_entry = |kv: usize| (11 * kv + 16).div_ceil(6);
        let voxel = per_entry(size_of::<VoxelKey>() + size_of::<super::object::Voxel>());
        let object_slot = per_entry(size_of::<u32>() + size_of::<MapObject>());
        self.objects
            .values()
            .map(|o| {
                object_slot
                    + o.voxels.len() * voxel
                    + 4 * (o.image_feature.capacity() + o.text_feature.capacity())
                    + o.class.capacity()
                    + o.class_votes
                        .keys()
                        .map(|k| k.capacity() + per_entry(size_of::<(String, u32)>()))
                        .sum::<usize>()
            })
            .sum()
    }

    /// An empty map.
    pub fn new(voxel_size: Real) -> Self {
        Self {
            voxel_size,
            objects: BTreeMap::new(),
            next_id: 1,
            floor_alignment: Iso3::identity(),
        }
    }

    /// Adds an object under a fresh id and returns it.
    pub fn insert_new(&mut self, mut object: MapObject) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        object.id = id;
        self.objects.insert(id, object);
        id
    }

    /// Key bounds of every non-empty object.
    pub fn boxes(&self) -> BTreeMap<u32, KeyBox> {
        self.objects
            .iter()
            .filter_map(|(id, o)| o.key_bounds().map(|b| (*id, b)))
            .collect()
    }

    /// Total number of voxels over all objects.
    pub fn voxel_count(&self) -> usize {
        self.objects.values().map(|o| o.voxels.len()).sum()
    }

    /// Merge pass: repeatedly fuses the most similar pairs above `merge_similarity` until none
    /// is left. The older object (lower id) survives and keeps its id.
    /// Only pairs with at least one object in `involving` are considered (what a build or an
    /// update touched). Returns the merges made as (survivor, absorbed) ids.
    pub fn merge_pass(
        &mut self,
        cfg: &AssociationConfig,
        involving: &BTreeSet<u32>,
        part_classes: &[String],
        mut touch: Option<&mut TouchEvidence>,
    ) -> Vec<(u32, u32)> {
        let mut merges = Vec::new();
        let mut involving = involving.clone();
        loop {
            let boxes = self.boxes();
            let pairs = merge_candidates(
                &self.objects,
                &boxes,
                self.voxel_size,
                cfg,
                Some(&involving),
                part_classes,
                touch.as_deref(),
            );
            if pairs.is_empty() {
                return merges;
            }
            for (a, b, _) in pairs {
                // The older object (lower id: ids only grow) survives, so an object that an
                // update re-observed in pieces keeps the id it had.
                let (keep, gone) = (a.min(b), a.max(b));
                if let Some(g) = self.objects.remove(&gone)
                    && let Some(k) = self.objects.get_mut(&keep)
                {
                    k.fuse(&g);
                    merges.push((keep, gone));
                    involving.insert(keep);
                    if let Some(t) = touch.as_deref_mut() {
                        t.absorbed(keep, gone);
                    }
                }
            }
        }
    }

    /// The objects that lie on no other object: less than `max_share` of their voxels within
    /// `delta_nn_m` of another object's (Eq. 3). A thing seen by few views is believable on
    /// its own (a plate on the floor that the scan passes twice); lying on another object it
    /// is more likely that object under a wrong label.
    pub fn lone_objects(&self, delta_nn_m: Real, max_share: Real) -> BTreeSet<u32> {
        let offsets = neighbour_offsets(delta_nn_m, self.voxel_size);
        let margin = (delta_nn_m / self.voxel_size).ceil() as i32;
        let boxes = self.boxes();
        self.objects
            .iter()
            .filter(|(id, o)| {
                let Some(own) = boxes.get(id) else {
                    return false;
                };
                !self.objects.iter().any(|(other_id, other)| {
                    other_id != *id
                        && boxes
                            .get(other_id)
                            .is_some_and(|b| boxes_overlap(own, b, margin))
                        && geometric_overlap(&o.voxels, &other.voxels, &offsets) >= max_share
                })
            })
            .map(|(id, _)| *id)
            .collect()
    }

    /// Drops objects with too few voxels or detections (`min_detections` per object).
    pub fn filter(
        &mut self,
        min_voxels: u32,
        min_detections: impl Fn(&MapObject) -> u32,
    ) -> FilterCounts {
        let mut counts = FilterCounts::default();
        self.objects.retain(|_, o| {
            if (o.voxels.len() as u32) < min_voxels {
                counts.too_few_voxels += 1;
                false
            } else if o.n_detections < min_detections(o) {
                counts.too_few_detections += 1;
                false
            } else {
                true
            }
        });
        counts
    }

    /// Gives every voxel claimed by several non-part objects to one of them: the object that
    /// observed it most often, then the more confident object, then the lower id. (The
    /// original code looked the winner up with an index into a filtered list, so a voxel
    /// could go to the wrong object; here the decision is made per voxel over the claimants
    /// themselves.) Returns how many voxels changed hands and which objects lost some.
    pub fn resolve_shared_voxels(&mut self, part_classes: &[String]) -> (usize, BTreeSet<u32>) {
        let mut claims: BTreeMap<VoxelKey, Vec<(u32, u32, Real)>> = BTreeMap::new();
        for (id, o) in &self.objects {
            if part_classes.iter().any(|c| c == &o.class) {
                continue;
            }
            let conf = o.confidence();
            for (k, v) in &o.voxels {
                claims.entry(*k).or_default().push((*id, v.count, conf));
            }
        }
        let mut losers: BTreeMap<u32, Vec<VoxelKey>> = BTreeMap::new();
        for (k, c) in claims.iter().filter(|(_, c)| c.len() > 1) {
            let Some(winner) = c
                .iter()
                .max_by(|a, b| a.1.cmp(&b.1).then(a.2.total_cmp(&b.2)).then(b.0.cmp(&a.0)))
                .map(|w| w.0)
            else {
                continue;
            };
            for (id, _, _) in c.iter().filter(|x| x.0 != winner) {
                losers.entry(*id).or_default().push(*k);
            }
        }
        let mut moved = 0;
        let ids: BTreeSet<u32> = losers.keys().copied().collect();
        for (id, keys) in losers {
            if let Some(o) = self.objects.get_mut(&id) {
                for k in keys {
                    o.voxels.remove(&k);
                    moved += 1;
                }
            }
        }
        (moved, ids)
    }

    /// Sorted voxel keys per object, for the scene graph.
    pub fn sorted_keys(&self) -> BTreeMap<u32, Vec<VoxelKey>> {
        self.objects
            .iter()
            .map(|(id, o)| (*id, o.voxels.keys().copied().collect()))
            .collect()
    }

    /// The objects as the scene graph sees them (`keys` from [`Self::sorted_keys`]).
    pub fn graph_input<'a>(
        &'a self,
        keys: &'a BTreeMap<u32, Vec<VoxelKey>>,
    ) -> Vec<ObjectGeometry<'a>> {
        self.objects
            .iter()
            .filter_map(|(id, o)| {
                keys.get(id).map(|k| ObjectGeometry {
                    id: *id,
                    class: o.class.as_str(),
                    keys: k,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::object::Voxel;

    fn obj(class: &str, keys: &[VoxelKey], count: u32, n_det: u32, score: f32) -> MapObject {
        MapObject {
            id: 0,
            class: class.into(),
            class_votes: BTreeMap::from([(class.into(), n_det)]),
            voxels: keys
                .iter()
                .map(|k| {
                    (
                        *k,
                        Voxel {
                            rgb: [9, 9, 9],
                            count,
                        },
                    )
                })
                .collect(),
            image_feature: vec![1.0, 0.0],
            text_feature: vec![1.0, 0.0],
            n_detections: n_det,
            score_sum: score * n_det as f32,
        }
    }

    #[test]
    fn ids_are_never_reused() {
        let mut m = ObjectMap::new(0.01);
        let a = m.insert_new(obj("mug", &[[0, 0, 0]], 1, 1, 0.5));
        m.objects.remove(&a);
        let b = m.insert_new(obj("mug", &[[0, 0, 0]], 1, 1, 0.5));
        assert_eq!((a, b), (1, 2));
    }

    #[test]
    fn shared_voxels_go_to_the_most_observed_claimant() {
        let mut m = ObjectMap::new(0.01);
        // Three claimants of voxel [5,0,0]; the third (index 2 in any filtered list) wins by
        // count even though it has the lowest confidence and the highest id.
        let a = m.insert_new(obj("table", &[[5, 0, 0], [6, 0, 0]], 2, 5, 0.9));
        let b = m.insert_new(obj("mug", &[[5, 0, 0], [4, 0, 0]], 3, 5, 0.8));
        let c = m.insert_new(obj("book", &[[5, 0, 0], [7, 0, 0]], 7, 5, 0.3));
        let h = m.insert_new(obj("handle", &[[5, 0, 0]], 99, 5, 0.9));
        let (moved, losers) = m.resolve_shared_voxels(&["handle".to_string()]);
        assert_eq!(moved, 2);
        assert_eq!(losers, [a, b].into_iter().collect());
        assert!(!m.objects[&a].voxels.contains_key(&[5, 0, 0]));
        assert!(!m.objects[&b].voxels.contains_key(&[5, 0, 0]));
        assert!(m.objects[&c].voxels.contains_key(&[5, 0, 0]));
        assert!(
            m.objects[&h].voxels.contains_key(&[5, 0, 0]),
            "parts may overlap"
        );
        // Ties on count go to the more confident object.
        let mut m = ObjectMap::new(0.01);
        let lo = m.insert_new(obj("a", &[[0, 0, 0]], 1, 1, 0.2));
        let hi = m.insert_new(obj("b", &[[0, 0, 0]], 1, 1, 0.7));
        m.resolve_shared_voxels(&[]);
        assert!(m.objects[&lo].voxels.is_empty());
        assert_eq!(m.objects[&hi].voxels.len(), 1);
    }

    #[test]
    fn filter_counts_reasons() {
        let mut m = ObjectMap::new(0.01);
        let many: Vec<VoxelKey> = (0..20).map(|x| [x, 0, 0]).collect();
        m.insert_new(obj("a", &many, 1, 5, 0.5));
        m.insert_new(obj("b", &many[..3], 1, 5, 0.5));
        m.insert_new(obj("c", &many, 1, 2, 0.5));
        let counts = m.filter(10, |_| 3);
        assert_eq!(
            counts,
            FilterCounts {
                too_few_voxels: 1,
                too_few_detections: 1
            }
        );
        assert_eq!(m.objects.len(), 1);
    }

    #[test]
    fn heap_bytes_grow_with_voxels_within_btree_bounds() {
        let mut m = ObjectMap::new(0.01);
        let empty = m.heap_bytes();
        assert_eq!(empty, 0);
        let keys: Vec<VoxelKey> = (0..10_000).map(|x| [x, 0, 0]).collect();
        m.insert_new(obj("table", &keys, 3, 4, 0.9));
        let b = m.heap_bytes();
        let kv =
            std::mem::size_of::<VoxelKey>() + std::mem::size_of::<super::super::object::Voxel>();
        // At least the payload, at most twice it plus the per-node headers.
        assert!(b >= 10_000 * kv && b <= 10_000 * (2 * kv + 8), "{b}");
    }

    #[test]
    fn merge_pass_fuses_fragments_into_the_oldest_object() {
        let mut m = ObjectMap::new(0.01);
        let big: Vec<VoxelKey> = (0..30).map(|x| [x, 0, 0]).collect();
        let a = m.insert_new(obj("mug", &big[..10], 1, 2, 0.5));
        let b = m.insert_new(obj("mug", &big, 1, 6, 0.5));
        let c = m.insert_new(obj("mug", &big[20..], 1, 1, 0.5));
        let all: BTreeSet<u32> = m.objects.keys().copied().collect();
        let merges = m.merge_pass(&AssociationConfig::default(), &all, &[], None);
        assert_eq!(merges.len(), 2);
        assert!(merges.iter().all(|(keep, _)| *keep == a));
        assert_eq!(m.objects.keys().copied().collect::<Vec<_>>(), vec![a]);
        assert_eq!(m.objects[&a].n_detections, 9);
        assert_eq!(m.objects[&a].voxels.len(), 30, "the union of all three");
        assert!(!m.objects.contains_key(&b) && !m.objects.contains_key(&c));
    }

    /// A plate alone on the floor is lone; a "cabinet" lying on a table top is not, and the
    /// table is not lying on it either (a sliver of the top under it).
    #[test]
    fn lone_objects_lie_on_no_other() {
        let mut m = ObjectMap::new(0.01);
        let top: Vec<VoxelKey> = (0..30)
            .flat_map(|x| (0..30).map(move |y| [x, y, 70]))
            .collect();
        let table = m.insert_new(obj("table", &top, 1, 9, 0.5));
        let on_top: Vec<VoxelKey> = (0..10).map(|x| [x, 5, 71]).collect();
        let cabinet = m.insert_new(obj("cabinet", &on_top, 1, 2, 0.5));
        let floor_plate: Vec<VoxelKey> = (0..10).map(|x| [x + 100, 5, 0]).collect();
        let plate = m.insert_new(obj("plate", &floor_plate, 1, 2, 0.5));
        let lone = m.lone_objects(0.01, 0.5);
        assert_eq!(lone, [table, plate].into());
        let cfg_min = |o: &MapObject| if lone.contains(&o.id) { 2 } else { 3 };
        let counts = m.filter(5, cfg_min);
        assert_eq!(counts.too_few_detections, 1);
        assert!(m.objects.contains_key(&plate) && !m.objects.contains_key(&cabinet));
    }
}
