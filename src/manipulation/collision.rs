//! Collision checks with parry3d: the arm's capsules against the memory's voxels (a parry
//! `Voxels` shape, the grasped object's voxels excepted), against each other (the URDF's
//! adjacent links excluded), and along joint paths at a step that cannot skip a small obstacle.
//!
//! parry3d 0.25 is `f32`; kinematics are `f64`. Poses are narrowed here, once per link, through
//! `geometry::math::iso_to_f32`.

use super::chain::{ArmModel, DOF, Joints};
use super::error::CollisionError;
use crate::config::CollisionConfig;
use crate::geometry::math::{Iso3, Iso3d, Point3, Real, Vec3, iso_to_f32};
use parry3d::shape::{Capsule, Voxels};

/// What a configuration touches (link names as in the URDF).
#[derive(Clone, Debug, PartialEq)]
pub enum Contact {
    /// A link's capsule overlaps an occupied voxel of the map.
    Environment { link: String },
    /// Two non-adjacent links overlap.
    SelfCollision { a: String, b: String },
    /// The object in the gripper overlaps an occupied voxel of the map.
    Held,
}

impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Contact::Environment { link } => write!(f, "{link} touches the map"),
            Contact::SelfCollision { a, b } => write!(f, "{a} touches {b}"),
            Contact::Held => write!(f, "the held object touches the map"),
        }
    }
}

/// The occupied voxels of the memory (map frame) as one parry shape.
#[derive(Clone)]
pub struct VoxelObstacles {
    /// `None` when every voxel was excepted (nothing to hit).
    shape: Option<Voxels>,
    /// `map_from_shape`: the shape's grid is anchored at the first kept voxel.
    map_from_shape: Iso3,
    count: usize,
}

impl std::fmt::Debug for VoxelObstacles {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VoxelObstacles")
            .field("count", &self.count)
            .finish()
    }
}

impl VoxelObstacles {
    /// Voxels of edge `voxel_size_m` centred at `centres` (map frame), less those whose indices
    /// are in `except` (the grasped object's). Centres are snapped to the lattice of the first
    /// kept centre, so a map on any grid origin is represented exactly.
    pub fn new(
        centres: &[Point3],
        voxel_size_m: Real,
        except: &[usize],
    ) -> Result<Self, CollisionError> {
        if !(voxel_size_m.is_finite() && voxel_size_m > 0.0) {
            return Err(CollisionError::BadVoxelSize { voxel_size_m });
        }
        let mut skip = vec![false; centres.len()];
        for &i in except {
            *skip.get_mut(i).ok_or(CollisionError::ExceptionOutOfRange {
                index: i,
                len: centres.len(),
            })? = true;
        }
        if let Some(index) = centres
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(CollisionError::NonFiniteVoxel { index });
        }
        let kept: Vec<&Point3> = centres
            .iter()
            .zip(skip.iter())
            .filter(|(_, s)| !**s)
            .map(|(p, _)| p)
            .collect();
        let Some(origin) = kept.first().map(|p| **p) else {
            return Ok(Self::empty());
        };
        let keys: Vec<nalgebra::Point3<i32>> = kept
            .iter()
            .map(|p| {
                ((*p - origin) / voxel_size_m)
                    .map(|v| v.round() as i32)
                    .into()
            })
            .collect();
        let shape = Voxels::new(Vec3::repeat(voxel_size_m), &keys);
        // Voxel k of the shape spans [k s, (k + 1) s); its centre must land on origin + k s.
        let map_from_shape = Iso3::translation(
            origin.x - 0.5 * voxel_size_m,
            origin.y - 0.5 * voxel_size_m,
            origin.z - 0.5 * voxel_size_m,
        );
        Ok(Self {
            shape: Some(shape),
            map_from_shape,
            count: kept.len(),
        })
    }

    /// No obstacles.
    pub fn empty() -> Self {
        Self {
            shape: None,
            map_from_shape: Iso3::identity(),
            count: 0,
        }
    }

    /// Voxels kept (after the exception set).
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

