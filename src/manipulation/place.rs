//! Place poses (paper Eq. 13): the held object is released with its bottom at
//! (x_m, y_m, z_max) of the target plus the buffer, at the spot nearest (x_m, y_m) whose column
//! is free for the held object's footprint; inside a container the spot must lie over the
//! container's interior floor (issue 16 "Place").
//!
//! The held object and the gripper move by a pure translation from where they were picked, so
//! the release tool pose is the grasp pose shifted by the same vector.

use super::chain::Joints;
use super::collision::{CollisionChecker, VoxelObstacles};
use super::error::PlaceError;
use super::fk::Frame;
use super::ik::{IkMode, IkSolver};
use crate::config::PlaceConfig;
use crate::geometry::math::{Iso3d, Point3, Point3d, Real, UnitQuatd, Vec3d};
use std::collections::HashSet;

/// How the held object ends up relative to the target (scene-graph relations).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlaceRelation {
    On,
    Inside,
}

impl PlaceRelation {
    /// The scene-graph word: `on`, `inside`.
    pub fn as_str(self) -> &'static str {
        match self {
            PlaceRelation::On => "on",
            PlaceRelation::Inside => "inside",
        }
    }
}

/// Inputs of a place, all in `map`, voxel centres as the memory stores them.
#[derive(Clone, Copy, Debug)]
pub struct PlaceRequest<'a> {
    /// The target's voxels (table, basket, ...).
    pub target: &'a [Point3],
    /// The held object's voxels, as they were when it was picked.
    pub held: &'a [Point3],
    /// Every other voxel of the memory (not target, not held).
    pub others: &'a [Point3],
    pub voxel_size_m: Real,
    pub relation: PlaceRelation,
    /// The tool pose at the grasp (`map_from_tcp`).
    pub grasp_map_from_tcp: Iso3d,
}

/// A release pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Place {
    /// Where the bottom centre of the held object is released, `map`.
    pub release_bottom: Point3d,
    /// The tool pose at release (`map_from_tcp`).
    pub map_from_tcp: Iso3d,
    /// Eq. 13's (x_m, y_m, z_max) of the target.
    pub eq13_anchor: Point3d,
    /// The support height under the spot, metres.
    pub support_z_m: f64,
    /// Spots tried before this one (nearer to (x_m, y_m); not free or not accepted).
    pub spots_rejected: usize,
}

fn bounds(points: &[Point3]) -> (Vec3d, Vec3d) {
    let mut lo = Vec3d::repeat(f64::INFINITY);
    let mut hi = Vec3d::repeat(f64::NEG_INFINITY);
    for p in points {
        let v = p.coords.cast::<f64>();
        lo = lo.inf(&v);
        hi = hi.sup(&v);
    }
    (lo, hi)
}

/// Eq. 13's frame of a request: the anchor (x_m, y_m, z_max) of the target, the bottom centre
/// of the held object, and the release height of that bottom (z_max plus the buffer).
fn eq13_frame(req: &PlaceRequest<'_>, config: &PlaceConfig) -> (Point3d, Point3d, f64) {
    let n = req.target.len().max(1) as f64;
    let (xm, ym) = req.target.iter().fold((0.0, 0.0), |(a, b), p| {
        (a + p.x as f64 / n, b + p.y as f64 / n)
    });
    let (_, thi) = bounds(req.target);
    let (hlo, hhi) = bounds(req.held);
    let held_bottom = Point3d::new(0.5 * (hlo.x + hhi.x), 0.5 * (hlo.y + hhi.y), hlo.z);
    (
        Point3d::new(xm, ym, thi.z),
        held_bottom,
        thi.z + config.buffer_m,
    )
}

fn finite(points: &[Point3]) -> bool {
    points
        .iter()
        .all(|p| p.coords.iter().all(|v| v.is_finite()))
}

/// Plans the release: spots on a grid of `search_step_m` around (x_m, y_m), nearest first
/// (ties by angle, so the order is deterministic), the first whose footprint column is free.
/// `Ok(None)` when no spot within `search_radius_m` is free.
pub fn plan_place(
    req: &PlaceRequest<'_>,
    config: &PlaceConfig,
) -> Result<Option<Place>, PlaceError> {
    plan_place_with(req, config, |_| true).map(|(p, _)| p)
}

