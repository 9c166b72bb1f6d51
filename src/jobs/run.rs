//! `dovsg run`: the daemon as a ROS 2 node (issue 17, first slice). Tasks arrive as text on
//! `topics.task` (std_msgs/String), wait in a bounded queue (`executive.queue_capacity`) and
//! are carried out one after the other by the task loop ([`Executive`]) with no reset between
//! them; every state change goes out as one JSON on `topics.status`, the scene graph on
//! `topics.scene_graph` after each task. `topics.cancel` (a task id, or empty for the current
//! task) cancels a waiting task at once and the current one at its next state change (base
//! stopped, arm to the ready pose). SIGINT / SIGTERM cancel the current task at once (a drive
//! stops within a control tick) and end the run (exit 0).
//!
//! The robot today is the in-process simulated one (`--sim-seed N`: the synthetic home N,
//! the robot where its scan ended); the robot over ROS 2 (the camera, base and xarm_ros2
//! drivers) is not built yet, and `run` without `--sim-seed` says so (exit 2).

use super::{JobError, Report};
use crate::config::Config;
use crate::executive::{Executive, StatusEvent, Task};
use crate::msg::std_msgs::StringMsg;
use crate::robot::{RobotError, SimRobot, SimulatedBase};
use crate::ros::{self, Node, Publisher, Subscriber, reliable_qos};
use crate::sim::NoiseSelection;
use crate::sim::base::{SimBase, SimBaseConfig};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// Poll period of the task and cancel topics while idle.
const IDLE_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// What `run` is asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub memory: PathBuf,
    /// The synthetic home the in-process simulated robot stands in.
    pub sim_seed: Option<u64>,
    pub offline: bool,
}

/// One task as it ended.
#[derive(Clone, Debug, Serialize)]
pub struct RunTask {
    pub id: String,
    pub text: String,
    pub done: bool,
    pub error: Option<(String, String)>,
}

/// What the run did, printed when it stops.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    pub tasks: Vec<RunTask>,
    /// Tasks refused because the queue was full, or cancelled before they started.
    pub refused: usize,
    pub cancelled_waiting: usize,
}

impl Report for RunReport {
    fn text(&self) -> String {
        let mut out = format!(
            "{} tasks ({} done), {} refused (queue full), {} cancelled while waiting\n",
            self.tasks.len(),
            self.tasks.iter().filter(|t| t.done).count(),
            self.refused,
            self.cancelled_waiting
        );
        for t in &self.tasks {
            out += &format!(
                "  {} \"{}\": {}\n",
                t.id,
                t.text,
                t.error
                    .as_ref()
                    .map_or("done".to_string(), |e| format!("failed ({}): {}", e.0, e.1))
            );
        }
        out
    }
}

/// The node's topics.
struct Io {
    tasks: Subscriber<StringMsg>,
    cancels: Subscriber<StringMsg>,
    status: Publisher<StringMsg>,
    graph: Publisher<StringMsg>,
}

/// The queue and what the topics asked.
struct Inbox {
    queue: VecDeque<Task>,
    capacity: usize,
    next_id: u64,
    refused: usize,
    cancelled_waiting: usize,
}

impl Inbox {
    /// Takes what arrived: new tasks queued (or refused when full), cancels applied to the
    /// queue; returns whether the current task (id `current`) is to be cancelled.
    fn poll(&mut self, io: &Io, current: Option<&str>, now_s: f64) -> Result<bool, JobError> {
        let mut cancel_current = false;
        while let Some(m) = io.cancels.take().map_err(RobotError::from)? {
            let id = m.data.trim();
            if id.is_empty() || Some(id) == current {
                cancel_current |= current.is_some();
            }
            let before = self.queue.len();
            self.queue.retain(|t| t.id != id);
            if self.queue.len() < before {
                self.cancelled_waiting += 1;
                publish(io, &waiting_event(id, "cancelled while waiting", now_s));
            }
        }
        while let Some(m) = io.tasks.take().map_err(RobotError::from)? {
            let text = m.data.trim().to_string();
            self.next_id += 1;
            let id = format!("task-{}", self.next_id);
            if self.queue.len() >= self.capacity {
                self.refused += 1;
                publish(
                    io,
                    &waiting_event(
                        &id,
                        "refused: the queue is full (executive.queue_capacity)",
                        now_s,
                    ),
                );
                continue;
            }
            publish(
                io,
                &StatusEvent {
                    task: id.clone(),
                    state: crate::executive::State::Queued,
                    subtask: None,
                    detail: text.clone(),
                    time_s: now_s,
                },
            );
            self.queue.push_back(Task { id, text });
        }
        Ok(cancel_current)
    }
}

