//! Detections and instance masks from a rendered id buffer, in the DESIGN.md §4 form: a list
//! of (id, class, score, box) and a mask whose pixel is the detection id (0 = none), ids drawn
//! anew per frame. Optional label noise: misses, similar-class confusion, over- and
//! under-segmentation.

use super::catalog::confusable;
use super::scene::{ObjectKind, Scene};
use crate::config::SimConfig;
use crate::geometry::image::MaskImage;
use crate::geometry::math::Real;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// A box in pixel-edge coordinates: pixel (u, v) spans [u - 0.5, u + 0.5] (pixel centres at
/// integers, as in `Pinhole`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BBox {
    pub u_min: Real,
    pub v_min: Real,
    pub u_max: Real,
    pub v_max: Real,
}

impl BBox {
    /// Centre and size, the `vision_msgs/BoundingBox2D` form.
    pub fn center_size(&self) -> ([Real; 2], [Real; 2]) {
        (
            [
                (self.u_min + self.u_max) / 2.0,
                (self.v_min + self.v_max) / 2.0,
            ],
            [self.u_max - self.u_min, self.v_max - self.v_min],
        )
    }
}

/// One detection of a frame. `object_ids` is ground truth for scoring (which objects the
/// mask covers); it is not part of the detector message.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// The mask value of this detection (1..=65535), random per frame.
    pub id: u16,
    pub class_name: String,
    pub score: Real,
    pub bbox: BBox,
    pub area_px: u32,
    pub object_ids: Vec<u32>,
}

/// Rates of label noise (probabilities per object and frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelNoise {
    pub miss: Real,
    pub confusion: Real,
    pub over_segment: Real,
    pub under_segment: Real,
}

/// Turns id buffers of one scene into detections.
#[derive(Clone, Debug)]
pub struct Labeler {
    /// Per object id: class and whether it is emitted at all.
    objects: Vec<Option<(String, ObjectKind, bool)>>,
    min_mask_px: u32,
    noise: Option<LabelNoise>,
}

#[derive(Clone, Copy, Default)]
struct Extent {
    count: u32,
    u0: u32,
    v0: u32,
    u1: u32,
    v1: u32,
}

impl Extent {
    fn add(&mut self, u: u32, v: u32) {
        if self.count == 0 {
            (self.u0, self.v0, self.u1, self.v1) = (u, v, u, v);
        } else {
            self.u0 = self.u0.min(u);
            self.v0 = self.v0.min(v);
            self.u1 = self.u1.max(u);
            self.v1 = self.v1.max(v);
        }
        self.count += 1;
    }
}

struct Segment {
    members: Vec<u32>,
    class: String,
    score_range: (Real, Real),
    extent: Extent,
}

/// Splits an object's pixels in two along the longer side of its box.
#[derive(Clone, Copy)]
struct Split {
    vertical: bool,
    at: u32,
    second: usize,
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[parent[x as usize] as usize];
        parent[x as usize] = p;
        x = p;
    }
    x
}

impl Labeler {
    /// A labeler for `scene` with the classes, minimum mask size and (when `noisy`) the noise
    /// rates of `cfg`.
    pub fn new(scene: &Scene, cfg: &SimConfig, noisy: bool) -> Self {
        let n = scene.next_id() as usize;
        let mut objects = vec![None; n];
        for o in &scene.objects {
            let emitted = !cfg.exclude_classes.iter().any(|c| c == &o.class);
            objects[o.id as usize] = Some((o.class.clone(), o.kind, emitted));
        }
        Self {
            objects,
            min_mask_px: cfg.min_mask_px,
            noise: noisy.then_some(LabelNoise {
                miss: cfg.label_miss_rate,
                confusion: cfg.label_confusion_rate,
                over_segment: cfg.label_over_segment_rate,
                under_segment: cfg.label_under_segment_rate,
            }),
        }
    }

    fn emitted(&self, id: u32) -> Option<&(String, ObjectKind, bool)> {
        self.objects
            .get(id as usize)
            .and_then(Option::as_ref)
            .filter(|o| o.2)
    }

