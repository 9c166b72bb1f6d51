//! Grasp tests on boxes whose answers are known: DovSG's heuristic cases, antipodal pairs on
//! opposite faces, and the planner's filters on an object standing on a table.

use super::*;
use crate::config::{CollisionConfig, ManipulationConfig};
use crate::manipulation::collision::box_voxels;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Surface voxels of the box [lo, hi] with outward face normals (corner voxels take one face).
fn box_surface(lo: Point3, hi: Point3, step: Real) -> (Vec<Point3>, Vec<Vec3>) {
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    let eps = 1e-4;
    for p in box_voxels(lo, hi, step) {
        let n = if (p.z - hi.z).abs() < eps {
            Vec3::z()
        } else if (p.z - lo.z).abs() < eps {
            -Vec3::z()
        } else if (p.x - hi.x).abs() < eps {
            Vec3::x()
        } else if (p.x - lo.x).abs() < eps {
            -Vec3::x()
        } else if (p.y - hi.y).abs() < eps {
            Vec3::y()
        } else if (p.y - lo.y).abs() < eps {
            -Vec3::y()
        } else {
            continue;
        };
        pts.push(p);
        nrm.push(n);
    }
    (pts, nrm)
}

fn to_f64(p: &[Point3]) -> Vec<Point3d> {
    p.iter().map(|p| p.coords.cast::<f64>().into()).collect()
}

#[test]
fn heuristic_top_down_is_lowered_by_a_third_of_a_short_object() -> TestResult {
    let cfg = GraspConfig::default();
    // 6 x 4 x 9 cm: H = 0.09 <= 2 max(W) = 0.12: top-down, lowered by min(0.05, 0.03).
    let pts = box_voxels(
        Point3::new(0.4, -0.02, 0.3),
        Point3::new(0.46, 0.02, 0.39),
        0.01,
    );
    let g = heuristic_grasp(&to_f64(&pts), &cfg).ok_or("no grasp")?;
    assert_eq!(g.kind, GraspKind::TopDown);
    let t = g.map_from_tcp.translation.vector;
    assert!((t - Vec3d::new(0.43, 0.0, 0.36)).norm() < 1e-6, "{t:?}");
    // Wx > Wy: DovSG's default frame diag(1, -1, -1), closing along y (the narrow side).
    let m = g.map_from_tcp.rotation.to_rotation_matrix();
    assert!((m.matrix() - na::Matrix3::from_diagonal(&Vec3d::new(1.0, -1.0, -1.0))).norm() < 1e-9);
    // Wy > Wx: closing along x instead.
    let pts = box_voxels(
        Point3::new(0.4, -0.03, 0.3),
        Point3::new(0.44, 0.03, 0.35),
        0.01,
    );
    let g = heuristic_grasp(&to_f64(&pts), &cfg).ok_or("no grasp")?;
    let y = g.map_from_tcp.rotation * Vec3d::y();
    assert!(y.x.abs() > 0.999, "{y:?}");
    // A deep object: lowered by the 0.05 m cap (H/3 = 0.067).
    let pts = box_voxels(
        Point3::new(0.4, -0.06, 0.3),
        Point3::new(0.52, 0.06, 0.5),
        0.01,
    );
    let g = heuristic_grasp(&to_f64(&pts), &cfg).ok_or("no grasp")?;
    assert!((g.map_from_tcp.translation.z - 0.45).abs() < 1e-6);
    Ok(())
}

#[test]
fn heuristic_side_grasp_for_tall_objects_and_empty_input() -> TestResult {
    let cfg = GraspConfig::default();
    // 4 x 4 x 20 cm: H > 2 max(W): from the side along base +x, at half height.
    let pts = box_voxels(
        Point3::new(0.4, -0.02, 0.3),
        Point3::new(0.44, 0.02, 0.5),
        0.01,
    );
    let g = heuristic_grasp(&to_f64(&pts), &cfg).ok_or("no grasp")?;
    assert_eq!(g.kind, GraspKind::Side);
    assert!((g.map_from_tcp.translation.z - 0.4).abs() < 1e-6);
    assert!((g.map_from_tcp.rotation * Vec3d::z() - Vec3d::x()).norm() < 1e-9);
    assert_eq!(heuristic_grasp(&[], &cfg), None);
    // DovSG's frame builder refuses a degenerate front/up pair.
    assert!(rotation_from_front_up(&Vec3d::z(), &Vec3d::z()).is_none());
    Ok(())
}

#[test]
fn antipodal_pairs_close_across_opposite_faces() {
    let cfg = GraspConfig::default();
    let (pts, nrm) = box_surface(
        Point3::new(0.4, -0.02, 0.3),
        Point3::new(0.46, 0.02, 0.36),
        0.01,
    );
    let obj = ObjectCloud {
        points: &pts,
        normals: &nrm,
        voxel_size_m: 0.01,
    };
    let c = antipodal_candidates(&obj, &cfg);
    assert!(!c.is_empty());
    for g in &c {
        let y = g.map_from_tcp.rotation * Vec3d::y();
        // Closing along a face normal (x, y or z of the box), never diagonally.
        assert!(y.abs().max() > 0.999, "{y:?}");
    }
    // Seeded: the same input gives the same candidates.
    assert_eq!(c, antipodal_candidates(&obj, &cfg));
    // A box wider than the opening in every direction has no pair.
    let (pts, nrm) = box_surface(Point3::new(0.0, 0.0, 0.0), Point3::new(0.2, 0.2, 0.2), 0.01);
    let big = ObjectCloud {
        points: &pts,
        normals: &nrm,
        voxel_size_m: 0.01,
    };
    assert!(antipodal_candidates(&big, &cfg).is_empty());
}

