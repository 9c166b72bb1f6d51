//! `dovsg grasp` and `dovsg place`: a grasp of an object of the memory, or a place on one
//! (Eq. 13), planned for the xArm6 with the base at the navigation goal beside the object
//! (or a given base pose), with what each filter removed (issue 16 "Interfaces").
//!
//! Objects are named by class ("the pen" is class `pen`); phrase grounding comes later.

use super::arm::pose_text;
use super::{JobError, Report};
use crate::config::Config;
use crate::geometry::GeometryError;
use crate::geometry::math::{Iso3d, Point3, Real};
use crate::geometry::normals::estimate_normals;
use crate::manipulation::grasp::gripper_for_width;
use crate::manipulation::{
    ArmModel, CollisionChecker, CollisionError, Grasp, GraspError, GraspKind, GraspPlanner,
    GraspReport, IkSolver, ObjectCloud, PlaceError, PlacePlanner, PlaceRelation, PlaceReport,
    PlaceRequest, PoseXyzw, VoxelObstacles,
};
use crate::memory::map::ObjectMap;
use crate::navigation::{GridInput, NavError, NavGrid, Pose2, SearchLimits, select_goal};
use crate::store::{KeyframeRecord, Store};
use serde::Serialize;
use std::path::PathBuf;

/// Why a grasp or place job failed.
#[derive(Debug, thiserror::Error)]
pub enum GraspJobError {
    /// No object of the memory has the class the phrase names (bad input, exit 2).
    #[error("no object of class `{class}` in the memory (classes: {known})")]
    NoObject { class: String, known: String },
    /// The memory has no keyframe to start the navigation goal search from.
    #[error("the memory has no keyframe pose to start from; give --base")]
    NoStart,
    #[error("no base pose beside object #{id}: {reason}; give --base")]
    Navigation { id: u32, reason: NavError },
    #[error("normals of object #{id}: {reason}")]
    Normals { id: u32, reason: GeometryError },
    #[error(transparent)]
    Grasp(#[from] GraspError),
    #[error(transparent)]
    Place(#[from] PlaceError),
    #[error(transparent)]
    Collision(#[from] CollisionError),
    /// The held object has no grasp, so there is nothing to carry to the place.
    #[error("no grasp of the held object #{id} ({class}): nothing to place")]
    NothingHeld { id: u32, class: String },
}

impl GraspJobError {
    /// Errors caused by the arguments (exit 2).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, GraspJobError::NoObject { .. })
    }
}

impl From<GraspJobError> for JobError {
    fn from(e: GraspJobError) -> Self {
        JobError::Grasp(e)
    }
}

/// What `grasp` is asked.
#[derive(Clone, Debug)]
pub struct GraspOptions {
    pub memory: PathBuf,
    /// The object: a class name, with an optional leading article ("the pen").
    pub object: String,
    /// The base pose in `map`; default: the navigation goal beside the object.
    pub base: Option<Pose2>,
}

/// What `place` is asked.
#[derive(Clone, Debug)]
pub struct PlaceOptions {
    pub memory: PathBuf,
    /// The target (class name): what the held object goes on or into.
    pub on: String,
    /// The held object (class name); it is grasped from the navigation goal beside it.
    pub holding: String,
    /// The base pose at the place; default: the navigation goal beside the target.
    pub base: Option<Pose2>,
    pub relation: PlaceRelation,
}

/// The class a phrase names: lower case, without a leading article.
pub fn class_of_phrase(phrase: &str) -> String {
    let p = phrase.trim().to_lowercase();
    for article in ["the ", "a ", "an "] {
        if let Some(rest) = p.strip_prefix(article) {
            return rest.trim().to_string();
        }
    }
    p
}

/// The memory's voxel centres by object (ids ascending) in one array, as the collision
/// checker takes them.
pub struct MemoryVoxels {
    pub voxel_size_m: Real,
    pub points: Vec<Point3>,
    /// `(id, class, start, end)`: object `id` owns `points[start..end]`.
    pub objects: Vec<(u32, String, usize, usize)>,
}

impl MemoryVoxels {
    pub fn new(map: &ObjectMap) -> Self {
        let mut points = Vec::new();
        let mut objects = Vec::new();
        for (id, o) in &map.objects {
            let start = points.len();
            points.extend(o.centres(map.voxel_size));
            objects.push((*id, o.class.clone(), start, points.len()));
        }
        Self {
            voxel_size_m: map.voxel_size,
            points,
            objects,
        }
    }

    /// Index range of object `id`'s voxels.
    pub fn range_of(&self, id: u32) -> Option<std::ops::Range<usize>> {
        self.objects
            .iter()
            .find(|o| o.0 == id)
            .map(|&(_, _, a, b)| a..b)
    }

    /// Object `id`'s voxel centres (none for an id the memory does not hold).
    pub fn points_of(&self, id: u32) -> &[Point3] {
        self.range_of(id).map_or(&[], |r| &self.points[r])
    }

    /// Every voxel centre but those of the objects `except`.
    pub fn points_except(&self, except: &[u32]) -> Vec<Point3> {
        self.objects
            .iter()
            .filter(|o| !except.contains(&o.0))
            .flat_map(|&(_, _, a, b)| self.points[a..b].iter().copied())
            .collect()
    }

    /// The object of the class `phrase` names with the most voxels (lowest id on ties).
    pub fn find(&self, phrase: &str) -> Result<u32, GraspJobError> {
        let class = class_of_phrase(phrase);
        self.objects
            .iter()
            .filter(|o| o.1 == class)
            .max_by(|a, b| (a.3 - a.2).cmp(&(b.3 - b.2)).then(b.0.cmp(&a.0)))
            .map(|o| o.0)
            .ok_or_else(|| {
                let mut known: Vec<&str> = self.objects.iter().map(|o| o.1.as_str()).collect();
                known.sort_unstable();
                known.dedup();
                GraspJobError::NoObject {
                    class,
                    known: known.join(", "),
                }
            })
    }

    /// Obstacles: every voxel but those of `except` (object ids).
    pub fn obstacles(&self, except: &[u32]) -> Result<VoxelObstacles, CollisionError> {
        let skip: Vec<usize> = except
            .iter()
            .filter_map(|id| self.range_of(*id))
            .flatten()
            .collect();
        VoxelObstacles::new(&self.points, self.voxel_size_m, &skip)
    }

    /// The navigation grid of the memory. The known area is the rectangle around the voxels
    /// and the keyframes' camera positions (floor points on a lattice of half a cell): the keyframes'
    /// floor back-projection is the navigation command's.
    pub fn nav_grid(
        &self,
        config: &Config,
        keyframes: &[KeyframeRecord],
    ) -> Result<NavGrid, NavError> {
        let (mut lo, mut hi) = ([Real::MAX; 2], [Real::MIN; 2]);
        let cams = keyframes
            .iter()
            .map(|k| Point3::from(k.map_from_camera.translation.vector));
        for p in self.points.iter().copied().chain(cams) {
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
        }
        let mut floor = Vec::new();
        // Finer than the grid's cells, so no cell between two lattice rows stays unknown.
        let step: Real = 0.5 * config.navigation.cell_size_m as Real;
        if lo[0] <= hi[0] {
            let (nx, ny) = (
                ((hi[0] - lo[0]) / step) as usize,
                ((hi[1] - lo[1]) / step) as usize,
            );
            for i in 0..=nx {
                for j in 0..=ny {
                    floor.push(Point3::new(
                        lo[0] + i as Real * step,
                        lo[1] + j as Real * step,
                        0.0,
                    ));
                }
            }
        }
        NavGrid::build(
            &GridInput {
                object_voxels: &self.points,
                voxel_size_m: self.voxel_size_m as f64,
                observed_points: &floor,
            },
            &config.navigation,
        )
    }
}

/// The arm's `link_base` in `map` for a base pose: `arm_base_offset_m` ahead of the base
/// centre, `arm_mount_height_m` above the floor, axes along the base's.
pub fn map_from_link_base(base: &Pose2, config: &Config) -> Iso3d {
    crate::robot::map_from_link_base(
        base,
        config.navigation.arm_base_offset_m,
        config.manipulation.arm_mount_height_m,
    )
}

/// A start for the goal search: the first keyframe whose floor position is free, else the
/// free cell nearest the first keyframe (the camera may pass closer to furniture than the
/// base's inflation radius).
pub fn start_pose(grid: &NavGrid, keyframes: &[KeyframeRecord]) -> Option<Pose2> {
    let xy = |k: &KeyframeRecord| {
        let t = k.map_from_camera.translation.vector;
        (t.x as f64, t.y as f64)
    };
    if let Some(p) = keyframes
        .iter()
        .map(xy)
        .find(|&(x, y)| grid.is_free_at_point(x, y))
    {
        return Some(Pose2::new(p.0, p.1, 0.0));
    }
    let (x0, y0) = keyframes.first().map(xy)?;
    super::navigate::nearest_free(grid, Pose2::new(x0, y0, 0.0), f64::INFINITY)
}

/// The navigation goal beside object `id` from `start` (DESIGN.md §5).
pub fn base_beside(
    mem: &MemoryVoxels,
    grid: &NavGrid,
    start: Pose2,
    id: u32,
    config: &Config,
) -> Result<Pose2, GraspJobError> {
    select_goal(
        grid,
        start,
        mem.points_of(id),
        None,
        &config.navigation,
        &SearchLimits::unlimited(),
    )
    .map(|g| g.pose)
    .map_err(|reason| GraspJobError::Navigation { id, reason })
}

/// Plans a grasp of object `id` with the arm's base at `map_from_base` (every other voxel of
/// the memory an obstacle).
pub fn plan_grasp_of(
    config: &Config,
    arm: &ArmModel,
    mem: &MemoryVoxels,
    id: u32,
    map_from_base: &Iso3d,
) -> Result<GraspReport, GraspJobError> {
    plan_grasp_accepting(config, arm, mem, id, map_from_base, &mut |_| true)
}

/// [`plan_grasp_of`], keeping only a grasp `accept` takes (see
/// [`GraspPlanner::plan_accepting`]).
pub fn plan_grasp_accepting(
    config: &Config,
    arm: &ArmModel,
    mem: &MemoryVoxels,
    id: u32,
    map_from_base: &Iso3d,
    accept: &mut dyn FnMut(&crate::manipulation::Grasp) -> bool,
) -> Result<GraspReport, GraspJobError> {
    let points = mem.points_of(id);
    let normals = estimate_normals(points, &config.normals)
        .map_err(|reason| GraspJobError::Normals { id, reason })?;
    let m = &config.manipulation;
    let ik = IkSolver::new(arm, &m.ik, m.ready_joints_rad);
    let cc = CollisionChecker::new(arm, &m.collision);
    let planner = GraspPlanner {
        ik: &ik,
        collision: &cc,
        config: &m.grasp,
        ready: m.ready_joints_rad,
    };
    let obstacles = mem.obstacles(&[id])?;
    let object = ObjectCloud {
        points,
        normals: &normals,
        voxel_size_m: mem.voxel_size_m,
    };
    Ok(planner.plan_accepting(&object, &obstacles, map_from_base, &[], accept)?)
}

/// An object as the reports name it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectRef {
    pub id: u32,
    pub class: String,
    pub voxels: usize,
}

/// The base pose used and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BaseRef {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// `navigation_goal` or `given`.
    pub source: &'static str,
    /// The arm's `link_base` in `map`.
    pub map_from_link_base: PoseXyzw,
}

