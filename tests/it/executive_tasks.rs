//! The daemon's task loop end to end on a synthetic home (issue 17): the memory built from the
//! scan (the shared seed-3 home), the in-process simulated robot standing where the scan
//! ended, and tasks given as text. Everything is judged from the simulator's truth and the
//! memory folder, not from the loop's own report.

use crate::common::seed3_home as home;
use dovsg::config::Config;
use dovsg::executive::{Executive, State, StatusEvent, Task};
use dovsg::robot::{Robot, SimRobot, SimulatedBase};
use dovsg::sim::NoiseSelection;
use dovsg::sim::base::{SimBase, SimBaseConfig};
use dovsg::sim::scene::Scene;
use dovsg::store::Store;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create");
    for e in std::fs::read_dir(from).expect("read dir") {
        let e = e.expect("entry");
        let dest = to.join(e.file_name());
        if e.file_type().expect("type").is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).expect("copy");
        }
    }
}

/// The seed-3 home's config (its scan had 90 frames), a private copy of its memory and the
/// simulated robot at the scan's end.
fn setup(dir: &Path) -> (Config, std::path::PathBuf, SimRobot) {
    let (_, out, memory) = home();
    let mut config = Config::default();
    config.sim.scan_frames = 90;
    let mine = dir.join("memory");
    copy_dir(memory, &mine);
    let scene = Scene::from_json(&std::fs::read_to_string(out.join("scene.json")).expect("read"))
        .expect("scene");
    let start = dovsg::jobs::sim_robot::scan_end_pose(&config, 3).expect("start");
    let base = SimulatedBase::new(SimBase::new(
        start,
        SimBaseConfig {
            odom_noise_xy_per_sqrt_m: 0.0,
            odom_noise_yaw_per_sqrt_rad: 0.0,
            ..SimBaseConfig::default()
        },
    ));
    let robot = SimRobot::new(&config, scene, base, NoiseSelection::none()).expect("robot");
    (config, mine, robot)
}

#[test]
fn a_task_runs_through_the_loop_with_typed_status_and_the_memory_updated() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (config, memory, mut robot) = setup(dir.path());
    let head_before = Store::open(&memory).expect("store").head().expect("head");
    let truth_before = robot.truth().clone();
    // The home's one box, on a table: the loop drives to it, looks, and tries to pick it up.
    let the_box = truth_before
        .objects
        .iter()
        .find(|o| o.class == "box")
        .expect("the seed-3 home has a box")
        .clone();
    let mut exec = Executive::new(&config, &memory, true).expect("executive");
    let task = Task {
        id: "t1".to_string(),
        text: "put the box on the shelf".to_string(),
    };
    let mut events: Vec<StatusEvent> = Vec::new();
    let mut judged = Vec::new();
    let outcome = exec.run_task_with(
        &mut robot,
        &task,
        &AtomicBool::new(false),
        &mut |e| events.push(e.clone()),
        &mut |r: &mut SimRobot, i, s| judged.push((i, s.clone(), r.true_base(), r.held())),
    );
    // Planned by the rules planner into DovSG's four steps.
    let plan = outcome.plan.as_ref().expect("planned");
    let actions: Vec<&str> = plan.subtasks.iter().map(|s| s.action.as_str()).collect();
    assert_eq!(actions, ["navigate", "pick_up", "navigate", "place"]);
    // The status stream: planning first, then the first navigation and its observation, and
    // exactly one terminal event, last, that agrees with the outcome.
    assert_eq!(events.first().map(|e| e.state), Some(State::Planning));
    let states: Vec<State> = events.iter().map(|e| e.state).collect();
    for s in [State::Navigating, State::Observing, State::Updating] {
        assert!(states.contains(&s), "{states:?}: {:?}", events.last());
    }
    let terminal: Vec<&StatusEvent> = events
        .iter()
        .filter(|e| matches!(e.state, State::Done | State::Failed))
        .collect();
    assert_eq!(terminal.len(), 1, "{states:?}");
    let last = events.last().expect("events");
    assert_eq!(last.state == State::Done, outcome.done, "{last:?}");
    assert!(events.iter().all(|e| e.task == "t1"));
    assert!(events.windows(2).all(|w| w[0].time_s <= w[1].time_s));
    let line: serde_json::Value = serde_json::from_str(&last.to_json()).expect("status JSON");
    assert_eq!(line["task"], "t1");
    // The first navigation, judged from the truth: the arm's base within reach of the box
    // (give or take where the follower may stop).
    let (i0, nav, base, _) = judged.first().expect("a subtask ran");
    assert_eq!(*i0, 0);
    assert!(nav.ok, "{nav:?}");
    let nav_cfg = &config.navigation;
    let arm = (
        base.x + nav_cfg.arm_base_offset_m * base.yaw.cos(),
        base.y + nav_cfg.arm_base_offset_m * base.yaw.sin(),
    );
    let (lo, hi) = the_box.aabb();
    let dx = (f64::from(lo.x) - arm.0)
        .max(arm.0 - f64::from(hi.x))
        .max(0.0);
    let dy = (f64::from(lo.y) - arm.1)
        .max(arm.1 - f64::from(hi.y))
        .max(0.0);
    assert!(
        dx.hypot(dy) <= nav_cfg.arm_reach_m + nav_cfg.follower.goal_tolerance_m,
        "arm base {arm:?} is {:.2} m from the box",
        dx.hypot(dy)
    );
    // The observation committed new memory versions, one per look, on top of the build.
    let store = Store::open(&memory).expect("store");
    let head = store.head().expect("head").expect("a version");
    assert!(!outcome.versions.is_empty());
    assert_eq!(Some(head), outcome.versions.last().copied());
    assert!(head > head_before.expect("built"));
    // Whatever happened, the daemon's word on each step agrees with the truth.
    for (_, s, _, held) in &judged {
        if s.action == dovsg::planning::Action::PickUp {
            assert_eq!(s.ok, *held == Some(the_box.id), "{s:?} holding {held:?}");
        }
    }
    if outcome.done {
        let after = robot.truth().object(the_box.id).expect("box");
        let shelf = after.parent.and_then(|p| robot.truth().object(p));
        assert_eq!(shelf.map(|o| o.class.as_str()), Some("shelf"));
    } else {
        // A failure is typed and leaves the robot's hand as the loop believes it.
        let (kind, message) = outcome.error.clone().expect("an error");
        assert!(!kind.is_empty() && !message.is_empty());
        assert_eq!(robot.held(), exec.holding().map(|_| the_box.id));
    }
}