/// The object in the gripper, rigidly attached to the tool point: its voxels as a parry
/// `Voxels` shape, scaled to 90 % about the object's centre so that at rest it does not touch
/// the support it stands on (one voxel below); a contact deeper than 5 % of its size is found.
#[derive(Clone)]
pub struct HeldObject {
    shape: Voxels,
    tcp_from_shape: Iso3,
    /// Farthest voxel corner from the tool point, metres (widens the path step's bound).
    extent_m: f64,
}

impl std::fmt::Debug for HeldObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeldObject")
            .field("extent_m", &self.extent_m)
            .finish()
    }
}

impl HeldObject {
    /// The object's voxel centres (map) as they were when grasped with the tool at
    /// `map_from_tcp`. `Ok(None)` for an empty object.
    pub fn new(
        centres: &[Point3],
        voxel_size_m: Real,
        map_from_tcp: &Iso3d,
    ) -> Result<Option<Self>, CollisionError> {
        let obs = VoxelObstacles::new(centres, voxel_size_m, &[])?;
        let Some(full) = obs.shape else {
            return Ok(None);
        };
        let shrunk = 0.9 * voxel_size_m;
        let keys: Vec<nalgebra::Point3<i32>> = full
            .voxels()
            .filter(|v| !v.state.is_empty())
            .map(|v| v.grid_coords)
            .collect();
        let shape = Voxels::new(Vec3::repeat(shrunk), &keys);
        // Full voxel k is centred at o + k s; scaled by 0.9 about the centroid c it sits at
        // 0.1 c + 0.9 o + k s', which is t + (k + 1/2) s' for the shape's translation t.
        let o = obs.map_from_shape.translation.vector + Vec3::repeat(0.5 * voxel_size_m);
        let n = centres.len() as Real;
        let c = centres.iter().fold(Vec3::zeros(), |a, p| a + p.coords / n);
        let t = 0.1 * c + 0.9 * o - Vec3::repeat(0.5 * shrunk);
        let map_from_shape = Iso3::translation(t.x, t.y, t.z);
        let tcp_from_shape = iso_to_f32(&map_from_tcp.inverse()) * map_from_shape;
        let tcp = map_from_tcp.translation.vector;
        let half_diag = 0.5 * 3f64.sqrt() * voxel_size_m as f64;
        let extent_m = centres
            .iter()
            .map(|p| (p.coords.cast::<f64>() - tcp).norm() + half_diag)
            .fold(0.0, f64::max);
        Ok(Some(Self {
            shape,
            tcp_from_shape,
            extent_m,
        }))
    }
}

/// Collision queries for one arm model.
#[derive(Clone, Debug)]
pub struct CollisionChecker<'a> {
    arm: &'a ArmModel,
    config: CollisionConfig,
    /// Capsules (padded: `finger_padding_m` for the tool's links, `padding_m` for the others)
    /// as parry shapes, in their links' frames.
    shapes: Vec<Capsule>,
    /// R_i: no point of any capsule is farther than this from arm joint i's origin, in any
    /// configuration, metres (bounds how far a link point moves per radian of joint i).
    lever_m: [f64; DOF],
    /// Per link: moved by the tool's drive (fingers and knuckles).
    tool_link: Vec<bool>,
}

impl<'a> CollisionChecker<'a> {
    pub fn new(arm: &'a ArmModel, config: &CollisionConfig) -> Self {
        // The tree is ordered parents first, so one pass marks every link below a tool joint.
        let mut tool_link = vec![false; arm.link_names.len()];
        for tj in &arm.tree {
            tool_link[tj.child] =
                tool_link[tj.parent] || matches!(tj.drive, super::chain::Drive::Tool { .. });
        }
        let shapes = arm
            .capsules
            .iter()
            .map(|c| {
                let pad = if tool_link[c.link] {
                    config.finger_padding_m
                } else {
                    config.padding_m
                };
                Capsule::new(
                    c.a.coords.cast::<Real>().into(),
                    c.b.coords.cast::<Real>().into(),
                    (c.radius + pad) as Real,
                )
            })
            .collect();
        Self {
            arm,
            config: config.clone(),
            shapes,
            lever_m: lever_arms(arm, config.padding_m.max(config.finger_padding_m)),
            tool_link,
        }
    }

