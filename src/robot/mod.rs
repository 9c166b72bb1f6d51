//! The robot's hardware behind small traits (DESIGN.md §2, issue 17's `src/robot/`). The drive
//! loop (`navigation::drive`) talks to a [`Base`], and cannot tell the in-process simulation
//! ([`SimulatedBase`]) from a base on ROS 2 ([`RosBase`]). The task loop (`executive`) talks to
//! a [`Robot`]: base, arm, gripper and wrist camera; [`SimRobot`] is the whole robot in a
//! synthetic home. The other side of the ROS 2 link, a simulated Ranger Mini speaking the
//! driver's topics, is [`sim_robot`] (`dovsg sim-robot`).

mod ros_base;
mod sim_base;
pub mod sim_gripper;
pub mod sim_robot;
mod simulated;

pub use ros_base::RosBase;
pub use sim_base::SimulatedBase;
pub use simulated::{SimRobot, WRIST_OPTICAL_FRAME};

use crate::config::ExecutiveConfig;
use crate::geometry::math::{Iso3d, UnitQuatd, Vec3d};
use crate::input::RgbdFrame;
use crate::manipulation::Joints;
use crate::navigation::{Pose2, Twist};
use crate::ros::RosError;

/// One odometry reading: the base's pose in its `odom` frame, and when it arrived on the
/// base's clock ([`Base::now_s`]). The arrival time, not the header stamp, judges staleness:
/// the driver's clock and ours need not agree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Odometry {
    pub received_s: f64,
    pub pose: Pose2,
}

/// Why the robot layer failed. Each variant names the topic or value involved.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    Ros(#[from] RosError),
    #[error("odometry on {topic} is not a usable planar pose: {reason}")]
    BadOdometry { topic: String, reason: &'static str },
    #[error("home {seed} has no scan to start the simulated base from; give --start X,Y,YAW")]
    NoStart { seed: u64 },
    #[error("the arm model does not load: {0}")]
    Model(String),
    #[error("simulator: {0}")]
    Sim(String),
    #[error("refused {what}: {reason}")]
    BadCommand {
        what: &'static str,
        reason: &'static str,
    },
}

/// A mobile base that takes velocity commands and reports odometry. Time is the base's own:
/// a simulation advances it in [`Base::wait_until`], a real base follows the wall clock.
pub trait Base {
    /// Seconds on this base's clock (monotone).
    fn now_s(&self) -> f64;
    /// The newest odometry received so far, `None` before the first one.
    fn odometry(&mut self) -> Result<Option<Odometry>, RobotError>;
    /// Sends a velocity command in the base frame (`cmd_vel`: vx, vy, wz).
    fn command(&mut self, cmd: Twist) -> Result<(), RobotError>;
    /// Lets time pass until `t_s` on the base's clock (at once when it has passed).
    fn wait_until(&mut self, t_s: f64) -> Result<(), RobotError>;
}

/// The whole mobile manipulator the task loop drives: the base, the xArm6 (joint moves, joint
/// states), its gripper (drive angle, `manipulation` convention: open at the lower limit) and
/// the wrist camera. Calls block until the motion is done, on the robot's clock.
pub trait Robot: Base {
    /// The arm's joint positions now, radians.
    fn arm_joints(&mut self) -> Result<Joints, RobotError>;
    /// Moves the arm through `waypoints` (straight in joint space between them).
    fn move_arm(&mut self, waypoints: &[Joints]) -> Result<(), RobotError>;
    /// The gripper's drive angle now, radians.
    fn gripper_rad(&mut self) -> Result<f64, RobotError>;
    /// Drives the gripper towards `target_rad` and returns where it stopped: short of a
    /// closing target when the fingers meet something.
    fn move_gripper(&mut self, target_rad: f64) -> Result<f64, RobotError>;
    /// One RGB-D frame of the wrist camera, posed in `map` through the robot's tf (odometry,
    /// joint states, the camera mount) and with the detections of the frame when the camera
    /// side runs perception.
    fn capture(&mut self) -> Result<RgbdFrame, RobotError>;
}

