//! `dovsg navigate --drive` over real DDS: `dovsg sim-robot` (the simulated Ranger Mini speaking
//! ranger_ros2's topics) and the navigator run as two processes in one private network
//! namespace; this test is a third participant that watches `/cmd_vel`, `/dovsg/path`, the
//! latched `/map` (joining late) and the simulator's true pose. The drive is judged by the
//! true pose, not by the navigator's report.

use crate::common::netns::{self, Process, TestResult};
use crate::common::{s, seed3_home};
use dovsg::config::FollowerConfig;
use dovsg::msg::geometry_msgs::Twist;
use dovsg::msg::nav_msgs::{OccupancyGrid, Odometry, Path};
use dovsg::navigation::messages::pose2_of_msg;
use dovsg::navigation::{Pose2, wrap_angle};
use dovsg::ros::{Node, Subscriber, reliable_qos, transient_local_qos};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The memory folder, handed to the child inside the namespace (it is built outside, once).
const MEMORY_ENV: &str = "DOVSG_TEST_NAV_MEMORY";
/// Bound on every wait; nothing asserts on time.
const TIMEOUT: Duration = Duration::from_secs(20);
/// A drive of a few metres at 0.3 m/s takes well under this.
const DRIVE_TIMEOUT: Duration = Duration::from_secs(120);

fn memory() -> PathBuf {
    match std::env::var_os(MEMORY_ENV) {
        Some(p) if netns::inside() => PathBuf::from(p),
        _ => seed3_home().2.clone(),
    }
}

/// A target a few poses of driving away from the memory's default start, and that start.
fn target_and_start(
    memory: &std::path::Path,
) -> Result<(String, Pose2), Box<dyn std::error::Error>> {
    for class in ["cabinet", "shelf", "table"] {
        let out =
            crate::common::dovsg(&["navigate", "--memory", s(memory), "--to", class, "--json"]);
        if !out.status.success() {
            continue;
        }
        let r: serde_json::Value = serde_json::from_slice(&out.stdout)?;
        let length = r["length_m"].as_f64().unwrap_or(0.0);
        let first = &r["path"][0];
        if length > 0.5 {
            let v = |i: usize| first[i].as_f64().ok_or("path pose");
            return Ok((class.to_string(), Pose2::new(v(0)?, v(1)?, v(2)?)));
        }
    }
    Err("no furniture class needs a drive of more than 0.5 m from the default start".into())
}

fn pose_arg(p: &Pose2) -> String {
    format!("{},{},{}", p.x, p.y, p.yaw)
}

/// Everything `sub` holds now, in order.
fn drain<M: dovsg::ros::DdsMessage>(sub: &Subscriber<M>) -> Result<Vec<M>, dovsg::ros::RosError> {
    let mut all = Vec::new();
    while let Some(m) = sub.take()? {
        all.push(m);
    }
    Ok(all)
}

fn true_pose(truth: &[Odometry]) -> Result<Pose2, Box<dyn std::error::Error>> {
    let last = truth.last().ok_or("no ground truth from sim-robot")?;
    assert_eq!(last.header.frame_id, "map");
    Ok(pose2_of_msg(&last.pose.pose).ok_or("ground truth is not a pose")?)
}

/// The test's own participant: every command the base was sent, and its true pose.
struct Observer {
    node: Node,
    truth_sub: Subscriber<Odometry>,
    cmd_sub: Subscriber<Twist>,
    truth: Vec<Odometry>,
    cmds: Vec<Twist>,
}

impl Observer {
    fn new(domain: u16) -> Result<Self, dovsg::ros::RosError> {
        let mut node = Node::new("/dovsg_test", "observer", domain)?;
        let truth_sub = node.subscriber("/sim/ground_truth", &reliable_qos())?;
        let cmd_sub = node.subscriber("/cmd_vel", &reliable_qos())?;
        Ok(Self {
            node,
            truth_sub,
            cmd_sub,
            truth: Vec::new(),
            cmds: Vec::new(),
        })
    }

    /// Takes what has arrived.
    fn take(&mut self) -> Result<(), dovsg::ros::RosError> {
        self.cmds.extend(drain(&self.cmd_sub)?);
        self.truth.extend(drain(&self.truth_sub)?);
        Ok(())
    }

