//! The daemon's long-term task loop (issue 17, DESIGN.md §1): for each task, plan -> for each
//! subtask { navigate to the target, observe (the wrist views) and update the memory and the
//! scene graph locally, ground the target again in the updated memory, act (pick up / place),
//! check the result with a fresh view } -> report, with no reset between tasks.
//!
//! A failing step is typed ([`StepError`]) and reported on the status stream; the loop tries
//! again what makes sense within `executive.*` bounds (a failed drive planned again from where
//! the base stopped, a pick that closed on nothing observed and planned again) and then gives
//! up on that task with the reason, never by panicking. The robot behind [`Robot`] may be the
//! simulated one or the real one; time is the robot's ([`clock`]).
//!
//! Not yet: relocalisation before the update (issue 13; the camera pose comes from the robot's
//! odometry and arm tf), the ROS 2 node around the loop (`dovsg run`), and observing while
//! holding an object before placing it (the wrist views are taken when the hand is empty and
//! after a place).

pub mod clock;
pub mod observe;

use crate::config::Config;
use crate::geometry::math::{Iso3d, Point3};
use crate::jobs::build::{FilterTotals, perceive};
use crate::jobs::grasp::{MemoryVoxels, map_from_link_base, plan_grasp_accepting};
use crate::jobs::locate::MemoryView;
use crate::jobs::models::Models;
use crate::jobs::plan::{GroundedSubtask, ground_plan};
use crate::jobs::update::{PosedFrame, commit_frames};
use crate::jobs::{JobError, StageTimes};
use crate::manipulation::{
    ArmModel, CollisionChecker, Grasp, HeldObject, IkSolver, MotionPlan, MotionPlanner,
    PlacePlanner, PlaceRelation, PlaceRequest, Segment, error::Stage,
};
use crate::navigation::{
    DriveError, Follower, NavError, NavGrid, Pose2, SearchLimits, drive, plan_path, select_goals,
};
use crate::perception::labels::LabelCounts;
use crate::planning::{Action, Plan, Planner, SpatialRelation, USER};
use crate::robot::{Robot, RobotError};
use crate::store::Store;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// One task as it arrived (`/dovsg/task`): an id for the status stream and the text.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Task {
    pub id: String,
    pub text: String,
}

/// Where the loop is (the `state` of a status event).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Waiting behind the current task (the daemon's queue).
    Queued,
    Planning,
    Navigating,
    Observing,
    Relocalising,
    Updating,
    Picking,
    Placing,
    Done,
    Failed,
}

/// One status event (`/dovsg/status`, one JSON per state change).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StatusEvent {
    pub task: String,
    pub state: State,
    /// Index of the subtask (from 0), absent while planning and at the end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub subtask: Option<usize>,
    pub detail: String,
    /// Seconds on the robot's clock.
    pub time_s: f64,
}

impl StatusEvent {
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Why a step failed. Each names what it could not do.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("the task does not plan: {0}")]
    Plan(#[from] crate::planning::PlanError),
    #[error("\"{phrase}\" is not in the memory ({reason})")]
    NotFound { phrase: String, reason: String },
    #[error("no way to object #{id}: {source}")]
    Navigation { id: u32, source: NavError },
    #[error("driving to object #{id}: {source}")]
    Drive { id: u32, source: DriveError },
    #[error(
        "no collision-free grasp of object #{id} from here ({candidates} candidates, \
         {removed_motion} with a grasp whose pick motion collides or has no IK)"
    )]
    NoGrasp {
        id: u32,
        candidates: usize,
        removed_motion: usize,
    },
    #[error("the pick motion of object #{id} fails: {source}")]
    PickMotion {
        id: u32,
        source: crate::manipulation::MotionError,
    },
    #[error("the gripper closed on nothing picking object #{id} (stopped at {gripper_rad:.3} rad)")]
    EmptyGripper { id: u32, gripper_rad: f64 },
    #[error("nothing is held to place as \"{phrase}\"")]
    NothingHeld { phrase: String },
    #[error("no free, reachable spot {relation} object #{target} from here")]
    NoPlace { target: u32, relation: &'static str },
    #[error("the place motion on object #{target} fails: {source}")]
    PlaceMotion {
        target: u32,
        source: crate::manipulation::MotionError,
    },
    #[error("planning the place on object #{target}: {source}")]
    PlacePlan {
        target: u32,
        source: crate::manipulation::PlaceError,
    },
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Job(Box<JobError>),
    #[error("no odometry from the base: where the robot stands is not known")]
    NoOdometry,
    #[error("cancelled")]
    Cancelled,
}

impl From<JobError> for StepError {
    fn from(e: JobError) -> Self {
        StepError::Job(Box::new(e))
    }
}