/// A grasp as printed: the tool pose (`link_tcp`) in `map` and in `link_base`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspOut {
    pub kind: &'static str,
    pub cost: f64,
    pub width_m: f64,
    pub joints: Vec<f64>,
    pub pose_map: PoseXyzw,
    pub pose_link_base: PoseXyzw,
}

/// How many candidates each filter removed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspFilters {
    pub candidates: usize,
    pub removed_opening: usize,
    /// The pads would not meet the object squarely (it would turn or slide in the grasp).
    pub removed_slip: usize,
    /// Tried cheapest first up to the winner; the filters below count among these.
    pub tried: usize,
    pub removed_ik: usize,
    pub removed_collision: usize,
    /// The open gripper would touch the object itself.
    pub removed_object: usize,
    /// Closing would touch the map.
    pub removed_closing: usize,
}

/// `dovsg grasp` (JSON with `--json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspOutput {
    pub object: ObjectRef,
    pub base: BaseRef,
    /// `null` when no candidate survives the filters.
    pub grasp: Option<GraspOut>,
    pub filters: GraspFilters,
}

/// A place as printed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlaceOut {
    pub relation: &'static str,
    pub joints: Vec<f64>,
    pub pose_map: PoseXyzw,
    pub pose_link_base: PoseXyzw,
    /// Where the held object's bottom centre is released, `map`.
    pub release_bottom: [f64; 3],
    /// Eq. 13's (x_m, y_m, z_max) of the target.
    pub eq13_anchor: [f64; 3],
    pub support_z_m: f64,
    /// The gripper drive angle holding the object, rad.
    pub gripper_rad: f64,
}

