//! Grasp candidates for an object of the memory and the choice among them: DovSG's heuristic
//! (top-down at the centre-top, side grasp for tall objects), antipodal pairs from the voxels'
//! normals, and poses from an external grasp network; each scored by DovSG's cost and filtered
//! by the gripper's opening, IK and collision (issue 16 "Grasp candidates").
//!
//! Grasp poses are `map_from_tcp` with the xArm gripper's convention: z is the approach
//! direction, y the closing direction (the pads sit at ±y), as DovSG's grasp matrices.

use super::chain::{ArmModel, Joints};
use super::collision::{CollisionChecker, VoxelObstacles};
use super::error::GraspError;
use super::fk::Frame;
use super::ik::{IkMode, IkSolver};
use crate::config::GraspConfig;
use crate::geometry::math::{Iso3d, Point3, Point3d, Real, UnitQuatd, Vec3, Vec3d};
use nalgebra as na;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Where a candidate came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraspKind {
    /// DovSG's heuristic, from above.
    TopDown,
    /// DovSG's heuristic for tall objects, from the side.
    Side,
    /// Two voxels with opposed normals within the opening.
    Antipodal,
    /// From an external grasp network (`/dovsg/grasp_candidates`, PoseArray).
    External,
}

/// A grasp pose before filtering.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspCandidate {
    pub map_from_tcp: Iso3d,
    pub kind: GraspKind,
}

/// A grasp that passed every filter.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    pub candidate: GraspCandidate,
    /// The same pose in the arm's `link_base`.
    pub base_from_tcp: Iso3d,
    pub joints: Joints,
    /// DovSG's cost: w |rotvec(R_ready⁻¹ R)| + (1 - w) |t - t_ready|.
    pub cost: f64,
    /// Object extent between the pads, metres.
    pub width_m: f64,
}

/// The chosen grasp (if any) and what each filter removed.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct GraspReport {
    pub best: Option<Grasp>,
    /// Candidates generated (both finger orders of each).
    pub candidates: usize,
    /// Removed because the pads would close on nothing or the object is wider than the opening
    /// (less the clearance on both sides).
    pub removed_opening: usize,
    /// Top-down candidates removed because the pads would not meet the object squarely: a
    /// pressed face, or the line between the two, is further than `pad_contact_max_angle_rad`
    /// from the pads' own directions (a pad pressed at an angle on a flat side turns the
    /// object or slides off it). Top-down closing directions are sampled blind to the
    /// object's shape; antipodal candidates are chosen by their normals, external ones by the
    /// grasp network, and DovSG's side grasp is kept as DovSG makes it.
    pub removed_slip: usize,
    /// Candidates that fit the opening and were tried, cheapest first, up to the winner; the
    /// filters below count among these.
    pub tried: usize,
    /// Removed because no joint vector reaches them.
    pub removed_ik: usize,
    /// Removed because the open arm would touch the map or itself at the grasp (and at every
    /// back-off).
    pub removed_collision: usize,
    /// Removed because the open gripper would touch the object itself (fingers not straddling
    /// it, or the palm in it).
    pub removed_object: usize,
    /// Removed because closing the gripper on the object would touch the map (fingertips
    /// dipping into the support).
    pub removed_closing: usize,
    /// Removed by the caller's own check ([`GraspPlanner::plan_accepting`]: the whole pick
    /// motion, pre-grasp to carry, for the task loop).
    pub removed_motion: usize,
}

/// The object to grasp: its voxel centres and normals in `map` (the memory's `f32`).
#[derive(Clone, Copy, Debug)]
pub struct ObjectCloud<'a> {
    pub points: &'a [Point3],
    pub normals: &'a [Vec3],
    pub voxel_size_m: Real,
}