impl StepError {
    /// A short stable name of the failure, for counting (`eval --tasks`' breakdown).
    pub fn kind(&self) -> &'static str {
        match self {
            StepError::Plan(_) => "plan",
            StepError::NotFound { .. } => "not_found",
            StepError::Navigation { .. } => "navigation",
            StepError::Drive { .. } => "drive",
            StepError::NoGrasp { .. } => "no_grasp",
            StepError::PickMotion { .. } => "pick_motion",
            StepError::EmptyGripper { .. } => "empty_gripper",
            StepError::NothingHeld { .. } => "nothing_held",
            StepError::NoPlace { .. } => "no_place",
            StepError::PlaceMotion { .. } => "place_motion",
            StepError::PlacePlan { .. } => "place_plan",
            StepError::Robot(_) => "robot",
            StepError::Job(_) => "memory",
            StepError::NoOdometry => "no_odometry",
            StepError::Cancelled => "cancelled",
        }
    }
}

/// What became of one subtask.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubtaskOutcome {
    pub action: Action,
    pub object: String,
    pub relative_to: Option<String>,
    /// The memory object acted on (the target; for `place`, the receptacle).
    pub object_id: Option<u32>,
    pub ok: bool,
    /// Tries taken (1 when the first worked).
    pub attempts: usize,
    /// The failure kind and message when not ok.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<(String, String)>,
}

/// What became of one task.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TaskOutcome {
    pub task: Task,
    pub plan: Option<Plan>,
    pub subtasks: Vec<SubtaskOutcome>,
    /// Every subtask done (as the robot saw it: the eval judges from the truth).
    pub done: bool,
    /// The failure kind and message when not done.
    pub error: Option<(String, String)>,
    /// Memory versions committed by this task's observations.
    pub versions: Vec<u32>,
    /// Robot-clock seconds the task took.
    pub time_s: f64,
}

/// What the gripper holds, as the loop knows it.
struct Holding {
    /// The memory object picked (its id when picked), and the phrase that named it.
    id: u32,
    phrase: String,
    /// The grasp, map frame.
    grasp: Grasp,
    /// The object's voxel centres when it was picked (the memory forgets the object as soon
    /// as it is held).
    points: Vec<Point3>,
    /// The gripper's drive angle holding it.
    gripper_rad: f64,
}

/// The task loop over one memory folder.
pub struct Executive<'a> {
    config: &'a Config,
    memory: PathBuf,
    models: Models,
    arm: ArmModel,
    planner: Box<dyn Planner>,
    holding: Option<Holding>,
    /// The navigation grid's input from the keyframes (read once: keyframes come with the
    /// build and every version shares them).
    floor: Option<crate::navigation::MemoryView>,
    /// Perception tallies over the whole run.
    pub labels: LabelCounts,
    pub filters: FilterTotals,
}

/// Publishes status events (the ROS topic, stderr, a test's list).
pub type StatusSink<'s> = dyn FnMut(&StatusEvent) + 's;

impl<'a> Executive<'a> {
    /// The loop over the memory in `memory` (built by `map build`), with the configured
    /// planner; `offline` as for every memory command (hashed text features).
    pub fn new(config: &'a Config, memory: &Path, offline: bool) -> Result<Self, JobError> {
        let planner =
            crate::planning::planner_from_config(&config.planning, &|var| std::env::var(var).ok())
                .map_err(JobError::from)?;
        Ok(Self {
            config,
            memory: memory.to_path_buf(),
            models: Models::load(config, offline)?,
            arm: ArmModel::xarm6().map_err(JobError::from)?,
            planner,
            holding: None,
            floor: None,
            labels: LabelCounts::default(),
            filters: FilterTotals::default(),
        })
    }

    /// Whether the gripper holds something the loop picked.
    pub fn holding(&self) -> Option<u32> {
        self.holding.as_ref().map(|h| h.id)
    }

