//! The whole simulated robot in process (issue 17's `SimRobot`): the Ranger Mini base
//! ([`SimulatedBase`]), the xArm6 moved to commanded joints, its gripper closing on the TRUE
//! geometry of a synthetic home ([`sim_gripper`](super::sim_gripper)) and carrying what it
//! closed on, and the wrist D455 rendered from the arm's pose. DESIGN.md §7: an object is
//! attached when a grasp closes around it and dropped onto the support below on release.
//!
//! The simulator keeps the truth (`truth()`), which people may change between tasks
//! (`set_scene`); what the robot reports (odometry, the camera's pose through its own tf) is
//! what a real one would, drift included.

use super::sim_gripper::{CloseOutcome, TrueWorld, first_touched, simulate_close};
use super::{Base, Odometry, Robot, RobotError, SimulatedBase, WristMount, map_from_link_base};
use crate::config::{Config, SimConfig};
use crate::geometry::camera::Pinhole;
use crate::geometry::image::DepthImage;
use crate::geometry::math::{Iso3, Iso3d, Real, UnitQuat, Vec3, iso_to_f32};
use crate::input::{FrameDetections, RgbdFrame};
use crate::manipulation::{ArmModel, Frame, Joints};
use crate::msg::builtin_interfaces::Time;
use crate::msg::std_msgs::Header;
use crate::navigation::{Pose2, Twist};
use crate::sim::noise::NoiseSelection;
use crate::sim::record::{FrameSource, START_NS, View};
use crate::sim::scene::{ObjectKind, Relation, Scene};
use crate::sim::trajectory::{camera_link_from_optical, d455_camera};

/// Joint speed of the simulated arm, rad/s (the xArm's default joint speed is about this).
const JOINT_SPEED_RAD_S: f64 = 1.0;
/// Time the gripper takes to open or close, seconds.
const GRIPPER_TIME_S: f64 = 1.0;
/// A released object lands on a surface at most this far above its bottom, metres (it was
/// lowered onto it, not dropped through it).
const LANDING_TOLERANCE_M: Real = 0.03;
/// The optical frame the wrist camera's images are stamped with.
pub const WRIST_OPTICAL_FRAME: &str = "camera_color_optical_frame";

/// What the gripper holds: the object and where it sits relative to the tool point.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Held {
    id: u32,
    tcp_from_object: Iso3d,
    /// The object's rotation when grasped (a release keeps it up to a turn about z).
    grasped_rotation: UnitQuat,
}

/// The simulated mobile manipulator.
pub struct SimRobot {
    scene: Scene,
    base: SimulatedBase,
    arm: ArmModel,
    joints: Joints,
    gripper_rad: f64,
    held: Option<Held>,
    mount: WristMount,
    arm_base_offset_m: f64,
    arm_mount_height_m: f64,
    sim: SimConfig,
    noise: NoiseSelection,
    seed: u64,
    camera: Pinhole,
    /// The renderer of the current scene; rebuilt after the scene changes.
    frames: Option<FrameSource>,
    captures: usize,
}

impl SimRobot {
    /// A robot in `scene`, its base already set up (start pose, odometry drift), the arm at
    /// the configured ready pose and the gripper open.
    pub fn new(
        config: &Config,
        scene: Scene,
        base: SimulatedBase,
        noise: NoiseSelection,
    ) -> Result<Self, RobotError> {
        let arm = ArmModel::xarm6().map_err(|e| RobotError::Model(e.to_string()))?;
        let (open, _) = arm.gripper_limits();
        let sim = config.sim.clone();
        Ok(Self {
            seed: scene.seed,
            scene,
            base,
            arm,
            joints: config.manipulation.ready_joints_rad,
            gripper_rad: open,
            held: None,
            mount: WristMount::from_config(&config.executive),
            arm_base_offset_m: config.navigation.arm_base_offset_m,
            arm_mount_height_m: config.manipulation.arm_mount_height_m,
            camera: d455_camera(sim.image_width, sim.image_height, sim.fx_px, sim.fy_px),
            sim,
            noise,
            frames: None,
            captures: 0,
        })
    }