    /// Detections (sorted by id) and the mask of one id buffer (`ids.len() == width * height`;
    /// a buffer of another length gives nothing).
    pub fn label(
        &self,
        ids: &[u32],
        width: u32,
        height: u32,
        rng: &mut ChaCha8Rng,
    ) -> (Vec<Detection>, MaskImage) {
        let mut mask = MaskImage::new(width, height);
        if ids.len() != width as usize * height as usize {
            return (vec![], mask);
        }
        let n = self.objects.len();
        let w = width as usize;
        let mut extents = vec![Extent::default(); n];
        for (i, &id) in ids.iter().enumerate() {
            if id != 0 && (id as usize) < n {
                extents[id as usize].add((i % w) as u32, (i / w) as u32);
            }
        }
        let present: Vec<u32> = (0..n as u32)
            .filter(|&id| extents[id as usize].count > 0 && self.emitted(id).is_some())
            .collect();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        if let Some(noise) = self.noise.filter(|z| z.under_segment > 0.0) {
            let small = |id: u32| self.emitted(id).is_some_and(|o| o.1 == ObjectKind::Small);
            let mut touching: BTreeMap<(u32, u32), u32> = BTreeMap::new();
            for (i, &a) in ids.iter().enumerate() {
                let right = (i % w + 1 < w).then(|| ids[i + 1]);
                let down = ids.get(i + w).copied();
                for b in [right, down].into_iter().flatten() {
                    if a != b && a != 0 && b != 0 && small(a) && small(b) {
                        *touching.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                    }
                }
            }
            for (&(a, b), &len) in &touching {
                if len >= 3 && rng.random_bool(noise.under_segment as f64) {
                    let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                    parent[ra.max(rb) as usize] = ra.min(rb);
                }
            }
        }
        let mut groups: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for &id in &present {
            groups.entry(find(&mut parent, id)).or_default().push(id);
        }
        let mut segments: Vec<Segment> = Vec::new();
        let mut seg_of = vec![usize::MAX; n];
        let mut split_of: Vec<Option<Split>> = vec![None; n];
        for members in groups.into_values() {
            let largest = members
                .iter()
                .copied()
                .max_by_key(|&id| (extents[id as usize].count, std::cmp::Reverse(id)))
                .unwrap_or(members[0]);
            let class = self
                .emitted(largest)
                .map(|o| o.0.clone())
                .unwrap_or_default();
            let merged = members.len() > 1;
            let idx = segments.len();
            for &m in &members {
                seg_of[m as usize] = idx;
            }
            let e = extents[largest as usize];
            let over = self.noise.is_some_and(|z| {
                !merged && e.count >= 2 * self.min_mask_px && rng.random_bool(z.over_segment as f64)
            });
            let score_range = if merged {
                (0.45, 0.75)
            } else if over {
                (0.5, 0.85)
            } else {
                (0.75, 0.98)
            };
            segments.push(Segment {
                members: members.clone(),
                class: class.clone(),
                score_range,
                extent: Extent::default(),
            });
            if over {
                let vertical = e.u1 - e.u0 >= e.v1 - e.v0;
                let at = if vertical {
                    (e.u0 + e.u1).div_ceil(2)
                } else {
                    (e.v0 + e.v1).div_ceil(2)
                };
                split_of[largest as usize] = Some(Split {
                    vertical,
                    at,
                    second: segments.len(),
                });
                segments.push(Segment {
                    members,
                    class,
                    score_range,
                    extent: Extent::default(),
                });
            }
        }
        let seg_at = |i: usize, id: u32, split_of: &[Option<Split>], seg_of: &[usize]| -> usize {
            let s = seg_of[id as usize];
            match split_of[id as usize] {
                Some(sp) => {
                    let c = if sp.vertical { i % w } else { i / w } as u32;
                    if c >= sp.at { sp.second } else { s }
                }
                None => s,
            }
        };
        for (i, &id) in ids.iter().enumerate() {
            if id != 0 && (id as usize) < n && seg_of[id as usize] != usize::MAX {
                let s = seg_at(i, id, &split_of, &seg_of);
                segments[s].extent.add((i % w) as u32, (i / w) as u32);
            }
        }
        // Which segments survive (size, misses), their classes (confusion) and scores.
        let mut alive: Vec<(usize, String, Real)> = Vec::new();
        for (k, seg) in segments.iter().enumerate() {
            if seg.extent.count < self.min_mask_px {
                continue;
            }
            let mut class = seg.class.clone();
            let mut range = seg.score_range;
            if let Some(z) = self.noise {
                if rng.random_bool(z.miss as f64) {
                    continue;
                }
                if rng.random_bool(z.confusion as f64)
                    && let Some(other) = confusable(&class, rng)
                {
                    class = other.to_string();
                    range = (0.3, 0.6);
                }
            }
            let score = if self.noise.is_some() {
                rng.random_range(range.0..range.1)
            } else {
                range.1
            };
            alive.push((k, class, score));
        }
        let fresh = rand::seq::index::sample(rng, u16::MAX as usize, alive.len());
        let mut det_id = vec![0u16; segments.len()];
        let mut detections = Vec::with_capacity(alive.len());
        for ((k, class_name, score), r) in alive.into_iter().zip(fresh.iter()) {
            // `r` < 65535, so the id is in 1..=65535 (0 means "no detection" in the mask).
            let id = r as u16 + 1;
            det_id[k] = id;
            let e = segments[k].extent;
            detections.push(Detection {
                id,
                class_name,
                score,
                bbox: BBox {
                    u_min: e.u0 as Real - 0.5,
                    v_min: e.v0 as Real - 0.5,
                    u_max: e.u1 as Real + 0.5,
                    v_max: e.v1 as Real + 0.5,
                },
                area_px: e.count,
                object_ids: segments[k].members.clone(),
            });
        }
        for (i, &id) in ids.iter().enumerate() {
            if id != 0 && (id as usize) < n && seg_of[id as usize] != usize::MAX {
                mask.data[i] = det_id[seg_at(i, id, &split_of, &seg_of)];
            }
        }
        detections.sort_by_key(|d| d.id);
        (detections, mask)
    }
}