    /// Runs one task to its end on `robot`. `cancel` stops it between steps and inside a drive
    /// (the base is stopped, the arm goes to the ready pose).
    pub fn run_task<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        task: &Task,
        cancel: &AtomicBool,
        status: &mut StatusSink<'_>,
    ) -> TaskOutcome {
        self.run_task_with(robot, task, cancel, status, &mut |_, _, _| {})
    }

    /// [`Self::run_task`], with `after(robot, i, outcome)` called as each subtask ends (an
    /// evaluation judges it there from the simulator's truth).
    pub fn run_task_with<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        task: &Task,
        cancel: &AtomicBool,
        status: &mut StatusSink<'_>,
        after: &mut dyn FnMut(&mut R, usize, &SubtaskOutcome),
    ) -> TaskOutcome {
        let t0 = robot.now_s();
        let mut out = TaskOutcome {
            task: task.clone(),
            plan: None,
            subtasks: Vec::new(),
            done: false,
            error: None,
            versions: Vec::new(),
            time_s: 0.0,
        };
        let mut emit = |time_s: f64, state: State, subtask: Option<usize>, detail: String| {
            let e = StatusEvent {
                task: task.id.clone(),
                state,
                subtask,
                detail,
                time_s,
            };
            tracing::info!(target: "dovsg::status", "{}", e.to_json());
            status(&e);
        };
        emit(robot.now_s(), State::Planning, None, task.text.clone());
        let plan = match self.planner.plan(&task.text) {
            Ok(p) => p,
            Err(e) => {
                let e = StepError::from(e);
                out.error = Some((e.kind().to_string(), e.to_string()));
                emit(robot.now_s(), State::Failed, None, e.to_string());
                return out;
            }
        };
        out.plan = Some(plan.clone());
        for (i, s) in plan.subtasks.iter().enumerate() {
            let mut attempts = 0;
            let r = loop {
                attempts += 1;
                if cancel.load(Ordering::Relaxed) {
                    break Err((StepError::Cancelled, None));
                }
                let r = self.subtask(
                    robot,
                    &plan,
                    i,
                    cancel,
                    &mut out.versions,
                    &mut |t, st, d| emit(t, st, Some(i), d),
                );
                match r {
                    Err((StepError::EmptyGripper { .. }, _))
                        if attempts <= self.config.executive.max_pick_retries =>
                    {
                        continue;
                    }
                    r => break r,
                }
            };
            let (ok, id, error) = match r {
                Ok(id) => (true, id, None),
                Err((e, id)) => (false, id, Some((e.kind().to_string(), e.to_string()))),
            };
            let done = SubtaskOutcome {
                action: s.action,
                object: s.object.clone(),
                relative_to: s.relative_to.clone(),
                object_id: id,
                ok,
                attempts,
                error: error.clone(),
            };
            after(robot, i, &done);
            out.subtasks.push(done);
            if let Some(err) = error {
                if err.0 == "cancelled" {
                    self.to_safe_pose(robot);
                }
                emit(robot.now_s(), State::Failed, Some(i), err.1.clone());
                out.error = Some(err);
                out.time_s = robot.now_s() - t0;
                return out;
            }
        }
        out.done = true;
        out.time_s = robot.now_s() - t0;
        emit(
            robot.now_s(),
            State::Done,
            None,
            format!("{} subtasks", plan.subtasks.len()),
        );
        out
    }

    /// Empties the hand where the robot stands (the gripper opens, the arm goes to the ready
    /// pose) and forgets what it held: after a task given up while holding something.
    pub fn drop_held<R: Robot + ?Sized>(&mut self, robot: &mut R) {
        let (open, _) = self.arm.gripper_limits();
        if let Err(e) = robot.move_gripper(open) {
            tracing::error!("cannot open the gripper: {e}");
        }
        self.to_safe_pose(robot);
        self.holding = None;
    }

    /// Base stopped, arm to the ready pose (a cancel, a give-up). Failures are logged: the
    /// task is already over.
    fn to_safe_pose<R: Robot + ?Sized>(&self, robot: &mut R) {
        if let Err(e) = robot.command(crate::navigation::Twist::ZERO) {
            tracing::error!("cannot stop the base: {e}");
        }
        if let Err(e) = robot.move_arm(&[self.config.manipulation.ready_joints_rad]) {
            tracing::error!("cannot move the arm to the ready pose: {e}");
        }
    }

    /// The grounding of subtask `i` of `plan` in the memory as it is now.
    fn ground(&self, plan: &Plan, i: usize) -> Result<GroundedSubtask, StepError> {
        let view = MemoryView::load(&self.memory)?;
        let mut g = ground_plan(self.config, &view, &self.models, plan)?;
        Ok(if i < g.len() {
            g.swap_remove(i)
        } else {
            GroundedSubtask::default()
        })
    }

    /// One subtask. `Ok` carries the memory object acted on; `Err` the failure and, when it
    /// got that far, the object.
    fn subtask<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        plan: &Plan,
        i: usize,
        cancel: &AtomicBool,
        versions: &mut Vec<u32>,
        note: &mut Note<'_>,
    ) -> Result<Option<u32>, (StepError, Option<u32>)> {
        let s = &plan.subtasks[i];
        let not_found = |phrase: &str, g: &GroundedSubtask| StepError::NotFound {
            phrase: phrase.to_string(),
            reason: g
                .not_found
                .map_or("no grounding".to_string(), |r| format!("{r:?}")),
        };
        let none = |e: StepError| (e, None);
        match s.action {
            Action::Navigate if s.object == USER => Err(none(StepError::NotFound {
                phrase: USER.to_string(),
                reason: "the user's position is not known to the robot".to_string(),
            })),
            Action::Navigate => {
                let g = self.ground(plan, i).map_err(none)?;
                let id = g.object.ok_or_else(|| none(not_found(&s.object, &g)))?;
                let with = |e: StepError| (e, Some(id));
                // Going to pick this object up, or to put the held one on it: the goal must let
                // the arm do that.
                let next = plan.subtasks.get(i + 1);
                let check = match next {
                    Some(n) if n.action == Action::PickUp && n.object == s.object => {
                        GoalCheck::Pick
                    }
                    Some(n)
                        if n.action == Action::Place
                            && n.relative_to.as_deref() == Some(s.object.as_str())
                            && self.holding.is_some() =>
                    {
                        GoalCheck::Place(place_relation(n.relation))
                    }
                    _ => GoalCheck::None,
                };
                self.navigate(robot, id, g.relative_to, check, cancel, note)
                    .map_err(with)?;
                if self.holding.is_none() {
                    self.observe(robot, versions, note).map_err(with)?;
                }
                Ok(Some(id))
            }
            Action::PickUp => {
                let g = self.ground(plan, i).map_err(none)?;
                let id = g.object.ok_or_else(|| none(not_found(&s.object, &g)))?;
                let with = |e: StepError| (e, Some(id));
                match self.pick(robot, id, &s.object, note) {
                    Ok(()) => {}
                    Err(e @ StepError::EmptyGripper { .. }) => {
                        // Look again before the next try: the object may have been pushed.
                        self.observe(robot, versions, note).map_err(with)?;
                        return Err(with(e));
                    }
                    Err(e) => return Err(with(e)),
                }
                // The robot knows it holds the object: the memory forgets its old place now.
                if let Some(v) = self.forget_held(robot.now_s()).map_err(with)? {
                    versions.push(v);
                }
                Ok(Some(id))
            }
            Action::Place => {
                if self.holding.is_none() {
                    return Err(none(StepError::NothingHeld {
                        phrase: s.object.clone(),
                    }));
                }
                let g = self.ground(plan, i).map_err(none)?;
                let phrase = s.relative_to.clone().unwrap_or_default();
                let target = g.relative_to.ok_or_else(|| none(not_found(&phrase, &g)))?;
                let with = |e: StepError| (e, Some(target));
                let relation = place_relation(s.relation);
                self.place(robot, target, relation, note).map_err(with)?;
                // The fresh view: the object where it was put.
                self.observe(robot, versions, note).map_err(with)?;
                Ok(Some(target))
            }
        }
    }

    /// Drives beside object `id` (nearest the `reference` object when given), planning again
    /// to the goal from where the base stopped when a drive fails, up to
    /// `executive.max_replans`.
    fn navigate<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        id: u32,
        reference: Option<u32>,
        check: GoalCheck,
        cancel: &AtomicBool,
        note: &mut Note<'_>,
    ) -> Result<(), StepError> {
        let store = Store::open(&self.memory).map_err(JobError::from)?;
        let (map, _) = store.load(None).map_err(JobError::from)?;
        let mut view = match &self.floor {
            Some(v) => v.clone(),
            None => {
                let (v, _) = crate::jobs::navigate::floor_view(self.config, &store, &map)?;
                self.floor = Some(v.clone());
                v
            }
        };
        view.add_objects(map.objects.values());
        let nav = &self.config.navigation;
        let grid = NavGrid::build(&view.input(), nav)
            .map_err(|source| StepError::Navigation { id, source })?;
        let mem = MemoryVoxels::new(&map);
        let target = mem.points_of(id);
        let reference = reference.map(|r| mem.points_of(r));
        // The goal (checked for the arm's next step) is chosen once: a drive that fails is
        // planned again to it from where the base stopped. A plan that fails is final (the
        // same grid and start would fail the same way).
        let mut goal: Option<Pose2> = None;
        let mut tries = 0;
        loop {
            tries += 1;
            let last = tries > self.config.executive.max_replans;
            let at = base_pose(robot)?;
            let start = crate::jobs::navigate::nearest_free(&grid, at, START_SNAP_M).unwrap_or(at);
            note(
                robot.now_s(),
                State::Navigating,
                format!("to #{id} from ({:.2}, {:.2}), try {tries}", at.x, at.y),
            );
            let limits = SearchLimits::unlimited();
            let band = match check {
                GoalCheck::None => 0.0,
                _ => self.config.executive.pick_base_band_m,
            };
            let chosen =
                match goal {
                    Some(g) => Ok(g),
                    None => select_goals(&grid, start, target, reference, nav, &limits, band).map(
                        |goals| match check {
                            GoalCheck::None => goals[0].pose,
                            GoalCheck::Pick => self.workable_goal(&mem, id, None, &goals),
                            GoalCheck::Place(r) => self.workable_goal(&mem, id, Some(r), &goals),
                        },
                    ),
                };
            let path = chosen
                .and_then(|g| {
                    goal = Some(g);
                    plan_path(&grid, start, g, &limits)
                })
                .map_err(|source| StepError::Navigation { id, source })?;
            let mut follower = Follower::new(&path.waypoints, &nav.follower)
                .map_err(|source| StepError::Navigation { id, source })?;
            match drive(
                robot,
                at,
                &mut follower,
                &grid,
                &nav.follower,
                cancel,
                |_, _| {},
            ) {
                Ok(d) => {
                    tracing::debug!(
                        id,
                        x = d.final_pose.x,
                        y = d.final_pose.y,
                        time_s = d.time_s,
                        travelled_m = d.travelled_m,
                        "arrived"
                    );
                    return Ok(());
                }
                Err(DriveError::Cancelled { .. }) => return Err(StepError::Cancelled),
                Err(source) if last => return Err(StepError::Drive { id, source }),
                Err(e) => tracing::warn!("drive to #{id} failed, planning again: {e}"),
            }
        }
    }

    /// The first of `goals` (nearest first, at least `executive.pick_base_spacing_m` apart,
    /// at most `executive.pick_base_candidates` of them) from which the arm can do its next
    /// step on the memory: grasp `id` (and carry it off) when `place` is `None`, else put the
    /// held object on (in) `id`. The best goal when none can (the step will then say why).
    fn workable_goal(
        &self,
        mem: &MemoryVoxels,
        id: u32,
        place: Option<PlaceRelation>,
        goals: &[crate::navigation::Goal],
    ) -> Pose2 {
        let c = &self.config.executive;
        let best = goals[0].pose;
        if c.pick_base_candidates == 0 {
            return best;
        }
        // The memory as the arm's planners see it, built once for every candidate.
        let scene = match (place, self.holding.as_ref()) {
            (None, _) => PickScene::new(mem, id).map(|s| Prepared::Pick(Box::new(s))),
            (Some(r), Some(h)) => {
                PlaceScene::new(mem, id, h).map(|s| Prepared::Place(Box::new(s), r, h))
            }
            (Some(_), None) => return best,
        };
        let scene = match scene {
            Ok(s) => s,
            Err(e) => {
                tracing::debug!(id, "no arm scene for the goal check: {e}");
                return best;
            }
        };
        let ready = self.config.manipulation.ready_joints_rad;
        let mut tried: Vec<Pose2> = Vec::new();
        for g in goals {
            if tried.len() >= c.pick_base_candidates {
                break;
            }
            if tried
                .iter()
                .any(|t| t.distance(&g.pose) < c.pick_base_spacing_m)
            {
                continue;
            }
            tried.push(g.pose);
            let map_from_base = map_from_link_base(&g.pose, self.config);
            let works = match &scene {
                Prepared::Pick(s) => self
                    .pick_plan(s, &map_from_base, &ready)
                    .map(|(_, p)| p.is_some()),
                Prepared::Place(s, r, h) => self
                    .place_plan(s, h, *r, &map_from_base, &ready)
                    .map(|_| true),
            };
            match works {
                Ok(true) => {
                    tracing::debug!(
                        id,
                        x = g.pose.x,
                        y = g.pose.y,
                        tried = tried.len(),
                        place = place.is_some(),
                        "workable goal"
                    );
                    return g.pose;
                }
                Ok(false) => {}
                Err(e) => tracing::debug!(id, "no step from this goal: {e}"),
            }
        }
        tracing::debug!(
            id,
            tried = tried.len(),
            place = place.is_some(),
            "no workable goal: the best goal"
        );
        best
    }

    /// The wrist views from every observation posture (the robot cut out of each), applied
    /// to the memory as one update. A refused update (the views contradict the memory too
    /// much to be trusted) keeps the memory as it was and is reported, not fatal.
    fn observe<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        versions: &mut Vec<u32>,
        note: &mut Note<'_>,
    ) -> Result<(), StepError> {
        let c = self.config;
        let ready = c.manipulation.ready_joints_rad;
        let poses = observe::postures(&ready, &c.executive);
        note(
            robot.now_s(),
            State::Observing,
            format!("{} wrist views", poses.len()),
        );
        let radius = observe::self_filter_radius_m(c);
        let mut frames = Vec::with_capacity(poses.len());
        for q in &poses {
            robot.move_arm(&[*q])?;
            let mut f = robot.capture()?;
            let odom = base_pose(robot)?;
            let map_from_tcp =
                map_from_link_base(&odom, c) * self.arm.fk(q, crate::manipulation::Frame::Tcp);
            observe::cut_out_tool(&mut f, &map_from_tcp, radius);
            frames.push(f);
        }
        robot.move_arm(&[ready])?;
        note(
            robot.now_s(),
            State::Updating,
            "memory and scene graph".to_string(),
        );
        let _lock = crate::jobs::memory_folder::lock_for_writing(&self.memory)?;
        let mut store = Store::open(&self.memory).map_err(JobError::from)?;
        let (from, map, graph) = load_head(&store, &self.memory)?;
        let mut posed = Vec::with_capacity(frames.len());
        for frame in frames {
            let detections =
                perceive(&frame, &self.models, c, &mut self.labels, &mut self.filters)?;
            let map_from_camera = crate::jobs::update::pose_in_map(&map, &frame);
            posed.push(PosedFrame {
                frame,
                detections,
                map_from_camera,
            });
        }
        let committed = commit_frames(
            c,
            &mut store,
            &self.memory,
            (from, &map, &graph),
            &posed,
            "wrist views",
            serde_json::json!({"source": "executive"}),
            false,
            &mut StageTimes::default(),
        );
        match committed {
            Ok(done) => {
                let u = &done.report;
                note(
                    robot.now_s(),
                    State::Updating,
                    format!(
                        "version {}: removed {:?}, moved {:?}, added {:?}",
                        done.version, u.removed, u.reidentified, u.added
                    ),
                );
                versions.push(done.version);
                Ok(())
            }
            Err(JobError::Update(e)) => {
                note(
                    robot.now_s(),
                    State::Updating,
                    format!("update refused, memory kept: {e}"),
                );
                Ok(())
            }
            Err(e) => Err(e.into()),
        }
    }

    /// The memory without the held object (a new version): the robot carries it, so the place
    /// it stood is empty. `None` when the memory no longer has it.
    fn forget_held(&mut self, time_s: f64) -> Result<Option<u32>, StepError> {
        let Some(h) = &self.holding else {
            return Ok(None);
        };
        let _lock = crate::jobs::memory_folder::lock_for_writing(&self.memory)?;
        let mut store = Store::open(&self.memory).map_err(JobError::from)?;
        let (from, mut map, mut graph) = load_head(&store, &self.memory)?;
        if map.objects.remove(&h.id).is_none() {
            return Ok(None);
        }
        // What stood on it lost its support: those edges are recomputed, the rest kept.
        let children: std::collections::BTreeSet<u32> =
            graph.children_of(Some(h.id)).into_iter().collect();
        let keys = map.sorted_keys();
        graph.recompute(
            &map.graph_input(&keys),
            &children,
            map.voxel_size,
            &self.config.scene_graph,
        );
        let summary = serde_json::json!({
            "source": "executive",
            "picked": h.id,
            "phrase": h.phrase,
            "time_s": time_s,
        });
        let version = store
            .commit(
                crate::store::VersionKind::Update,
                Some(from),
                &map,
                &graph,
                "picked up",
                0,
                &summary.to_string(),
            )
            .map_err(JobError::from)?;
        crate::jobs::memory_folder::publish_scene_graph(
            &self.memory,
            &crate::memory::graph_json::SceneGraphJson::new(version, 0, &map, &graph),
        );
        Ok(Some(version))
    }

    /// The cheapest grasp of `id` from `map_from_base` whose whole pick motion (from joints
    /// `current`: pre-grasp, approach, close, lift, carry) is free on the memory, with that
    /// motion; the planner's report either way.
    fn pick_plan(
        &self,
        scene: &PickScene<'_>,
        map_from_base: &Iso3d,
        current: &crate::manipulation::Joints,
    ) -> Result<
        (
            crate::manipulation::GraspReport,
            Option<(Grasp, MotionPlan)>,
        ),
        StepError,
    > {
        let (mem, id) = (scene.mem, scene.id);
        let m = &self.config.manipulation;
        let ik = IkSolver::new(&self.arm, &m.ik, m.ready_joints_rad);
        let cc = CollisionChecker::new(&self.arm, &m.collision);
        let motion = MotionPlanner {
            ik: &ik,
            collision: &cc,
            config: &m.motion,
            carry: m.ready_joints_rad,
        };
        let points = mem.points_of(id);
        let (mut planned, mut last_error) = (None, None);
        let report = plan_grasp_accepting(
            self.config,
            &self.arm,
            mem,
            id,
            map_from_base,
            &mut |g: &Grasp| {
                let Ok(held) = HeldObject::new(points, mem.voxel_size_m, &g.candidate.map_from_tcp)
                else {
                    return false;
                };
                keep_motion(
                    motion.plan_pick(
                        current,
                        g,
                        map_from_base,
                        &scene.all,
                        &scene.without,
                        held.as_ref(),
                    ),
                    &mut planned,
                    &mut last_error,
                )
            },
        )
        .map_err(JobError::from)?;
        if let Some(e) = &last_error {
            tracing::debug!(
                id,
                removed = report.removed_motion,
                "pick motions that failed, the last: {e}"
            );
        }
        Ok(match (report.best.clone(), planned) {
            (Some(g), Some(p)) => (report, Some((g, p))),
            _ => (report, None),
        })
    }

    /// Picks object `id` from where the base stands: the grasp planned on the memory, the pick
    /// motion (pre-grasp, approach, close, lift, carry), and the gripper's word on whether it
    /// holds something.
    fn pick<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        id: u32,
        phrase: &str,
        note: &mut Note<'_>,
    ) -> Result<(), StepError> {
        let c = self.config;
        let m = &c.manipulation;
        note(robot.now_s(), State::Picking, format!("#{id}"));
        let store = Store::open(&self.memory).map_err(JobError::from)?;
        let (map, _) = store.load(None).map_err(JobError::from)?;
        let mem = MemoryVoxels::new(&map);
        let odom = base_pose(robot)?;
        let map_from_base = map_from_link_base(&odom, c);
        let current = robot.arm_joints()?;
        let scene = PickScene::new(&mem, id)?;
        let (report, planned) = self.pick_plan(&scene, &map_from_base, &current)?;
        let Some((grasp, plan)) = planned else {
            return Err(StepError::NoGrasp {
                id,
                candidates: report.candidates,
                removed_motion: report.removed_motion,
            });
        };
        let points = mem.points_of(id).to_vec();
        let (open, closed) = self.arm.gripper_limits();
        robot.move_gripper(open)?;
        let mut holding_at = None;
        for seg in &plan.segments {
            if seg.stage == Stage::Close {
                let reached = robot.move_gripper(closed)?;
                if (reached - closed).abs() <= c.executive.holding_margin_rad {
                    // Back out the way the hand came in (the approach, then the pre-grasp
                    // segment, both checked free), then to the ready pose.
                    robot.move_gripper(open)?;
                    let back: Vec<_> = plan
                        .segments
                        .iter()
                        .filter(|s| matches!(s.stage, Stage::PreGrasp | Stage::Grasp))
                        .flat_map(|s| s.waypoints.iter().copied())
                        .rev()
                        .collect();
                    robot.move_arm(&back)?;
                    robot.move_arm(&[m.ready_joints_rad])?;
                    return Err(StepError::EmptyGripper {
                        id,
                        gripper_rad: reached,
                    });
                }
                holding_at = Some(reached);
            } else {
                robot.move_arm(&seg.waypoints)?;
            }
        }
        let gripper_rad = holding_at.unwrap_or(closed);
        note(
            robot.now_s(),
            State::Picking,
            format!("holding #{id} (gripper at {gripper_rad:.3} rad)"),
        );
        self.holding = Some(Holding {
            id,
            phrase: phrase.to_string(),
            grasp,
            points,
            gripper_rad,
        });
        Ok(())
    }

    /// The place motion of the held object `h` on (in) `target` from `map_from_base`, joints
    /// `current`: the first Eq. 13 spot whose whole motion (to the release, open, retreat) is
    /// free on the memory.
    fn place_plan(
        &self,
        scene: &PlaceScene<'_>,
        h: &Holding,
        relation: PlaceRelation,
        map_from_base: &Iso3d,
        current: &crate::manipulation::Joints,
    ) -> Result<MotionPlan, StepError> {
        let (mem, target) = (scene.mem, scene.target);
        let m = &self.config.manipulation;
        let req = PlaceRequest {
            target: mem.points_of(target),
            held: &h.points,
            others: &scene.others,
            voxel_size_m: mem.voxel_size_m,
            relation,
            grasp_map_from_tcp: h.grasp.candidate.map_from_tcp,
        };
        let ik = IkSolver::new(&self.arm, &m.ik, m.ready_joints_rad);
        let cc = CollisionChecker::new(&self.arm, &m.collision);
        let planner = PlacePlanner {
            ik: &ik,
            collision: &cc,
            config: &m.place,
        };
        // Where the fingers stopped on the object (the driver's word), for the collision checks.
        let gripper_rad = h.gripper_rad;
        let held = HeldObject::new(&h.points, mem.voxel_size_m, &h.grasp.candidate.map_from_tcp)
            .map_err(|e| StepError::PlaceMotion {
                target,
                source: e.into(),
            })?;
        let motion = MotionPlanner {
            ik: &ik,
            collision: &cc,
            config: &m.motion,
            carry: m.ready_joints_rad,
        };
        let obstacles = &scene.without_held;
        let (mut planned, mut last_error) = (None, None);
        let report = planner
            .plan_accepting(
                &req,
                map_from_base,
                obstacles,
                gripper_rad,
                current,
                &mut |p| {
                    keep_motion(
                        motion.plan_place(
                            current,
                            p,
                            gripper_rad,
                            map_from_base,
                            obstacles,
                            held.as_ref(),
                        ),
                        &mut planned,
                        &mut last_error,
                    )
                },
            )
            .map_err(|source| StepError::PlacePlan { target, source })?;
        match (report.best.is_some(), planned, last_error) {
            (true, Some(plan), _) => Ok(plan),
            (_, _, Some(source)) => Err(StepError::PlaceMotion { target, source }),
            _ => Err(StepError::NoPlace {
                target,
                relation: relation.as_str(),
            }),
        }
    }

    /// Places the held object on (or in) object `target` from where the base stands (Eq. 13
    /// and the free-footprint search of `manipulation::place`), then opens and retreats.
    fn place<R: Robot + ?Sized>(
        &mut self,
        robot: &mut R,
        target: u32,
        relation: PlaceRelation,
        note: &mut Note<'_>,
    ) -> Result<(), StepError> {
        let c = self.config;
        let Some(h) = self.holding.as_ref() else {
            return Err(StepError::NothingHeld {
                phrase: String::new(),
            });
        };
        note(
            robot.now_s(),
            State::Placing,
            format!("#{} {} #{target}", h.id, relation.as_str()),
        );
        let store = Store::open(&self.memory).map_err(JobError::from)?;
        let (map, _) = store.load(None).map_err(JobError::from)?;
        let mem = MemoryVoxels::new(&map);
        let odom = base_pose(robot)?;
        let map_from_base: Iso3d = map_from_link_base(&odom, c);
        let current = robot.arm_joints()?;
        let scene = PlaceScene::new(&mem, target, h)?;
        let plan = self.place_plan(&scene, h, relation, &map_from_base, &current)?;
        let (open, _) = self.arm.gripper_limits();
        for seg in &plan.segments {
            run_segment(robot, seg, open)?;
        }
        self.holding = None;
        Ok(())
    }
}

