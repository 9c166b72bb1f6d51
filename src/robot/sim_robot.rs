//! The simulated Ranger Mini as its own ROS 2 node (`dovsg sim-robot`), speaking what the
//! ranger_ros2 driver speaks: velocity commands in on `cmd_vel`, wheel odometry out on `odom`
//! (nav_msgs/Odometry, frame `odom`, child `base_link`, the odometry frame's origin where the
//! base was switched on) and the same transform on `/tf`. Like a simulator's ground-truth
//! plugin (Gazebo's p3d), it also publishes the true pose in the `map` frame on a topic of its
//! own, which no real driver has and nothing in the daemon reads: tests judge by it.
//!
//! Like the base's firmware, it stops when commands stop coming (`cmd_timeout_s`), so a
//! controller that dies mid-drive does not leave the base running.

use super::{RobotError, compose, inverse};
use crate::msg::builtin_interfaces::Time;
use crate::msg::geometry_msgs::{
    self, PoseWithCovariance, Transform, TransformStamped, TwistWithCovariance, Vector3,
};
use crate::msg::nav_msgs::Odometry;
use crate::msg::std_msgs::Header;
use crate::msg::tf2_msgs::TFMessage;
use crate::navigation::messages::{pose_msg, twist_msg, wall_stamp_ns};
use crate::navigation::{Pose2, Twist};
use crate::ros::{Node, Publisher, reliable_qos};
use crate::sim::base::{SimBase, SimBaseConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Frames of the driver's messages (REP-105).
pub const ODOM_FRAME: &str = "odom";
pub const BASE_FRAME: &str = "base_link";
/// Frame of the ground-truth pose.
pub const MAP_FRAME: &str = "map";

/// What the simulated robot is and where it starts.
#[derive(Clone, Debug)]
pub struct SimRobotOptions {
    /// True start pose in the map frame.
    pub start: Pose2,
    /// Kinematics, limits, delay and odometry noise of the base.
    pub base: SimBaseConfig,
    /// Rate of integration and of `odom` / `/tf` publication, hertz (ranger_ros2: 50).
    pub rate_hz: f64,
    /// With no command for this long, the base is commanded to stop, seconds.
    pub cmd_timeout_s: f64,
    /// Topics: commands in, odometry and transforms out, ground truth out.
    pub cmd_vel_topic: String,
    pub odom_topic: String,
    pub tf_topic: String,
    pub truth_topic: String,
}

/// What the run did, printed when it stops.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SimRobotReport {
    /// True pose and odometry's pose when it stopped, map frame, `[x, y, yaw]`.
    pub true_pose: [f64; 3],
    pub odom_pose: [f64; 3],
    /// Simulated (= wall-clock) time, seconds.
    pub time_s: f64,
    /// Velocity commands received, and how often the command watchdog stopped the base.
    pub commands: usize,
    pub watchdog_stops: usize,
}

/// Runs the simulated base on `node` until `stop` is raised.
pub fn run_sim_robot(
    node: &mut Node,
    opts: &SimRobotOptions,
    stop: &AtomicBool,
) -> Result<SimRobotReport, RobotError> {
    let cmd_vel = node.subscriber::<geometry_msgs::Twist>(&opts.cmd_vel_topic, &reliable_qos())?;
    let odom_pub: Publisher<Odometry> = node.publisher(&opts.odom_topic, &reliable_qos())?;
    let tf_pub: Publisher<TFMessage> = node.publisher(&opts.tf_topic, &reliable_qos())?;
    let truth_pub: Publisher<Odometry> = node.publisher(&opts.truth_topic, &reliable_qos())?;
    let mut sim = SimBase::new(opts.start, opts.base.clone());
    // The odometry frame's origin is where the base started.
    let odom_from_map = inverse(&opts.start);
    let period = Duration::from_secs_f64(1.0 / opts.rate_hz);
    let t0 = Instant::now();
    let mut next = t0;
    let mut last_cmd_s = f64::NEG_INFINITY;
    let mut moving_command = false;
    let mut commands = 0;
    let mut watchdog_stops = 0;
    while !stop.load(Ordering::Relaxed) {
        let now_s = t0.elapsed().as_secs_f64();
        // Integrate up to now with the commands in force, then take the new ones.
        while sim.time_s() + 1e-9 < now_s {
            sim.step((now_s - sim.time_s()).min(0.01));
        }
        while let Some(m) = cmd_vel.take()? {
            let cmd = Twist {
                vx: m.linear.x,
                vy: m.linear.y,
                wz: m.angular.z,
            };
            moving_command = cmd != Twist::ZERO;
            sim.command(cmd);
            last_cmd_s = now_s;
            commands += 1;
        }
        if moving_command && now_s - last_cmd_s > opts.cmd_timeout_s {
            tracing::warn!(
                "no command on {} for {:.2} s: stopping the base",
                opts.cmd_vel_topic,
                now_s - last_cmd_s
            );
            sim.command(Twist::ZERO);
            moving_command = false;
            watchdog_stops += 1;
        }
        let stamp = wall_stamp();
        let odom_pose = compose(&odom_from_map, &sim.odom_pose());
        let v = sim.velocity();
        odom_pub.publish(odometry(stamp, ODOM_FRAME, &odom_pose, &v))?;
        tf_pub.publish(TFMessage {
            transforms: vec![transform(stamp, ODOM_FRAME, BASE_FRAME, &odom_pose)],
        })?;
        truth_pub.publish(odometry(stamp, MAP_FRAME, &sim.true_pose(), &v))?;
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    let pose3 = |p: Pose2| [p.x, p.y, p.yaw];
    Ok(SimRobotReport {
        true_pose: pose3(sim.true_pose()),
        odom_pose: pose3(sim.odom_pose()),
        time_s: sim.time_s(),
        commands,
        watchdog_stops,
    })
}

fn wall_stamp() -> Time {
    Time::from_nanos(wall_stamp_ns())
}

/// `nav_msgs/Odometry` of `base_link` in `frame`, with the base-frame velocity.
fn odometry(stamp: Time, frame: &str, pose: &Pose2, v: &Twist) -> Odometry {
    Odometry {
        header: Header {
            stamp,
            frame_id: frame.to_string(),
        },
        child_frame_id: BASE_FRAME.to_string(),
        pose: PoseWithCovariance {
            pose: pose_msg(pose),
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: twist_msg(v),
            covariance: [0.0; 36],
        },
    }
}

fn transform(stamp: Time, parent: &str, child: &str, pose: &Pose2) -> TransformStamped {
    let p = pose_msg(pose);
    TransformStamped {
        header: Header {
            stamp,
            frame_id: parent.to_string(),
        },
        child_frame_id: child.to_string(),
        transform: Transform {
            translation: Vector3 {
                x: p.position.x,
                y: p.position.y,
                z: 0.0,
            },
            rotation: p.orientation,
        },
    }
}