    /// The arm closing on an object at `q`, gripper at `gripper_rad`: the map's voxels (the
    /// object's own excepted) and self-collision, but not the tool's links against each other
    /// (the pads close on the object between them, so their padded capsules may overlap where
    /// the bare pads cannot meet). `None`: free.
    pub fn check_grasping(
        &self,
        q: &Joints,
        gripper_rad: f64,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
    ) -> Option<Contact> {
        let poses = self.arm.link_poses(q, gripper_rad);
        self.environment_contact(&poses, map_from_base, obstacles)
            .or_else(|| self.self_contact_filtered(&poses, true))
    }

    /// The first link whose bare capsule (no padding) comes closer than `clearance_m` to one of
    /// `points` (map frame): the object's own voxel centres, which the open gripper must
    /// straddle without touching. `None`: clear.
    pub fn link_near_points(
        &self,
        q: &Joints,
        gripper_rad: f64,
        map_from_base: &Iso3d,
        points: &[Point3],
        clearance_m: f64,
    ) -> Option<String> {
        let poses = self.arm.link_poses(q, gripper_rad);
        let base_from_map = map_from_base.inverse();
        let pts: Vec<nalgebra::Point3<f64>> = points
            .iter()
            .map(|p| base_from_map.transform_point(&p.coords.cast::<f64>().into()))
            .collect();
        for c in &self.arm.capsules {
            let (a, b) = (
                poses[c.link].transform_point(&c.a),
                poses[c.link].transform_point(&c.b),
            );
            let reach = c.radius + clearance_m;
            if pts.iter().any(|p| segment_distance(&a, &b, p) < reach) {
                return Some(self.arm.link_name(c.link).to_string());
            }
        }
        None
    }

    /// The bound R_i of every arm joint, metres.
    pub fn lever_arms(&self) -> [f64; DOF] {
        self.lever_m
    }

    /// The first contact of the arm at `q` (gripper at `gripper_rad`) with the map's voxels,
    /// the arm's base placed at `map_from_base`; then self-collision. `None`: free.
    pub fn check(
        &self,
        q: &Joints,
        gripper_rad: f64,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
    ) -> Option<Contact> {
        self.check_holding(q, gripper_rad, map_from_base, obstacles, None)
    }

    /// [`check`](Self::check), and the held object (if any) against the map's voxels, which
    /// must not contain the held object's own.
    pub fn check_holding(
        &self,
        q: &Joints,
        gripper_rad: f64,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
        held: Option<&HeldObject>,
    ) -> Option<Contact> {
        let poses = self.arm.link_poses(q, gripper_rad);
        if let (Some(vox), Some(h)) = (&obstacles.shape, held) {
            let shape_from_held = obstacles.map_from_shape.inverse()
                * iso_to_f32(&(map_from_base * self.arm.fk(q, super::fk::Frame::Tcp)))
                * h.tcp_from_shape;
            if parry3d::query::intersection_test(&Iso3::identity(), vox, &shape_from_held, &h.shape)
                .unwrap_or(true)
            {
                return Some(Contact::Held);
            }
        }
        self.environment_contact(&poses, map_from_base, obstacles)
            .or_else(|| self.self_contact(&poses))
    }

