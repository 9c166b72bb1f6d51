//! The scene description of a synthetic home (`scene.json`): objects made of textured
//! primitives, their poses, and the true scene graph (on / inside / belong, floor as root)
//! known by construction, plus the ground truth a mapping result is scored against.

use super::SimError;
use super::shape::{Material, Shape};
use crate::geometry::math::{Iso3, Point3, Real, Vec3};
use serde::{Deserialize, Serialize};

/// Version of the `scene.json` layout.
pub const SCENE_VERSION: u32 = 1;

/// Serde form of an [`Iso3`]: translation and quaternion (x, y, z, w), the ROS order, as
/// `f32` so a scene read back writes the same bytes.
pub(crate) mod pose_serde {
    use super::*;
    use crate::geometry::math::{Translation3, UnitQuat};
    use serde::{Deserializer, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct PoseJson {
        t: [Real; 3],
        q: [Real; 4],
    }

    pub fn serialize<S: Serializer>(iso: &Iso3, s: S) -> Result<S::Ok, S::Error> {
        let q = iso.rotation.quaternion();
        let t = iso.translation.vector;
        PoseJson {
            t: [t.x, t.y, t.z],
            q: [q.i, q.j, q.k, q.w],
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Iso3, D::Error> {
        let p = PoseJson::deserialize(d)?;
        let bad = || serde::de::Error::custom("pose with non-finite values or zero quaternion");
        if p.t.iter().chain(p.q.iter()).any(|v| !v.is_finite()) {
            return Err(bad());
        }
        let q = nalgebra::Quaternion::new(p.q[3], p.q[0], p.q[1], p.q[2]);
        let norm = q.norm();
        if norm < 1e-6 {
            return Err(bad());
        }
        // A quaternion written by us is already unit: keep its bits (byte-identical round
        // trips); anything else is normalised.
        let rot = if (norm - 1.0).abs() < 1e-6 {
            UnitQuat::new_unchecked(q)
        } else {
            UnitQuat::from_quaternion(q / norm)
        };
        Ok(Iso3::from_parts(
            Translation3::new(p.t[0], p.t[1], p.t[2]),
            rot,
        ))
    }
}

/// Relation of an object to its parent (DESIGN.md §5). `On` with no parent = on the floor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    On,
    Inside,
    Belong,
}

/// What role an object plays in the home.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// Floor, walls, ceiling: no relation, never moved.
    Structure,
    /// Tables, cabinets, shelves, chairs: on the floor, hold small objects.
    Furniture,
    /// Parts that are objects of their own (cabinet handles, relation `belong`).
    Part,
    /// Movable small objects (mug, apple, ...).
    Small,
}

/// One textured primitive of an object, posed in the object frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    pub shape: Shape,
    /// `object_from_part`.
    #[serde(with = "pose_serde")]
    pub pose: Iso3,
    pub material: Material,
    /// Part of a cabinet front (door or drawer): moves when the front opens.
    #[serde(default)]
    pub front: bool,
}

/// How a cabinet front opens.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum FrontKind {
    /// A door turning about the vertical axis through `hinge` (object-frame x, y).
    Door {
        hinge: [Real; 2],
        open_angle_rad: Real,
    },
    /// A drawer sliding out along the object's +y by `travel_m`.
    Drawer { travel_m: Real },
}

/// The front of a cabinet and whether it is open.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Front {
    pub kind: FrontKind,
    pub open: bool,
}

impl Front {
    /// `object_from_object'`: the motion of the front's parts when it opens (the object frame
    /// before and after). Closing is its inverse.
    pub fn opening_motion(&self) -> Iso3 {
        match self.kind {
            FrontKind::Door {
                hinge,
                open_angle_rad,
            } => {
                let h = Vec3::new(hinge[0], hinge[1], 0.0);
                Iso3::translation(h.x, h.y, 0.0)
                    * Iso3::rotation(Vec3::z() * open_angle_rad)
                    * Iso3::translation(-h.x, -h.y, 0.0)
            }
            FrontKind::Drawer { travel_m } => Iso3::translation(0.0, travel_m, 0.0),
        }
    }
}

