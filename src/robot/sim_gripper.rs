//! The simulated gripper against the TRUE geometry of a synthetic home: the fingers close from
//! open until one touches something; the grasp holds when both fingers then touch one object
//! and no link touches anything else (open, or at any step of the closing). `eval --grasp`
//! judges planned grasps with it, and [`SimRobot`](super::SimRobot) uses it to decide what its
//! gripper picks up.

use crate::geometry::math::{Iso3, Iso3d, Real, iso_to_f32};
use crate::manipulation::{ArmModel, Frame, Joints};
use crate::sim::scene::Scene;
use parry3d::shape::{Capsule, SharedShape};
use serde::Serialize;

/// Drive-angle steps from open to closed in the closing simulation.
pub const CLOSE_STEPS: usize = 200;
/// When the first finger touches, the other must be within this of the object, metres (the
/// object is pushed at most this far as the fingers centre it).
pub const OTHER_FINGER_TOLERANCE_M: Real = 0.01;
/// The open gripper may reach this far into the target's true surface, metres, and still count
/// as straddling it (a pad brushing the surface within a millimetre is a touch, not a push).
pub const SURFACE_TOLERANCE_M: Real = 0.001;
/// Parts farther than this from the tool point cannot meet the gripper's moving links while
/// it closes, metres (the fingers reach 0.1 m from it; a broad phase for the sweep).
pub const SWEEP_RADIUS_M: Real = 0.3;

/// The true geometry: every part of every object as a parry shape in `map`.
pub struct TrueWorld {
    parts: Vec<(u32, Iso3, SharedShape)>,
}

impl TrueWorld {
    pub fn new(scene: &Scene) -> Self {
        let mut parts = Vec::new();
        for o in &scene.objects {
            for (map_from_part, part) in o.part_poses() {
                parts.push((
                    o.id,
                    map_from_part * part.shape.parry_from_part(),
                    part.shape.to_parry().shared(),
                ));
            }
        }
        Self { parts }
    }

    /// The first object (id order of the parts) other than `except` that `shape` at `pose`
    /// touches.
    pub fn touches_other(&self, pose: &Iso3, shape: &Capsule, except: u32) -> Option<u32> {
        self.parts
            .iter()
            .filter(|(id, _, _)| *id != except)
            .find(|(_, iso, s)| {
                parry3d::query::intersection_test(pose, shape, iso, s.as_ref()).unwrap_or(true)
            })
            .map(|(id, _, _)| *id)
    }

    /// Whether `shape` at `pose` reaches deeper than `tolerance` into object `id`.
    pub fn penetrates(&self, pose: &Iso3, shape: &Capsule, id: u32, tolerance: Real) -> bool {
        self.parts
            .iter()
            .filter(|(i, _, _)| *i == id)
            .any(|(_, iso, s)| {
                match parry3d::query::contact(pose, shape, iso, s.as_ref(), 0.0) {
                    Ok(Some(c)) => c.dist < -tolerance,
                    Ok(None) => false,
                    // An unsupported pair cannot be judged free.
                    Err(_) => true,
                }
            })
    }

    /// The narrowest horizontal width of object `id`'s largest part (by volume: a banana's
    /// half, a mug's body, not its handle or an apple's stem), metres: the least, over closing
    /// directions in the horizontal plane (every degree of half a turn), of its extent along
    /// that direction (support function of the true part). A parallel gripper above a support
    /// closes roughly horizontally, so a body wider than the opening in every such direction
    /// cannot be grasped. `None` when the part has no support function.
    pub fn min_horizontal_width(&self, id: u32) -> Option<Real> {
        let parts: Vec<&(u32, Iso3, SharedShape)> = self
            .parts
            .iter()
            .filter(|(i, _, _)| *i == id)
            .max_by(|a, b| {
                a.2.mass_properties(1.0)
                    .mass()
                    .total_cmp(&b.2.mass_properties(1.0).mass())
            })
            .into_iter()
            .collect();
        if parts.is_empty() {
            return None;
        }
        let mut best = Real::INFINITY;
        for deg in 0..180 {
            let a = (deg as Real).to_radians();
            let d = nalgebra::Vector3::new(a.cos(), a.sin(), 0.0);
            let (mut hi, mut lo) = (Real::NEG_INFINITY, Real::INFINITY);
            for (_, iso, shape) in &parts {
                let sm = shape.as_support_map()?;
                hi = hi.max(sm.support_point(iso, &d).coords.dot(&d));
                lo = lo.min(sm.support_point(iso, &-d).coords.dot(&d));
            }
            best = best.min(hi - lo);
        }
        Some(best)
    }