    /// The first link (padded) that overlaps an occupied voxel, link poses given.
    fn environment_contact(
        &self,
        poses: &[Iso3d],
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
    ) -> Option<Contact> {
        if let Some(vox) = &obstacles.shape {
            let base32 = iso_to_f32(map_from_base);
            let shape_from_map = obstacles.map_from_shape.inverse();
            for (c, s) in self.arm.capsules.iter().zip(self.shapes.iter()) {
                let shape_from_link = shape_from_map * base32 * iso_to_f32(&poses[c.link]);
                // Unsupported pairs cannot occur for capsule-voxels; treat one as a contact
                // (a check that cannot answer must not say "free").
                let hit =
                    parry3d::query::intersection_test(&Iso3::identity(), vox, &shape_from_link, s)
                        .unwrap_or(true);
                if hit {
                    return Some(Contact::Environment {
                        link: self.arm.link_name(c.link).to_string(),
                    });
                }
            }
        }
        None
    }

    /// Self-collision only.
    pub fn self_collision(&self, q: &Joints, gripper_rad: f64) -> Option<Contact> {
        self.self_contact(&self.arm.link_poses(q, gripper_rad))
    }

    fn self_contact(&self, poses: &[Iso3d]) -> Option<Contact> {
        self.self_contact_filtered(poses, false)
    }

    /// Self-collision; with `skip_tool_pairs`, pairs of two tool links are not checked.
    fn self_contact_filtered(&self, poses: &[Iso3d], skip_tool_pairs: bool) -> Option<Contact> {
        let caps = &self.arm.capsules;
        for &(i, j) in &self.arm.self_pairs {
            if skip_tool_pairs && self.tool_link[caps[i].link] && self.tool_link[caps[j].link] {
                continue;
            }
            let (pi, pj) = (
                iso_to_f32(&poses[caps[i].link]),
                iso_to_f32(&poses[caps[j].link]),
            );
            if parry3d::query::intersection_test(&pi, &self.shapes[i], &pj, &self.shapes[j])
                .unwrap_or(true)
            {
                return Some(Contact::SelfCollision {
                    a: self.arm.link_name(caps[i].link).to_string(),
                    b: self.arm.link_name(caps[j].link).to_string(),
                });
            }
        }
        None
    }

    /// Interpolation steps for the straight joint-space segment `a`-`b`: every capsule point
    /// moves at most Σ |Δq_i| R_i along it, so `n = ceil(Σ |Δq_i| R_i / (min_obstacle / 2))`
    /// samples leave no gap longer than half the smallest obstacle (issue 16: 5 cm).
    pub fn segment_steps(&self, a: &Joints, b: &Joints) -> usize {
        self.segment_steps_holding(a, b, None)
    }

    /// [`segment_steps`](Self::segment_steps) with every lever arm widened by the held
    /// object's extent from the tool point.
    pub fn segment_steps_holding(
        &self,
        a: &Joints,
        b: &Joints,
        held: Option<&HeldObject>,
    ) -> usize {
        let extra = held.map_or(0.0, |h| h.extent_m);
        let travel: f64 = (0..DOF)
            .map(|i| (b[i] - a[i]).abs() * (self.lever_m[i] + extra))
            .sum();
        let step = 0.5 * self.config.min_obstacle_m;
        ((travel / step).ceil() as usize).max(1)
    }

    /// Checks the joint path through `waypoints` (straight in joint space between them) at the
    /// resolution of [`segment_steps`](Self::segment_steps). Returns the first contact with the
    /// index of the segment it lies on.
    pub fn check_path(
        &self,
        waypoints: &[Joints],
        gripper_rad: f64,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
    ) -> Result<Option<(usize, Contact)>, CollisionError> {
        self.check_path_holding(waypoints, gripper_rad, map_from_base, obstacles, None)
    }