/// [`plan_place`] with a further test of each free spot (`accept`, e.g. IK and collision of
/// the release pose): the nearest free spot it accepts wins. Also returns how many spots were
/// rejected (not free or not accepted) in all.
pub fn plan_place_with(
    req: &PlaceRequest<'_>,
    config: &PlaceConfig,
    mut accept: impl FnMut(&Place) -> bool,
) -> Result<(Option<Place>, usize), PlaceError> {
    if req.target.is_empty() {
        return Err(PlaceError::EmptyTarget);
    }
    if req.held.is_empty() {
        return Err(PlaceError::EmptyHeld);
    }
    for (which, pts) in [
        ("target", req.target),
        ("held", req.held),
        ("other", req.others),
    ] {
        if !finite(pts) {
            return Err(PlaceError::NonFinitePoint { which });
        }
    }
    let s = req.voxel_size_m as f64;
    let key = |x: f64, y: f64, z: f64| {
        (
            (x / s).round() as i64,
            (y / s).round() as i64,
            (z / s).round() as i64,
        )
    };
    let mut occupied: HashSet<(i64, i64, i64)> = HashSet::new();
    let mut target_cells: HashSet<(i64, i64, i64)> = HashSet::new();
    for p in req.target {
        let k = key(p.x as f64, p.y as f64, p.z as f64);
        occupied.insert(k);
        target_cells.insert(k);
    }
    for p in req.others {
        occupied.insert(key(p.x as f64, p.y as f64, p.z as f64));
    }
    // Eq. 13: (x_m, y_m) the mean of the target's voxels, z_max its top.
    let (anchor, held_bottom, release_z) = eq13_frame(req, config);
    let (xm, ym, z_max) = (anchor.x, anchor.y, anchor.z);
    let (tlo, thi) = bounds(req.target);
    let (hlo, hhi) = bounds(req.held);
    let (hx, hy) = (
        0.5 * (hhi.x - hlo.x) + 0.5 * s,
        0.5 * (hhi.y - hlo.y) + 0.5 * s,
    );
    // Turned about the vertical the footprint sweeps a disc: with more than one release
    // heading the free square must hold it at all of them.
    let (hx, hy) = if config.release_yaw_steps > 1 {
        let r = hx.hypot(hy);
        (r, r)
    } else {
        (hx, hy)
    };
    let half = Vec3d::new(
        hx + config.footprint_margin_m,
        hy + config.footprint_margin_m,
        0.0,
    );
    let held_h = hhi.z - hlo.z + s;
    // Candidate spots, nearest first: within DovSG's radius, or over the whole top.
    let radius = if config.search_whole_top {
        let far = [tlo.x, thi.x]
            .iter()
            .flat_map(|&x| [tlo.y, thi.y].map(|y| (x - xm).hypot(y - ym)))
            .fold(0.0, f64::max);
        config.search_radius_m.max(far)
    } else {
        config.search_radius_m
    };
    let r = (radius / config.search_step_m).floor() as i64;
    let mut spots: Vec<(i64, i64)> = (-r..=r)
        .flat_map(|i| (-r..=r).map(move |j| (i, j)))
        .filter(|(i, j)| i * i + j * j <= r * r)
        .collect();
    spots.sort_by(|a, b| {
        let d = |(i, j): &(i64, i64)| (i * i + j * j, (*j as f64).atan2(*i as f64));
        let (da, db) = (d(a), d(b));
        da.0.cmp(&db.0).then(da.1.total_cmp(&db.1))
    });
    let cells = |lo: f64, hi: f64| ((lo / s).round() as i64)..=((hi / s).round() as i64);
    let mut rejected = 0;
    for (i, j) in spots {
        let (x, y) = (
            xm + i as f64 * config.search_step_m,
            ym + j as f64 * config.search_step_m,
        );
        // Support: the target's highest voxel under the footprint.
        let mut support: Option<i64> = None;
        for kx in cells(x - half.x, x + half.x) {
            for ky in cells(y - half.y, y + half.y) {
                for kz in cells(tlo.z, thi.z) {
                    if target_cells.contains(&(kx, ky, kz)) {
                        support = Some(support.map_or(kz, |z: i64| z.max(kz)));
                    }
                }
            }
        }
        // The spot's centre must stand on the target too (not hang over its edge).
        let (cx, cy) = ((x / s).round() as i64, (y / s).round() as i64);
        let centre_supported = cells(tlo.z, thi.z).any(|kz| target_cells.contains(&(cx, cy, kz)));
        let Some(support_k) = support.filter(|_| centre_supported) else {
            rejected += 1;
            continue;
        };
        let support_z = support_k as f64 * s;
        if req.relation == PlaceRelation::Inside && support_z > z_max - 2.0 * s {
            // The top of the container, not its interior.
            rejected += 1;
            continue;
        }
        // The column from just above the support to the top of the released object is free.
        let top = release_z + held_h;
        let blocked = cells(x - half.x, x + half.x).any(|kx| {
            cells(y - half.y, y + half.y)
                .any(|ky| cells(support_z + s, top).any(|kz| occupied.contains(&(kx, ky, kz))))
        });
        if blocked {
            rejected += 1;
            continue;
        }
        let release_bottom = Point3d::new(x, y, release_z);
        let shift = release_bottom - held_bottom;
        let map_from_tcp = Iso3d::from_parts(
            (req.grasp_map_from_tcp.translation.vector + shift).into(),
            req.grasp_map_from_tcp.rotation,
        );
        let place = Place {
            release_bottom,
            map_from_tcp,
            eq13_anchor: Point3d::new(xm, ym, z_max),
            support_z_m: support_z,
            spots_rejected: rejected,
        };
        if accept(&place) {
            return Ok((Some(place), rejected));
        }
        rejected += 1;
    }
    Ok((None, rejected))
}

