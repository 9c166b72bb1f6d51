use super::*;
use crate::sim::box_world::{Box3, BoxWorld};

type R = Result<(), NavError>;

fn column(x: f32, y: f32, n: usize, z0: f32, dz: f32) -> Vec<Point3> {
    (0..n)
        .map(|k| Point3::new(x, y, z0 + k as f32 * dz))
        .collect()
}

fn floor(size: f32) -> Vec<Point3> {
    let mut out = Vec::new();
    let n = (size / 0.02) as usize;
    for j in 0..n {
        for i in 0..n {
            out.push(Point3::new(
                0.01 + i as f32 * 0.02,
                0.01 + j as f32 * 0.02,
                0.0,
            ));
        }
    }
    out
}

fn input<'a>(voxels: &'a [Point3], observed: &'a [Point3], v: f64) -> GridInput<'a> {
    GridInput {
        object_voxels: voxels,
        voxel_size_m: v,
        observed_points: observed,
    }
}

#[test]
fn obstacle_needs_the_scaled_count_in_the_height_band() -> R {
    // DovSG's count, where the arithmetic is easy to follow.
    let cfg = NavigationConfig {
        obstacle_voxels_at_1cm: 100,
        ..Default::default()
    };
    let fl = floor(2.0);
    // 100 voxels of 1 cm in one cell between z 0.1 and 1.09: an obstacle.
    let mut v = column(1.02, 1.02, 100, 0.1, 0.01);
    let g = NavGrid::build_in_bounds(&input(&v, &fl, 0.01), [0.0; 2], [2.0; 2], &cfg)?;
    let c = g
        .cell_at(1.02, 1.02)
        .ok_or(NavError::NoPath { expanded: 0 })?;
    assert!(g.is_obstacle(c) && g.is_lethal(c) && g.is_blocked(c));
    // 99 are not; voxels below 0.1 m or above 1.3 m never count.
    v.pop();
    v.extend(column(1.02, 1.02, 9, 0.0, 0.01));
    v.extend(column(1.02, 1.02, 50, 1.31, 0.01));
    let g = NavGrid::build_in_bounds(&input(&v, &fl, 0.01), [0.0; 2], [2.0; 2], &cfg)?;
    assert!(!g.is_obstacle(c) && !g.is_blocked(c));
    // At 2 cm voxels, 25 suffice (surface-area scaling).
    let v = column(1.02, 1.02, 25, 0.1, 0.02);
    let g = NavGrid::build_in_bounds(&input(&v, &fl, 0.02), [0.0; 2], [2.0; 2], &cfg)?;
    assert!(g.is_obstacle(c));
    Ok(())
}

#[test]
fn inflation_and_distance_are_exact_around_one_obstacle() -> R {
    let cfg = NavigationConfig::default();
    let fl = floor(3.0);
    let v = column(1.525, 1.525, 200, 0.2, 0.005);
    let g = NavGrid::build_in_bounds(&input(&v, &fl, 0.01), [0.0; 2], [3.0; 2], &cfg)?;
    let o = g
        .cell_at(1.525, 1.525)
        .ok_or(NavError::NoPath { expanded: 0 })?;
    let r = cfg.inflation_radius_m();
    let mut blocked = 0;
    for y in 10..50 {
        for x in 10..50 {
            let c = Cell { x, y };
            let d =
                0.05 * ((x as f64 - o.x as f64).powi(2) + (y as f64 - o.y as f64).powi(2)).sqrt();
            assert_eq!(
                g.distance_at(g.index(c)),
                d.min(g.distance_cap_m()),
                "{c:?}"
            );
            assert_eq!(g.is_blocked(c), d < r);
            blocked += usize::from(g.is_blocked(c));
            let p = g.penalty_at(g.index(c));
            assert!(p >= 0.0 && p <= cfg.proximity_weight);
        }
    }
    // Exactly the cells whose centre is closer than the inflation radius.
    let expect = (-4i32..=4)
        .flat_map(|dy| (-4i32..=4).map(move |dx| (dx, dy)))
        .filter(|(dx, dy)| f64::from(dx * dx + dy * dy).sqrt() * 0.05 < r)
        .count();
    assert_eq!(blocked, expect);
    Ok(())
}