/// How many spots each filter removed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlaceFilters {
    pub spots_not_free: usize,
    /// Free spots beyond the arm's reach probed towards the anchor (no IK tried).
    pub removed_reach: usize,
    pub removed_ik: usize,
    pub removed_collision: usize,
}

/// `dovsg place` (JSON with `--json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlaceOutput {
    pub target: ObjectRef,
    pub held: ObjectRef,
    /// The base at the pick (navigation goal beside the held object) and its grasp.
    pub pick_base: BaseRef,
    pub pick: GraspOut,
    pub base: BaseRef,
    /// `null` when no spot survives the filters.
    pub place: Option<PlaceOut>,
    pub filters: PlaceFilters,
}

fn kind_name(k: GraspKind) -> &'static str {
    match k {
        GraspKind::TopDown => "top_down",
        GraspKind::Side => "side",
        GraspKind::Antipodal => "antipodal",
        GraspKind::External => "external",
    }
}

fn grasp_out(g: &Grasp) -> GraspOut {
    GraspOut {
        kind: kind_name(g.candidate.kind),
        cost: g.cost,
        width_m: g.width_m,
        joints: g.joints.to_vec(),
        pose_map: PoseXyzw::from_iso(&g.candidate.map_from_tcp),
        pose_link_base: PoseXyzw::from_iso(&g.base_from_tcp),
    }
}