    /// The true scene now (a held object where the gripper carries it).
    pub fn truth(&self) -> &Scene {
        &self.scene
    }

    /// People changed the home: the new truth. Refused while the gripper holds something
    /// (the simulator would lose track of it).
    pub fn set_scene(&mut self, scene: Scene) -> Result<(), RobotError> {
        if let Some(h) = self.held {
            return Err(RobotError::Sim(format!(
                "the scene cannot change while the gripper holds object {}",
                h.id
            )));
        }
        self.scene = scene;
        self.frames = None;
        Ok(())
    }

    /// The true base pose (map frame).
    pub fn true_base(&self) -> Pose2 {
        self.base.sim().true_pose()
    }

    /// The object the gripper holds, if any.
    pub fn held(&self) -> Option<u32> {
        self.held.map(|h| h.id)
    }

    fn true_map_from_base(&self) -> Iso3d {
        map_from_link_base(
            &self.true_base(),
            self.arm_base_offset_m,
            self.arm_mount_height_m,
        )
    }

    fn true_map_from_tcp(&self) -> Iso3d {
        self.true_map_from_base() * self.arm.fk(&self.joints, Frame::Tcp)
    }

    /// Moves the held object to where the tool carries it.
    fn carry_held(&mut self) {
        let Some(h) = self.held else {
            return;
        };
        let pose = iso_to_f32(&(self.true_map_from_tcp() * h.tcp_from_object));
        if let Some(o) = self.scene.object_mut(h.id) {
            o.pose = pose;
            self.frames = None;
        }
    }

    /// Closes the gripper: on the object its fingers meet, attached when the closing holds.
    fn close(&mut self) -> f64 {
        let (_, closed) = self.arm.gripper_limits();
        let map_from_base = self.true_map_from_base();
        let world = TrueWorld::new(&self.scene);
        let Some(id) = first_touched(&self.arm, &world, &self.joints, &map_from_base) else {
            return closed;
        };
        let movable = self
            .scene
            .object(id)
            .is_some_and(|o| o.kind == ObjectKind::Small);
        let r = simulate_close(&self.arm, &world, &self.joints, &map_from_base, id);
        tracing::debug!(id, movable, outcome = ?r.outcome, "simulated gripper closed");
        if r.outcome != CloseOutcome::Closes || !movable {
            return if r.outcome == CloseOutcome::Closes {
                r.gripper_rad
            } else {
                closed
            };
        }
        if let Some(o) = self.scene.object(id) {
            let map_from_object = crate::geometry::math::iso_to_f64(&o.pose);
            self.held = Some(Held {
                id,
                tcp_from_object: self.true_map_from_tcp().inverse() * map_from_object,
                grasped_rotation: o.pose.rotation,
            });
        }
        r.gripper_rad
    }

    /// Opens the gripper: a held object settles onto the highest support surface under it
    /// (its rotation kept up to a turn about z), or onto the floor.
    fn release(&mut self) {
        self.carry_held();
        let Some(h) = self.held.take() else {
            return;
        };
        let Some(o) = self.scene.object(h.id).cloned() else {
            return;
        };
        // Upright again: only the turn about z of the carry is kept.
        let turn = o.pose.rotation * h.grasped_rotation.inverse();
        let m = turn.to_rotation_matrix();
        let yaw = m[(1, 0)].atan2(m[(0, 0)]);
        let rotation = UnitQuat::from_axis_angle(&Vec3::z_axis(), yaw) * h.grasped_rotation;
        let at = o.pose.translation.vector;
        let upright = Iso3::from_parts(Vec3::new(at.x, at.y, 0.0).into(), rotation);
        let (lo, _) = crate::sim::scene::parts_aabb(&upright, &o.parts);
        let (carried_lo, _) = o.aabb();
        let centre = o.centroid();
        let mut best: Option<(Real, Option<u32>, Relation)> = None;
        for other in &self.scene.objects {
            if other.id == h.id {
                continue;
            }
            for s in &other.surfaces {
                let map_from_surface = other.pose * s.pose;
                let local = map_from_surface.inverse_transform_point(&centre);
                let z = map_from_surface.translation.vector.z;
                if local.x.abs() > s.half_x
                    || local.y.abs() > s.half_y
                    || z > carried_lo.z + LANDING_TOLERANCE_M
                {
                    continue;
                }
                if best.is_none_or(|b| z > b.0) {
                    best = Some((z, Some(other.id), s.relation));
                }
            }
        }
        let (z, parent, relation) = best.unwrap_or((0.0, None, Relation::On));
        let pose = Iso3::from_parts(Vec3::new(at.x, at.y, z - lo.z).into(), rotation);
        if let Some(obj) = self.scene.object_mut(h.id) {
            obj.pose = pose;
            obj.parent = parent;
            obj.relation = Some(relation);
        }
        self.frames = None;
        tracing::debug!(
            id = h.id,
            ?parent,
            ?relation,
            z,
            "simulated gripper released"
        );
    }