#[test]
fn unseen_cells_block_only_when_conservative() -> R {
    let fl: Vec<Point3> = floor(2.0).into_iter().filter(|p| p.x < 1.0).collect();
    let cfg = NavigationConfig::default();
    let g = NavGrid::build_in_bounds(&input(&[], &fl, 0.01), [0.0; 2], [2.0; 2], &cfg)?;
    assert!(g.is_free_at_point(0.5, 1.0));
    assert!(
        !g.is_free_at_point(0.9, 1.0),
        "within the inflation of the unknown half (it reaches the map's edge)"
    );
    assert!(!g.is_free_at_point(1.5, 1.0));
    // An unseen pocket inside seen floor is blocked, and inflated only when asked.
    let ring: Vec<Point3> = floor(2.0)
        .into_iter()
        .filter(|p| (p.x - 1.0).abs().max((p.y - 1.0).abs()) > 0.2)
        .collect();
    let g = NavGrid::build_in_bounds(&input(&[], &ring, 0.01), [0.0; 2], [2.0; 2], &cfg)?;
    assert!(!g.is_free_at_point(1.0, 1.0), "the pocket itself");
    assert!(g.is_free_at_point(1.0, 1.3), "beside the pocket");
    let wary = NavigationConfig {
        inflate_unknown: true,
        ..cfg.clone()
    };
    let g = NavGrid::build_in_bounds(&input(&[], &ring, 0.01), [0.0; 2], [2.0; 2], &wary)?;
    assert!(
        !g.is_free_at_point(1.0, 1.3),
        "within the pocket's inflation"
    );
    let open = NavigationConfig {
        conservative: false,
        ..cfg
    };
    let g = NavGrid::build_in_bounds(&input(&[], &fl, 0.01), [0.0; 2], [2.0; 2], &open)?;
    assert!(g.is_free_at_point(1.5, 1.0));
    assert!(!g.is_known(Cell { x: 30, y: 20 }));
    Ok(())
}

#[test]
fn local_rebuild_equals_full_rebuild() -> R {
    let cfg = NavigationConfig::default();
    for seed in 0..12u64 {
        let before = BoxWorld::random(seed, [6.0, 5.0], 6, 0.6);
        let mut after = before.clone();
        // Remove one box and add another (an object moved).
        let removed = after.boxes.remove(0);
        let added = Box3 {
            min: [0.8 + seed as f64 * 0.2, 0.7, 0.0],
            max: [1.4 + seed as f64 * 0.2, 1.2, 0.6],
        };
        after.boxes.push(added);
        let (v0, v1) = (before.object_voxels(0.02), after.object_voxels(0.02));
        let fl = before.floor_points(0.04);
        let bounds = ([-0.25, -0.25], [6.25, 5.25]);
        let mut local = NavGrid::build_in_bounds(&input(&v0, &fl, 0.02), bounds.0, bounds.1, &cfg)?;
        let full = NavGrid::build_in_bounds(&input(&v1, &fl, 0.02), bounds.0, bounds.1, &cfg)?;
        assert!(local != full);
        for b in [removed, added] {
            // Surface voxel centres lie up to half a voxel outside the box.
            let touched = local.update_region(
                &input(&v1, &fl, 0.02),
                [b.min[0] - 0.01, b.min[1] - 0.01],
                [b.max[0] + 0.01, b.max[1] + 0.01],
            )?;
            assert!(touched.is_some());
        }
        assert!(local == full, "seed {seed}: {local:?} vs {full:?}");
    }
    Ok(())
}

#[test]
fn local_rebuild_outside_or_with_another_voxel_size() -> R {
    let cfg = NavigationConfig::default();
    let fl = floor(1.0);
    let mut g = NavGrid::build_in_bounds(&input(&[], &fl, 0.01), [0.0; 2], [1.0; 2], &cfg)?;
    let before = g.clone();
    assert_eq!(
        g.update_region(&input(&[], &fl, 0.01), [5.0, 5.0], [6.0, 6.0])?,
        None
    );
    assert_eq!(g, before);
    assert!(matches!(
        g.update_region(&input(&[], &fl, 0.02), [0.0, 0.0], [1.0, 1.0]),
        Err(NavError::InvalidInput { .. })
    ));
    Ok(())
}