/// DovSG's `get_pose_from_front_up_end_effector`: columns [left, new_up, front] with
/// up' = -up, left = up' × front, new_up = front × left. `None` when front ∥ up.
pub fn rotation_from_front_up(front: &Vec3d, up: &Vec3d) -> Option<UnitQuatd> {
    let f = front.try_normalize(1e-12)?;
    let u = -up.try_normalize(1e-12)?;
    let left = u.cross(&f).try_normalize(1e-9)?;
    let new_up = f.cross(&left);
    let m = na::Matrix3::from_columns(&[left, new_up, f]);
    Some(UnitQuatd::from_rotation_matrix(
        &na::Rotation3::from_matrix_unchecked(m),
    ))
}

/// DovSG's heuristic grasp in the arm base frame (`objecthandler.py`
/// `heuristics_pick_up_point`): top-down at the centre-top lowered by min(0.05 m, H/3), closing
/// across the narrower horizontal side; from the side (along base +x) at half height when
/// H > 2 max(Wx, Wy).
pub fn heuristic_grasp(points_base: &[Point3d], config: &GraspConfig) -> Option<GraspCandidate> {
    let first = points_base.first()?;
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in points_base {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let (wx, wy, h) = (hi.x - lo.x, hi.y - lo.y, hi.z - lo.z);
    let mut pick = Vec3d::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), hi.z);
    let (front, up, kind) = if h > config.side_grasp_aspect * wx.max(wy) {
        pick.z = lo.z + h / 2.0;
        (Vec3d::x(), Vec3d::y(), GraspKind::Side)
    } else {
        pick.z -= config.top_grasp_max_depth_m.min(h / 3.0);
        let up = if wy > wx { Vec3d::x() } else { Vec3d::y() };
        (-Vec3d::z(), up, GraspKind::TopDown)
    };
    let rot = rotation_from_front_up(&front, &up)?;
    Some(GraspCandidate {
        map_from_tcp: Iso3d::from_parts(na::Translation3::from(pick), rot),
        kind,
    })
}

/// Antipodal candidates: for seeded sample voxels, the voxel whose normal is most nearly
/// opposed (unoriented normals: |n_i · n_j| and |n_i · d| both >= cos(max angle)) within the
/// opening; the pads close along d, approaches fan out from map -z about d.
pub fn antipodal_candidates(object: &ObjectCloud<'_>, config: &GraspConfig) -> Vec<GraspCandidate> {
    let pts = object.points;
    if pts.len() < 2 || config.antipodal_samples == 0 {
        return Vec::new();
    }
    let cos_max = config.antipodal_max_angle_rad.cos();
    let max_gap = config.max_opening_m - object.voxel_size_m as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut out = Vec::new();
    let mut used = std::collections::BTreeSet::new();
    for _ in 0..config.antipodal_samples {
        let i = rng.random_range(0..pts.len());
        let (pi, ni) = (pts[i].coords.cast::<f64>(), object.normals[i].cast::<f64>());
        let Some(ni) = ni.try_normalize(1e-9) else {
            continue;
        };
        let mut best: Option<(f64, usize)> = None;
        for (j, (pj, nj)) in pts.iter().zip(object.normals.iter()).enumerate() {
            let d = pj.coords.cast::<f64>() - pi;
            let dist = d.norm();
            if dist < 1e-6 || dist > max_gap {
                continue;
            }
            let Some(nj) = nj.cast::<f64>().try_normalize(1e-9) else {
                continue;
            };
            let (a, b) = (ni.dot(&nj).abs(), ni.dot(&(d / dist)).abs());
            if a >= cos_max && b >= cos_max {
                let score = a + b;
                if best.is_none_or(|(s, _)| score > s) {
                    best = Some((score, j));
                }
            }
        }
        let Some((_, j)) = best else {
            continue;
        };
        if !used.insert((i.min(j), i.max(j))) {
            continue;
        }
        let pj = pts[j].coords.cast::<f64>();
        let centre = 0.5 * (pi + pj);
        let Some(y) = (pj - pi).try_normalize(1e-9) else {
            continue;
        };
        // Approach in the plane orthogonal to the closing axis, starting from straight down.
        let down = -Vec3d::z();
        let z0 = (down - y * y.dot(&down))
            .try_normalize(1e-6)
            .unwrap_or_else(|| y.cross(&Vec3d::x()).normalize());
        let n = config.antipodal_approaches;
        for k in 0..n {
            let phi = if n == 1 {
                0.0
            } else {
                -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / (n - 1) as f64
            };
            let z = UnitQuatd::from_axis_angle(&na::Unit::new_unchecked(y), phi) * z0;
            let x = y.cross(&z);
            let m = na::Matrix3::from_columns(&[x, y, z]);
            let rot = UnitQuatd::from_rotation_matrix(&na::Rotation3::from_matrix_unchecked(m));
            out.push(GraspCandidate {
                map_from_tcp: Iso3d::from_parts(na::Translation3::from(centre), rot),
                kind: GraspKind::Antipodal,
            });
        }
    }
    out
}

