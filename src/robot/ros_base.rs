//! The base on ROS 2 behind [`Base`]: velocity commands out on `cmd_vel`
//! (geometry_msgs/Twist, reliable), odometry in on `odom` (nav_msgs/Odometry), as the
//! ranger_ros2 driver speaks them. The wall clock is the base's clock.

use super::{Base, Odometry, RobotError};
use crate::msg::geometry_msgs;
use crate::msg::nav_msgs;
use crate::navigation::Twist;
use crate::navigation::messages::{pose2_of_msg, twist_msg};
use crate::ros::{Node, Publisher, Subscriber, reliable_qos, sensor_qos};
use std::time::{Duration, Instant};

/// A base driven over ROS 2 through one node's publisher and subscriber.
pub struct RosBase {
    cmd_vel: Publisher<geometry_msgs::Twist>,
    odom: Subscriber<nav_msgs::Odometry>,
    t0: Instant,
    latest: Option<Odometry>,
}

impl RosBase {
    /// Creates the `cmd_vel` publisher (reliable, as rclcpp's default that the drivers
    /// subscribe with) and the `odom` subscriber on `node`. The subscriber is best-effort,
    /// keep-last 2: a best-effort reader matches reliable and best-effort writers alike (a
    /// reliable one would never match a best-effort driver), and only the newest reading counts.
    pub fn new(node: &mut Node, cmd_vel_topic: &str, odom_topic: &str) -> Result<Self, RobotError> {
        let cmd_vel = node.publisher(cmd_vel_topic, &reliable_qos())?;
        let odom = node.subscriber(odom_topic, &sensor_qos())?;
        Ok(Self {
            cmd_vel,
            odom,
            t0: Instant::now(),
            latest: None,
        })
    }
}

impl Base for RosBase {
    fn now_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    fn odometry(&mut self) -> Result<Option<Odometry>, RobotError> {
        // Take everything queued; the newest one counts.
        while let Some(msg) = self.odom.take()? {
            let Some(pose) = pose2_of_msg(&msg.pose.pose) else {
                return Err(RobotError::BadOdometry {
                    topic: self.odom.topic().to_string(),
                    reason: "a coordinate or the orientation is not finite, or the quaternion is zero",
                });
            };
            self.latest = Some(Odometry {
                received_s: self.now_s(),
                pose,
            });
        }
        Ok(self.latest)
    }

    fn command(&mut self, cmd: Twist) -> Result<(), RobotError> {
        self.cmd_vel.publish(twist_msg(&cmd))?;
        Ok(())
    }

    fn wait_until(&mut self, t_s: f64) -> Result<(), RobotError> {
        let left = t_s - self.now_s();
        if left > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(left));
        }
        Ok(())
    }
}