#[test]
fn occupancy_round_trip_keeps_every_layer_the_planner_reads() -> R {
    let cfg = NavigationConfig::default();
    let w = BoxWorld::random(5, [4.0, 3.0], 3, 0.6);
    let (v, fl) = (w.object_voxels(0.02), w.floor_points(0.04));
    let g = NavGrid::build(&input(&v, &fl, 0.02), &cfg)?;
    let occ = g.to_occupancy(false);
    assert_eq!(occ.data.len(), g.width() * g.height());
    assert!(occ.data.iter().all(|&d| d == 0 || d == 100 || d == -1));
    assert!(occ.data.contains(&100) && occ.data.contains(&-1) && occ.data.contains(&0));
    let back = NavGrid::from_occupancy(&occ, &cfg)?;
    assert_eq!(back.to_occupancy(false), occ);
    for i in 0..g.width() * g.height() {
        assert_eq!(back.blocked_at(i), g.blocked_at(i));
        assert_eq!(back.distance_at(i), g.distance_at(i));
    }
    // The inflated layer marks more cells occupied.
    let inflated = g.to_occupancy(true);
    let count = |o: &OccupancyGridData| o.data.iter().filter(|&&d| d == 100).count();
    assert!(count(&inflated) > count(&occ));
    let mut bad = occ.clone();
    bad.data.pop();
    assert!(NavGrid::from_occupancy(&bad, &cfg).is_err());
    Ok(())
}

#[test]
fn degenerate_inputs() -> R {
    let cfg = NavigationConfig::default();
    let g = NavGrid::build(&input(&[], &[], 0.01), &cfg)?;
    assert_eq!((g.width(), g.height()), (0, 0));
    assert_eq!(g.cell_at(0.0, 0.0), None);
    assert!(g.to_occupancy(true).data.is_empty());
    // Non-finite points are skipped, not spread over the grid.
    let nan = vec![Point3::new(f32::NAN, 0.0, 0.5), Point3::new(0.5, 0.5, 0.0)];
    let g = NavGrid::build(&input(&nan, &[], 0.01), &cfg)?;
    assert!(g.width() > 0 && g.width() < 20);
    assert!(NavGrid::build(&input(&[], &[], 0.0), &cfg).is_err());
    let far = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1e6, 1e6, 0.0)];
    assert!(NavGrid::build(&input(&far, &[], 0.01), &cfg).is_err());
    Ok(())
}

#[test]
fn ranger_mini_footprint_inflates_by_its_circumscribed_radius() -> R {
    let fl = floor(3.0);
    let v = column(1.525, 1.525, 200, 0.2, 0.005);
    let ranger = NavigationConfig {
        footprint_length_m: 0.738,
        footprint_width_m: 0.5,
        ..Default::default()
    };
    let g = NavGrid::build_in_bounds(&input(&v, &fl, 0.01), [0.0; 2], [3.0; 2], &ranger)?;
    assert!(!g.is_free_at_point(1.525 + 0.45, 1.525));
    assert!(g.is_free_at_point(1.525 + 0.5, 1.525));
    Ok(())
}

#[test]
fn a_table_top_seen_from_above_blocks_the_cells_under_it() -> R {
    // What the memory holds of a table seen from above: one layer of 1 cm surface voxels at
    // 0.74 m over 0.8 x 0.6 m (25 per 5 cm cell), no legs seen.
    let mut top = Vec::new();
    for j in 0..60 {
        for i in 0..80 {
            top.push(Point3::new(
                0.605 + i as f32 * 0.01,
                0.705 + j as f32 * 0.01,
                0.74,
            ));
        }
    }
    let fl = floor(2.0);
    let under = |cfg: &NavigationConfig| -> Result<bool, NavError> {
        let g = NavGrid::build_in_bounds(&input(&top, &fl, 0.01), [0.0; 2], [2.0; 2], cfg)?;
        let c = g
            .cell_at(1.0, 1.0)
            .ok_or(NavError::NoPath { expanded: 0 })?;
        Ok(g.is_obstacle(c))
    };
    assert!(
        under(&NavigationConfig::default())?,
        "the base would drive under the table"
    );
    // DovSG's count lets the base under it.
    let dovsg = NavigationConfig {
        obstacle_voxels_at_1cm: 100,
        ..Default::default()
    };
    assert!(!under(&dovsg)?);
    Ok(())
}