/// DovSG's candidate cost against the ready tool pose (both in `link_base`).
pub fn grasp_cost(base_from_tcp: &Iso3d, base_from_ready_tcp: &Iso3d, rotation_weight: f64) -> f64 {
    let rot = (base_from_ready_tcp.rotation.inverse() * base_from_tcp.rotation).angle();
    let trans = (base_from_tcp.translation.vector - base_from_ready_tcp.translation.vector).norm();
    rotation_weight * rot + (1.0 - rotation_weight) * trans
}

/// Where the pads touch, in the tcp frame, at one drive angle: the z span of their faces (the
/// pad capsule's segment, half a radius past each end) and their half-width across x (the
/// radius). The xArm gripper's four-bar moves the pads along z as it closes, so the span is
/// asked at the angle the pads meet the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PadBand {
    pub z_lo: f64,
    pub z_hi: f64,
    pub half_width_m: f64,
}

/// The pad band of the model's `left_finger` at drive angle `g` (the fingers are symmetric);
/// `None` when the model has no such link or capsule.
pub fn pad_band(arm: &ArmModel, g: f64) -> Option<PadBand> {
    let l = arm.link_index("left_finger")?;
    let cap = arm.capsules().iter().find(|c| c.link == l)?;
    let zero = [0.0; super::chain::DOF];
    let tcp_from_finger = arm.fk(&zero, Frame::Tcp).inverse() * arm.link_poses(&zero, g)[l];
    let (a, b) = (
        tcp_from_finger.transform_point(&cap.a),
        tcp_from_finger.transform_point(&cap.b),
    );
    let r = cap.radius;
    Some(PadBand {
        z_lo: a.z.min(b.z) - 0.5 * r,
        z_hi: a.z.max(b.z) + 0.5 * r,
        half_width_m: r,
    })
}

/// The union of the pad bands over the drive's range (sampled every 0.05 rad, ends included:
/// the band moves under a millimetre between samples).
pub fn swept_pad_band(arm: &ArmModel) -> Option<PadBand> {
    let (lo, hi) = arm.gripper_limits();
    let n = ((hi - lo) / 0.05).ceil().max(1.0) as usize;
    let mut out: Option<PadBand> = None;
    for k in 0..=n {
        let b = pad_band(arm, lo + (hi - lo) * k as f64 / n as f64)?;
        out = Some(out.map_or(b, |o| PadBand {
            z_lo: o.z_lo.min(b.z_lo),
            z_hi: o.z_hi.max(b.z_hi),
            half_width_m: o.half_width_m,
        }));
    }
    out
}

/// A candidate fitted to the object: centred on what lies between the pads.
#[derive(Clone, Copy, Debug)]
struct Fit {
    base_from_tcp: Iso3d,
    /// Span of the voxel centres between the pads along the closing axis, metres (the true
    /// width is within a voxel of it, equal on average).
    width_m: f64,
    /// Drive angle the closing sweep is checked up to: a voxel narrower than `width_m`.
    close_rad: f64,
}