/// `map_from_tcp` turned by `yaw` about the vertical line through `pivot` (the held object's
/// release point), so the object lands on the same spot at another heading.
fn turned_about_vertical(map_from_tcp: &Iso3d, pivot: &Point3d, yaw: f64) -> Iso3d {
    if yaw == 0.0 {
        return *map_from_tcp;
    }
    let turn = Iso3d::from_parts(
        nalgebra::Translation3::from(pivot.coords),
        UnitQuatd::from_axis_angle(&Vec3d::z_axis(), yaw),
    ) * Iso3d::translation(-pivot.x, -pivot.y, -pivot.z);
    turn * map_from_tcp
}

/// A release pose the arm reaches without touching anything.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmPlace {
    pub place: Place,
    /// The release tool pose in `link_base`.
    pub base_from_tcp: Iso3d,
    pub joints: Joints,
}

/// The chosen place (if any) and what each filter removed.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PlaceReport {
    pub best: Option<ArmPlace>,
    /// Spots whose footprint column was not free (or not over the interior for `inside`).
    pub spots_not_free: usize,
    /// Free spots farther from the arm's axis than the reach probed towards the anchor
    /// (`search_whole_top` only; not tried with IK).
    pub removed_reach: usize,
    /// Free spots no joint vector reaches.
    pub removed_ik: usize,
    /// Free, reachable spots where the arm would touch the map or itself.
    pub removed_collision: usize,
    /// Free, reachable, collision-free spots the caller's check refused
    /// ([`PlacePlanner::plan_accepting`]: the whole place motion, for the task loop).
    pub removed_motion: usize,
    /// The probed reach at the release height, metres from the arm's axis (`None`: not
    /// probed, or the anchor itself is reachable).
    pub probed_reach_m: Option<f64>,
}

/// Place planning with the arm: Eq. 13 spots filtered by IK and collision.
pub struct PlacePlanner<'a> {
    pub ik: &'a IkSolver<'a>,
    pub collision: &'a CollisionChecker<'a>,
    pub config: &'a PlaceConfig,
}

