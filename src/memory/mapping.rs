//! The mapping pipeline of one keyframe after another (paper III-A, III-B): each detection's
//! masked depth is back-projected, voxelised, denoised with DBSCAN and turned into a candidate
//! object, which is associated with the map (Eq. 3-6) and fused (Eq. 7); merge and denoise
//! passes run periodically and once at the end.

use super::association::{KeyBox, TouchEvidence, associate};
use super::free_space::FreeSpace;
use super::map::{FilterCounts, ObjectMap};
use super::object::{MapObject, Voxel, VoxelSet};
use crate::config::Config;
use crate::geometry::GeometryError;
use crate::geometry::camera::Pinhole;
use crate::geometry::cloud::PointCloud;
use crate::geometry::dbscan::{denoise, denoise_with_min_eps};
use crate::geometry::image::{DepthImage, RgbImage};
use crate::geometry::math::{Iso3, Point3, Real};
use crate::geometry::voxel::{add_voxel, voxel_downsample, voxel_key};
use crate::perception::Detection;
use serde::Serialize;
use std::collections::BTreeMap;

/// One keyframe ready for mapping: images, pose in the floor-aligned map, and detections that
/// already passed the 2D filters and carry their features.
#[derive(Clone, Copy, Debug)]
pub struct KeyframeInput<'a> {
    pub stamp_ns: u64,
    pub camera: &'a Pinhole,
    pub map_from_camera: Iso3,
    pub rgb: &'a RgbImage,
    pub depth: &'a DepthImage,
    pub detections: &'a [Detection],
}

/// Why a detection did not become (part of) an object, counted over a build.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DetectionCounts {
    /// Detections turned into 3D candidates.
    pub kept: usize,
    /// Background classes (floor, wall...): used for floor alignment, never objects.
    pub background: usize,
    /// No mask pixel had valid depth in range.
    pub no_depth: usize,
    /// Fewer voxels than `association.min_voxels` after denoising.
    pub too_few_voxels: usize,
    /// Candidates fused into an existing object.
    pub associated: usize,
    /// Candidates that started a new object.
    pub new_objects: usize,
}

/// Counters of a whole build or update integration.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MappingStats {
    pub keyframes: usize,
    pub detections: DetectionCounts,
    pub merges: usize,
    pub denoised_voxels_removed: usize,
    pub filtered: FilterCounts,
    pub shared_voxels_resolved: usize,
}

/// Why mapping failed (input that violates the pipeline's contract, not bad frames).
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    #[error("geometry: {0}")]
    Geometry(#[from] GeometryError),
}

/// Incremental map builder: feed keyframes, then `finish`.
pub struct MapBuilder<'c> {
    config: &'c Config,
    map: ObjectMap,
    stats: MappingStats,
    /// Minimum detections of objects kept at the end (3 for a scan, 2 after an update).
    min_detections: u32,
    /// Objects that existed before this builder started (an update): the end-of-build
    /// filters spare them.
    protected: std::collections::BTreeSet<u32>,
    /// Objects that received or lost voxels here (fused into, created, merged, denoised).
    touched: std::collections::BTreeSet<u32>,
    /// Objects changed since the last denoise pass (each pass looks at these only).
    dirty: std::collections::BTreeSet<u32>,
    /// Pairs of objects that one keyframe showed apart, and the objects the builder resumed
    /// with: the merge pass's contact rule.
    touch: TouchEvidence,
}

/// What a finished builder hands back.
#[derive(Clone, Debug)]
pub struct Finished {
    pub map: ObjectMap,
    pub stats: MappingStats,
    /// Ids of the objects whose content the builder changed (existing ones included).
    pub touched: std::collections::BTreeSet<u32>,
}

impl<'c> MapBuilder<'c> {
    /// A builder starting from an empty map (a scan).
    pub fn new(config: &'c Config) -> Self {
        Self {
            config,
            map: ObjectMap::new(config.map.voxel_size_m),
            stats: MappingStats::default(),
            min_detections: config.association.min_detections,
            protected: Default::default(),
            touched: Default::default(),
            dirty: Default::default(),
            touch: TouchEvidence {
                free_space: free_space(config),
                ..Default::default()
            },
        }
    }

    /// A builder continuing an existing map (an update): new objects need
    /// `update.min_detections`, and existing objects are never filtered away here.
    pub fn resume(config: &'c Config, map: ObjectMap) -> Self {
        let protected: std::collections::BTreeSet<u32> = map.objects.keys().copied().collect();
        Self {
            config,
            map,
            stats: MappingStats::default(),
            min_detections: config.update.min_detections,
            touch: TouchEvidence {
                old: protected.clone(),
                free_space: free_space(config),
                ..Default::default()
            },
            protected,
            touched: Default::default(),
            dirty: Default::default(),
        }
    }