    /// The parts within `radius` of `centre` (their bounding spheres), as a smaller world.
    pub fn near(&self, centre: &nalgebra::Point3<Real>, radius: Real) -> TrueWorld {
        let parts = self
            .parts
            .iter()
            .filter(|(_, iso, s)| {
                let b = s.compute_bounding_sphere(iso);
                nalgebra::distance(b.center(), centre) <= b.radius() + radius
            })
            .cloned()
            .collect();
        TrueWorld { parts }
    }

    /// Distance from `shape` at `pose` to object `id` (0 when touching).
    pub fn distance_to(&self, pose: &Iso3, shape: &Capsule, id: u32) -> Real {
        self.parts
            .iter()
            .filter(|(i, _, _)| *i == id)
            .map(|(_, iso, s)| {
                parry3d::query::distance(pose, shape, iso, s.as_ref()).unwrap_or(0.0)
            })
            .fold(Real::INFINITY, Real::min)
    }
}

/// The arm's capsules (no padding: the physical links) in `map` at `q`, gripper `g`.
pub fn capsules_in_map(
    arm: &ArmModel,
    q: &Joints,
    g: f64,
    map_from_base: &Iso3d,
) -> Vec<(usize, Iso3, Capsule)> {
    let poses = arm.link_poses(q, g);
    arm.capsules()
        .iter()
        .map(|c| {
            let pose = iso_to_f32(&(map_from_base * poses[c.link]));
            let cap = Capsule::new(
                c.a.coords.cast::<Real>().into(),
                c.b.coords.cast::<Real>().into(),
                c.radius as Real,
            );
            (c.link, pose, cap)
        })
        .collect()
}