/// The memory as the grasp and pick-motion planners see it, built once however many base
/// poses are tried: the object picked, the obstacles with every voxel and without its own.
struct PickScene<'m> {
    mem: &'m MemoryVoxels,
    id: u32,
    all: crate::manipulation::VoxelObstacles,
    without: crate::manipulation::VoxelObstacles,
}

impl<'m> PickScene<'m> {
    fn new(mem: &'m MemoryVoxels, id: u32) -> Result<Self, StepError> {
        Ok(Self {
            mem,
            id,
            all: mem.obstacles(&[]).map_err(pick_collision(id))?,
            without: mem.obstacles(&[id]).map_err(pick_collision(id))?,
        })
    }
}

/// The memory as the place planners see it, built once however many base poses are tried:
/// the receptacle, the obstacles without the held object (its voxels lie where it was
/// picked), and every voxel but the receptacle's and the held object's (the free-spot check).
struct PlaceScene<'m> {
    mem: &'m MemoryVoxels,
    target: u32,
    without_held: crate::manipulation::VoxelObstacles,
    others: Vec<Point3>,
}

impl<'m> PlaceScene<'m> {
    fn new(mem: &'m MemoryVoxels, target: u32, held: &Holding) -> Result<Self, StepError> {
        Ok(Self {
            mem,
            target,
            without_held: mem
                .obstacles(&[held.id])
                .map_err(|e| StepError::PlaceMotion {
                    target,
                    source: e.into(),
                })?,
            others: mem.points_except(&[target, held.id]),
        })
    }
}