/// A rectangle small objects can stand on: centred at `pose` (object frame, z up, on the top
/// face), `half_x` by `half_y` metres, with `clearance_m` free height above it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Surface {
    /// `object_from_surface`.
    #[serde(with = "pose_serde")]
    pub pose: Iso3,
    pub half_x: Real,
    pub half_y: Real,
    pub clearance_m: Real,
    /// `On` for tops and shelf boards, `Inside` for cabinet interiors.
    pub relation: Relation,
    /// On a drawer: moves with the front.
    #[serde(default)]
    pub front: bool,
}

/// An object instance with a stable id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    pub id: u32,
    pub class: String,
    pub kind: ObjectKind,
    /// `map_from_object` (origin at the bottom centre for furniture and small objects).
    #[serde(with = "pose_serde")]
    pub pose: Iso3,
    pub parts: Vec<Part>,
    /// Support or owner; `None` with relation `On` = on the floor.
    pub parent: Option<u32>,
    /// `None` only for structure.
    pub relation: Option<Relation>,
    /// Inside a cabinet whose front is closed (no camera can see it).
    pub hidden: bool,
    /// Seen (enough mask pixels) in at least 3 frames of the scan loop of this state.
    pub visible: bool,
    #[serde(default)]
    pub front: Option<Front>,
    #[serde(default)]
    pub surfaces: Vec<Surface>,
}

impl Object {
    /// `map_from_part` of every part.
    pub fn part_poses(&self) -> impl Iterator<Item = (Iso3, &Part)> + '_ {
        self.parts.iter().map(|p| (self.pose * p.pose, p))
    }

    /// Axis-aligned bounding box in the map frame.
    pub fn aabb(&self) -> (Point3, Point3) {
        parts_aabb(&self.pose, &self.parts)
    }

    /// Volume-weighted mean of the part centres, map frame.
    pub fn centroid(&self) -> Point3 {
        let (mut acc, mut w) = (Vec3::zeros(), 0.0);
        for (map_from_part, part) in self.part_poses() {
            let v = part.shape.volume();
            acc += map_from_part.translation.vector * v;
            w += v;
        }
        if w > 0.0 {
            Point3::from(acc / w)
        } else {
            Point3::from(self.pose.translation.vector)
        }
    }
}

/// Axis-aligned bounding box (map frame) of `parts` posed at `map_from_object`.
pub fn parts_aabb(map_from_object: &Iso3, parts: &[Part]) -> (Point3, Point3) {
    let mut lo = Point3::new(Real::MAX, Real::MAX, Real::MAX);
    let mut hi = Point3::new(Real::MIN, Real::MIN, Real::MIN);
    for part in parts {
        let iso = map_from_object * part.pose * part.shape.parry_from_part();
        let a = part.shape.to_parry().as_dyn().compute_aabb(&iso);
        lo = lo.inf(&a.mins);
        hi = hi.sup(&a.maxs);
    }
    (lo, hi)
}

/// The room: floor centred at the map origin, x in [-size_x/2, size_x/2], walls up to height.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    pub size_x: Real,
    pub size_y: Real,
    pub height: Real,
}

/// A whole home. Objects are sorted by id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub version: u32,
    pub seed: u64,
    pub room: Room,
    pub objects: Vec<Object>,
}

/// Ground truth of one object, what a mapping result is scored against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    pub id: u32,
    pub class: String,
    pub kind: ObjectKind,
    pub centroid: [Real; 3],
    pub bbox_min: [Real; 3],
    pub bbox_max: [Real; 3],
    pub parent: Option<u32>,
    pub relation: Option<Relation>,
    pub hidden: bool,
    pub visible: bool,
}

/// The true scene graph in the DESIGN.md §4 JSON form (no voxel counts: they do not exist).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphTruth {
    pub version: u32,
    pub stamp_ns: u64,
    pub objects: Vec<GraphObject>,
    pub edges: Vec<GraphEdge>,
}