pub fn filters_of(r: &GraspReport) -> GraspFilters {
    GraspFilters {
        candidates: r.candidates,
        removed_opening: r.removed_opening,
        removed_slip: r.removed_slip,
        tried: r.tried,
        removed_ik: r.removed_ik,
        removed_collision: r.removed_collision,
        removed_object: r.removed_object,
        removed_closing: r.removed_closing,
    }
}

fn object_ref(mem: &MemoryVoxels, id: u32) -> ObjectRef {
    let (class, voxels) = mem
        .objects
        .iter()
        .find(|o| o.0 == id)
        .map_or((String::new(), 0), |o| (o.1.clone(), o.3 - o.2));
    ObjectRef { id, class, voxels }
}

fn base_ref(base: &Pose2, given: bool, config: &Config) -> BaseRef {
    BaseRef {
        x: base.x,
        y: base.y,
        yaw: base.yaw,
        source: if given { "given" } else { "navigation_goal" },
        map_from_link_base: PoseXyzw::from_iso(&map_from_link_base(base, config)),
    }
}

/// What a job needs of the memory: its voxels, the navigation grid and a start.
struct Loaded {
    mem: MemoryVoxels,
    grid: NavGrid,
    keyframes: Vec<KeyframeRecord>,
}

fn load(config: &Config, memory: &std::path::Path) -> Result<Loaded, JobError> {
    let store = Store::open(memory)?;
    let (map, _) = store.load(None)?;
    let mem = MemoryVoxels::new(&map);
    let keyframes = store.keyframes()?;
    let grid = mem
        .nav_grid(config, &keyframes)
        .map_err(|reason| GraspJobError::Navigation { id: 0, reason })?;
    Ok(Loaded {
        mem,
        grid,
        keyframes,
    })
}

