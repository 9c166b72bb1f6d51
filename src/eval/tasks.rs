//! `dovsg eval --tasks` (issue 17, the paper's Table II in simulation): per synthetic home, the
//! memory built from the scan, then one two-clause long-term task ("put the X on the Y, then
//! put the Z on the W") after each change level, carried out by the daemon's loop
//! ([`Executive`]) on the in-process [`SimRobot`], with no reset between tasks. The scene is
//! changed by "people" (`sim::change::apply_level` on the simulator's truth, including what
//! the robot moved) before each task; the memory learns of it only through the robot's views.
//!
//! Success is judged from the simulator's truth, never from the daemon's report:
//! - `navigate`: the arm's true `link_base` stopped within `navigation.arm_reach_m` (floor
//!   plane) of the true object's box, what the goal selection promises, give or take the
//!   follower's stop tolerance (`navigation.follower.goal_tolerance_m`);
//! - `pick_up`: the gripper holds the true object;
//! - `place`: the object rests on (its true parent is) the named receptacle, the hand empty;
//! - a task: both objects end on their receptacles.
//!
//! Objects are named by a class that is unique in the home (so "the keys" means one thing);
//! receptacles by their class, unique when the home has one (`target_ambiguous` says when it
//! has several: then any of them is what the words ask for).

use super::harness::{EvalOptions, run_seeds};
use crate::config::Config;
use crate::eval::score::ratio;
use crate::executive::{Executive, StatusEvent, Task, TaskOutcome};
use crate::geometry::math::Real;
use crate::jobs::synth::sim_config;
use crate::jobs::{JobError, Report};
use crate::planning::Action;
use crate::robot::sim_gripper::TrueWorld;
use crate::robot::{SimRobot, SimulatedBase};
use crate::sim::base::{SimBase, SimBaseConfig};
use crate::sim::change::apply_level;
use crate::sim::scene::{ObjectKind, Relation, Scene};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

/// The paper's Table II (real robot, LLM-judged): whole long-term tasks and each subtask kind.
pub const PAPER_WHOLE: f64 = 0.35;
pub const PAPER_PICK: f64 = 0.81;
pub const PAPER_PLACE: f64 = 0.87;
pub const PAPER_NAVIGATE: f64 = 0.94;

/// One clause: move `object` onto `target`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Clause {
    pub object_id: u32,
    pub object: String,
    /// Receptacle class; `targets` are the true ids of that class.
    pub target: String,
    pub targets: Vec<u32>,
    pub target_ambiguous: bool,
}

/// One subtask judged from the truth.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JudgedSubtask {
    pub action: Action,
    pub object: String,
    /// The daemon said it worked.
    pub reported_ok: bool,
    /// The truth says it worked.
    pub true_ok: bool,
}

/// One task in one home after one change level.
#[derive(Clone, Debug, Serialize)]
pub struct TaskResult {
    pub seed: u64,
    pub level: String,
    pub text: String,
    pub clauses: Vec<Clause>,
    /// Both objects on their receptacles in the truth.
    pub success: bool,
    pub subtasks: Vec<JudgedSubtask>,
    /// The daemon's own outcome.
    pub reported_done: bool,
    pub error: Option<(String, String)>,
    /// Robot-clock seconds.
    pub time_s: f64,
    /// Memory versions the task's observations committed.
    pub versions: usize,
}

/// Success rates of one group of tasks (rates in [0, 1]; 0 for an empty group).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Rates {
    pub tasks: usize,
    pub whole_task_success: f64,
    pub navigate: f64,
    pub pick_up: f64,
    pub place: f64,
    /// Subtasks where the daemon's report agrees with the truth.
    pub report_agrees: f64,
}

/// The measurement (`--json-out`).
#[derive(Clone, Debug, Serialize)]
pub struct TaskEvalReport {
    pub noise: String,
    pub whole_task_success: f64,
    pub subtasks: BTreeMap<String, f64>,
    pub per_level: BTreeMap<String, Rates>,
    pub all: Rates,
    /// Seeds where no task could be drawn for a level (too few objects), `seed:level`.
    pub skipped: Vec<String>,
    /// Failed tasks: `{seed, level, text, error kind, message}`.
    pub failures: Vec<serde_json::Value>,
    /// Failures by the step that failed first (the daemon's error kind, or `judged:<action>`
    /// when the daemon reported success and the truth disagrees).
    pub failure_breakdown: BTreeMap<String, usize>,
    pub tasks: Vec<TaskResult>,
}