#[test]
fn a_task_naming_nothing_in_memory_fails_with_the_phrase_and_moves_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (config, memory, mut robot) = setup(dir.path());
    let start = robot.true_base();
    let mut exec = Executive::new(&config, &memory, true).expect("executive");
    let mut events = Vec::new();
    let outcome = exec.run_task(
        &mut robot,
        &Task {
            id: "t2".to_string(),
            text: "put the unicorn on the table".to_string(),
        },
        &AtomicBool::new(false),
        &mut |e| events.push(e.clone()),
    );
    assert!(!outcome.done);
    let (kind, message) = outcome.error.expect("an error");
    assert_eq!(kind, "not_found");
    assert!(message.contains("unicorn"), "{message}");
    assert_eq!(events.last().map(|e| e.state), Some(State::Failed));
    assert_eq!(robot.true_base(), start, "the base did not move");
    assert!(outcome.versions.is_empty());
}

#[test]
fn a_cancelled_task_stops_before_moving() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (config, memory, mut robot) = setup(dir.path());
    let start = robot.true_base();
    // The arm away from the ready pose: the cancel must bring it back.
    let mut away = config.manipulation.ready_joints_rad;
    away[0] += 0.5;
    robot.move_arm(&[away]).expect("move");
    let mut exec = Executive::new(&config, &memory, true).expect("executive");
    let outcome = exec.run_task(
        &mut robot,
        &Task {
            id: "t3".to_string(),
            text: "put the box on the shelf".to_string(),
        },
        &AtomicBool::new(true),
        &mut |_| {},
    );
    assert!(!outcome.done);
    assert_eq!(outcome.error.map(|e| e.0).as_deref(), Some("cancelled"));
    // The base stood still while the arm moved (time passed: the pose may differ in its
    // last bit, as the simulation integrates a standing base).
    let end = robot.true_base();
    assert!(
        end.distance(&start) < 1e-9 && (end.yaw - start.yaw).abs() < 1e-9,
        "{end:?} {start:?}"
    );
    assert_eq!(
        robot.arm_joints().expect("joints"),
        config.manipulation.ready_joints_rad,
        "the arm is at the ready pose"
    );
}