impl Loaded {
    /// The given base, or the navigation goal beside `id` from the first free keyframe (or
    /// from `from`, when given).
    fn base(
        &self,
        config: &Config,
        given: Option<Pose2>,
        id: u32,
        from: Option<Pose2>,
    ) -> Result<Pose2, GraspJobError> {
        if let Some(b) = given {
            return Ok(b);
        }
        let start = from
            .or_else(|| start_pose(&self.grid, &self.keyframes))
            .ok_or(GraspJobError::NoStart)?;
        base_beside(&self.mem, &self.grid, start, id, config)
    }
}

/// Runs `grasp`.
pub fn grasp_job(config: &Config, opts: &GraspOptions) -> Result<GraspOutput, JobError> {
    let l = load(config, &opts.memory)?;
    let id = l.mem.find(&opts.object)?;
    let base = l.base(config, opts.base, id, None)?;
    let arm = ArmModel::xarm6()?;
    let report = plan_grasp_of(config, &arm, &l.mem, id, &map_from_link_base(&base, config))?;
    Ok(GraspOutput {
        object: object_ref(&l.mem, id),
        base: base_ref(&base, opts.base.is_some(), config),
        grasp: report.best.as_ref().map(grasp_out),
        filters: filters_of(&report),
    })
}

/// Runs `place`: grasps the held object from the navigation goal beside it, then plans the
/// release on (or in) the target from the given base or the goal beside the target.
pub fn place_job(config: &Config, opts: &PlaceOptions) -> Result<PlaceOutput, JobError> {
    let l = load(config, &opts.memory)?;
    let target = l.mem.find(&opts.on)?;
    let held = l.mem.find(&opts.holding)?;
    let arm = ArmModel::xarm6()?;
    let pick_base = l.base(config, None, held, None)?;
    let pick = plan_grasp_of(
        config,
        &arm,
        &l.mem,
        held,
        &map_from_link_base(&pick_base, config),
    )?;
    let Some(grasp) = pick.best else {
        let r = object_ref(&l.mem, held);
        return Err(GraspJobError::NothingHeld {
            id: r.id,
            class: r.class,
        }
        .into());
    };
    let base = l.base(config, opts.base, target, Some(pick_base))?;
    let map_from_base = map_from_link_base(&base, config);
    let m = &config.manipulation;
    let ik = IkSolver::new(&arm, &m.ik, m.ready_joints_rad);
    let cc = CollisionChecker::new(&arm, &m.collision);
    let planner = PlacePlanner {
        ik: &ik,
        collision: &cc,
        config: &m.place,
    };
    let others = l.mem.points_except(&[target, held]);
    let req = PlaceRequest {
        target: l.mem.points_of(target),
        held: l.mem.points_of(held),
        others: &others,
        voxel_size_m: l.mem.voxel_size_m,
        relation: opts.relation,
        grasp_map_from_tcp: grasp.candidate.map_from_tcp,
    };
    let (g_open, _) = arm.gripper_limits();
    let gripper_rad = gripper_for_width(&arm, grasp.width_m).unwrap_or(g_open);
    let obstacles = l.mem.obstacles(&[held]).map_err(GraspJobError::from)?;
    let report: PlaceReport = planner
        .plan(
            &req,
            &map_from_base,
            &obstacles,
            gripper_rad,
            &m.ready_joints_rad,
        )
        .map_err(GraspJobError::from)?;
    let place = report.best.as_ref().map(|p| PlaceOut {
        relation: opts.relation.as_str(),
        joints: p.joints.to_vec(),
        pose_map: PoseXyzw::from_iso(&p.place.map_from_tcp),
        pose_link_base: PoseXyzw::from_iso(&p.base_from_tcp),
        release_bottom: p.place.release_bottom.coords.into(),
        eq13_anchor: p.place.eq13_anchor.coords.into(),
        support_z_m: p.place.support_z_m,
        gripper_rad,
    });
    Ok(PlaceOutput {
        target: object_ref(&l.mem, target),
        held: object_ref(&l.mem, held),
        pick_base: base_ref(&pick_base, false, config),
        pick: grasp_out(&grasp),
        base: base_ref(&base, opts.base.is_some(), config),
        place,
        filters: PlaceFilters {
            spots_not_free: report.spots_not_free,
            removed_reach: report.removed_reach,
            removed_ik: report.removed_ik,
            removed_collision: report.removed_collision,
        },
    })
}

