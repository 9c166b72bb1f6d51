//! `dovsg navigate`: plans from a pose to beside an object of the memory. The grid comes from
//! the memory's object voxels and the floor its keyframes saw; the target is, until phrase
//! grounding lands (the planning issue's `locate`), the object of a class nearest the start.

mod picture;
mod ros_drive;

use super::{JobError, Report};
use crate::bag::{BagFrames, BagReader};
use crate::config::Config;
use crate::geometry::math::{Iso3, Real, Vec3};
use crate::memory::map::ObjectMap;
use crate::navigation::{
    FloorSampling, MemoryView, NavError, NavGrid, Pose2, SearchLimits, plan_to_object,
};
use crate::store::Store;
use crate::store::keyframes::KEYFRAMES_FILE;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

pub use picture::draw_png;
pub use ros_drive::{DriveReport, drive_over_ros};

/// What `navigate` is asked to do.
#[derive(Clone, Debug)]
pub struct NavigateOptions {
    pub memory: PathBuf,
    /// A class name (a leading "the", "a" or "an" is ignored).
    pub to: String,
    /// Start pose (map frame); default: the floor position of the last keyframe's camera.
    pub from: Option<Pose2>,
    /// Also draw the grid, objects, path and goal into this PNG.
    pub png: Option<PathBuf>,
    /// Drive the base along the path over ROS 2 (`/odom` in, `/cmd_vel` out), publishing
    /// `/map` and `/dovsg/path` first.
    pub drive: bool,
    /// Raised (by SIGINT or SIGTERM) to stop a drive: the base is stopped, the run fails.
    pub cancel: Arc<AtomicBool>,
}

/// Why `navigate` failed.
#[derive(Debug, thiserror::Error)]
pub enum NavigateError {
    #[error("no object of class \"{class}\" in the memory (classes: {known})")]
    NoSuchClass { class: String, known: String },
    #[error("{memory} has no keyframes to start from; give --from X,Y[,YAW]")]
    NoStart { memory: PathBuf },
    // The reason is the source: the error chain prints it once.
    #[error("cannot plan")]
    Plan(#[from] NavError),
    #[error("cannot drive")]
    Drive(#[from] crate::navigation::DriveError),
    #[error(transparent)]
    Ros(#[from] crate::ros::RosError),
    #[error("cannot write {path}: {source}")]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
}

impl NavigateError {
    /// Errors of the input (exit 2) rather than of the run (exit 1).
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            NavigateError::NoStart { .. }
                | NavigateError::Ros(crate::ros::RosError::DomainIdEnv { .. })
        )
    }
}

/// The object navigated to.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetRef {
    pub id: u32,
    pub class: String,
}

/// What `navigate` prints: poses are `[x, y, yaw]` in the map frame (metres, radians).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NavigateReport {
    pub target: TargetRef,
    pub goal: [f64; 3],
    pub path: Vec<[f64; 3]>,
    pub length_m: f64,
    pub min_clearance_m: f64,
    /// How the drive went, with `--drive`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drive: Option<DriveReport>,
}

impl Report for NavigateReport {
    fn text(&self) -> String {
        let [x, y, yaw] = self.goal;
        format!(
            "target #{} {}\ngoal ({x:.2}, {y:.2}) facing {:.0} deg\npath {} waypoints, {:.2} m, \
             least clearance {:.2} m\n",
            self.target.id,
            self.target.class,
            yaw.to_degrees(),
            self.path.len(),
            self.length_m,
            self.min_clearance_m
        ) + &self.drive.as_ref().map_or(String::new(), |d| {
            format!(
                "reached in {:.1} s, {:.2} m driven, {:.3} m / {:.1} deg from the goal\n",
                d.time_s, d.travelled_m, d.goal_error_m, d.goal_error_deg
            )
        })
    }
}

/// The class a `--to` phrase names: trimmed, lower case, without a leading article.
pub fn class_of_phrase(phrase: &str) -> String {
    let p = phrase.trim().to_lowercase();
    for article in ["the ", "a ", "an "] {
        if let Some(rest) = p.strip_prefix(article) {
            return rest.trim().to_string();
        }
    }
    p
}