    /// [`check_path`](Self::check_path) carrying `held`.
    pub fn check_path_holding(
        &self,
        waypoints: &[Joints],
        gripper_rad: f64,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
        held: Option<&HeldObject>,
    ) -> Result<Option<(usize, Contact)>, CollisionError> {
        if let Some(w) = waypoints
            .iter()
            .position(|q| q.iter().any(|v| !v.is_finite()))
        {
            return Err(CollisionError::NonFinitePath { waypoint: w });
        }
        if let Some(first) = waypoints.first()
            && let Some(c) = self.check_holding(first, gripper_rad, map_from_base, obstacles, held)
        {
            return Ok(Some((0, c)));
        }
        for (seg, pair) in waypoints.windows(2).enumerate() {
            let (a, b) = (&pair[0], &pair[1]);
            let n = self.segment_steps_holding(a, b, held);
            for k in 1..=n {
                let t = k as f64 / n as f64;
                let mut q = [0.0; DOF];
                for i in 0..DOF {
                    q[i] = a[i] + t * (b[i] - a[i]);
                }
                if let Some(c) = self.check_holding(&q, gripper_rad, map_from_base, obstacles, held)
                {
                    return Ok(Some((seg, c)));
                }
            }
        }
        Ok(None)
    }
}

/// R_i for every arm joint: the largest distance from joint i's frame origin to a point of a
/// capsule (radius + padding included) downstream of it, over all configurations. Along the
/// chain, distances add up: R_i <= Σ_{k>i} |origin_k| + (capsule point in the frame of the last
/// arm joint above it), the latter independent of the arm joints (tool joints at both ends of
/// their range).
fn lever_arms(arm: &ArmModel, pad: f64) -> [f64; DOF] {
    // For each link, the arm joints above it (the number of arm joints on its path).
    let mut depth = vec![0usize; arm.link_names.len()];
    for tj in &arm.tree {
        depth[tj.child] = depth[tj.parent]
            + match tj.drive {
                super::chain::Drive::Arm(_) => 1,
                _ => 0,
            };
    }
    // Child link of arm joint k (its frame).
    let mut frame_link = [arm.base; DOF];
    for tj in &arm.tree {
        if let super::chain::Drive::Arm(k) = tj.drive {
            frame_link[k] = tj.child;
        }
    }
    let (glo, ghi) = arm.gripper_limits;
    let zero = [0.0; DOF];
    let poses = [arm.link_poses(&zero, glo), arm.link_poses(&zero, ghi)];
    let link_len: Vec<f64> = arm
        .chain
        .iter()
        .map(|c| c.origin.translation.vector.norm())
        .collect();
    let mut lever = [0.0f64; DOF];
    for c in &arm.capsules {
        let d = depth[c.link];
        if d == 0 {
            continue;
        }
        let last = d - 1;
        // Farthest capsule point from the last arm joint's frame origin.
        let mut local = 0.0f64;
        for p in &poses {
            let rel = p[frame_link[last]].inverse() * p[c.link];
            for e in [c.a, c.b] {
                local = local.max(rel.transform_point(&e).coords.norm());
            }
        }
        let local = local + c.radius + pad;
        for (i, l) in lever.iter_mut().enumerate().take(d) {
            let between: f64 = link_len[i + 1..=last].iter().sum();
            *l = l.max(between + local);
        }
    }
    lever
}

