//! `dovsg run` over real DDS (issue 17): the daemon as its own process in a private network
//! namespace, on the in-process simulated robot of the seed-3 home, and this test as a second
//! participant publishing tasks on `/dovsg/task` and cancels on `/dovsg/cancel`, and reading
//! `/dovsg/status` (one JSON per state change) and the latched `/dovsg/scene_graph`.

use crate::common::netns::{self, Process, TestResult};
use crate::common::{s, seed3_home};
use dovsg::msg::std_msgs::StringMsg;
use dovsg::ros::{Node, Publisher, Subscriber, reliable_qos, transient_local_qos};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const MEMORY_ENV: &str = "DOVSG_TEST_RUN_MEMORY";
const CONFIG_ENV: &str = "DOVSG_TEST_RUN_CONFIG";
/// Bound on every wait; nothing asserts on time.
const TIMEOUT: Duration = Duration::from_secs(300);

/// A private copy of the seed-3 memory (the daemon adds versions) and a config naming the
/// home's 90-frame scan, made outside the namespace.
fn fixture() -> (PathBuf, PathBuf) {
    if netns::inside()
        && let (Some(m), Some(c)) = (std::env::var_os(MEMORY_ENV), std::env::var_os(CONFIG_ENV))
    {
        return (PathBuf::from(m), PathBuf::from(c));
    }
    let (dir, _, memory) = seed3_home();
    let root = dir.path().join(format!("run-{}", std::process::id()));
    let mine = root.join("memory");
    std::fs::create_dir_all(&mine).expect("create");
    for e in std::fs::read_dir(memory).expect("memory") {
        let e = e.expect("entry");
        if e.file_type().expect("type").is_file() {
            std::fs::copy(e.path(), mine.join(e.file_name())).expect("copy");
        }
    }
    let config = root.join("run.toml");
    std::fs::write(&config, "[sim]\nscan_frames = 90\n").expect("config");
    (mine, config)
}

/// JSON of every status message received so far.
fn statuses(sub: &Subscriber<StringMsg>, out: &mut Vec<serde_json::Value>) -> TestResult {
    while let Some(m) = sub.take()? {
        out.push(serde_json::from_str(&m.data)?);
    }
    Ok(())
}