    /// `map_from_camera_link` of the wrist camera for a base pose.
    fn map_from_camera_link(&self, base: &Pose2) -> Iso3d {
        map_from_link_base(base, self.arm_base_offset_m, self.arm_mount_height_m)
            * self.arm.fk(&self.joints, Frame::Eef)
            * self.mount.eef_from_camera_link()
    }
}

impl Base for SimRobot {
    fn now_s(&self) -> f64 {
        self.base.now_s()
    }

    fn odometry(&mut self) -> Result<Option<Odometry>, RobotError> {
        self.base.odometry()
    }

    fn command(&mut self, cmd: Twist) -> Result<(), RobotError> {
        self.base.command(cmd)
    }

    fn wait_until(&mut self, t_s: f64) -> Result<(), RobotError> {
        self.base.wait_until(t_s)?;
        self.carry_held();
        Ok(())
    }
}

impl Robot for SimRobot {
    fn arm_joints(&mut self) -> Result<Joints, RobotError> {
        Ok(self.joints)
    }

    fn move_arm(&mut self, waypoints: &[Joints]) -> Result<(), RobotError> {
        for q in waypoints {
            if q.iter().any(|v| !v.is_finite()) {
                return Err(RobotError::BadCommand {
                    what: "arm joint target",
                    reason: "not finite",
                });
            }
            let dq = q
                .iter()
                .zip(&self.joints)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            self.joints = *q;
            let t = self.now_s() + dq / JOINT_SPEED_RAD_S;
            self.wait_until(t)?;
        }
        Ok(())
    }

    fn gripper_rad(&mut self) -> Result<f64, RobotError> {
        Ok(self.gripper_rad)
    }

    fn move_gripper(&mut self, target_rad: f64) -> Result<f64, RobotError> {
        if !target_rad.is_finite() {
            return Err(RobotError::BadCommand {
                what: "gripper target",
                reason: "not finite",
            });
        }
        let (open, closed) = self.arm.gripper_limits();
        let target = target_rad.clamp(open.min(closed), open.max(closed));
        let closing = (target - open).abs() > (self.gripper_rad - open).abs();
        self.carry_held();
        self.gripper_rad = if closing && self.held.is_some() {
            // Already closed on the object: the fingers cannot go further.
            self.gripper_rad
        } else if closing {
            // The fingers stop where they meet something, or at the target.
            let stop = self.close();
            if (stop - open).abs() < (target - open).abs() {
                stop
            } else {
                if let Some(h) = self.held.take() {
                    // Commanded short of the contact: the fingers never reached the object.
                    tracing::debug!(id = h.id, "gripper target short of the object");
                }
                target
            }
        } else {
            self.release();
            target
        };
        let t = self.now_s() + GRIPPER_TIME_S;
        self.wait_until(t)?;
        Ok(self.gripper_rad)
    }