/// What a goal check plans on.
enum Prepared<'m, 'h> {
    Pick(Box<PickScene<'m>>),
    Place(Box<PlaceScene<'m>>, PlaceRelation, &'h Holding),
}

/// A planner's accept hook for a whole motion: keeps the first that plans (and accepts its
/// candidate), else remembers the error for the report.
fn keep_motion<T, E>(r: Result<T, E>, kept: &mut Option<T>, last_error: &mut Option<E>) -> bool {
    match r {
        Ok(p) => {
            *kept = Some(p);
            true
        }
        Err(e) => {
            *last_error = Some(e);
            false
        }
    }
}

/// Where the base stands (its newest odometry), or a typed failure when none has come: an arm
/// motion planned from a guessed base pose would be planned in the wrong place.
fn base_pose<R: Robot + ?Sized>(robot: &mut R) -> Result<Pose2, StepError> {
    Ok(robot.odometry()?.ok_or(StepError::NoOdometry)?.pose)
}

/// What the goal of a navigation must allow the arm to do next.
#[derive(Clone, Copy, Debug, PartialEq)]
enum GoalCheck {
    None,
    Pick,
    Place(PlaceRelation),
}

/// The place relation a subtask's spatial word asks for.
fn place_relation(r: Option<SpatialRelation>) -> PlaceRelation {
    match r {
        Some(SpatialRelation::In) => PlaceRelation::Inside,
        _ => PlaceRelation::On,
    }
}

/// A status note from inside a subtask: robot time, state, detail.
type Note<'n> = dyn FnMut(f64, State, String) + 'n;

/// How far the base may start from the nearest free cell, metres (a camera pose or a stop
/// beside furniture can sit inside the inflated obstacles).
const START_SNAP_M: f64 = 0.5;

/// A place segment on the robot: the release opens the gripper, the others move the arm.
fn run_segment<R: Robot + ?Sized>(
    robot: &mut R,
    seg: &Segment,
    open: f64,
) -> Result<(), StepError> {
    if seg.stage == Stage::Release {
        robot.move_gripper(open)?;
    } else {
        robot.move_arm(&seg.waypoints)?;
    }
    Ok(())
}

fn pick_collision(id: u32) -> impl Fn(crate::manipulation::CollisionError) -> StepError {
    move |e| StepError::PickMotion {
        id,
        source: e.into(),
    }
}

/// The memory's head version, map and graph.
fn load_head(
    store: &Store,
    memory: &Path,
) -> Result<
    (
        u32,
        crate::memory::map::ObjectMap,
        crate::memory::scene_graph::SceneGraph,
    ),
    StepError,
> {
    let from = store.head().map_err(JobError::from)?.ok_or_else(|| {
        JobError::from(crate::store::StoreError::Empty {
            path: Store::file_in(memory),
        })
    })?;
    let (map, graph) = store.load(Some(from)).map_err(JobError::from)?;
    Ok((from, map, graph))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::RgbdFrame;
    use crate::manipulation::Joints;
    use crate::navigation::Twist;
    use crate::robot::{Base, Odometry};

    /// A robot whose base has sent no odometry yet.
    struct Silent;

    impl Base for Silent {
        fn now_s(&self) -> f64 {
            0.0
        }
        fn odometry(&mut self) -> Result<Option<Odometry>, RobotError> {
            Ok(None)
        }
        fn command(&mut self, _: Twist) -> Result<(), RobotError> {
            Ok(())
        }
        fn wait_until(&mut self, _: f64) -> Result<(), RobotError> {
            Ok(())
        }
    }

    impl Robot for Silent {
        fn arm_joints(&mut self) -> Result<Joints, RobotError> {
            Ok([0.0; 6])
        }
        fn move_arm(&mut self, _: &[Joints]) -> Result<(), RobotError> {
            Ok(())
        }
        fn gripper_rad(&mut self) -> Result<f64, RobotError> {
            Ok(0.0)
        }
        fn move_gripper(&mut self, t: f64) -> Result<f64, RobotError> {
            Ok(t)
        }
        fn capture(&mut self) -> Result<RgbdFrame, RobotError> {
            Err(RobotError::Sim("no camera".to_string()))
        }
    }

    #[test]
    fn no_odometry_is_a_typed_failure_not_a_pose_at_the_origin() {
        let e = base_pose(&mut Silent).expect_err("no odometry");
        assert_eq!(e.kind(), "no_odometry");
    }
}