    /// Takes for `d` (to let the last commands land), or while `process` lives (RustDDS drops
    /// the unread samples of a writer whose participant has left), at most `d`.
    fn take_for(&mut self, d: Duration, mut process: Option<&mut Process>) -> TestResult {
        let until = Instant::now() + d;
        while Instant::now() < until {
            self.take()?;
            if let Some(p) = process.as_deref_mut()
                && !p.running()?
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    fn moving_commands(&self) -> usize {
        self.cmds
            .iter()
            .filter(|c| c.linear.x != 0.0 || c.linear.y != 0.0)
            .count()
    }

    /// The last command was a stop and the base is truly at rest.
    fn assert_stopped(&self) -> TestResult {
        let last = self.cmds.last().ok_or("no command")?;
        assert_eq!(
            (last.linear.x, last.linear.y, last.angular.z),
            (0.0, 0.0, 0.0)
        );
        let speed = self
            .truth
            .last()
            .map(|t| t.twist.twist.linear.x.hypot(t.twist.twist.linear.y));
        assert!(
            speed.is_some_and(|v| v < 1e-3),
            "the base is at rest: {speed:?}"
        );
        Ok(())
    }
}

/// `dovsg navigate --drive` to `class` from `start`.
fn drive_args<'a>(memory: &'a std::path::Path, class: &'a str, start: &'a str) -> Vec<&'a str> {
    vec![
        "navigate",
        "--memory",
        s(memory),
        "--to",
        class,
        "--from",
        start,
        "--drive",
    ]
}

/// `dovsg sim-robot` of home 3 at `start`.
fn sim_robot(domain: u16, start: &str, extra: &[&str]) -> std::io::Result<Process> {
    let mut args = vec!["sim-robot", "--seed", "3", "--start", start, "--json"];
    args.extend(extra);
    Process::spawn(domain, &args)
}

#[test]
fn navigate_drives_the_simulated_base_over_dds_to_the_goal() -> TestResult {
    let memory = memory();
    netns::in_netns(
        module_path!(),
        "navigate_drives_the_simulated_base_over_dds_to_the_goal",
        &[(MEMORY_ENV, memory.as_os_str())],
        || drive_to_the_goal(&memory),
    )
}