/// The arm's `link_base` in `map` for a base pose: `offset_m` ahead of the base centre,
/// `height_m` above the floor, axes along the base's.
pub fn map_from_link_base(base: &Pose2, offset_m: f64, height_m: f64) -> Iso3d {
    Iso3d::from_parts(
        nalgebra::Translation3::new(
            base.x + offset_m * base.yaw.cos(),
            base.y + offset_m * base.yaw.sin(),
            height_m,
        ),
        UnitQuatd::from_axis_angle(&Vec3d::z_axis(), base.yaw),
    )
}

/// Where the wrist camera sits on the flange (`executive.wrist_camera_*`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WristMount {
    pub offset_m: [f64; 3],
    pub tilt_rad: f64,
}

impl WristMount {
    pub fn from_config(c: &ExecutiveConfig) -> Self {
        Self {
            offset_m: c.wrist_camera_offset_m,
            tilt_rad: c.wrist_camera_tilt_rad,
        }
    }

    /// `link_eef_from_camera_link`: camera_link x (forward) is the flange's x leaned by the
    /// tilt towards the flange's z (the tool axis), camera_link y is the flange's -y, so that
    /// with the tool pointing down the camera looks ahead and below the horizon, upright.
    pub fn eef_from_camera_link(&self) -> Iso3d {
        let (s, c) = self.tilt_rad.sin_cos();
        let x = Vec3d::new(c, 0.0, s);
        let y = Vec3d::new(0.0, -1.0, 0.0);
        let z = x.cross(&y);
        let rot =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
        let [ox, oy, oz] = self.offset_m;
        Iso3d::from_parts(
            nalgebra::Translation3::new(ox, oy, oz),
            UnitQuatd::from_rotation_matrix(&rot),
        )
    }
}

/// `a ∘ b` for planar poses: the pose `b` (given in frame A's child) expressed in A's parent.
pub fn compose(a: &Pose2, b: &Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    Pose2::new(
        a.x + c * b.x - s * b.y,
        a.y + s * b.x + c * b.y,
        crate::navigation::wrap_angle(a.yaw + b.yaw),
    )
}

/// The inverse of a planar pose: `compose(&inverse(a), a)` is the identity.
pub fn inverse(a: &Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    Pose2::new(
        -(c * a.x + s * a.y),
        s * a.x - c * a.y,
        crate::navigation::wrap_angle(-a.yaw),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_and_inverse_are_rigid_motions() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(0.3, 0.4, -2.5);
        let id = compose(&inverse(&a), &a);
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.yaw.abs() < 1e-12);
        // A point 1 m ahead of a base at (1, -2) facing 90 deg is at (1, -1).
        let p = compose(
            &Pose2::new(1.0, -2.0, std::f64::consts::FRAC_PI_2),
            &Pose2::new(1.0, 0.0, 0.0),
        );
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y + 1.0).abs() < 1e-12);
        // Composition keeps distances.
        let ab = compose(&a, &b);
        assert!((ab.distance(&a) - b.x.hypot(b.y)).abs() < 1e-12);
    }

    #[test]
    fn the_wrist_camera_looks_ahead_and_down_at_the_ready_pose() -> Result<(), RobotError> {
        let config = crate::config::Config::default();
        let arm =
            crate::manipulation::ArmModel::xarm6().map_err(|e| RobotError::Model(e.to_string()))?;
        let mount = WristMount::from_config(&config.executive);
        let base = Pose2::new(0.0, 0.0, 0.0);
        let cam = map_from_link_base(&base, 0.183, 0.3)
            * arm.fk(
                &config.manipulation.ready_joints_rad,
                crate::manipulation::Frame::Eef,
            )
            * mount.eef_from_camera_link();
        let forward = cam.rotation * Vec3d::x();
        let up = cam.rotation * Vec3d::z();
        // 35 deg below the horizon, straight ahead of the base, upright.
        assert!(forward.y.abs() < 1e-4, "{forward:?}");
        assert!((forward.z + config.executive.wrist_camera_tilt_rad.sin()).abs() < 1e-4);
        assert!(forward.x > 0.8 && up.z > 0.8, "{forward:?} {up:?}");
        // About a metre above the floor.
        assert!((cam.translation.vector.z - 1.0).abs() < 0.1, "{cam:?}");
        Ok(())
    }
}