/// Closes the gripper from open with the arm at `joints` on the true object `target` and
/// judges it. The result's `gripper_rad` is the drive angle at the closing contact when the
/// grasp closes (where the fingers stop on the object), fully closed otherwise.
pub fn simulate_close(
    arm: &ArmModel,
    world: &TrueWorld,
    joints: &Joints,
    map_from_base: &Iso3d,
    target: u32,
) -> CloseResult {
    let fingers = [
        arm.link_index("left_finger"),
        arm.link_index("right_finger"),
    ];
    let is_finger = |link: usize| fingers.contains(&Some(link));
    let (g_open, g_closed) = arm.gripper_limits();
    let open = capsules_in_map(arm, joints, g_open, map_from_base);
    for (l, pose, cap) in &open {
        // Open, nothing else may be touched, and the object only within the surface tolerance
        // (the fingers straddle it).
        if let Some(id) = world.touches_other(pose, cap, target) {
            return CloseResult::new(CloseOutcome::OpenContact, Some(id), Some(*l), g_closed);
        }
        if world.penetrates(pose, cap, target, SURFACE_TOLERANCE_M) {
            return CloseResult::new(CloseOutcome::OpenContact, Some(target), Some(*l), g_closed);
        }
    }
    // Only the gripper's links move while it closes; they stay near the tool point.
    let tcp = iso_to_f32(&(map_from_base * arm.fk(joints, Frame::Tcp)));
    let near = world.near(&tcp.translation.vector.into(), SWEEP_RADIUS_M);
    let moving: Vec<bool> = {
        let still = arm.link_poses(joints, g_open);
        let shut = arm.link_poses(joints, g_closed);
        (0..still.len())
            .map(|l| {
                (still[l].translation.vector - shut[l].translation.vector).norm() > 1e-9
                    || still[l].rotation.angle_to(&shut[l].rotation) > 1e-9
            })
            .collect()
    };
    for k in 1..=CLOSE_STEPS {
        let g = g_open + (g_closed - g_open) * k as f64 / CLOSE_STEPS as f64;
        let caps = capsules_in_map(arm, joints, g, map_from_base);
        for (l, pose, cap) in &caps {
            if moving[*l]
                && let Some(id) = near.touches_other(pose, cap, target)
            {
                return CloseResult::new(CloseOutcome::ClosedContact, Some(id), Some(*l), g_closed);
            }
        }
        let d: Vec<Real> = caps
            .iter()
            .filter(|(l, _, _)| is_finger(*l))
            .map(|(_, pose, cap)| near.distance_to(pose, cap, target))
            .collect();
        if !d.iter().any(|&x| x <= 0.0) {
            continue;
        }
        if d.len() != 2 || d.iter().any(|&x| x > OTHER_FINGER_TOLERANCE_M) {
            return CloseResult::new(CloseOutcome::OneFinger, None, None, g_closed);
        }
        for (l, pose, cap) in &caps {
            if let Some(id) = world.touches_other(pose, cap, target) {
                return CloseResult::new(CloseOutcome::ClosedContact, Some(id), Some(*l), g_closed);
            }
        }
        return CloseResult::new(CloseOutcome::Closes, None, None, g);
    }
    CloseResult::new(CloseOutcome::ClosesOnNothing, None, None, g_closed)
}

/// How a closing went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CloseOutcome {
    /// Both fingers on the object, nothing else touched.
    Closes,
    /// The open gripper at the grasp pose touches something (or pushes into the object).
    OpenContact,
    /// Closing, no finger meets the object.
    ClosesOnNothing,
    /// Closing, one finger touches and the other is farther than the tolerance.
    OneFinger,
    /// At the closing contact (or while closing) a link touches something other than the object.
    ClosedContact,
}

/// The closing's outcome, what was touched by which link (failures), and where the drive
/// stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloseResult {
    pub outcome: CloseOutcome,
    pub touched: Option<u32>,
    pub link: Option<usize>,
    pub gripper_rad: f64,
}

impl CloseResult {
    fn new(
        outcome: CloseOutcome,
        touched: Option<u32>,
        link: Option<usize>,
        gripper_rad: f64,
    ) -> Self {
        Self {
            outcome,
            touched,
            link,
            gripper_rad,
        }
    }
}

/// The object the fingers of a gripper closing at `joints` meet first (id order on a tie), if
/// any: what a closing with no known target closes on.
pub fn first_touched(
    arm: &ArmModel,
    world: &TrueWorld,
    joints: &Joints,
    map_from_base: &Iso3d,
) -> Option<u32> {
    let fingers = [
        arm.link_index("left_finger"),
        arm.link_index("right_finger"),
    ];
    let (g_open, g_closed) = arm.gripper_limits();
    let tcp = iso_to_f32(&(map_from_base * arm.fk(joints, Frame::Tcp)));
    let near = world.near(&tcp.translation.vector.into(), SWEEP_RADIUS_M);
    for k in 0..=CLOSE_STEPS {
        let g = g_open + (g_closed - g_open) * k as f64 / CLOSE_STEPS as f64;
        for (l, pose, cap) in capsules_in_map(arm, joints, g, map_from_base) {
            if !fingers.contains(&Some(l)) {
                continue;
            }
            let hit = near.parts.iter().find(|(_, iso, s)| {
                parry3d::query::intersection_test(&pose, &cap, iso, s.as_ref()).unwrap_or(true)
            });
            if let Some((id, _, _)) = hit {
                return Some(*id);
            }
        }
    }
    None
}