fn rates(tasks: &[&TaskResult]) -> Rates {
    let subs: Vec<&JudgedSubtask> = tasks.iter().flat_map(|t| t.subtasks.iter()).collect();
    let kind = |a: Action| {
        let of: Vec<&&JudgedSubtask> = subs.iter().filter(|s| s.action == a).collect();
        ratio(of.iter().filter(|s| s.true_ok).count(), of.len()) as f64
    };
    Rates {
        tasks: tasks.len(),
        whole_task_success: ratio(tasks.iter().filter(|t| t.success).count(), tasks.len()) as f64,
        navigate: kind(Action::Navigate),
        pick_up: kind(Action::PickUp),
        place: kind(Action::Place),
        report_agrees: ratio(
            subs.iter().filter(|s| s.reported_ok == s.true_ok).count(),
            subs.len(),
        ) as f64,
    }
}

/// Draws the task after a change: two small objects of classes unique in the home, visible
/// and not hidden, that fit the gripper's opening, each to a receptacle (furniture with a top)
/// of a class other than its support's.
fn draw_task(scene: &Scene, config: &Config, rng: &mut ChaCha8Rng) -> Option<Vec<Clause>> {
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for o in &scene.objects {
        *count.entry(o.class.as_str()).or_default() += 1;
    }
    let world = TrueWorld::new(scene);
    let max_w = config.manipulation.grasp.max_opening_m as Real;
    let mut small: Vec<&crate::sim::scene::Object> = scene
        .objects
        .iter()
        .filter(|o| {
            o.kind == ObjectKind::Small
                && o.visible
                && !o.hidden
                && count.get(o.class.as_str()) == Some(&1)
                && world.min_horizontal_width(o.id).is_some_and(|w| w <= max_w)
        })
        .collect();
    small.shuffle(rng);
    let mut receptacles: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| {
            o.kind == ObjectKind::Furniture
                && o.surfaces
                    .iter()
                    .any(|s| s.relation == Relation::On && !s.front)
        })
        .map(|o| o.class.as_str())
        .collect();
    receptacles.sort_unstable();
    receptacles.dedup();
    let mut clauses = Vec::new();
    for o in small.into_iter().take(2) {
        let parent_class = o
            .parent
            .and_then(|p| scene.object(p))
            .map(|p| p.class.as_str());
        let mut options: Vec<&str> = receptacles
            .iter()
            .copied()
            .filter(|c| Some(*c) != parent_class)
            .collect();
        options.shuffle(rng);
        let target = options.first()?;
        let targets: Vec<u32> = scene
            .objects
            .iter()
            .filter(|t| t.class == *target)
            .map(|t| t.id)
            .collect();
        clauses.push(Clause {
            object_id: o.id,
            object: o.class.clone(),
            target: target.to_string(),
            target_ambiguous: targets.len() > 1,
            targets,
        });
    }
    (clauses.len() == 2).then_some(clauses)
}

fn task_text(clauses: &[Clause]) -> String {
    clauses
        .iter()
        .map(|c| format!("put the {} on the {}", c.object, c.target))
        .collect::<Vec<_>>()
        .join(", then ")
}

/// Distance in the floor plane from (x, y) to object `id`'s true box, metres.
fn floor_distance(scene: &Scene, id: u32, x: f64, y: f64) -> Option<Real> {
    let (lo, hi) = scene.object(id)?.aabb();
    let (x, y) = (x as Real, y as Real);
    let dx = (lo.x - x).max(x - hi.x).max(0.0);
    let dy = (lo.y - y).max(y - hi.y).max(0.0);
    Some(dx.hypot(dy))
}

/// Judges subtask `i` (just finished) of a task made of `clauses` in the truth now.
fn judge(
    robot: &SimRobot,
    config: &Config,
    clauses: &[Clause],
    action: Action,
    object: &str,
) -> bool {
    let scene = robot.truth();
    let clause_of_object = clauses.iter().find(|c| c.object == object);
    match action {
        Action::Navigate => {
            let nav = &config.navigation;
            let base = robot.true_base();
            let arm = (
                base.x + nav.arm_base_offset_m * base.yaw.cos(),
                base.y + nav.arm_base_offset_m * base.yaw.sin(),
            );
            let ids: Vec<u32> = match clause_of_object {
                Some(c) => vec![c.object_id],
                None => clauses
                    .iter()
                    .find(|c| c.target == object)
                    .map(|c| c.targets.clone())
                    .unwrap_or_default(),
            };
            ids.iter().any(|&id| {
                floor_distance(scene, id, arm.0, arm.1).is_some_and(|d| {
                    f64::from(d) <= nav.arm_reach_m + nav.follower.goal_tolerance_m
                })
            })
        }
        Action::PickUp => clause_of_object.is_some_and(|c| robot.held() == Some(c.object_id)),
        Action::Place => {
            clause_of_object.is_some_and(|c| on_target(scene, c) && robot.held().is_none())
        }
    }
}