/// Why a reachable candidate was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Reject {
    Collision,
    Object,
    Closing,
}

/// Everything grasp planning needs besides the object.
pub struct GraspPlanner<'a> {
    pub ik: &'a IkSolver<'a>,
    pub collision: &'a CollisionChecker<'a>,
    pub config: &'a GraspConfig,
    /// The arm's ready pose (IK seed, cost reference).
    pub ready: Joints,
}

impl GraspPlanner<'_> {
    /// Generates, scores and filters the candidates and returns the cheapest that survives.
    /// `obstacles` is the memory's voxels with this object's excepted; `map_from_base` the
    /// arm's `link_base` in `map`; `external` poses from a grasp network, in `map`.
    ///
    /// Every candidate is first centred on the object between its pads (a parallel gripper
    /// closes both pads together, so an off-centre pose pushes the object); candidates are then
    /// tried cheapest first and the first that passes IK, the open-gripper checks (map voxels
    /// padded, the object's own voxels at `object_clearance_m`) and the closing sweep wins:
    /// the same choice as filtering all and taking the cheapest, without solving IK for the
    /// rest. A candidate whose checks fail is retried backed off along its approach.
    pub fn plan(
        &self,
        object: &ObjectCloud<'_>,
        obstacles: &VoxelObstacles,
        map_from_base: &Iso3d,
        external: &[Iso3d],
    ) -> Result<GraspReport, GraspError> {
        self.plan_accepting(object, obstacles, map_from_base, external, &mut |_| true)
    }

    /// [`Self::plan`], where a grasp that passes every filter is kept only when `accept` takes
    /// it too (else the next cheapest is tried): the caller's check of what the planner does
    /// not see, such as the whole pick motion.
    pub fn plan_accepting(
        &self,
        object: &ObjectCloud<'_>,
        obstacles: &VoxelObstacles,
        map_from_base: &Iso3d,
        external: &[Iso3d],
        accept: &mut dyn FnMut(&Grasp) -> bool,
    ) -> Result<GraspReport, GraspError> {
        if object.points.is_empty() {
            return Err(GraspError::EmptyObject);
        }
        if object.points.len() != object.normals.len() {
            return Err(GraspError::NormalCount {
                points: object.points.len(),
                normals: object.normals.len(),
            });
        }
        if let Some(index) = object
            .points
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(GraspError::NonFinitePoint { index });
        }
        let arm: &ArmModel = self.ik.arm();
        let base_from_map = map_from_base.inverse();
        let points_base: Vec<Point3d> = object
            .points
            .iter()
            .map(|p| base_from_map.transform_point(&p.coords.cast::<f64>().into()))
            .collect();
        // The memory holds the object's seen surface; its inside and the underside it rests on
        // are never seen. Fits and the open gripper's clearance use the object as solid below
        // its seen surface, so a pad cannot slip into a hollow shell or under a plate.
        let solid_base = if self.config.solid_below_surface {
            solid_below(&points_base, object.voxel_size_m as f64)
        } else {
            points_base.clone()
        };
        let solid_map: Vec<Point3> = solid_base
            .iter()
            .map(|p| {
                map_from_base
                    .transform_point(p)
                    .coords
                    .cast::<Real>()
                    .into()
            })
            .collect();
        let points_base = solid_base;
        let mut cands = Vec::new();
        if let Some(mut h) = heuristic_grasp(&points_base, self.config) {
            h.map_from_tcp = map_from_base * h.map_from_tcp;
            cands.push(h);
        }
        cands.extend(
            top_down_candidates(&points_base, self.config)
                .into_iter()
                .map(|mut c| {
                    c.map_from_tcp = map_from_base * c.map_from_tcp;
                    c
                }),
        );
        cands.extend(antipodal_candidates(object, self.config));
        cands.extend(external.iter().map(|p| GraspCandidate {
            map_from_tcp: *p,
            kind: GraspKind::External,
        }));
        // The gripper is symmetric: each pose also with the fingers swapped (pi about z).
        let flip = Iso3d::rotation(Vec3d::new(0.0, 0.0, std::f64::consts::PI));
        let cands: Vec<GraspCandidate> = cands
            .into_iter()
            .flat_map(|c| {
                let f = GraspCandidate {
                    map_from_tcp: c.map_from_tcp * flip,
                    kind: c.kind,
                };
                [c, f]
            })
            .collect();
        let ready_tcp = arm.fk(&self.ready, Frame::Tcp);
        let voxel = object.voxel_size_m as f64;
        let mut report = GraspReport {
            candidates: cands.len(),
            ..GraspReport::default()
        };
        let mut fitted = Vec::new();
        for (index, c) in cands.into_iter().enumerate() {
            let fit = self
                .fit(&(base_from_map * c.map_from_tcp), &points_base, voxel)
                .filter(|f| {
                    f.width_m + 2.0 * self.config.object_clearance_m <= self.config.max_opening_m
                });
            let Some(fit) = fit else {
                report.removed_opening += 1;
                continue;
            };
            if c.kind == GraspKind::TopDown && !self.meets_squarely(&fit, &points_base, voxel) {
                report.removed_slip += 1;
                continue;
            }
            let cost = grasp_cost(
                &fit.base_from_tcp,
                &ready_tcp,
                self.config.rotation_cost_weight,
            );
            fitted.push((cost, index, c.kind, fit));
        }
        fitted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (_, _, kind, fit) in fitted {
            report.tried += 1;
            let Ok(sol) = self
                .ik
                .solve(&fit.base_from_tcp, Frame::Tcp, IkMode::Pose, &self.ready)
            else {
                report.removed_ik += 1;
                continue;
            };
            let mut result = self.first_free(
                fit,
                sol.joints,
                &points_base,
                voxel,
                map_from_base,
                &solid_map,
                obstacles,
            );
            // IK returns the posture nearest its seed; a pose is often reached free by another
            // (the upper arm leaning back over a table edge): a few seeded postures are tried
            // before the candidate is dropped for a collision.
            let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed);
            let mut tried_q = vec![sol.joints];
            for _ in 0..self.config.ik_posture_retries {
                if !matches!(result, Err(Reject::Collision)) {
                    break;
                }
                let mut seed = [0.0; super::chain::DOF];
                for (v, l) in seed.iter_mut().zip(arm.limits().iter()) {
                    *v = rng.random_range(l.lower..=l.upper);
                }
                let Ok(alt) = self
                    .ik
                    .solve(&fit.base_from_tcp, Frame::Tcp, IkMode::Pose, &seed)
                else {
                    continue;
                };
                let seen = tried_q.iter().any(|q| {
                    q.iter()
                        .zip(alt.joints.iter())
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max)
                        < 0.05
                });
                if seen {
                    continue;
                }
                tried_q.push(alt.joints);
                result = self.first_free(
                    fit,
                    alt.joints,
                    &points_base,
                    voxel,
                    map_from_base,
                    &solid_map,
                    obstacles,
                );
            }
            match result {
                Ok((fit, joints)) => {
                    let grasp = Grasp {
                        candidate: GraspCandidate {
                            map_from_tcp: map_from_base * fit.base_from_tcp,
                            kind,
                        },
                        base_from_tcp: fit.base_from_tcp,
                        joints,
                        cost: grasp_cost(
                            &fit.base_from_tcp,
                            &ready_tcp,
                            self.config.rotation_cost_weight,
                        ),
                        width_m: fit.width_m,
                    };
                    if accept(&grasp) {
                        report.best = Some(grasp);
                        break;
                    }
                    report.removed_motion += 1;
                }
                Err(Reject::Collision) => report.removed_collision += 1,
                Err(Reject::Object) => report.removed_object += 1,
                Err(Reject::Closing) => report.removed_closing += 1,
            }
        }
        Ok(report)
    }

    /// Centres `base_from_tcp` on the object's voxels between the pads along the closing axis
    /// (y), with the pad band taken at the angle the pads meet that width (it moves as they
    /// close); `None` when nothing lies between the pads.
    fn fit(&self, base_from_tcp: &Iso3d, points_base: &[Point3d], voxel: f64) -> Option<Fit> {
        let arm = self.ik.arm();
        let mut pose = *base_from_tcp;
        // The first pass looks over all the pads sweep while closing: a pose backed off
        // above a flat object has it below the open pads, yet the pads dip onto it as they
        // close. Later passes take the band at the angle the pads meet the width found; two
        // settle it (the band moves by millimetres).
        let mut band = swept_pad_band(arm)?;
        let mut width = 0.0;
        for _ in 0..3 {
            let tcp_from_base = pose.inverse();
            let mut range: Option<(f64, f64)> = None;
            for p in points_base {
                let q = tcp_from_base.transform_point(p);
                if q.x.abs() <= band.half_width_m && q.z >= band.z_lo && q.z <= band.z_hi {
                    range = Some(range.map_or((q.y, q.y), |(a, b)| (a.min(q.y), b.max(q.y))));
                }
            }
            let (lo, hi) = range?;
            pose *= na::Translation3::new(0.0, 0.5 * (lo + hi), 0.0);
            width = hi - lo;
            band = pad_band(arm, gripper_for_width(arm, width)?)?;
        }
        Some(Fit {
            base_from_tcp: pose,
            width_m: width,
            close_rad: gripper_for_width(arm, (width - voxel).max(0.0))?,
        })
    }

    /// Whether the pads of a fitted pose meet the object squarely, judged in the plane the
    /// pads close in (tcp x across the pad, y the closing axis) at the pads' height. On each
    /// side the face a pad presses is the object's voxels within 1.5 voxels of that side's
    /// extreme, over the pad's width and a voxel beyond it. Two conditions, both from the
    /// friction cone (`pad_contact_max_angle_rad`) of a flat pad:
    /// - the face's principal direction lies within the angle of the pad (tcp x): a pad
    ///   pressed on a face at an angle touches it with its rim, and the contact normal, the
    ///   face's, is outside the cone, so the object turns or slides;
    /// - the line between the two faces' centres lies within the angle of the closing axis.
    ///
    /// Across a pen both hold; at 22.5 or 45 deg to it the pads' rims press the pen's sides.
    /// A round side, or a corner between two faces, is symmetric about the pad's middle and
    /// met squarely from any direction.
    fn meets_squarely(&self, fit: &Fit, points_base: &[Point3d], voxel: f64) -> bool {
        if self.config.pad_contact_max_angle_rad >= std::f64::consts::FRAC_PI_2 {
            return true;
        }
        let Some(band) = pad_band(self.ik.arm(), fit.close_rad) else {
            return false;
        };
        let tcp_from_base = fit.base_from_tcp.inverse();
        let at_height: Vec<Point3d> = points_base
            .iter()
            .map(|p| tcp_from_base.transform_point(p))
            .filter(|q| q.z >= band.z_lo && q.z <= band.z_hi)
            .collect();
        let between = || {
            at_height
                .iter()
                .filter(|q| q.x.abs() <= band.half_width_m)
                .map(|q| q.y)
        };
        let (Some(lo), Some(hi)) = (between().reduce(f64::min), between().reduce(f64::max)) else {
            return false;
        };
        let cos_max = self.config.pad_contact_max_angle_rad.cos();
        // The face near one extreme: its centre, and whether its principal direction is
        // within the cone of tcp x (a single point or a symmetric patch has none, and passes).
        let face = |inward: f64, extreme: f64| {
            let near: Vec<&Point3d> = at_height
                .iter()
                .filter(|q| {
                    q.x.abs() <= band.half_width_m + voxel
                        && (q.y - extreme) * inward <= 1.5 * voxel + 1e-9
                })
                .collect();
            let n = near.len().max(1) as f64;
            let c = near.iter().fold(Vec3d::zeros(), |a, q| a + q.coords / n);
            let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
            for q in &near {
                let (dx, dy) = (q.x - c.x, q.y - c.y);
                sxx += dx * dx;
                syy += dy * dy;
                sxy += dx * dy;
            }
            // The principal axis of the 2 x 2 scatter, as the cosine of its angle to x.
            let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
            let flat = sxx - syy;
            let square = (flat.hypot(2.0 * sxy) < 1e-12) || angle.cos().abs() >= cos_max;
            (c, square)
        };
        let ((a, a_square), (b, b_square)) = (face(1.0, lo), face(-1.0, hi));
        if !(a_square && b_square) {
            return false;
        }
        let d = b - a;
        // Faces a voxel apart or less are one contact: the axis is taken as y.
        let across = d.y.abs().max(voxel);
        d.x.hypot(d.z).atan2(across) <= self.config.pad_contact_max_angle_rad
    }

    /// The candidate, or the first of its back-offs along the approach, whose checks all pass:
    /// the open arm against the map (padded), the open arm against the object's own voxels
    /// (bare, at `object_clearance_m`), and the closing sweep against the map. `Err` carries
    /// the reason the last try failed.
    #[allow(clippy::too_many_arguments)]
    fn first_free(
        &self,
        fit: Fit,
        joints: Joints,
        points_base: &[Point3d],
        voxel: f64,
        map_from_base: &Iso3d,
        object_map: &[Point3],
        obstacles: &VoxelObstacles,
    ) -> Result<(Fit, Joints), Reject> {
        let cfg = self.config;
        let (g_open, _) = self.ik.arm().gripper_limits();
        let mut why = Reject::Collision;
        let mut last_q = joints;
        for k in 0..=cfg.backoff_steps {
            let (f, q) = if k == 0 {
                (fit, joints)
            } else {
                let back = fit.base_from_tcp
                    * na::Translation3::new(0.0, 0.0, -(k as f64) * cfg.backoff_step_m);
                let Some(f) = self.fit(&back, points_base, voxel) else {
                    break;
                };
                let Ok(s) = self
                    .ik
                    .solve(&f.base_from_tcp, Frame::Tcp, IkMode::Pose, &last_q)
                else {
                    break;
                };
                (f, s.joints)
            };
            last_q = q;
            if let Some(c) = self.collision.check(&q, g_open, map_from_base, obstacles) {
                tracing::debug!(k, contact = %c, "open contact");
                why = Reject::Collision;
                continue;
            }
            if let Some(l) = self.collision.link_near_points(
                &q,
                g_open,
                map_from_base,
                object_map,
                cfg.object_clearance_m,
            ) {
                tracing::debug!(k, link = %l, "object contact");
                why = Reject::Object;
                continue;
            }
            let steps = ((f.close_rad - g_open) / cfg.closing_step_rad)
                .ceil()
                .max(1.0) as usize;
            let sweep_hits = (1..=steps).find_map(|i| {
                let g = g_open + (f.close_rad - g_open) * i as f64 / steps as f64;
                self.collision
                    .check_grasping(&q, g, map_from_base, obstacles)
            });
            if let Some(c) = sweep_hits {
                tracing::debug!(k, contact = %c, "closing contact");
                why = Reject::Closing;
                continue;
            }
            return Ok((f, q));
        }
        Err(why)
    }
}