/// `detections` as the `vision_msgs/Detection2DArray` of DESIGN.md §4 (`class_id` the class
/// name, `id` the mask value), stamped with `header`: what a bag or an external detector
/// carries beside the mask.
pub fn detection_array(
    detections: &[Detection],
    header: &crate::msg::std_msgs::Header,
) -> crate::msg::vision_msgs::Detection2DArray {
    use crate::msg::vision_msgs::{
        BoundingBox2D, Detection2D, Detection2DArray, ObjectHypothesis, ObjectHypothesisWithPose,
        Point2D, Pose2D,
    };
    Detection2DArray {
        header: header.clone(),
        detections: detections
            .iter()
            .map(|d| {
                let (c, s) = d.bbox.center_size();
                Detection2D {
                    header: header.clone(),
                    results: vec![ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: d.class_name.clone(),
                            score: d.score as f64,
                        },
                        ..Default::default()
                    }],
                    bbox: BoundingBox2D {
                        center: Pose2D {
                            position: Point2D {
                                x: c[0] as f64,
                                y: c[1] as f64,
                            },
                            theta: 0.0,
                        },
                        size_x: s[0] as f64,
                        size_y: s[1] as f64,
                    },
                    id: d.id.to_string(),
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Iso3;
    use crate::sim::scene::{Object, Relation, Room, SCENE_VERSION};
    use crate::sim::shape::{Material, Pattern, Shape};
    use rand::SeedableRng;

    fn scene(classes: &[&str]) -> Scene {
        let m = Material {
            base: [0; 3],
            accent: [0; 3],
            pattern: Pattern::Plain,
            scale_m: 1.0,
            salt: 0,
        };
        Scene {
            version: SCENE_VERSION,
            seed: 0,
            room: Room {
                size_x: 3.0,
                size_y: 3.0,
                height: 2.5,
            },
            objects: classes
                .iter()
                .enumerate()
                .map(|(i, c)| Object {
                    id: i as u32 + 1,
                    class: c.to_string(),
                    kind: if *c == "floor" {
                        ObjectKind::Structure
                    } else {
                        ObjectKind::Small
                    },
                    pose: Iso3::identity(),
                    parts: vec![crate::sim::scene::Part {
                        shape: Shape::Sphere { radius: 0.1 },
                        pose: Iso3::identity(),
                        material: m,
                        front: false,
                    }],
                    parent: None,
                    relation: (*c != "floor").then_some(Relation::On),
                    hidden: false,
                    visible: true,
                    front: None,
                    surfaces: vec![],
                })
                .collect(),
        }
    }

    /// 20x10 image: left half object 2 (mug), right half object 3 (cup), top row floor (1).
    fn ids() -> Vec<u32> {
        (0..200)
            .map(|i| {
                let (u, v) = (i % 20, i / 20);
                if v == 0 {
                    1
                } else if u < 10 {
                    2
                } else {
                    3
                }
            })
            .collect()
    }

    #[test]
    fn clean_labels_follow_the_id_buffer() {
        let s = scene(&["floor", "mug", "cup"]);
        let cfg = SimConfig {
            min_mask_px: 5,
            ..SimConfig::default()
        };
        let lab = Labeler::new(&s, &cfg, false);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let ids = ids();
        let (dets, mask) = lab.label(&ids, 20, 10, &mut rng);
        assert_eq!(dets.len(), 3);
        for d in &dets {
            assert_eq!(d.object_ids.len(), 1);
            let obj = d.object_ids[0];
            for (i, &m) in mask.data.iter().enumerate() {
                assert_eq!(m == d.id, ids[i] == obj, "pixel {i}");
            }
        }
        let mug = dets.iter().find(|d| d.class_name == "mug").expect("mug");
        assert_eq!(mug.area_px, 90);
        assert_eq!(
            mug.bbox,
            BBox {
                u_min: -0.5,
                v_min: 0.5,
                u_max: 9.5,
                v_max: 9.5
            }
        );
        // Ids are redrawn per frame.
        let (again, _) = lab.label(&ids, 20, 10, &mut rng);
        assert_ne!(
            dets.iter().map(|d| d.id).collect::<Vec<_>>(),
            again.iter().map(|d| d.id).collect::<Vec<_>>()
        );
        // Excluded classes and tiny masks vanish; a wrong-size buffer gives nothing.
        let cfg2 = SimConfig {
            exclude_classes: vec!["floor".into()],
            min_mask_px: 91,
            ..cfg.clone()
        };
        let (few, mask2) = Labeler::new(&s, &cfg2, false).label(&ids, 20, 10, &mut rng);
        assert!(few.is_empty(), "{few:?}");
        assert!(mask2.data.iter().all(|&m| m == 0));
        assert!(lab.label(&ids[..10], 20, 10, &mut rng).0.is_empty());
    }

    #[test]
    fn noise_merges_splits_misses_and_confuses() {
        let s = scene(&["floor", "mug", "cup"]);
        let always = |f: fn(&mut SimConfig)| {
            let mut c = SimConfig {
                min_mask_px: 5,
                label_miss_rate: 0.0,
                label_confusion_rate: 0.0,
                label_over_segment_rate: 0.0,
                label_under_segment_rate: 0.0,
                ..SimConfig::default()
            };
            f(&mut c);
            c
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let ids = ids();
        let under = always(|c| c.label_under_segment_rate = 1.0);
        let (d, _) = Labeler::new(&s, &under, true).label(&ids, 20, 10, &mut rng);
        assert_eq!(d.len(), 2, "mug and cup touch: merged into one");
        assert!(
            d.iter()
                .any(|x| x.object_ids == vec![2, 3] && x.area_px == 180)
        );
        let over = always(|c| c.label_over_segment_rate = 1.0);
        let (d, _) = Labeler::new(&s, &over, true).label(&ids, 20, 10, &mut rng);
        assert_eq!(d.len(), 6, "every object split in two: {d:?}");
        let miss = always(|c| c.label_miss_rate = 1.0);
        assert!(
            Labeler::new(&s, &miss, true)
                .label(&ids, 20, 10, &mut rng)
                .0
                .is_empty()
        );
        let conf = always(|c| c.label_confusion_rate = 1.0);
        let (d, _) = Labeler::new(&s, &conf, true).label(&ids, 20, 10, &mut rng);
        let classes: Vec<&str> = d.iter().map(|x| x.class_name.as_str()).collect();
        assert!(classes.contains(&"cup") && classes.contains(&"mug") && classes.contains(&"floor"));
        let mug_obj = d
            .iter()
            .find(|x| x.object_ids == vec![2])
            .expect("mug object");
        assert_eq!(mug_obj.class_name, "cup", "mug is confused with cup");
    }
}
