//! `dovsg sim-robot`: the simulated base of a synthetic home as its own ROS 2 process, speaking
//! the ranger_ros2 driver's topics (`robot::sim_robot`), so that `dovsg navigate --drive` (and
//! later `dovsg run`) drives it exactly as it drives the robot. The arm, gripper and cameras
//! of issue 17's `SimRobot` are not simulated yet.

use super::{JobError, Report};
use crate::config::Config;
use crate::navigation::Pose2;
use crate::robot::RobotError;
use crate::robot::sim_robot::{SimRobotOptions, SimRobotReport, run_sim_robot};
use crate::ros::{self, Node};
use crate::sim::base::SimBaseConfig;
use crate::sim::trajectory::{camera_link_from_optical, scan_loop};
use std::sync::atomic::AtomicBool;

/// Topic of the simulator's true base pose (nav_msgs/Odometry in `map`), by default.
pub const DEFAULT_TRUTH_TOPIC: &str = "/sim/ground_truth";

/// What `sim-robot` is asked to do.
#[derive(Clone, Debug)]
pub struct SimRobotJob {
    /// The home (its scan trajectory gives the default start).
    pub seed: u64,
    /// True start pose in the map frame; default: the floor pose of the scan's last camera.
    pub start: Option<Pose2>,
    /// Scale of the odometry noise: 0 exact, 1 the simulator's default drift.
    pub odom_noise: f64,
    pub truth_topic: String,
}

impl Report for SimRobotReport {
    fn text(&self) -> String {
        let [x, y, yaw] = self.true_pose;
        format!(
            "stopped after {:.1} s at ({x:.3}, {y:.3}) facing {:.1} deg (true pose); {} \
             commands, {} watchdog stops\n",
            self.time_s,
            yaw.to_degrees(),
            self.commands,
            self.watchdog_stops
        )
    }
}

/// The floor pose of the last camera of home `seed`'s scan (where a robot that just scanned
/// the home stands, and where `navigate` starts from a memory built from that scan).
pub fn scan_end_pose(config: &Config, seed: u64) -> Result<Pose2, JobError> {
    // The scan of `sim::record::plan`, without rendering or planning the change levels.
    let scene = crate::sim::generate::generate_home(seed, &config.sim)?;
    let scan = scan_loop(&scene.room, config.sim.scan_frames as usize);
    let Some(last) = scan.last() else {
        return Err(JobError::Robot(RobotError::NoStart { seed }));
    };
    let map_from_optical = last * camera_link_from_optical();
    Ok(super::navigate::floor_pose_of_camera(&map_from_optical))
}

/// Runs the simulated base until `stop` is raised (SIGINT or SIGTERM).
pub fn sim_robot(
    config: &Config,
    job: &SimRobotJob,
    stop: &AtomicBool,
) -> Result<SimRobotReport, JobError> {
    let start = match job.start {
        Some(p) => p,
        None => scan_end_pose(config, job.seed)?,
    };
    let defaults = SimBaseConfig::default();
    let base = SimBaseConfig {
        odom_noise_xy_per_sqrt_m: defaults.odom_noise_xy_per_sqrt_m * job.odom_noise,
        odom_noise_yaw_per_sqrt_rad: defaults.odom_noise_yaw_per_sqrt_rad * job.odom_noise,
        seed: job.seed,
        ..defaults
    };
    let domain_id = ros::domain_id_from_env(config.ros.domain_id).map_err(RobotError::from)?;
    let mut node = Node::new("/", "ranger_base_node", domain_id).map_err(RobotError::from)?;
    let topics = &config.topics;
    let opts = SimRobotOptions {
        start,
        base,
        rate_hz: 50.0,
        cmd_timeout_s: 0.5,
        cmd_vel_topic: topics.cmd_vel.clone(),
        odom_topic: topics.odom.clone(),
        tf_topic: topics.tf.clone(),
        truth_topic: job.truth_topic.clone(),
    };
    tracing::info!(
        domain_id,
        x = start.x,
        y = start.y,
        yaw = start.yaw,
        "simulated base up: {} in, {} and {} out",
        opts.cmd_vel_topic,
        opts.odom_topic,
        opts.truth_topic
    );
    Ok(run_sim_robot(&mut node, &opts, stop)?)
}