/// Waits until `done(events)` holds, reading the status topic.
fn wait_for(
    sub: &Subscriber<StringMsg>,
    events: &mut Vec<serde_json::Value>,
    daemon: &mut Process,
    what: &str,
    done: impl Fn(&[serde_json::Value]) -> bool,
) -> TestResult {
    let deadline = Instant::now() + TIMEOUT;
    while !done(events) {
        statuses(sub, events)?;
        if !daemon.running()? {
            return Err(format!("the daemon exited while waiting for {what}").into());
        }
        if Instant::now() > deadline {
            return Err(format!("no {what} within {TIMEOUT:?}: {events:?}").into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn terminal(events: &[serde_json::Value], task: &str) -> Option<serde_json::Value> {
    events
        .iter()
        .find(|e| e["task"] == task && (e["state"] == "done" || e["state"] == "failed"))
        .cloned()
}

#[test]
fn run_takes_tasks_and_cancels_over_dds_and_reports_every_state() -> TestResult {
    let (memory, config) = fixture();
    netns::in_netns(
        module_path!(),
        "run_takes_tasks_and_cancels_over_dds_and_reports_every_state",
        &[
            (MEMORY_ENV, memory.as_os_str()),
            (CONFIG_ENV, config.as_os_str()),
        ],
        || run_tasks(&memory, &config),
    )
}

fn run_tasks(memory: &Path, config: &Path) -> TestResult {
    const DOMAIN: u16 = 101;
    let mut node = Node::new("/dovsg_test", "task_giver", DOMAIN)?;
    let status: Subscriber<StringMsg> = node.subscriber("/dovsg/status", &reliable_qos())?;
    let tasks: Publisher<StringMsg> = node.publisher("/dovsg/task", &reliable_qos())?;
    let cancel: Publisher<StringMsg> = node.publisher("/dovsg/cancel", &reliable_qos())?;
    let graph: Subscriber<StringMsg> =
        node.subscriber("/dovsg/scene_graph", &transient_local_qos(1))?;
    let mut daemon = Process::spawn(
        DOMAIN,
        &[
            "--config",
            s(config),
            "run",
            "--memory",
            s(memory),
            "--sim-seed",
            "3",
            "--offline",
            "--json",
        ],
    )?;
    // Discovery: the daemon's task subscription is matched before anything is sent.
    let deadline = Instant::now() + TIMEOUT;
    while node.discovered_subscriptions("/dovsg/task")? == 0
        || node.discovered_subscriptions("/dovsg/cancel")? == 0
    {
        if !daemon.running()? || Instant::now() > deadline {
            let out = daemon.finish(Duration::from_secs(5))?;
            return Err(format!(
                "the daemon never subscribed: {}",
                String::from_utf8_lossy(&out.stderr)
            )
            .into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut events = Vec::new();
    // 1. A task naming nothing the memory holds: queued, planned, failed with the phrase.
    tasks.publish(StringMsg {
        data: "put the unicorn on the table".to_string(),
    })?;
    wait_for(&status, &mut events, &mut daemon, "task-1's end", |e| {
        terminal(e, "task-1").is_some()
    })?;
    let end = terminal(&events, "task-1").ok_or("no end")?;
    assert_eq!(end["state"], "failed", "{end}");
    assert!(
        end["detail"].as_str().unwrap_or("").contains("unicorn"),
        "{end}"
    );
    let states: Vec<&str> = events
        .iter()
        .filter(|e| e["task"] == "task-1")
        .filter_map(|e| e["state"].as_str())
        .collect();
    assert_eq!(states, ["queued", "planning", "failed"], "{events:?}");
    // 2. A real task, then a second one queued behind it and cancelled while it waits, then
    //    the first cancelled while it runs: the base stops, nothing is left running.
    tasks.publish(StringMsg {
        data: "put the box on the shelf".to_string(),
    })?;
    tasks.publish(StringMsg {
        data: "put the bottle on the table".to_string(),
    })?;
    wait_for(&status, &mut events, &mut daemon, "task-3 queued", |e| {
        e.iter()
            .any(|x| x["task"] == "task-3" && x["state"] == "queued")
    })?;
    cancel.publish(StringMsg {
        data: "task-3".to_string(),
    })?;
    wait_for(
        &status,
        &mut events,
        &mut daemon,
        "task-2 navigating",
        |e| {
            e.iter()
                .any(|x| x["task"] == "task-2" && x["state"] == "navigating")
        },
    )?;
    cancel.publish(StringMsg {
        data: String::new(),
    })?;
    wait_for(&status, &mut events, &mut daemon, "task-2's end", |e| {
        terminal(e, "task-2").is_some() && terminal(e, "task-3").is_some()
    })?;
    let t2 = terminal(&events, "task-2").ok_or("no end")?;
    let t3 = terminal(&events, "task-3").ok_or("no end")?;
    assert_eq!(t3["state"], "failed");
    assert!(
        t3["detail"].as_str().unwrap_or("").contains("cancelled"),
        "{t3}"
    );
    // Task 3 never started: no planning event.
    assert!(
        !events
            .iter()
            .any(|e| e["task"] == "task-3" && e["state"] == "planning")
    );
    // Task 2 was cancelled: the cancel arrives during its first navigation, and its wrist
    // views and update (next state changes) come before any step that could end it.
    assert_eq!(t2["state"], "failed", "{t2}");
    assert_eq!(t2["detail"], "cancelled", "{t2}");
    // Every event is one JSON object of the documented shape.
    for e in &events {
        assert!(e["task"].is_string() && e["state"].is_string() && e["detail"].is_string());
        assert!(e["time_s"].is_number(), "{e}");
    }
    // The scene graph was published (latched) after each task.
    let mut g = None;
    let deadline = Instant::now() + TIMEOUT;
    while g.is_none() && Instant::now() < deadline {
        g = graph.take()?;
        std::thread::sleep(Duration::from_millis(20));
    }
    let g: serde_json::Value = serde_json::from_str(&g.ok_or("no scene graph")?.data)?;
    assert!(g["objects"].as_array().is_some_and(|o| !o.is_empty()));
    // SIGTERM: the daemon stops and reports the three tasks.
    daemon.signal("TERM")?;
    let out = daemon.finish(Duration::from_secs(60))?;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(report["cancelled_waiting"], 1, "{report}");
    let ids: Vec<&str> = report["tasks"]
        .as_array()
        .ok_or("tasks")?
        .iter()
        .filter_map(|t| t["id"].as_str())
        .collect();
    assert_eq!(ids, ["task-1", "task-2"], "{report}");
    Ok(())
}