fn on_target(scene: &Scene, c: &Clause) -> bool {
    scene.object(c.object_id).is_some_and(|o| {
        o.parent.is_some_and(|p| c.targets.contains(&p)) && o.relation == Some(Relation::On)
    })
}

/// One home: scan, build, then a task after each change level.
fn evaluate_seed(
    config: &Config,
    opts: &EvalOptions,
    seed: u64,
) -> Result<(Vec<TaskResult>, Vec<String>), JobError> {
    let dir = opts.work.join(format!("tasks-seed-{seed}"));
    let home = super::harness::scanned_home(
        config,
        &dir,
        seed,
        opts.frames,
        opts.noise,
        opts.offline,
        opts.quiet,
    )?;
    let (memory, scene) = (home.memory, home.scene);
    let start = crate::jobs::sim_robot::scan_end_pose(config, seed)?;
    let defaults = SimBaseConfig::default();
    let odom_scale = if opts.noise.pose { 1.0 } else { 0.0 };
    let base = SimBase::new(
        start,
        SimBaseConfig {
            odom_noise_xy_per_sqrt_m: defaults.odom_noise_xy_per_sqrt_m * odom_scale,
            odom_noise_yaw_per_sqrt_rad: defaults.odom_noise_yaw_per_sqrt_rad * odom_scale,
            seed,
            ..defaults
        },
    );
    let mut robot = SimRobot::new(config, scene, SimulatedBase::new(base), opts.noise)
        .map_err(JobError::Robot)?;
    let mut exec = Executive::new(config, &memory, opts.offline)?;
    let sim_cfg = sim_config(config, opts.frames);
    // Separate from the recording's streams: the people's changes of this evaluation.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a5c_5eed);
    let cancel = AtomicBool::new(false);
    let (mut results, mut skipped) = (Vec::new(), Vec::new());
    for (k, &level) in opts.levels.iter().enumerate() {
        let changed = match apply_level(robot.truth(), level, &sim_cfg, &mut rng) {
            Ok(c) => c.scene,
            Err(e) => {
                tracing::warn!(seed, level = level.name(), "no change applied: {e}");
                skipped.push(format!("{seed}:{}", level.name()));
                continue;
            }
        };
        robot.set_scene(changed).map_err(JobError::Robot)?;
        let Some(clauses) = draw_task(robot.truth(), config, &mut rng) else {
            skipped.push(format!("{seed}:{}", level.name()));
            continue;
        };
        let task = Task {
            id: format!("seed{seed}-{k}-{}", level.name()),
            text: task_text(&clauses),
        };
        let mut judged = Vec::new();
        let outcome: TaskOutcome = exec.run_task_with(
            &mut robot,
            &task,
            &cancel,
            &mut |_e: &StatusEvent| {},
            &mut |robot: &mut SimRobot, _i, s| {
                judged.push(JudgedSubtask {
                    action: s.action,
                    object: s.object.clone(),
                    reported_ok: s.ok,
                    true_ok: judge(robot, config, &clauses, s.action, &s.object),
                });
            },
        );
        // The planner's subtasks the loop never reached count as failed.
        if let Some(plan) = &outcome.plan {
            for s in plan.subtasks.iter().skip(judged.len()) {
                judged.push(JudgedSubtask {
                    action: s.action,
                    object: s.object.clone(),
                    reported_ok: false,
                    true_ok: false,
                });
            }
        }
        let success = clauses.iter().all(|c| on_target(robot.truth(), c));
        tracing::info!(seed, level = level.name(), success, task = %task.text, "task judged");
        // A task given up while holding: the hand is emptied where it stands (a person takes
        // the object), so the next task starts with an empty hand, as the daemon assumes.
        if robot.held().is_some() {
            exec.drop_held(&mut robot);
        }
        results.push(TaskResult {
            seed,
            level: level.name().to_string(),
            text: task.text.clone(),
            clauses,
            success,
            subtasks: judged,
            reported_done: outcome.done,
            error: outcome.error.clone(),
            time_s: outcome.time_s,
            versions: outcome.versions.len(),
        });
    }
    Ok((results, skipped))
}