fn drive_to_the_goal(memory: &std::path::Path) -> TestResult {
    const DOMAIN: u16 = 81;
    let (class, start) = target_and_start(memory)?;
    let start_arg = pose_arg(&start);
    // Exact odometry: the drive must then end within the follower's tolerance in TRUTH.
    let mut robot = sim_robot(DOMAIN, &start_arg, &["--odom-noise", "0"])?;
    let mut seen = Observer::new(DOMAIN)?;
    let path_sub: Subscriber<Path> = seen
        .node
        .subscriber("/dovsg/path", &transient_local_qos(1))?;
    let deadline = Instant::now() + TIMEOUT;
    while seen.truth.is_empty() {
        seen.take()?;
        if Instant::now() > deadline {
            return Err("sim-robot published no ground truth".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let begin = true_pose(&seen.truth)?;
    assert!(begin.distance(&start) < 1e-9, "sim-robot starts at --start");

    let mut args = drive_args(memory, &class, &start_arg);
    args.push("--json");
    let mut nav = Process::spawn(DOMAIN, &args)?;
    let mut map: Option<OccupancyGrid> = None;
    let mut map_sub: Option<Subscriber<OccupancyGrid>> = None;
    let mut path: Option<Path> = None;
    let deadline = Instant::now() + DRIVE_TIMEOUT;
    while nav.running()? {
        if Instant::now() > deadline {
            return Err("navigate --drive did not finish".into());
        }
        seen.take()?;
        if path.is_none() {
            path = path_sub.take()?;
        }
        // Join /map only once the base is moving: the map was published before, so only
        // transient-local durability can deliver it.
        if map_sub.is_none() && seen.moving_commands() > 0 {
            map_sub = Some(seen.node.subscriber("/map", &transient_local_qos(1))?);
        }
        if let (Some(sub), None) = (&map_sub, &map) {
            map = sub.take()?;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = nav.finish(TIMEOUT)?;
    assert!(
        out.status.success(),
        "navigate --drive: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let drive = &report["drive"];
    assert_eq!(drive["reached"], true, "{report}");

    // Let the last commands land, then read where the base truly is.
    seen.take_for(Duration::from_millis(500), None)?;
    seen.assert_stopped()?;
    let (cmds, truth) = (&seen.cmds, &seen.truth);
    let goal = report["goal"].as_array().ok_or("goal")?;
    let g = |i: usize| goal[i].as_f64().ok_or("goal pose");
    let goal = Pose2::new(g(0)?, g(1)?, g(2)?);
    let end = true_pose(truth)?;
    let cfg = FollowerConfig::default();
    assert!(
        end.distance(&goal) <= cfg.goal_tolerance_m
            && wrap_angle(end.yaw - goal.yaw).abs() <= cfg.goal_yaw_tolerance_deg.to_radians(),
        "true end {end:?}, goal {goal:?}"
    );
    assert!(
        end.distance(&begin) > 0.4,
        "the base drove: {begin:?} -> {end:?}"
    );

    // Commands: within the follower's limits (the last one is a stop, checked above).
    assert!(cmds.len() >= 20, "{} commands", cmds.len());
    for c in cmds {
        assert!(
            c.linear.x.hypot(c.linear.y) <= cfg.max_linear_mps + 1e-9,
            "{c:?}"
        );
        assert!(
            c.angular.z.abs() <= cfg.max_angular_deg_s.to_radians() + 1e-9,
            "{c:?}"
        );
    }

    // /dovsg/path is the printed path; /map is latched, in the map frame, and free under it.
    let path = path.ok_or("no /dovsg/path")?;
    let printed = report["path"].as_array().ok_or("path")?;
    assert_eq!(path.header.frame_id, "map");
    assert_eq!(path.poses.len(), printed.len());
    for (p, q) in path.poses.iter().zip(printed) {
        let p = pose2_of_msg(&p.pose).ok_or("path pose")?;
        let q = [0, 1].map(|i| q[i].as_f64().unwrap_or(f64::NAN));
        assert!((p.x - q[0]).abs() < 1e-9 && (p.y - q[1]).abs() < 1e-9);
    }
    let map = map.ok_or("the late joiner got no /map")?;
    assert_eq!(map.header.frame_id, "map");
    assert!((f64::from(map.info.resolution) - 0.05).abs() < 1e-6);
    let (w, h) = (map.info.width as usize, map.info.height as usize);
    assert_eq!(map.data.len(), w * h);
    for p in &path.poses {
        let cx = ((p.pose.position.x - map.info.origin.position.x) / 0.05).floor();
        let cy = ((p.pose.position.y - map.info.origin.position.y) / 0.05).floor();
        assert!(cx >= 0.0 && cy >= 0.0 && (cx as usize) < w && (cy as usize) < h);
        assert_eq!(
            map.data[cy as usize * w + cx as usize],
            0,
            "path over a non-free cell"
        );
    }

    robot.signal("TERM")?;
    let out = robot.finish(TIMEOUT)?;
    assert!(
        out.status.success(),
        "sim-robot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sim: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(
        sim["watchdog_stops"], 0,
        "the navigator stopped the base itself: {sim}"
    );
    assert!(
        sim["commands"].as_u64().unwrap_or(0) >= cmds.len() as u64 / 2,
        "{sim}"
    );
    Ok(())
}

#[test]
fn sigint_mid_drive_stops_the_base_and_no_driver_is_a_clear_error() -> TestResult {
    let memory = memory();
    netns::in_netns(
        module_path!(),
        "sigint_mid_drive_stops_the_base_and_no_driver_is_a_clear_error",
        &[(MEMORY_ENV, memory.as_os_str())],
        || interrupted_and_driverless(&memory),
    )
}

fn interrupted_and_driverless(memory: &std::path::Path) -> TestResult {
    const DOMAIN: u16 = 82;
    let (class, start) = target_and_start(memory)?;
    let start_arg = pose_arg(&start);
    let drive_args = drive_args(memory, &class, &start_arg);

    // No base driver: a clear error, soon (the wait is configured down to 1 s).
    let dir = tempfile::tempdir()?;
    let cfg = dir.path().join("quick.toml");
    std::fs::write(&cfg, "[navigation.follower]\nfirst_odom_timeout_s = 1.0\n")?;
    let mut args: Vec<&str> = vec!["--config", s(&cfg)];
    args.extend(&drive_args);
    let out = Process::spawn(DOMAIN, &args)?.finish(TIMEOUT)?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no odometry within") && err.contains("first_odom_timeout_s"),
        "{err}"
    );

    // SIGINT while driving: the navigator stops the base and fails with the reason.
    let mut robot = sim_robot(DOMAIN, &start_arg, &[])?;
    let mut seen = Observer::new(DOMAIN)?;
    let mut nav = Process::spawn(DOMAIN, &drive_args)?;
    let deadline = Instant::now() + TIMEOUT;
    // Interrupt once the base has been commanded for a while (it is then moving).
    while seen.moving_commands() < 20 {
        if Instant::now() > deadline || !nav.running()? {
            return Err("the navigator never drove".into());
        }
        seen.take()?;
        std::thread::sleep(Duration::from_millis(5));
    }
    nav.signal("INT")?;
    seen.take_for(TIMEOUT, Some(&mut nav))?;
    let out = nav.finish(TIMEOUT)?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("cancelled"), "{err}");
    seen.take_for(Duration::from_millis(1500), None)?;
    seen.assert_stopped()?;
    robot.signal("TERM")?;
    let out = robot.finish(TIMEOUT)?;
    let sim: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    // Stopped by the navigator's own stop, not by the firmware watchdog.
    assert_eq!(sim["watchdog_stops"], 0, "{sim}");
    Ok(())
}