/// The object of `class` whose centroid is nearest to `start` in the floor plane (lowest id on
/// ties), or `None`.
pub fn nearest_of_class(map: &ObjectMap, class: &str, start: &Pose2) -> Option<u32> {
    let mut best: Option<(f64, u32)> = None;
    for (id, o) in &map.objects {
        if o.class.to_lowercase() != class {
            continue;
        }
        let Some(c) = o.centroid(map.voxel_size) else {
            continue;
        };
        let d = (f64::from(c.x) - start.x).hypot(f64::from(c.y) - start.y);
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, *id));
        }
    }
    best.map(|(_, id)| id)
}

/// How far a default start (the last keyframe's floor position) may move to a free cell, metres.
const DEFAULT_START_SNAP_M: f64 = 0.5;

/// `start` when its cell is free, else the centre of the free cell nearest it within
/// `radius_m` (same heading), else `None`.
pub fn nearest_free(grid: &NavGrid, start: Pose2, radius_m: f64) -> Option<Pose2> {
    if grid.is_free_at_point(start.x, start.y) {
        return Some(start);
    }
    (0..grid.width() * grid.height())
        .filter(|&i| !grid.blocked_at(i))
        .map(|i| grid.centre(grid.cell(i)))
        .map(|c| ((c[0] - start.x).hypot(c[1] - start.y), c))
        .filter(|(d, _)| *d <= radius_m)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| Pose2::new(c[0], c[1], start.yaw))
}

/// The floor pose under a camera: its position, and yaw of its optical axis in the floor plane.
pub fn floor_pose_of_camera(map_from_camera: &Iso3) -> Pose2 {
    let t = map_from_camera.translation.vector;
    let z = map_from_camera.rotation * Vec3::z();
    let yaw = if z.x.hypot(z.y) > 1e-6 {
        f64::from(z.y).atan2(f64::from(z.x))
    } else {
        0.0
    };
    Pose2::new(f64::from(t.x), f64::from(t.y), yaw)
}

/// The memory's grid input and the pose of its last keyframe (if any).
pub fn memory_view(
    config: &Config,
    store: &Store,
    map: &ObjectMap,
) -> Result<(MemoryView, Option<Iso3>), JobError> {
    let (mut view, last) = floor_view(config, store, map)?;
    view.add_objects(map.objects.values());
    Ok((view, last))
}

/// The grid input of the keyframes alone (the floor they saw and stood on), with the pose of
/// the last one: what every version of a memory shares (keyframes come with the build), so a
/// long-running caller reads `keyframes.mcap` once.
pub fn floor_view(
    config: &Config,
    store: &Store,
    map: &ObjectMap,
) -> Result<(MemoryView, Option<Iso3>), JobError> {
    let mut view = MemoryView::new(f64::from(map.voxel_size));
    // The keyframes bag sits beside the SQLite file in the memory folder.
    let keyframes_path = store
        .path()
        .parent()
        .unwrap_or(Path::new("."))
        .join(KEYFRAMES_FILE);
    let sampling = FloorSampling {
        depth_min_m: config.camera.depth_min_m,
        depth_max_m: config.camera.depth_max_m,
        ..FloorSampling::default()
    };
    if !keyframes_path.exists() {
        tracing::warn!(
            path = %keyframes_path.display(),
            "no keyframes: the floor is known only where the robot stood"
        );
    } else {
        let reader = BagReader::open(&keyframes_path)?;
        for frame in BagFrames::new(&reader, config)? {
            let frame = frame?;
            view.add_floor_from_depth(
                &frame.depth_m,
                &frame.camera,
                &frame.map_from_camera,
                &sampling,
            );
        }
    }
    let keyframes = store.keyframes()?;
    // The base stood under every keyframe camera: its inscribed disc there is known floor.
    let nav = &config.navigation;
    for k in &keyframes {
        let p = floor_pose_of_camera(&k.map_from_camera);
        view.add_visited_floor(
            p.x,
            p.y,
            nav.footprint_inscribed_radius_m(),
            0.5 * nav.cell_size_m,
        );
    }
    let last = keyframes.last().map(|k| k.map_from_camera);
    Ok((view, last))
}