    fn capture(&mut self) -> Result<RgbdFrame, RobotError> {
        self.carry_held();
        if self.frames.is_none() {
            self.frames = Some(
                FrameSource::new(&self.scene, &self.sim, self.noise, self.seed, 1000)
                    .map_err(|e| RobotError::Sim(e.to_string()))?,
            );
        }
        let truth = iso_to_f32(&self.map_from_camera_link(&self.true_base()));
        // What the robot's tf says: its odometry, the arm's joint states, the mount.
        let odom = self.base.odometry()?.map_or(self.true_base(), |o| o.pose);
        let reported = iso_to_f32(&self.map_from_camera_link(&odom));
        let stamp_ns = START_NS + (self.now_s().max(0.0) * 1e9) as u64;
        let index = self.captures;
        self.captures += 1;
        let Some(frames) = self.frames.as_mut() else {
            return Err(RobotError::Sim("no renderer".to_string()));
        };
        let f = frames.render(
            index,
            &View {
                stamp_ns,
                map_from_camera_link: truth,
            },
        );
        let header = Header {
            stamp: Time::from_nanos(stamp_ns),
            frame_id: WRIST_OPTICAL_FRAME.to_string(),
        };
        // Through the driver's 16-bit millimetres, as a real frame arrives.
        let mm = f.depth.to_millimetres();
        let depth_m = DepthImage::from_millimetres(f.depth.width, f.depth.height, &mm)
            .unwrap_or_else(|| f.depth.clone());
        Ok(RgbdFrame {
            stamp_ns,
            frame_id: WRIST_OPTICAL_FRAME.to_string(),
            detections: Some(FrameDetections {
                array: crate::sim::labels::detection_array(&f.detections, &header),
                mask: f.mask,
            }),
            rgb: f.rgb,
            depth_m,
            camera: self.camera,
            map_from_camera: reported * camera_link_from_optical(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Object, Part, Room, Surface};
    use crate::sim::shape::{Material, Pattern, Shape};

    fn material() -> Material {
        Material {
            base: [200, 40, 40],
            accent: [0, 0, 0],
            pattern: Pattern::Plain,
            scale_m: 0.05,
            salt: 1,
        }
    }

    fn block(id: u32, class: &str, kind: ObjectKind, at: [Real; 3], half: [Real; 3]) -> Object {
        Object {
            id,
            class: class.to_string(),
            kind,
            pose: Iso3::translation(at[0], at[1], at[2]),
            parts: vec![Part {
                shape: Shape::Box { half_extents: half },
                pose: Iso3::translation(0.0, 0.0, half[2]),
                material: material(),
                front: false,
            }],
            parent: None,
            relation: Some(Relation::On),
            hidden: false,
            visible: true,
            front: None,
            surfaces: Vec::new(),
        }
    }

    /// A 4 x 4 m floor: a 2 cm x 6 cm x 8 cm block standing where the tool point of the ready
    /// pose is, its top 3 cm above the tool point so the fingers straddle it; a table (top at
    /// 0.5 m) to the base's left.
    fn robot() -> SimRobot {
        let config = Config::default();
        let base = Pose2::new(0.0, 0.0, 0.0);
        let arm = ArmModel::xarm6().expect("xarm6 model");
        let map_from_tcp = map_from_link_base(
            &base,
            config.navigation.arm_base_offset_m,
            config.manipulation.arm_mount_height_m,
        ) * arm.fk(&config.manipulation.ready_joints_rad, Frame::Tcp);
        let t = map_from_tcp.translation.vector.cast::<Real>();
        let mut table = block(
            2,
            "table",
            ObjectKind::Furniture,
            [0.28, 0.6, 0.0],
            [0.3, 0.3, 0.25],
        );
        table.surfaces.push(Surface {
            pose: Iso3::translation(0.0, 0.0, 0.5),
            half_x: 0.3,
            half_y: 0.3,
            clearance_m: 0.5,
            relation: Relation::On,
            front: false,
        });
        let mut pen = block(
            1,
            "pen",
            ObjectKind::Small,
            [t.x, t.y, t.z - 0.05],
            [0.01, 0.03, 0.04],
        );
        pen.parent = None;
        let scene = Scene {
            version: 1,
            seed: 5,
            room: Room {
                size_x: 4.0,
                size_y: 4.0,
                height: 2.5,
            },
            objects: vec![
                pen,
                table,
                block(
                    3,
                    "floor",
                    ObjectKind::Structure,
                    [0.0, 0.0, -0.02],
                    [2.0, 2.0, 0.01],
                ),
            ],
        };
        let sim = crate::sim::base::SimBase::new(base, crate::sim::base::SimBaseConfig::default());
        SimRobot::new(
            &config,
            scene,
            SimulatedBase::new(sim),
            NoiseSelection::none(),
        )
        .expect("robot")
    }

    #[test]
    fn the_gripper_holds_what_it_closes_on_carries_it_and_sets_it_on_a_support() {
        let mut r = robot();
        let (open, closed) = r.arm.gripper_limits();
        // Closing on the block: the fingers stop short of closed, on it.
        let stop = r.move_gripper(closed).expect("close");
        assert_eq!(r.held(), Some(1));
        assert!((stop - closed).abs() > 0.02, "stopped at {stop}");
        // Closing again changes nothing: the fingers are on the block.
        assert_eq!(r.move_gripper(closed).expect("close"), stop);
        assert_eq!(r.held(), Some(1));
        // Carried: the base drives half a metre to its left, over the table.
        let before = r.truth().object(1).expect("pen").pose;
        r.command(Twist {
            vx: 0.0,
            vy: 0.25,
            wz: 0.0,
        })
        .expect("command");
        let t = r.now_s() + 2.0;
        r.wait_until(t).expect("drive");
        r.command(Twist::ZERO).expect("stop");
        let t = r.now_s() + 1.0;
        r.wait_until(t).expect("stop");
        let carried = r.truth().object(1).expect("pen").pose;
        let moved = carried.translation.vector - before.translation.vector;
        let base = r.true_base();
        assert!((moved.y as f64 - base.y).abs() < 1e-4, "{moved:?} {base:?}");
        assert!(base.y > 0.35 && moved.z.abs() < 1e-4, "{base:?} {moved:?}");
        // Released over the table top (z 0.5 m, below the block's bottom): it lands on it,
        // upright.
        r.move_gripper(open).expect("open");
        assert_eq!(r.held(), None);
        let o = r.truth().object(1).expect("pen");
        assert_eq!(o.parent, Some(2));
        assert_eq!(o.relation, Some(Relation::On));
        let (lo, _) = o.aabb();
        assert!((lo.z - 0.5).abs() < 1e-4, "bottom at {}", lo.z);
        assert!((o.pose.rotation * Vec3::z() - Vec3::z()).norm() < 1e-4);
    }

    #[test]
    fn a_closing_on_nothing_ends_fully_closed_and_a_release_over_the_floor_lands_on_it() {
        let mut r = robot();
        let (open, closed) = r.arm.gripper_limits();
        // Away from the block (joint 1 at -90 deg: nothing there).
        let mut q = r.arm_joints().expect("joints");
        q[0] = -std::f64::consts::FRAC_PI_2;
        r.move_arm(&[q]).expect("move");
        assert_eq!(r.move_gripper(closed).expect("close"), closed);
        assert_eq!(r.held(), None);
        // Back over the block: picked, then carried to the right and let go over the floor.
        r.move_gripper(open).expect("open");
        q[0] = 0.0;
        r.move_arm(&[q]).expect("move");
        r.move_gripper(closed).expect("close");
        assert_eq!(r.held(), Some(1));
        q[0] = -std::f64::consts::FRAC_PI_2;
        r.move_arm(&[q]).expect("move");
        r.move_gripper(open).expect("open");
        let o = r.truth().object(1).expect("pen");
        assert_eq!(o.parent, None);
        let (lo, _) = o.aabb();
        assert!(lo.z.abs() < 1e-4, "bottom at {}", lo.z);
        // A capture sees the scene from the wrist (depth somewhere), stamped in the optical frame.
        let f = r.capture().expect("capture");
        assert_eq!(f.frame_id, WRIST_OPTICAL_FRAME);
        assert!(f.depth_m.data.iter().any(|d| *d > 0.0));
        // The reported pose is the odometry's: with no drift, the true one.
        assert!(r.set_scene(r.truth().clone()).is_ok());
    }
}