    /// Records the floor alignment that was applied to the poses given to `integrate`.
    pub fn set_floor_alignment(&mut self, map_from_input: Iso3) {
        self.map.floor_alignment = map_from_input;
    }

    /// The map so far.
    pub fn map(&self) -> &ObjectMap {
        &self.map
    }

    /// Counters so far.
    pub fn stats(&self) -> &MappingStats {
        &self.stats
    }

    /// Integrates one keyframe.
    pub fn integrate(&mut self, frame: &KeyframeInput<'_>) -> Result<(), MappingError> {
        if self.config.association.merge_column_gap_m > 0.0 {
            self.touch
                .free_space
                .add(frame.camera, &frame.map_from_camera, frame.depth);
        }
        let mut candidates = Vec::new();
        for det in frame.detections {
            if self
                .config
                .map
                .background_classes
                .iter()
                .any(|c| c == &det.class_name)
            {
                self.stats.detections.background += 1;
                continue;
            }
            match candidate_object(det, frame, self.config)? {
                Candidate::Object(o) => {
                    self.stats.detections.kept += 1;
                    candidates.push(o);
                }
                Candidate::NoDepth => self.stats.detections.no_depth += 1,
                Candidate::TooFewVoxels => self.stats.detections.too_few_voxels += 1,
            }
        }
        let boxes: Vec<Option<KeyBox>> = candidates.iter().map(|c| c.key_bounds()).collect();
        let object_boxes = self.map.boxes();
        let matches = associate(
            &candidates,
            &boxes,
            &self.map.objects,
            &object_boxes,
            self.map.voxel_size,
            &self.config.association,
            &self.config.scene_graph.part_classes,
        );
        // The object each candidate went to, by class: two of one class are two objects.
        let mut landed: Vec<(String, u32)> = Vec::with_capacity(candidates.len());
        for (cand, m) in candidates.into_iter().zip(matches) {
            tracing::trace!(
                class = %cand.class,
                voxels = cand.voxels.len(),
                matched = ?m.map(|x| x.0),
                bounds = ?cand.aabb(self.map.voxel_size),
                "candidate"
            );
            match m.and_then(|(id, _)| self.map.objects.get_mut(&id)) {
                Some(obj) => {
                    obj.fuse(&cand);
                    landed.push((cand.class.clone(), obj.id));
                    self.touched.insert(obj.id);
                    self.dirty.insert(obj.id);
                    self.stats.detections.associated += 1;
                }
                None => {
                    let class = cand.class.clone();
                    let id = self.map.insert_new(cand);
                    landed.push((class, id));
                    self.touched.insert(id);
                    self.dirty.insert(id);
                    self.stats.detections.new_objects += 1;
                }
            }
        }
        for (i, (class, a)) in landed.iter().enumerate() {
            for (other, b) in &landed[i + 1..] {
                if class == other {
                    self.touch.seen_apart(*a, *b);
                }
            }
        }
        self.stats.keyframes += 1;
        let k = self.stats.keyframes as u32;
        if k.is_multiple_of(self.config.association.denoise_every_keyframes) {
            self.denoise_objects()?;
        }
        if k.is_multiple_of(self.config.association.merge_every_keyframes) {
            self.merge();
        }
        Ok(())
    }

    fn merge(&mut self) {
        let merges = self.map.merge_pass(
            &self.config.association,
            &self.touched,
            &self.config.scene_graph.part_classes,
            Some(&mut self.touch),
        );
        self.stats.merges += merges.len();
        for (keep, gone) in merges {
            tracing::debug!(keep, gone, "merged");
            self.touched.insert(keep);
            self.touched.remove(&gone);
            self.dirty.insert(keep);
            self.dirty.remove(&gone);
        }
    }

    /// Re-runs DBSCAN on the voxel centres of every object this builder touched and keeps the
    /// largest cluster (and those attached to it), removing fragments that joined by mistake.
    fn denoise_objects(&mut self) -> Result<(), MappingError> {
        let s = self.map.voxel_size;
        let dirty = std::mem::take(&mut self.dirty);
        for obj in self
            .map
            .objects
            .values_mut()
            .filter(|o| dirty.contains(&o.id))
        {
            // Only what changed since the last pass: an update must leave unseen objects alone,
            // and an object nobody added to since is as clean as it was.
            let keys: Vec<_> = obj.voxels.keys().copied().collect();
            let centres: Vec<Point3> = obj.centres(s).collect();
            let kept = denoise_with_min_eps(
                &centres,
                &self.config.dbscan,
                self.config.dbscan.fused_min_eps_m as f64,
            )?;
            if kept.kept.len() < keys.len() {
                self.stats.denoised_voxels_removed += keys.len() - kept.kept.len();
                self.touched.insert(obj.id);
                let keep: std::collections::BTreeSet<usize> = kept.kept.into_iter().collect();
                for (i, k) in keys.iter().enumerate() {
                    if !keep.contains(&i) {
                        obj.voxels.remove(k);
                    }
                }
            }
        }
        Ok(())
    }

