//! `dovsg navigate --drive`: the plan goes out on ROS 2 and the base drives it. `/map`
//! (nav_msgs/OccupancyGrid, transient-local, so RViz or a late node still gets it) and
//! `/dovsg/path` (nav_msgs/Path) are published once, then the follower turns `/odom` into
//! `/cmd_vel` at its rate until the goal is reached or a typed failure stops the base.

use super::NavigateError;
use crate::config::Config;
use crate::navigation::messages::wall_stamp_ns;
use crate::navigation::{Follower, NavGrid, Pose2, Twist, drive, occupancy_grid_msg, path_msg};
use crate::robot::{Base, RosBase};
use crate::ros::{self, Node, transient_local_qos};
use serde::Serialize;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// How often the final stop is sent, and how far apart: a reliable sample sent just before
/// the node goes away may never be acknowledged, so the stop is repeated for 0.25 s.
const STOP_REPEATS: usize = 5;
const STOP_SPACING: Duration = Duration::from_millis(50);

/// How the drive went, in `navigate --json` as `drive`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DriveReport {
    /// Always true in a printed report: a drive that fails is an error with its reason.
    pub reached: bool,
    /// Where odometry put the base at the stop, map frame `[x, y, yaw]`.
    pub final_pose: [f64; 3],
    /// Distance and heading error from the goal at the stop, metres and degrees.
    pub goal_error_m: f64,
    pub goal_error_deg: f64,
    pub time_s: f64,
    pub travelled_m: f64,
    pub commands: usize,
    /// The DDS domain the node ran on.
    pub domain_id: u16,
}

/// Publishes the map and path, then drives from `start` along `waypoints`.
pub fn drive_over_ros(
    config: &Config,
    grid: &NavGrid,
    start: Pose2,
    waypoints: &[Pose2],
    cancel: &AtomicBool,
) -> Result<DriveReport, NavigateError> {
    let domain_id = ros::domain_id_from_env(config.ros.domain_id)?;
    let topics = &config.topics;
    let mut node = Node::new("/dovsg", "navigator", domain_id)?;
    let stamp = wall_stamp_ns();
    // Writers keep their latest sample for late joiners (as map_server does).
    let map_pub = node.publisher(&topics.map, &transient_local_qos(1))?;
    map_pub.publish(occupancy_grid_msg(grid, false, stamp))?;
    let path_pub = node.publisher(&topics.path, &transient_local_qos(1))?;
    path_pub.publish(path_msg(waypoints, stamp))?;
    let mut base = RosBase::new(&mut node, &topics.cmd_vel, &topics.odom)
        .map_err(crate::navigation::DriveError::from)?;
    let follow = &config.navigation.follower;
    let mut follower = Follower::new(waypoints, follow)?;
    tracing::info!(
        domain_id,
        waypoints = waypoints.len(),
        "driving on {} from {}",
        topics.cmd_vel,
        topics.odom
    );
    let driven = drive(
        &mut base,
        start,
        &mut follower,
        grid,
        follow,
        cancel,
        |t, p| {
            tracing::debug!(t, x = p.x, y = p.y, yaw = p.yaw, "pose");
        },
    );
    for _ in 0..STOP_REPEATS {
        if let Err(e) = base.command(Twist::ZERO) {
            tracing::error!("cannot send the stop: {e}");
        }
        std::thread::sleep(STOP_SPACING);
    }
    let driven = driven?;
    let goal = waypoints.last().copied().unwrap_or(start);
    let p = driven.final_pose;
    Ok(DriveReport {
        reached: true,
        final_pose: [p.x, p.y, p.yaw],
        goal_error_m: p.distance(&goal),
        goal_error_deg: crate::navigation::wrap_angle(p.yaw - goal.yaw)
            .abs()
            .to_degrees(),
        time_s: driven.time_s,
        travelled_m: driven.travelled_m,
        commands: driven.commands,
        domain_id,
    })
}