impl PlacePlanner<'_> {
    /// `obstacles`: the memory's voxels without the held object's (it travels with the hand);
    /// `gripper_rad` the drive angle holding it; `current` the IK seed.
    pub fn plan(
        &self,
        req: &PlaceRequest<'_>,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
        gripper_rad: f64,
        current: &Joints,
    ) -> Result<PlaceReport, PlaceError> {
        self.plan_accepting(
            req,
            map_from_base,
            obstacles,
            gripper_rad,
            current,
            &mut |_| true,
        )
    }

    /// [`Self::plan`], where a release that passes every filter is kept only when `accept`
    /// takes it too (else the search goes on): the caller's check of the whole place motion.
    pub fn plan_accepting(
        &self,
        req: &PlaceRequest<'_>,
        map_from_base: &Iso3d,
        obstacles: &VoxelObstacles,
        gripper_rad: f64,
        current: &Joints,
        accept: &mut dyn FnMut(&ArmPlace) -> bool,
    ) -> Result<PlaceReport, PlaceError> {
        let base_from_map = map_from_base.inverse();
        let mut report = PlaceReport::default();
        let mut found = None;
        let steps = self.config.release_yaw_steps.max(1);
        // Headings nearest the grasped one first: 0, +d, -d, +2d, ...
        let d = std::f64::consts::TAU / f64::from(steps);
        let headings: Vec<f64> = (0..steps)
            .map(|k| {
                let step = f64::from(k.div_ceil(2));
                if k % 2 == 1 { step * d } else { -step * d }
            })
            .collect();
        // IK of the release at `map_from_tcp` turned by `yaw` about the release point.
        let solve = |map_from_tcp: &Iso3d, pivot: &Point3d, yaw: f64| {
            let map_from_tcp = turned_about_vertical(map_from_tcp, pivot, yaw);
            let base_from_tcp = base_from_map * map_from_tcp;
            self.ik
                .solve(&base_from_tcp, Frame::Tcp, IkMode::Pose, current)
                .ok()
                .map(|sol| (map_from_tcp, base_from_tcp, sol.joints))
        };
        let probed = if self.config.search_whole_top {
            self.probe_reach(req, map_from_base, &headings, &solve)
        } else {
            None
        };
        report.probed_reach_m = probed;
        let axis = map_from_base.translation.vector;
        let (place, rejected) = plan_place_with(req, self.config, |p| {
            if let Some(r) = probed {
                let off = (p.release_bottom.x - axis.x).hypot(p.release_bottom.y - axis.y);
                if off > r + self.config.search_step_m {
                    report.removed_reach += 1;
                    return false;
                }
            }
            let mut reached = false;
            let mut motion_rejected = false;
            for &yaw in &headings {
                let Some((map_from_tcp, base_from_tcp, joints)) =
                    solve(&p.map_from_tcp, &p.release_bottom, yaw)
                else {
                    continue;
                };
                reached = true;
                if self
                    .collision
                    .check(&joints, gripper_rad, map_from_base, obstacles)
                    .is_some()
                {
                    continue;
                }
                let mut place = p.clone();
                place.map_from_tcp = map_from_tcp;
                if !accept(&ArmPlace {
                    place,
                    base_from_tcp,
                    joints,
                }) {
                    motion_rejected = true;
                    continue;
                }
                found = Some((map_from_tcp, base_from_tcp, joints));
                return true;
            }
            if motion_rejected {
                report.removed_motion += 1;
            } else if reached {
                report.removed_collision += 1;
            } else {
                report.removed_ik += 1;
            }
            false
        })?;
        let filtered = report.removed_reach
            + report.removed_ik
            + report.removed_collision
            + report.removed_motion;
        report.spots_not_free = rejected - filtered;
        if let (Some(mut place), Some((map_from_tcp, base_from_tcp, joints))) = (place, found) {
            place.map_from_tcp = map_from_tcp;
            report.best = Some(ArmPlace {
                place,
                base_from_tcp,
                joints,
            });
        }
        Ok(report)
    }

    /// How far from the arm's axis (joint 1, the z axis of `link_base`) the release can be at
    /// its height, probed on the line from the axis to Eq. 13's anchor: the arm's workspace at
    /// one height and tool attitude is (nearly) an annulus about that axis, so spots beyond it
    /// need no IK. `None` when the anchor itself is reachable (nothing is pruned); `Some(0)`
    /// when no point of the line is, at 5 cm steps (the attitude is out of reach at this
    /// height: every spot is pruned). At most about 30 IK calls, against the hundreds a big
    /// table's top would cost (a failing place took 57 s in release before this probe).
    fn probe_reach(
        &self,
        req: &PlaceRequest<'_>,
        map_from_base: &Iso3d,
        headings: &[f64],
        solve: &impl Fn(&Iso3d, &Point3d, f64) -> Option<(Iso3d, Iso3d, Joints)>,
    ) -> Option<f64> {
        let (anchor, held_bottom, release_z) = eq13_frame(req, self.config);
        let axis = map_from_base.translation.vector;
        let (dx, dy) = (anchor.x - axis.x, anchor.y - axis.y);
        let r_anchor = dx.hypot(dy);
        if r_anchor < 1e-6 {
            return None;
        }
        let grasp = &req.grasp_map_from_tcp;
        let reachable = |r: f64| {
            let bottom = Point3d::new(
                axis.x + dx / r_anchor * r,
                axis.y + dy / r_anchor * r,
                release_z,
            );
            let shift = bottom - held_bottom;
            let tcp = Iso3d::from_parts((grasp.translation.vector + shift).into(), grasp.rotation);
            headings
                .iter()
                .any(|&yaw| solve(&tcp, &bottom, yaw).is_some())
        };
        if reachable(r_anchor) {
            return None;
        }
        // Inwards in coarse steps to a reachable point, then bisect to a few millimetres.
        const COARSE_M: f64 = 0.05;
        let mut lo = r_anchor;
        loop {
            lo -= COARSE_M;
            if lo <= 0.0 {
                return Some(0.0);
            }
            if reachable(lo) {
                break;
            }
        }
        let mut hi = (lo + COARSE_M).min(r_anchor);
        while hi - lo > 0.005 {
            let mid = 0.5 * (lo + hi);
            if reachable(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(lo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Vec3;
    use crate::manipulation::collision::box_voxels;

    fn table() -> Vec<Point3> {
        // A 0.6 x 0.4 m table top at z = 0.7 (two voxel layers).
        box_voxels(
            Point3::new(0.0, 0.0, 0.69),
            Point3::new(0.6, 0.4, 0.7),
            0.01,
        )
    }

    fn pen() -> Vec<Point3> {
        box_voxels(
            Point3::new(2.0, 2.0, 0.0),
            Point3::new(2.1, 2.02, 0.02),
            0.01,
        )
    }

    fn request<'a>(
        target: &'a [Point3],
        held: &'a [Point3],
        others: &'a [Point3],
        relation: PlaceRelation,
    ) -> PlaceRequest<'a> {
        PlaceRequest {
            target,
            held,
            others,
            voxel_size_m: 0.01,
            relation,
            grasp_map_from_tcp: Iso3d::translation(2.05, 2.01, 0.02),
        }
    }

    #[test]
    fn clean_table_gives_eq13_point() -> Result<(), PlaceError> {
        let (t, h) = (table(), pen());
        let p = plan_place(
            &request(&t, &h, &[], PlaceRelation::On),
            &PlaceConfig::default(),
        )?;
        let p = p.ok_or(PlaceError::EmptyTarget)?;
        // Eq. 13: (x_m, y_m, z_max) = (0.3, 0.2, 0.7), released 0.1 m above.
        assert!(
            (p.release_bottom - Point3d::new(0.3, 0.2, 0.8)).norm() < 1e-5,
            "{p:?}"
        );
        assert_eq!(p.spots_rejected, 0);
        // The tool moves with the held object: it stays 0.02 m above the pen's bottom.
        assert!((p.map_from_tcp.translation.vector - Vec3d::new(0.3, 0.2, 0.82)).norm() < 1e-5);
        Ok(())
    }

    #[test]
    fn clutter_at_the_centre_moves_the_spot() -> Result<(), PlaceError> {
        let (t, h) = (table(), pen());
        let mug = box_voxels(
            Point3::new(0.25, 0.15, 0.71),
            Point3::new(0.35, 0.25, 0.8),
            0.01,
        );
        let p = plan_place(
            &request(&t, &h, &mug, PlaceRelation::On),
            &PlaceConfig::default(),
        )?;
        let p = p.ok_or(PlaceError::EmptyTarget)?;
        assert!(p.spots_rejected > 0);
        // The footprint (0.11 x 0.03 m + margins) clears the mug.
        let dx = (p.release_bottom.x - 0.3).abs() - 0.05 - 0.065;
        let dy = (p.release_bottom.y - 0.2).abs() - 0.05 - 0.025;
        assert!(dx >= -1e-6 || dy >= -1e-6, "{p:?}");
        Ok(())
    }

    #[test]
    fn full_table_has_no_spot_and_errors_are_typed() -> Result<(), PlaceError> {
        let (t, h) = (table(), pen());
        let clutter = box_voxels(
            Point3::new(0.0, 0.0, 0.71),
            Point3::new(0.6, 0.4, 0.75),
            0.01,
        );
        assert_eq!(
            plan_place(
                &request(&t, &h, &clutter, PlaceRelation::On),
                &PlaceConfig::default()
            )?,
            None
        );
        assert_eq!(
            plan_place(
                &request(&[], &h, &[], PlaceRelation::On),
                &PlaceConfig::default()
            ),
            Err(PlaceError::EmptyTarget)
        );
        assert_eq!(
            plan_place(
                &request(&t, &[], &[], PlaceRelation::On),
                &PlaceConfig::default()
            ),
            Err(PlaceError::EmptyHeld)
        );
        let bad = [Point3::new(Real::NAN, 0.0, 0.0)];
        assert!(matches!(
            plan_place(
                &request(&t, &h, &bad, PlaceRelation::On),
                &PlaceConfig::default()
            ),
            Err(PlaceError::NonFinitePoint { which: "other" })
        ));
        Ok(())
    }

    #[test]
    fn arm_filters_drop_spots_out_of_reach() -> Result<(), Box<dyn std::error::Error>> {
        use crate::config::ManipulationConfig;
        use crate::manipulation::chain::ArmModel;
        let arm = ArmModel::xarm6()?;
        let cfg = ManipulationConfig::default();
        let ik = IkSolver::new(&arm, &cfg.ik, cfg.ready_joints_rad);
        let cc = CollisionChecker::new(&arm, &cfg.collision);
        let planner = PlacePlanner {
            ik: &ik,
            collision: &cc,
            config: &cfg.place,
        };
        // The table of `table()` with its near edge 0.3 m in front of the arm, whose base
        // stands at (-0.3, 0.2, 0.4) in map: (x_m, y_m) is 0.6 m out, at the edge of reach for
        // a top-down tool 0.1 m above the table, so spots nearer the arm win.
        let (t, h) = (table(), pen());
        let top_down =
            crate::manipulation::grasp::rotation_from_front_up(&(-Vec3d::z()), &Vec3d::y())
                .ok_or("frame")?;
        let mut req = request(&t, &h, &[], PlaceRelation::On);
        req.grasp_map_from_tcp =
            Iso3d::from_parts(nalgebra::Translation3::new(2.05, 2.01, 0.03), top_down);
        let map_from_base = Iso3d::translation(-0.3, 0.2, 0.4);
        let obs = VoxelObstacles::new(&t, 0.01, &[])?;
        let r = planner.plan(&req, &map_from_base, &obs, 0.6, &cfg.ready_joints_rad)?;
        let best = r.best.as_ref().ok_or("no place")?;
        let fk = arm.fk(&best.joints, Frame::Tcp);
        assert!((fk.translation.vector - best.base_from_tcp.translation.vector).norm() < 1e-4);
        assert!(cc.check(&best.joints, 0.6, &map_from_base, &obs).is_none());
        assert_eq!(r.spots_not_free, 0, "{r:?}");
        // Rejections by the arm's filters are counted, and the spot stays on the table.
        assert_eq!(
            best.place.spots_rejected,
            r.removed_reach + r.removed_ik + r.removed_collision
        );
        assert!(best.place.release_bottom.x >= 0.0 && best.place.release_bottom.x <= 0.6);
        Ok(())
    }

    #[test]
    fn a_deep_table_gets_the_reachable_spot_nearest_its_centre()
    -> Result<(), Box<dyn std::error::Error>> {
        use crate::config::ManipulationConfig;
        use crate::manipulation::chain::ArmModel;
        let arm = ArmModel::xarm6()?;
        let mut cfg = ManipulationConfig::default();
        let ik = IkSolver::new(&arm, &cfg.ik, cfg.ready_joints_rad);
        let cc = CollisionChecker::new(&arm, &cfg.collision);
        // A 1.6 x 1.4 m top at 0.75 m; the arm's base stands 0.25 m before its long side, at
        // its middle, 0.3 m above the floor: the centre is 0.95 m away, out of reach.
        let t = box_voxels(
            Point3::new(0.0, 0.0, 0.74),
            Point3::new(1.6, 1.4, 0.75),
            0.01,
        );
        let h = pen();
        let top_down =
            crate::manipulation::grasp::rotation_from_front_up(&(-Vec3d::z()), &Vec3d::y())
                .ok_or("frame")?;
        let mut req = request(&t, &h, &[], PlaceRelation::On);
        req.grasp_map_from_tcp =
            Iso3d::from_parts(nalgebra::Translation3::new(2.05, 2.01, 0.03), top_down);
        let map_from_base = Iso3d::from_parts(
            nalgebra::Translation3::new(0.8, -0.25, 0.3),
            UnitQuatd::from_axis_angle(&Vec3d::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let obs = VoxelObstacles::new(&t, 0.01, &[])?;
        let plan = |cfg: &PlaceConfig| {
            PlacePlanner {
                ik: &ik,
                collision: &cc,
                config: cfg,
            }
            .plan(
                &req,
                &map_from_base,
                &obs,
                0.6,
                &ManipulationConfig::default().ready_joints_rad,
            )
        };
        // DovSG's search alone (0.3 m about the centre) finds nothing the arm reaches.
        cfg.place.search_whole_top = false;
        let dovsg = plan(&cfg.place)?;
        assert!(dovsg.best.is_none(), "{dovsg:?}");
        assert!(dovsg.removed_ik > 0);
        // Over the whole top, the spot is on the table, between its near edge and the centre.
        cfg.place.search_whole_top = true;
        let r = plan(&cfg.place)?;
        let best = r.best.as_ref().ok_or("no place on the whole top")?;
        let b = best.place.release_bottom;
        assert!(
            b.x > 0.0 && b.x < 1.6 && b.y > 0.0 && b.y < 0.7 - 0.3,
            "{b:?}"
        );
        assert!(
            (b.x - 0.8).abs() < 0.2,
            "nearest the centre means in front of it: {b:?}"
        );
        assert!(
            r.probed_reach_m.is_some_and(|m| m > 0.3 && m < 0.95),
            "{r:?}"
        );
        assert!(r.removed_reach > 0, "{r:?}");
        let fk = arm.fk(&best.joints, Frame::Tcp);
        assert!((fk.translation.vector - best.base_from_tcp.translation.vector).norm() < 1e-4);
        Ok(())
    }

    #[test]
    fn inside_a_basket_uses_its_floor_not_its_rim() -> Result<(), PlaceError> {
        // An open box: floor at z = 0.3, walls up to 0.5, inner 0.3 x 0.3 m.
        let mut basket = box_voxels(Point3::new(0.0, 0.0, 0.3), Point3::new(0.3, 0.3, 0.3), 0.01);
        for (lo, hi) in [
            (Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.0, 0.3, 0.5)),
            (Vec3::new(0.3, 0.0, 0.3), Vec3::new(0.3, 0.3, 0.5)),
            (Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.3, 0.0, 0.5)),
            (Vec3::new(0.0, 0.3, 0.3), Vec3::new(0.3, 0.3, 0.5)),
        ] {
            basket.extend(box_voxels(Point3::from(lo), Point3::from(hi), 0.01));
        }
        let h = pen();
        let p = plan_place(
            &request(&basket, &h, &[], PlaceRelation::Inside),
            &PlaceConfig::default(),
        )?;
        let p = p.ok_or(PlaceError::EmptyTarget)?;
        assert!((p.support_z_m - 0.3).abs() < 1e-6, "{p:?}");
        // Released 0.1 m above the rim, over the interior.
        assert!((p.release_bottom.z - 0.6).abs() < 1e-5);
        assert!(p.release_bottom.x > 0.07 && p.release_bottom.x < 0.23);
        // A solid block of the same size has no interior: nothing inside it.
        let block = box_voxels(Point3::new(0.0, 0.0, 0.3), Point3::new(0.3, 0.3, 0.5), 0.01);
        assert_eq!(
            plan_place(
                &request(&block, &h, &[], PlaceRelation::Inside),
                &PlaceConfig::default()
            )?,
            None
        );
        Ok(())
    }
}