fn joints_text(q: &[f64]) -> String {
    q.iter()
        .map(|v| format!("{v:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn base_text(b: &BaseRef) -> String {
    let src = if b.source == "given" {
        "given"
    } else {
        "navigation goal"
    };
    format!(
        "base ({:.3}, {:.3}, yaw {:.3}) [{src}], link_base at {}",
        b.x,
        b.y,
        b.yaw,
        pose_text(&b.map_from_link_base)
    )
}

fn grasp_text(g: &GraspOut) -> String {
    format!(
        "  kind {}, cost {:.4}, width {:.3} m\n  joints (rad): {}\n  link_tcp in map:       {}\n  link_tcp in link_base: {}\n",
        g.kind,
        g.cost,
        g.width_m,
        joints_text(&g.joints),
        pose_text(&g.pose_map),
        pose_text(&g.pose_link_base)
    )
}

impl Report for GraspOutput {
    fn text(&self) -> String {
        let mut out = format!(
            "object #{} {} ({} voxels)\n{}\n",
            self.object.id,
            self.object.class,
            self.object.voxels,
            base_text(&self.base)
        );
        match &self.grasp {
            Some(g) => out += &format!("grasp:\n{}", grasp_text(g)),
            None => out += "no grasp: every candidate was filtered out\n",
        }
        let f = &self.filters;
        out += &format!(
            "candidates {}: removed by opening {}, slip {}; tried {} cheapest first: removed by IK {}, collision {}, touching the object {}, closing {}\n",
            f.candidates,
            f.removed_opening,
            f.removed_slip,
            f.tried,
            f.removed_ik,
            f.removed_collision,
            f.removed_object,
            f.removed_closing
        );
        out
    }
}

impl Report for PlaceOutput {
    fn text(&self) -> String {
        let mut out = format!(
            "holding #{} {} (picked from {}):\n{}",
            self.held.id,
            self.held.class,
            base_text(&self.pick_base),
            grasp_text(&self.pick)
        );
        out += &format!(
            "target #{} {} ({} voxels)\n{}\n",
            self.target.id,
            self.target.class,
            self.target.voxels,
            base_text(&self.base)
        );
        match &self.place {
            Some(p) => {
                let [x, y, z] = p.release_bottom;
                let [ax, ay, az] = p.eq13_anchor;
                out += &format!(
                    "place {}: release bottom at ({x:.3}, {y:.3}, {z:.3}), Eq. 13 anchor ({ax:.3}, {ay:.3}, {az:.3}), support z {:.3} m, gripper {:.3} rad\n  joints (rad): {}\n  link_tcp in map:       {}\n  link_tcp in link_base: {}\n",
                    p.relation,
                    p.support_z_m,
                    p.gripper_rad,
                    joints_text(&p.joints),
                    pose_text(&p.pose_map),
                    pose_text(&p.pose_link_base)
                );
            }
            None => out += "no place: every spot was filtered out\n",
        }
        let f = &self.filters;
        out += &format!(
            "spots removed: not free {}, out of reach {}, IK {}, collision {}\n",
            f.spots_not_free, f.removed_reach, f.removed_ik, f.removed_collision
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::geometry::math::Vec3d;

    #[test]
    fn phrases_name_classes_and_the_mount_is_ahead_of_the_base() {
        assert_eq!(class_of_phrase("the pen"), "pen");
        assert_eq!(class_of_phrase(" A Mug "), "mug");
        assert_eq!(class_of_phrase("table"), "table");
        let cfg = Config::default();
        let m = map_from_link_base(&Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2), &cfg);
        let t = m.translation.vector;
        assert!((t.x - 1.0).abs() < 1e-12 && (t.y - 2.183).abs() < 1e-12);
        assert!((t.z - cfg.manipulation.arm_mount_height_m).abs() < 1e-12);
        // link_base x points along the base's heading.
        assert!((m.rotation * Vec3d::x() - Vec3d::y()).norm() < 1e-12);
    }
}