/// Distance from `p` to the segment `a`-`b`.
fn segment_distance(
    a: &nalgebra::Point3<f64>,
    b: &nalgebra::Point3<f64>,
    p: &nalgebra::Point3<f64>,
) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// Voxel centres filling the axis-aligned box `[lo, hi]` at `step` (test and sim fixtures).
pub fn box_voxels(lo: Point3, hi: Point3, step: Real) -> Vec<Point3> {
    let n = |a: Real, b: Real| (((b - a) / step).round() as i32).max(0);
    let (nx, ny, nz) = (n(lo.x, hi.x), n(lo.y, hi.y), n(lo.z, hi.z));
    let mut out = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                out.push(Point3::new(
                    lo.x + i as Real * step,
                    lo.y + j as Real * step,
                    lo.z + k as Real * step,
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ManipulationConfig;
    use crate::manipulation::fk::Frame;

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn ready_and_zero_poses_are_free_of_self_collision() -> TestResult {
        let arm = ArmModel::xarm6()?;
        let cc = CollisionChecker::new(&arm, &CollisionConfig::default());
        let ready = ManipulationConfig::default().ready_joints_rad;
        assert_eq!(cc.self_collision(&ready, 0.0), None);
        assert_eq!(cc.self_collision(&[0.0; DOF], 0.0), None);
        // Turning the wrist back from the zero pose puts the hand into the base.
        let back = [0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0];
        assert!(
            matches!(cc.self_collision(&back, 0.0), Some(Contact::SelfCollision { a, .. }) if a == "link_base")
        );
        // Closed on nothing, the pads touch each other.
        assert!(matches!(
            cc.self_collision(&ready, 0.85),
            Some(Contact::SelfCollision { .. })
        ));
        Ok(())
    }

    #[test]
    fn capsule_hits_voxel_and_exception_removes_it() -> TestResult {
        let arm = ArmModel::xarm6()?;
        let cc = CollisionChecker::new(&arm, &CollisionConfig::default());
        let q = ManipulationConfig::default().ready_joints_rad;
        let tcp = arm.fk(&q, Frame::Tcp).translation.vector.cast::<Real>();
        // A voxel between the pads at the tool point: the open fingers straddle it.
        let between = vec![Point3::from(tcp)];
        let obs = VoxelObstacles::new(&between, 0.01, &[])?;
        assert_eq!(cc.check(&q, 0.0, &Iso3d::identity(), &obs), None);
        // A voxel at the flange is hit...
        let flange = arm.fk(&q, Frame::Eef).translation.vector.cast::<Real>();
        let both = vec![
            Point3::from(tcp),
            Point3::from(flange + Vec3::new(0.0, 0.0, -0.03)),
        ];
        let obs = VoxelObstacles::new(&both, 0.01, &[])?;
        assert!(matches!(
            cc.check(&q, 0.0, &Iso3d::identity(), &obs),
            Some(Contact::Environment { .. })
        ));
        // ...unless it is the grasped object's.
        let obs = VoxelObstacles::new(&both, 0.01, &[1])?;
        assert_eq!(cc.check(&q, 0.0, &Iso3d::identity(), &obs), None);
        // The same voxel moved with the base: the map pose is honoured.
        let map_from_base = Iso3d::translation(5.0, 0.0, 0.0);
        let obs = VoxelObstacles::new(&both, 0.01, &[])?;
        assert_eq!(cc.check(&q, 0.0, &map_from_base, &obs), None);
        Ok(())
    }

    #[test]
    fn held_object_rests_free_on_its_support_and_hits_a_wall() -> TestResult {
        let arm = ArmModel::xarm6()?;
        let cc = CollisionChecker::new(&arm, &CollisionConfig::default());
        let q = ManipulationConfig::default().ready_joints_rad;
        let tcp = arm.fk(&q, Frame::Tcp);
        let t = tcp.translation.vector.cast::<Real>();
        // A 4 x 4 x 8 cm box held at its middle, standing on a table one voxel below it.
        let lo = Point3::from(t - Vec3::new(0.02, 0.02, 0.04));
        let object = box_voxels(lo, lo + Vec3::new(0.04, 0.04, 0.08), 0.01);
        let held = HeldObject::new(&object, 0.01, &tcp)?.ok_or("empty")?;
        let table_lo = Point3::new(t.x - 0.06, t.y - 0.06, lo.z - 0.01);
        let table = box_voxels(table_lo, table_lo + Vec3::new(0.12, 0.12, 0.0), 0.01);
        let obs = VoxelObstacles::new(&table, 0.01, &[])?;
        assert_eq!(
            cc.check_holding(&q, 0.4, &Iso3d::identity(), &obs, Some(&held)),
            None
        );
        // A plate against the box's side, between the pads: free for the arm, not for what it
        // holds.
        let wall_lo = Point3::new(t.x + 0.02, t.y - 0.01, lo.z);
        let wall = box_voxels(wall_lo, wall_lo + Vec3::new(0.0, 0.02, 0.08), 0.01);
        let obs = VoxelObstacles::new(&wall, 0.01, &[])?;
        assert_eq!(cc.check(&q, 0.0, &Iso3d::identity(), &obs), None);
        assert_eq!(
            cc.check_holding(&q, 0.0, &Iso3d::identity(), &obs, Some(&held)),
            Some(Contact::Held)
        );
        // Holding widens the path step's bound.
        let far = [0.3, q[1], q[2], q[3], q[4], q[5]];
        assert!(cc.segment_steps_holding(&q, &far, Some(&held)) >= cc.segment_steps(&q, &far));
        assert!(HeldObject::new(&[], 0.01, &tcp)?.is_none());
        Ok(())
    }

    #[test]
    fn bad_inputs_are_typed() {
        let p = [Point3::origin()];
        assert!(matches!(
            VoxelObstacles::new(&p, 0.0, &[]),
            Err(CollisionError::BadVoxelSize { .. })
        ));
        assert!(matches!(
            VoxelObstacles::new(&p, 0.01, &[3]),
            Err(CollisionError::ExceptionOutOfRange { index: 3, len: 1 })
        ));
        let nan = [Point3::new(Real::NAN, 0.0, 0.0)];
        assert!(matches!(
            VoxelObstacles::new(&nan, 0.01, &[]),
            Err(CollisionError::NonFiniteVoxel { index: 0 })
        ));
        assert!(VoxelObstacles::new(&[], 0.01, &[]).is_ok_and(|o| o.is_empty()));
    }

    #[test]
    fn path_check_cannot_skip_a_5cm_obstacle() -> TestResult {
        let arm = ArmModel::xarm6()?;
        let cfg = CollisionConfig::default();
        let cc = CollisionChecker::new(&arm, &cfg);
        // Swing joint1 by 2 rad with the arm reaching out: the tool point sweeps an arc of
        // radius ~0.45 m (about 0.9 m long). A 5 cm cube anywhere on the arc must be found.
        let a = [-1.0, 0.3, -1.2, 0.0, 1.5, 0.0];
        let mut b = a;
        b[0] = 1.0;
        let n = cc.segment_steps(&a, &b);
        let mut found = 0;
        let trials = 25;
        for k in 0..trials {
            let mut q = a;
            q[0] = -0.6 + 1.2 * k as f64 / (trials - 1) as f64;
            let c = arm.fk(&q, Frame::Tcp).translation.vector.cast::<Real>();
            // Cube of 5 x 5 x 5 voxels (1 cm) centred between the pads, offset in z so the
            // fingers, not the gap, pass through it.
            let lo = Point3::from(c - Vec3::new(0.02, 0.02, 0.05));
            let cube = box_voxels(lo, lo + Vec3::repeat(0.04), 0.01);
            let obs = VoxelObstacles::new(&cube, 0.01, &[])?;
            assert_eq!(
                cc.check(&a, 0.0, &Iso3d::identity(), &obs),
                None,
                "start free"
            );
            assert_eq!(
                cc.check(&b, 0.0, &Iso3d::identity(), &obs),
                None,
                "end free"
            );
            if cc
                .check_path(&[a, b], 0.0, &Iso3d::identity(), &obs)?
                .is_some()
            {
                found += 1;
            }
        }
        assert_eq!(found, trials, "{n} steps");
        // The step is derived, not fixed: half the swing needs about half the steps.
        let mut half = a;
        half[0] = 0.0;
        assert!(cc.segment_steps(&a, &half) <= n / 2 + 1);
        assert!(matches!(
            cc.check_path(
                &[a, [f64::NAN; DOF]],
                0.0,
                &Iso3d::identity(),
                &VoxelObstacles::empty()
            ),
            Err(CollisionError::NonFinitePath { waypoint: 1 })
        ));
        Ok(())
    }
}