/// Runs the measurement over all seeds.
pub fn evaluate_tasks(config: &Config, opts: &EvalOptions) -> Result<TaskEvalReport, JobError> {
    let per_seed = run_seeds(opts, |seed| evaluate_seed(config, opts, seed))?;
    let mut tasks = Vec::new();
    let mut skipped = Vec::new();
    for (t, s) in per_seed {
        tasks.extend(t);
        skipped.extend(s);
    }
    let all_refs: Vec<&TaskResult> = tasks.iter().collect();
    let all = rates(&all_refs);
    let mut per_level = BTreeMap::new();
    for level in &opts.levels {
        let of: Vec<&TaskResult> = tasks.iter().filter(|t| t.level == level.name()).collect();
        per_level.insert(level.name().to_string(), rates(&of));
    }
    let mut failures = Vec::new();
    let mut failure_breakdown: BTreeMap<String, usize> = BTreeMap::new();
    for t in tasks.iter().filter(|t| !t.success) {
        let kind = match (&t.error, t.subtasks.iter().find(|s| !s.true_ok)) {
            (Some((k, _)), _) => k.clone(),
            (None, Some(s)) => format!("judged:{}", s.action.as_str()),
            (None, None) => "judged:task".to_string(),
        };
        *failure_breakdown.entry(kind.clone()).or_default() += 1;
        failures.push(serde_json::json!({
            "seed": t.seed,
            "level": t.level,
            "text": t.text,
            "kind": kind,
            "message": t.error.as_ref().map(|e| e.1.clone()),
        }));
    }
    let report = TaskEvalReport {
        noise: super::harness::noise_name(&opts.noise),
        whole_task_success: all.whole_task_success,
        subtasks: BTreeMap::from([
            ("navigate".to_string(), all.navigate),
            ("pick_up".to_string(), all.pick_up),
            ("place".to_string(), all.place),
        ]),
        per_level,
        all,
        skipped,
        failures,
        failure_breakdown,
        tasks,
    };
    super::harness::write_json_out(opts.json_out.as_deref(), &report)?;
    Ok(report)
}

impl Report for TaskEvalReport {
    fn text(&self) -> String {
        let pct = |x: f64| format!("{:5.1} %", 100.0 * x);
        let mut out = format!(
            "long-term tasks through the daemon's loop on the simulated robot, judged from the truth (noise {})\n",
            self.noise
        );
        out += &format!(
            "{:<12} {:>5} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            "level", "tasks", "whole", "navigate", "pick_up", "place", "agrees"
        );
        let mut row = |name: &str, r: &Rates| {
            out += &format!(
                "{:<12} {:>5} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
                name,
                r.tasks,
                pct(r.whole_task_success),
                pct(r.navigate),
                pct(r.pick_up),
                pct(r.place),
                pct(r.report_agrees)
            );
        };
        for (name, r) in &self.per_level {
            row(name, r);
        }
        row("all", &self.all);
        out += &format!(
            "{:<12} {:>5} {:>9} {:>9} {:>9} {:>9}\n",
            "paper (II)",
            "",
            pct(PAPER_WHOLE),
            pct(PAPER_NAVIGATE),
            pct(PAPER_PICK),
            pct(PAPER_PLACE)
        );
        if !self.skipped.is_empty() {
            out += &format!("no task drawn: {}\n", self.skipped.join(", "));
        }
        if !self.failure_breakdown.is_empty() {
            out += "failed tasks by first failing step:\n";
            for (k, n) in &self.failure_breakdown {
                out += &format!("  {k}: {n}\n");
            }
        }
        for t in self.tasks.iter().filter(|t| !t.success) {
            out += &format!(
                "  seed {} {}: \"{}\": {}\n",
                t.seed,
                t.level,
                t.text,
                t.error
                    .as_ref()
                    .map_or("reported done, the truth disagrees".to_string(), |e| e
                        .1
                        .clone())
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tasks_name_unique_small_objects_and_other_receptacles() {
        let config = Config::default();
        let scene = crate::sim::generate::generate_home(1, &config.sim).expect("home 1");
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let clauses = draw_task(&scene, &config, &mut rng).expect("home 1 has a task");
        assert_eq!(clauses.len(), 2);
        assert_ne!(clauses[0].object_id, clauses[1].object_id);
        for c in &clauses {
            let o = scene.object(c.object_id).expect("drawn from the scene");
            assert_eq!(o.kind, ObjectKind::Small);
            assert_eq!(
                scene.objects.iter().filter(|x| x.class == o.class).count(),
                1,
                "{} is not unique",
                o.class
            );
            let parent = o
                .parent
                .and_then(|p| scene.object(p))
                .map(|p| p.class.clone());
            assert_ne!(parent.as_deref(), Some(c.target.as_str()));
            assert!(!c.targets.is_empty());
            // Not yet on its target: the task asks for a change.
            assert!(!on_target(&scene, c));
        }
        let text = task_text(&clauses);
        assert!(
            text.starts_with("put the ") && text.contains(", then put the "),
            "{text}"
        );
    }
}