#[test]
fn cost_is_dovsg_weighting_of_rotation_and_translation() {
    let ready = Iso3d::translation(0.1, 0.0, 0.5);
    let moved = Iso3d::translation(0.4, 0.0, 0.9);
    assert!((grasp_cost(&moved, &ready, 0.7) - 0.3 * 0.5).abs() < 1e-12);
    let turned = ready * Iso3d::rotation(Vec3d::new(0.0, 0.0, 1.0));
    assert!((grasp_cost(&turned, &ready, 0.7) - 0.7).abs() < 1e-12);
}

#[test]
fn gripper_width_maps_onto_the_drive_angle() -> TestResult {
    let arm = ArmModel::xarm6()?;
    // Open: the 0.085 m of the xArm gripper; closed: the pads meet.
    assert!((pad_gap_m(&arm, 0.0).ok_or("no fingers")? - 0.085).abs() < 1e-3);
    assert!(pad_gap_m(&arm, 0.85).ok_or("no fingers")?.abs() < 3e-3);
    let g = gripper_for_width(&arm, 0.04).ok_or("no fingers")?;
    assert!((pad_gap_m(&arm, g).ok_or("no fingers")? - 0.04).abs() < 1e-6);
    assert_eq!(gripper_for_width(&arm, 0.2), Some(0.0));
    Ok(())
}

#[test]
fn planner_picks_a_box_on_a_table_and_counts_filters() -> TestResult {
    let arm = ArmModel::xarm6()?;
    let mut cfg = ManipulationConfig::default();
    cfg.grasp.antipodal_samples = 24;
    let ik = IkSolver::new(&arm, &cfg.ik, cfg.ready_joints_rad);
    let cc = CollisionChecker::new(&arm, &CollisionConfig::default());
    // Table top at z = 0.10..0.12 in front of the arm; a 4 x 4 x 8 cm box on it at x = 0.45.
    let table = box_voxels(
        Point3::new(0.25, -0.3, 0.1),
        Point3::new(0.75, 0.3, 0.12),
        0.01,
    );
    let (obj_pts, obj_nrm) = box_surface(
        Point3::new(0.43, -0.02, 0.13),
        Point3::new(0.47, 0.02, 0.21),
        0.01,
    );
    let scene = VoxelObstacles::new(&table, 0.01, &[])?;
    let planner = GraspPlanner {
        ik: &ik,
        collision: &cc,
        config: &cfg.grasp,
        ready: cfg.ready_joints_rad,
    };
    let object = ObjectCloud {
        points: &obj_pts,
        normals: &obj_nrm,
        voxel_size_m: 0.01,
    };
    // External candidates: one out of reach, one from below the table top.
    let far = Iso3d::translation(3.0, 0.0, 0.2);
    let below = Iso3d::from_parts(
        na::Translation3::new(0.45, 0.0, 0.15),
        UnitQuatd::identity(),
    );
    let report = planner.plan(&object, &scene, &Iso3d::identity(), &[far, below])?;
    let best = report.best.as_ref().ok_or("no grasp")?;
    // The far pose has nothing between its pads; tried candidates are counted up to the winner.
    assert!(report.removed_opening > 0, "{report:?}");
    let removed = report.removed_ik
        + report.removed_collision
        + report.removed_object
        + report.removed_closing;
    assert_eq!(removed + 1, report.tried, "{report:?}");
    assert!(
        report.tried + report.removed_opening + report.removed_slip == report.candidates
            || report.tried < report.candidates
    );
    // The pads straddle the box centred: its centre lies on the tool's closing axis.
    let c = best
        .base_from_tcp
        .inverse_transform_point(&Point3d::new(0.45, 0.0, 0.17));
    assert!(c.y.abs() < 1e-6, "{c:?}");
    // The winner is reachable, free, between 4 and 5 cm wide, and cheapest among survivors.
    let fk = arm.fk(&best.joints, Frame::Tcp);
    assert!((fk.translation.vector - best.base_from_tcp.translation.vector).norm() < 1e-4);
    assert!(
        cc.check(&best.joints, 0.0, &Iso3d::identity(), &scene)
            .is_none()
    );
    // Open, the bare links keep the clearance from the box's own voxels.
    assert!(
        cc.link_near_points(
            &best.joints,
            0.0,
            &Iso3d::identity(),
            &obj_pts,
            cfg.grasp.object_clearance_m
        )
        .is_none()
    );
    assert!(
        best.width_m >= 0.0399 && best.width_m <= 0.051,
        "{}",
        best.width_m
    );
    // Same inputs, same answer (seeded).
    assert_eq!(
        planner.plan(&object, &scene, &Iso3d::identity(), &[far, below])?,
        report
    );
    // A base pose moves the whole problem: the same box 5 m away in map, base next to it.
    let map_from_base = Iso3d::translation(5.0, 0.0, 0.0);
    let shift = |v: &[Point3]| {
        v.iter()
            .map(|p| p + Vec3::new(5.0, 0.0, 0.0))
            .collect::<Vec<_>>()
    };
    let (t2, o2) = (shift(&table), shift(&obj_pts));
    let scene2 = VoxelObstacles::new(&t2, 0.01, &[])?;
    let obj2 = ObjectCloud {
        points: &o2,
        normals: &obj_nrm,
        voxel_size_m: 0.01,
    };
    let r2 = planner.plan(&obj2, &scene2, &map_from_base, &[])?;
    let b2 = r2.best.ok_or("no grasp after the move")?;
    assert!((b2.cost - best.cost).abs() < 1e-3 || b2.cost <= best.cost);
    Ok(())
}