fn waiting_event(id: &str, detail: &str, time_s: f64) -> StatusEvent {
    StatusEvent {
        task: id.to_string(),
        state: crate::executive::State::Failed,
        subtask: None,
        detail: detail.to_string(),
        time_s,
    }
}

/// Publishes a status event (and logs it); a failing publish is logged, not fatal: the
/// robot must not stop because a status subscriber went away.
fn publish(io: &Io, e: &StatusEvent) {
    let json = e.to_json();
    tracing::info!(target: "dovsg::status", "{json}");
    if let Err(err) = io.status.publish(StringMsg { data: json }) {
        tracing::warn!("cannot publish the status: {err}");
    }
}

/// The in-process simulated robot of home `seed`, where its scan ended.
fn sim_robot(config: &Config, seed: u64) -> Result<SimRobot, JobError> {
    let scene = crate::sim::generate::generate_home(seed, &config.sim)?;
    let start = super::sim_robot::scan_end_pose(config, seed)?;
    let base = SimBase::new(
        start,
        SimBaseConfig {
            seed,
            ..SimBaseConfig::default()
        },
    );
    Ok(SimRobot::new(
        config,
        scene,
        SimulatedBase::new(base),
        NoiseSelection::none(),
    )?)
}

/// Runs the daemon until `stop` is raised.
pub fn run(config: &Config, opts: &RunOptions, stop: &AtomicBool) -> Result<RunReport, JobError> {
    let Some(seed) = opts.sim_seed else {
        return Err(JobError::NoRobot);
    };
    let mut robot = sim_robot(config, seed)?;
    let mut exec = Executive::new(config, &opts.memory, opts.offline)?;
    let domain_id = ros::domain_id_from_env(config.ros.domain_id).map_err(RobotError::from)?;
    let mut node = Node::new("/", "dovsg", domain_id).map_err(RobotError::from)?;
    let t = &config.topics;
    let qos = reliable_qos();
    let io = Io {
        tasks: node.subscriber(&t.task, &qos).map_err(RobotError::from)?,
        cancels: node.subscriber(&t.cancel, &qos).map_err(RobotError::from)?,
        status: node.publisher(&t.status, &qos).map_err(RobotError::from)?,
        graph: node
            .publisher(&t.scene_graph, &ros::transient_local_qos(1))
            .map_err(RobotError::from)?,
    };
    tracing::info!(
        domain_id,
        seed,
        "dovsg running: tasks on {}, status on {}, cancel on {}",
        t.task,
        t.status,
        t.cancel
    );
    let mut inbox = Inbox {
        queue: VecDeque::new(),
        capacity: config.executive.queue_capacity,
        next_id: 0,
        refused: 0,
        cancelled_waiting: 0,
    };
    let mut done = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        inbox.poll(&io, None, crate::robot::Base::now_s(&robot))?;
        let Some(task) = inbox.queue.pop_front() else {
            std::thread::sleep(IDLE_POLL);
            continue;
        };
        let cancel = AtomicBool::new(false);
        let finished = AtomicBool::new(false);
        let mut poll_error = None;
        let outcome = std::thread::scope(|scope| {
            // A signal cancels at once, also in the middle of a drive (which watches the flag).
            scope.spawn(|| {
                while !finished.load(Ordering::Relaxed) {
                    if stop.load(Ordering::Relaxed) {
                        cancel.store(true, Ordering::Relaxed);
                    }
                    std::thread::sleep(IDLE_POLL);
                }
            });
            let outcome = exec.run_task(&mut robot, &task, &cancel, &mut |e| {
                publish(&io, e);
                // Between state changes: what arrived meanwhile, and a cancel of this task.
                match inbox.poll(&io, Some(&task.id), e.time_s) {
                    Ok(true) => cancel.store(true, Ordering::Relaxed),
                    Ok(false) => {}
                    Err(e) => poll_error = Some(e),
                }
            });
            finished.store(true, Ordering::Relaxed);
            outcome
        });
        if let Some(e) = poll_error {
            return Err(e);
        }
        let graph_path = opts.memory.join("scene_graph.json");
        match std::fs::read_to_string(&graph_path) {
            Ok(json) => {
                if let Err(e) = io.graph.publish(StringMsg { data: json }) {
                    tracing::warn!("cannot publish the scene graph: {e}");
                }
            }
            Err(e) => tracing::warn!("no scene graph at {}: {e}", graph_path.display()),
        }
        done.push(RunTask {
            id: task.id.clone(),
            text: task.text.clone(),
            done: outcome.done,
            error: outcome.error.clone(),
        });
    }
    Ok(RunReport {
        tasks: done,
        refused: inbox.refused,
        cancelled_waiting: inbox.cancelled_waiting,
    })
}