    /// End of the scan (or of an update's frames): a denoise and merge pass, the filters, and
    /// one owner per voxel. Objects the builder resumed with are never filtered out here.
    pub fn finish(mut self) -> Result<Finished, MappingError> {
        self.denoise_objects()?;
        self.merge();
        let assoc = &self.config.association;
        let protected = std::mem::take(&mut self.protected);
        let mut kept_old: BTreeMap<u32, MapObject> = BTreeMap::new();
        for id in &protected {
            if let Some(o) = self.map.objects.remove(id) {
                kept_old.insert(*id, o);
            }
        }
        // A scan keeps an object seen by fewer views when it lies on no other object.
        let lone = if protected.is_empty() && assoc.min_detections_lone < self.min_detections {
            self.map
                .lone_objects(assoc.delta_nn_m, assoc.lone_max_overlap)
        } else {
            Default::default()
        };
        let (min, min_lone) = (self.min_detections, assoc.min_detections_lone);
        let counts = self.map.filter(assoc.min_voxels, |o| {
            if lone.contains(&o.id) { min_lone } else { min }
        });
        self.map.objects.extend(kept_old);
        let (moved, losers) = self
            .map
            .resolve_shared_voxels(&self.config.scene_graph.part_classes);
        self.stats.shared_voxels_resolved = moved;
        self.touched.extend(losers);
        let after = self.map.filter(assoc.min_voxels, |_| 0);
        self.stats.filtered = FilterCounts {
            too_few_voxels: counts.too_few_voxels + after.too_few_voxels,
            too_few_detections: counts.too_few_detections,
        };
        let alive: std::collections::BTreeSet<u32> = self.map.objects.keys().copied().collect();
        self.touched.retain(|id| alive.contains(id));
        Ok(Finished {
            map: self.map,
            stats: self.stats,
            touched: self.touched,
        })
    }
}

/// The builder's record of where its keyframes saw through space (the column rule).
fn free_space(config: &Config) -> FreeSpace {
    FreeSpace::new(
        config.association.merge_column_depth_pool_px,
        config.camera.depth_min_m,
        config.camera.depth_max_m,
    )
}

enum Candidate {
    Object(MapObject),
    NoDepth,
    TooFewVoxels,
}

/// One detection to a candidate object: masked depth -> points in the map -> 1 cm voxels ->
/// DBSCAN denoising (adaptive eps) -> voxel set with colours, plus the features.
fn candidate_object(
    det: &Detection,
    frame: &KeyframeInput<'_>,
    config: &Config,
) -> Result<Candidate, MappingError> {
    let (min_d, max_d) = (config.camera.depth_min_m, config.camera.depth_max_m);
    let mut cloud = PointCloud::with_capacity(det.mask.area() as usize);
    for (u, v) in det.mask.pixels() {
        let Some(z) = frame.depth.get(u, v) else {
            continue;
        };
        if z < min_d || z > max_d {
            continue;
        }
        let Some(rgb) = frame.rgb.get(u, v) else {
            continue;
        };
        let p_cam = frame.camera.back_project(u as Real, v as Real, z);
        cloud
            .positions
            .push(frame.map_from_camera.transform_point(&p_cam));
        cloud.colors.push([
            rgb[0] as Real / 255.0,
            rgb[1] as Real / 255.0,
            rgb[2] as Real / 255.0,
        ]);
    }
    if cloud.is_empty() {
        return Ok(Candidate::NoDepth);
    }
    let s = config.map.voxel_size_m;
    let down = voxel_downsample(&cloud, s as f64)?;
    let kept = denoise(&down.positions, &config.dbscan)?;
    if (kept.kept.len() as u32) < config.association.min_voxels {
        return Ok(Candidate::TooFewVoxels);
    }
    let mut voxels = VoxelSet::new();
    for i in kept.kept {
        let Some(key) = voxel_key(&down.positions[i], s as f64)? else {
            continue;
        };
        add_voxel(&mut voxels, key, Voxel::from_rgb01(down.colors[i]));
    }
    Ok(Candidate::Object(MapObject {
        id: 0,
        class: det.class_name.clone(),
        class_votes: BTreeMap::from([(det.class_name.clone(), 1)]),
        voxels,
        image_feature: det.image_feature.clone().unwrap_or_default(),
        text_feature: det.text_feature.clone().unwrap_or_default(),
        n_detections: 1,
        score_sum: det.score,
    }))
}