#[test]
fn planner_input_errors_are_typed() -> TestResult {
    let arm = ArmModel::xarm6()?;
    let cfg = ManipulationConfig::default();
    let ik = IkSolver::new(&arm, &cfg.ik, cfg.ready_joints_rad);
    let cc = CollisionChecker::new(&arm, &CollisionConfig::default());
    let planner = GraspPlanner {
        ik: &ik,
        collision: &cc,
        config: &cfg.grasp,
        ready: cfg.ready_joints_rad,
    };
    let scene = VoxelObstacles::empty();
    let empty = ObjectCloud {
        points: &[],
        normals: &[],
        voxel_size_m: 0.01,
    };
    assert_eq!(
        planner.plan(&empty, &scene, &Iso3d::identity(), &[]),
        Err(GraspError::EmptyObject)
    );
    let p = [Point3::origin()];
    let mismatched = ObjectCloud {
        points: &p,
        normals: &[],
        voxel_size_m: 0.01,
    };
    assert_eq!(
        planner.plan(&mismatched, &scene, &Iso3d::identity(), &[]),
        Err(GraspError::NormalCount {
            points: 1,
            normals: 0
        })
    );
    Ok(())
}

#[test]
fn a_pen_on_a_table_is_grasped_with_the_fingertips_clear_of_the_top() -> TestResult {
    let arm = ArmModel::xarm6()?;
    let cfg = ManipulationConfig::default();
    let ik = IkSolver::new(&arm, &cfg.ik, cfg.ready_joints_rad);
    let cc = CollisionChecker::new(&arm, &cfg.collision);
    // Table top voxels centred at z = 0.10 (surface 0.105); a pen 14 cm long and 1.4 cm thick
    // lying along y on it: two voxel layers at z = 0.11 and 0.12.
    let table = box_voxels(
        Point3::new(0.25, -0.3, 0.1),
        Point3::new(0.75, 0.3, 0.1),
        0.01,
    );
    let (pts, nrm) = box_surface(
        Point3::new(0.45, -0.07, 0.11),
        Point3::new(0.46, 0.07, 0.12),
        0.01,
    );
    let scene = VoxelObstacles::new(&table, 0.01, &[])?;
    let planner = GraspPlanner {
        ik: &ik,
        collision: &cc,
        config: &cfg.grasp,
        ready: cfg.ready_joints_rad,
    };
    let object = ObjectCloud {
        points: &pts,
        normals: &nrm,
        voxel_size_m: 0.01,
    };
    let report = planner.plan(&object, &scene, &Iso3d::identity(), &[])?;
    let best = report.best.as_ref().ok_or("no grasp of the pen")?;
    // Across the pen (closing along x), 1 cm between the voxel centres.
    let y = best.base_from_tcp.rotation * Vec3d::y();
    assert!(y.x.abs() > 0.99, "{y:?}");
    assert!((best.width_m - 0.01).abs() < 1e-6, "{}", best.width_m);
    // Closing a voxel past that width, nothing but the pen is touched: the fingertips that dip
    // as the four-bar closes stay above the table's voxels.
    let close = gripper_for_width(&arm, 0.0).ok_or("no fingers")?;
    for k in 0..=10 {
        let g = close * k as f64 / 10.0;
        assert_eq!(
            cc.check_grasping(&best.joints, g, &Iso3d::identity(), &scene),
            None,
            "drive {g}"
        );
    }
    // Without the back-off the pen's own mid line would put the fingertips into the table.
    let mut shallow = cfg.grasp.clone();
    shallow.backoff_steps = 0;
    shallow.top_down_yaws = 0;
    shallow.antipodal_samples = 0;
    let stiff = GraspPlanner {
        config: &shallow,
        ..planner
    };
    let r = stiff.plan(&object, &scene, &Iso3d::identity(), &[])?;
    assert!(
        r.best.is_none() && r.removed_closing + r.removed_collision > 0,
        "{r:?}"
    );
    Ok(())
}
