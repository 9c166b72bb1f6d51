//! The robot's hardware behind small traits (DESIGN.md §2, issue 17's `src/robot/`). Today the
//! base: the drive loop (`navigation::drive`) talks to a [`Base`], and cannot tell the
//! in-process simulation ([`SimulatedBase`]) from a base on ROS 2 ([`RosBase`]). The other
//! side of the ROS 2 link, a simulated Ranger Mini speaking the driver's topics, is
//! [`sim_robot`] (`dovsg sim-robot`).

mod ros_base;
mod sim_base;
pub mod sim_robot;

pub use ros_base::RosBase;
pub use sim_base::SimulatedBase;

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
}