/// The object as solid below its seen surface (arm base frame, z up): every vertical column
/// of voxels filled from the object's lowest voxel up to the column's highest, at the voxel
/// step. Sorted by column, so the output is deterministic.
pub fn solid_below(points: &[Point3d], voxel: f64) -> Vec<Point3d> {
    let Some(bottom) = points.iter().map(|p| p.z).reduce(f64::min) else {
        return Vec::new();
    };
    let mut top: std::collections::BTreeMap<(i64, i64), (f64, f64, f64)> = Default::default();
    for p in points {
        let key = ((p.x / voxel).round() as i64, (p.y / voxel).round() as i64);
        let e = top.entry(key).or_insert((p.x, p.y, p.z));
        if p.z > e.2 {
            *e = (p.x, p.y, p.z);
        }
    }
    let mut out = Vec::new();
    for (x, y, z_top) in top.into_values() {
        let n = ((z_top - bottom) / voxel).round().max(0.0) as usize;
        out.extend((0..=n).map(|k| Point3d::new(x, y, z_top - k as f64 * voxel)));
    }
    out
}

/// Top-down candidates at `config.top_down_yaws` closing directions over half a turn, at the
/// heuristic's point (the box's centre-top lowered by min(depth, H/3)), in the arm base frame.
pub fn top_down_candidates(points_base: &[Point3d], config: &GraspConfig) -> Vec<GraspCandidate> {
    let Some(first) = points_base.first() else {
        return Vec::new();
    };
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in points_base {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let h = hi.z - lo.z;
    let pick = Vec3d::new(
        0.5 * (lo.x + hi.x),
        0.5 * (lo.y + hi.y),
        hi.z - config.top_grasp_max_depth_m.min(h / 3.0),
    );
    let n = config.top_down_yaws;
    let tilts = config.top_tilt_steps;
    let mut out = Vec::new();
    for k in 0..n {
        let yaw = std::f64::consts::PI * k as f64 / n as f64;
        let up = Vec3d::new(yaw.cos(), yaw.sin(), 0.0);
        let Some(rot) = rotation_from_front_up(&-Vec3d::z(), &up) else {
            continue;
        };
        // Straight down, then leaning both ways about the closing axis (tcp y): an object
        // beyond the reach of a vertical hand is reached by a hand that leans over it.
        for t in 0..=2 * tilts {
            let signed = t as f64 - tilts as f64;
            let angle = if tilts == 0 {
                0.0
            } else {
                config.top_max_tilt_rad * signed / tilts as f64
            };
            let tilt = UnitQuatd::from_axis_angle(&Vec3d::y_axis(), angle);
            out.push(GraspCandidate {
                map_from_tcp: Iso3d::from_parts(na::Translation3::from(pick), rot * tilt),
                kind: GraspKind::TopDown,
            });
        }
    }
    out
}

/// The pad gap of the xArm gripper at drive angle `g`, metres, from the finger capsules of the
/// model (`left_finger`, `right_finger`); `None` when the model has no such links.
pub fn pad_gap_m(arm: &ArmModel, g: f64) -> Option<f64> {
    let (l, r) = (
        arm.link_index("left_finger")?,
        arm.link_index("right_finger")?,
    );
    let poses = arm.link_poses(&[0.0; super::chain::DOF], g);
    let cap = |link: usize| arm.capsules().iter().find(|c| c.link == link);
    let (cl, cr) = (cap(l)?, cap(r)?);
    let (pl, pr) = (
        poses[l].transform_point(&cl.a),
        poses[r].transform_point(&cr.a),
    );
    let gripper = poses[arm.link_index("xarm_gripper_base_link")?];
    let dy = gripper.inverse_transform_vector(&(pl - pr)).y;
    Some(dy - cl.radius - cr.radius)
}

/// The drive angle that brings the pads to `width_m` (bisection on [`pad_gap_m`]; the gap
/// shrinks monotonically as the drive closes). Widths outside the range clamp to it.
pub fn gripper_for_width(arm: &ArmModel, width_m: f64) -> Option<f64> {
    let (mut lo, mut hi) = arm.gripper_limits();
    if pad_gap_m(arm, lo)? <= width_m {
        return Some(lo);
    }
    if pad_gap_m(arm, hi)? >= width_m {
        return Some(hi);
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if pad_gap_m(arm, mid)? > width_m {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests;