/// Runs `navigate`.
pub fn navigate(config: &Config, opts: &NavigateOptions) -> Result<NavigateReport, JobError> {
    let store = Store::open(&opts.memory)?;
    let (map, _) = store.load(None)?;
    let class = class_of_phrase(&opts.to);
    let (view, last) = memory_view(config, &store, &map)?;
    let start = match (opts.from, last) {
        (Some(p), _) => p,
        (None, Some(pose)) => floor_pose_of_camera(&pose),
        (None, None) => {
            return Err(NavigateError::NoStart {
                memory: opts.memory.clone(),
            }
            .into());
        }
    };
    let Some(id) = nearest_of_class(&map, &class, &start) else {
        let mut known: Vec<&str> = map.objects.values().map(|o| o.class.as_str()).collect();
        known.sort_unstable();
        known.dedup();
        return Err(NavigateError::NoSuchClass {
            class,
            known: if known.is_empty() {
                "none".to_string()
            } else {
                known.join(", ")
            },
        }
        .into());
    };
    let nav = &config.navigation;
    let grid = NavGrid::build(&view.input(), nav).map_err(NavigateError::Plan)?;
    if tracing::enabled!(tracing::Level::DEBUG) {
        let cells = grid.width() * grid.height();
        let free = (0..cells).filter(|&i| !grid.blocked_at(i)).count();
        tracing::debug!(
            object_voxels = view.object_voxels.len(),
            floor_points = view.observed_points.len(),
            cells,
            free,
            "navigation grid"
        );
    }
    // A start taken from the camera (not given) may sit inside the inflation of furniture the
    // camera passed close to: the base then starts from the nearest free cell within reach.
    // The base itself is where it is: a drive starts from the unsnapped pose.
    let base_at = start;
    let start = if opts.from.is_none() {
        nearest_free(&grid, start, DEFAULT_START_SNAP_M).unwrap_or(start)
    } else {
        start
    };
    let target: Vec<_> = map
        .objects
        .get(&id)
        .map(|o| o.centres(map.voxel_size as Real).collect())
        .unwrap_or_default();
    let t0 = Instant::now();
    let clock = move || t0.elapsed().as_secs_f64();
    let limits = SearchLimits {
        clock: Some(&clock),
        budget_s: nav.planner_time_budget_s,
        ..SearchLimits::unlimited()
    };
    let (goal, path) =
        plan_to_object(&grid, start, &target, None, nav, &limits).map_err(NavigateError::Plan)?;
    if let Some(png) = &opts.png {
        draw_png(png, &grid, &map, id, start, &path.waypoints).map_err(|source| {
            NavigateError::Png {
                path: png.clone(),
                source,
            }
        })?;
    }
    let class = map
        .objects
        .get(&id)
        .map(|o| o.class.clone())
        .unwrap_or(class);
    let drive = if opts.drive {
        Some(drive_over_ros(
            config,
            &grid,
            base_at,
            &path.waypoints,
            &opts.cancel,
        )?)
    } else {
        None
    };
    Ok(NavigateReport {
        target: TargetRef { id, class },
        goal: [goal.pose.x, goal.pose.y, goal.pose.yaw],
        path: path.waypoints.iter().map(|p| [p.x, p.y, p.yaw]).collect(),
        length_m: path.length_m,
        min_clearance_m: path.min_clearance_m,
        drive,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phrases_name_classes() {
        assert_eq!(class_of_phrase("  The Table "), "table");
        assert_eq!(class_of_phrase("an apple"), "apple");
        assert_eq!(class_of_phrase("mug"), "mug");
        assert_eq!(class_of_phrase("theatre"), "theatre");
    }

    #[test]
    fn camera_floor_pose_follows_the_optical_axis() {
        // Optical z along map +y (camera looking north, level).
        let rot = crate::geometry::math::UnitQuat::from_axis_angle(
            &Vec3::x_axis(),
            -std::f32::consts::FRAC_PI_2,
        );
        let pose = Iso3::from_parts(Vec3::new(1.0, 2.0, 1.2).into(), rot);
        let p = floor_pose_of_camera(&pose);
        assert!((p.x - 1.0).abs() < 1e-6 && (p.y - 2.0).abs() < 1e-6);
        assert!((p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{p:?}");
        // Looking straight down: yaw 0.
        let down = Iso3::from_parts(
            Vec3::new(0.0, 0.0, 1.0).into(),
            crate::geometry::math::UnitQuat::from_axis_angle(&Vec3::x_axis(), std::f32::consts::PI),
        );
        assert_eq!(floor_pose_of_camera(&down).yaw, 0.0);
    }
}