/// One object of [`GraphTruth`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphObject {
    pub id: u32,
    pub class: String,
    pub centroid: [Real; 3],
    pub bbox_min: [Real; 3],
    pub bbox_max: [Real; 3],
}

/// One edge of [`GraphTruth`]; `parent: None` = on the floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphEdge {
    pub child: u32,
    pub parent: Option<u32>,
    pub relation: Relation,
}

/// A physical inconsistency found by [`Scene::physical_problems`].
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// Two objects overlap by more than the tolerance.
    Intersect { a: u32, b: u32, depth_m: Real },
    /// An object does not rest on its support's top surface.
    Unsupported { id: u32, gap_m: Real },
}

/// Penetration tolerated between touching objects, metres.
pub const CONTACT_TOLERANCE_M: Real = 1e-3;
/// Largest gap between an object's bottom and its support surface, metres.
pub const SUPPORT_TOLERANCE_M: Real = 2e-3;

impl Scene {
    /// Compact JSON (deterministic: same scene, same bytes).
    pub fn to_json(&self) -> String {
        // Plain structs of numbers and strings always serialise; the fallback keeps this total.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses and checks a scene: version, unique sorted ids, existing parents, valid shapes.
    pub fn from_json(text: &str) -> Result<Scene, SimError> {
        let scene: Scene =
            serde_json::from_str(text).map_err(|source| SimError::Json { source })?;
        scene.check_structure()?;
        Ok(scene)
    }

    /// The structural invariants `from_json` enforces.
    pub fn check_structure(&self) -> Result<(), SimError> {
        if self.version != SCENE_VERSION {
            return Err(SimError::Version {
                found: self.version,
                expected: SCENE_VERSION,
            });
        }
        let bad = |id: u32, reason: &str| SimError::InvalidScene {
            id,
            reason: reason.to_string(),
        };
        for w in self.objects.windows(2) {
            if w[0].id >= w[1].id {
                return Err(bad(w[1].id, "object ids must be unique and sorted"));
            }
        }
        for o in &self.objects {
            if o.id == 0 {
                return Err(bad(0, "id 0 is reserved for 'no object' in masks"));
            }
            if o.parts.is_empty() {
                return Err(bad(o.id, "object has no parts"));
            }
            if o.parts.iter().any(|p| !p.shape.is_valid()) {
                return Err(bad(o.id, "shape with a non-positive or non-finite size"));
            }
            if let Some(p) = o.parent
                && self.object(p).is_none()
            {
                return Err(bad(o.id, "parent id does not exist"));
            }
            if (o.kind == ObjectKind::Structure) != o.relation.is_none() {
                return Err(bad(o.id, "structure (and only structure) has no relation"));
            }
        }
        Ok(())
    }

    /// The object with this id.
    pub fn object(&self, id: u32) -> Option<&Object> {
        self.objects
            .binary_search_by_key(&id, |o| o.id)
            .ok()
            .map(|i| &self.objects[i])
    }

    /// Mutable access to the object with this id.
    pub fn object_mut(&mut self, id: u32) -> Option<&mut Object> {
        self.objects
            .binary_search_by_key(&id, |o| o.id)
            .ok()
            .map(|i| &mut self.objects[i])
    }

    /// The next free id (ids are never reused).
    pub fn next_id(&self) -> u32 {
        self.objects.last().map_or(1, |o| o.id + 1)
    }

    /// Per-object ground truth, sorted by id.
    pub fn truth(&self) -> Vec<ObjectTruth> {
        self.objects
            .iter()
            .map(|o| {
                let (lo, hi) = o.aabb();
                ObjectTruth {
                    id: o.id,
                    class: o.class.clone(),
                    kind: o.kind,
                    centroid: o.centroid().coords.into(),
                    bbox_min: lo.coords.into(),
                    bbox_max: hi.coords.into(),
                    parent: o.parent,
                    relation: o.relation,
                    hidden: o.hidden,
                    visible: o.visible,
                }
            })
            .collect()
    }

    /// The true scene graph in the §4 form: every non-structure object and its edge.
    pub fn graph(&self, stamp_ns: u64) -> GraphTruth {
        let mut objects = Vec::new();
        let mut edges = Vec::new();
        for t in self.truth() {
            let Some(relation) = t.relation else { continue };
            objects.push(GraphObject {
                id: t.id,
                class: t.class,
                centroid: t.centroid,
                bbox_min: t.bbox_min,
                bbox_max: t.bbox_max,
            });
            edges.push(GraphEdge {
                child: t.id,
                parent: t.parent,
                relation,
            });
        }
        GraphTruth {
            version: 1,
            stamp_ns,
            objects,
            edges,
        }
    }

    /// Overlaps between objects and objects not resting on their support. Empty for a
    /// physically consistent home.
    pub fn physical_problems(&self) -> Vec<Problem> {
        let mut problems = Vec::new();
        let parts: Vec<_> = self
            .objects
            .iter()
            .flat_map(|o| {
                o.part_poses().map(move |(map_from_part, part)| {
                    let iso = map_from_part * part.shape.parry_from_part();
                    let shape = part.shape.to_parry();
                    let aabb = shape.as_dyn().compute_aabb(&iso);
                    (o, iso, shape, aabb)
                })
            })
            .collect();
        let mut worst: std::collections::BTreeMap<(u32, u32), Real> = Default::default();
        for (i, (oa, ia, sa, aa)) in parts.iter().enumerate() {
            for (ob, ib, sb, ab) in &parts[i + 1..] {
                if oa.id == ob.id
                    || (oa.kind == ObjectKind::Structure && ob.kind == ObjectKind::Structure)
                    || !parry3d::bounding_volume::BoundingVolume::intersects(aa, ab)
                {
                    continue;
                }
                let Ok(Some(c)) = parry3d::query::contact(ia, sa.as_dyn(), ib, sb.as_dyn(), 0.0)
                else {
                    continue;
                };
                if c.dist < -CONTACT_TOLERANCE_M {
                    let key = (oa.id.min(ob.id), oa.id.max(ob.id));
                    let e = worst.entry(key).or_insert(0.0);
                    *e = e.max(-c.dist);
                }
            }
        }
        for ((a, b), depth_m) in worst {
            problems.push(Problem::Intersect { a, b, depth_m });
        }
        for o in &self.objects {
            if let Some(gap_m) = self.support_gap(o)
                && gap_m > SUPPORT_TOLERANCE_M
            {
                problems.push(Problem::Unsupported { id: o.id, gap_m });
            }
        }
        problems
    }

    /// How far (metres) an `on`/`inside` object's bottom is from the nearest support surface
    /// of its parent under its centroid (the floor at z = 0 for no parent). `None` when the
    /// object has no support relation.
    pub fn support_gap(&self, o: &Object) -> Option<Real> {
        match o.relation {
            Some(Relation::On) | Some(Relation::Inside) => {}
            _ => return None,
        }
        let (lo, _) = o.aabb();
        let c = o.centroid();
        let Some(parent_id) = o.parent else {
            return Some(lo.z.abs());
        };
        let Some(parent) = self.object(parent_id) else {
            return Some(Real::INFINITY);
        };
        let mut best = Real::INFINITY;
        for s in &parent.surfaces {
            let map_from_surface = parent.pose * s.pose;
            let p = map_from_surface.inverse_transform_point(&c);
            if p.x.abs() <= s.half_x + 1e-3 && p.y.abs() <= s.half_y + 1e-3 {
                best = best.min((lo.z - map_from_surface.translation.vector.z).abs());
            }
        }
        Some(best)
    }

    /// Ids of the objects resting on or inside `id` (directly), sorted.
    pub fn children(&self, id: u32) -> Vec<u32> {
        self.objects
            .iter()
            .filter(|o| o.parent == Some(id))
            .map(|o| o.id)
            .collect()
    }
}
