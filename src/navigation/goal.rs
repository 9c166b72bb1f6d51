//! Goal selection beside an object (DESIGN.md §5, issue 15): a free cell the base can reach,
//! at the standoff beyond the inflated footprint of the object (its voxels, not its centroid,
//! so a long table is approached at its nearest side), facing it, with the arm in reach.

use super::NavError;
use super::astar::{SearchLimits, Watch, neighbours};
use super::distance::squared_edt;
use super::grid::{Cell, NavGrid};
use super::{Pose2, wrap_angle};
use crate::config::NavigationConfig;
use crate::geometry::math::Point3;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A chosen goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Goal {
    /// Where the base centre should stop, facing the object (yaw towards its nearest cell).
    pub pose: Pose2,
    pub cell: Cell,
    /// Cost of the cheapest path from the start (A*'s cost model), metres-equivalent.
    pub travel_cost: f64,
    /// Distance from the base centre to the object's nearest footprint cell centre, metres.
    pub standoff_m: f64,
    /// Distance from the arm base to the object's nearest footprint cell centre, metres.
    pub arm_distance_m: f64,
}

/// Picks the goal for reaching `target` (its voxels, map frame) from `start`.
///
/// Candidates are the reachable free cells whose distance to the target's footprint is the
/// least available at or beyond `inflation radius + goal_standoff_m` (a cell-wide band, so all
/// sides of the object compete). A candidate faces the footprint's nearest cell; it is kept when
/// the arm base (`arm_base_offset_m` ahead) is within `arm_reach_m` of the object. The winner
/// has the least `travel_cost + relative_to_weight * d(arm base, relative_to)`; ties go to the
/// lowest cell index, so the choice is deterministic.
pub fn select_goal(
    grid: &NavGrid,
    start: Pose2,
    target: &[Point3],
    relative_to: Option<&[Point3]>,
    config: &NavigationConfig,
    limits: &SearchLimits,
) -> Result<Goal, NavError> {
    let band_m = grid.cell_size_m();
    let mut all = select_goals(grid, start, target, relative_to, config, limits, band_m)?;
    Ok(all.swap_remove(0))
}

/// The candidates of [`select_goal`] in a band `band_m` wide beyond the least standoff
/// (one cell: exactly its candidates, the first its choice), nearest the object first and then
/// by its score: for a caller that must also check what the grid cannot, such as whether the
/// arm finds a grasp from there. Never empty on `Ok`.
pub fn select_goals(
    grid: &NavGrid,
    start: Pose2,
    target: &[Point3],
    relative_to: Option<&[Point3]>,
    config: &NavigationConfig,
    limits: &SearchLimits,
    band_m: f64,
) -> Result<Vec<Goal>, NavError> {
    let start_cell = grid.cell_at(start.x, start.y).ok_or(NavError::OutsideMap {
        x: start.x,
        y: start.y,
    })?;
    if grid.is_blocked(start_cell) {
        return Err(NavError::StartOccupied {
            x: start.x,
            y: start.y,
        });
    }
    let footprint = footprint_cells(grid, target);
    if footprint.is_empty() {
        return Err(NavError::NoReachableGoal { target_cells: 0 });
    }
    let reference = relative_to.map(|r| footprint_cells(grid, r));
    let (w, h) = (grid.width(), grid.height());
    let mut sites = vec![false; w * h];
    for &i in &footprint {
        sites[i] = true;
    }
    let s = grid.cell_size_m();
    let d_fp: Vec<f64> = squared_edt(&sites, w, h)
        .into_iter()
        .map(|q| q.sqrt() * s)
        .collect();
    let travel = travel_costs(grid, grid.index(start_cell), limits)?;

    let desired = grid.inflation_radius_m() + config.goal_standoff_m;
    let eligible = |i: usize| travel[i].is_finite() && d_fp[i] >= desired - 0.5 * s;
    let Some(d_min) = (0..w * h)
        .filter(|&i| eligible(i))
        .map(|i| d_fp[i])
        .min_by(f64::total_cmp)
    else {
        return Err(NavError::NoReachableGoal {
            target_cells: footprint.len(),
        });
    };
    let mut found: Vec<(f64, Goal)> = Vec::new();
    let band = band_m.max(s);
    for i in (0..w * h).filter(|&i| eligible(i) && d_fp[i] < d_min + band) {
        let c = grid.cell(i);
        let p = grid.centre(c);
        let Some(near) = nearest(grid, &footprint, p) else {
            continue;
        };
        let yaw = (near[1] - p[1]).atan2(near[0] - p[0]);
        let arm = [
            p[0] + config.arm_base_offset_m * yaw.cos(),
            p[1] + config.arm_base_offset_m * yaw.sin(),
        ];
        let Some(arm_near) = nearest(grid, &footprint, arm) else {
            continue;
        };
        let arm_distance = dist(arm, arm_near);
        if arm_distance > config.arm_reach_m {
            continue;
        }
        let rel = reference
            .as_ref()
            .and_then(|r| nearest(grid, r, arm))
            .map_or(0.0, |q| dist(arm, q));
        let score = travel[i] + config.relative_to_weight * rel;
        found.push((
            score,
            Goal {
                pose: Pose2::new(p[0], p[1], wrap_angle(yaw)),
                cell: c,
                travel_cost: travel[i],
                standoff_m: dist(p, near),
                arm_distance_m: arm_distance,
            },
        ));
    }
    if found.is_empty() {
        return Err(NavError::NoReachableGoal {
            target_cells: footprint.len(),
        });
    }
    // Rings of one cell outwards, each by score; cells come in index order and the sort is
    // stable: ties keep the lowest index first.
    let ring = |g: &Goal| ((d_fp[grid.index(g.cell)] - d_min) / s).floor() as i64;
    found.sort_by(|a, b| ring(&a.1).cmp(&ring(&b.1)).then(a.0.total_cmp(&b.0)));
    Ok(found.into_iter().map(|(_, g)| g).collect())
}

/// Sorted, deduplicated indices of the cells holding the points' floor projection.
fn footprint_cells(grid: &NavGrid, points: &[Point3]) -> Vec<usize> {
    let mut cells: Vec<usize> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
        .filter_map(|p| grid.cell_at(f64::from(p.x), f64::from(p.y)))
        .map(|c| grid.index(c))
        .collect();
    cells.sort_unstable();
    cells.dedup();
    cells
}

/// Centre of the footprint cell nearest to `p` (first by index on ties).
fn nearest(grid: &NavGrid, cells: &[usize], p: [f64; 2]) -> Option<[f64; 2]> {
    cells
        .iter()
        .map(|&i| grid.centre(grid.cell(i)))
        .min_by(|a, b| dist(*a, p).total_cmp(&dist(*b, p)))
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Dijkstra from `start` over free cells with A*'s edge costs: the travel cost of every
/// reachable cell (infinite elsewhere).
fn travel_costs(grid: &NavGrid, start: usize, limits: &SearchLimits) -> Result<Vec<f64>, NavError> {
    #[derive(PartialEq)]
    struct Item(f64, usize);
    impl Eq for Item {}
    impl Ord for Item {
        fn cmp(&self, o: &Self) -> Ordering {
            o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
        }
    }
    impl PartialOrd for Item {
        fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
            Some(self.cmp(o))
        }
    }
    let watch = Watch::new(limits);
    let mut cost = vec![f64::INFINITY; grid.width() * grid.height()];
    let mut heap = BinaryHeap::new();
    let mut nb = [(0usize, 0.0f64); 8];
    cost[start] = 0.0;
    heap.push(Item(0.0, start));
    let mut expanded = 0;
    while let Some(Item(c, i)) = heap.pop() {
        if c > cost[i] {
            continue;
        }
        expanded += 1;
        watch.check(expanded)?;
        let k = neighbours(grid, i, &mut nb);
        for &(j, step) in &nb[..k] {
            if c + step < cost[j] {
                cost[j] = c + step;
                heap.push(Item(cost[j], j));
            }
        }
    }
    Ok(cost)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::GridInput;
    use crate::sim::box_world::{Box3, BoxWorld};

    fn world() -> BoxWorld {
        BoxWorld {
            size: [6.0, 5.0],
            boxes: vec![
                // A long table along x.
                Box3 {
                    min: [1.0, 2.0, 0.0],
                    max: [5.0, 2.8, 0.75],
                },
                // A cabinet near the table's east end, below it.
                Box3 {
                    min: [4.2, 0.6, 0.0],
                    max: [4.8, 1.1, 0.9],
                },
            ],
        }
    }

    fn grid(w: &BoxWorld) -> Result<NavGrid, NavError> {
        let voxels = w.object_voxels(0.02);
        let floor = w.floor_points(0.04);
        NavGrid::build(
            &GridInput {
                object_voxels: &voxels,
                voxel_size_m: 0.02,
                observed_points: &floor,
            },
            &NavigationConfig::default(),
        )
    }

    #[test]
    fn long_table_is_approached_at_its_nearest_side() -> Result<(), NavError> {
        let w = world();
        let g = grid(&w)?;
        let cfg = NavigationConfig::default();
        let table = w.box_voxels(0, 0.02);
        let lim = SearchLimits::unlimited();
        // From below the table's west end: the goal is below the table, not at its centroid.
        let goal = select_goal(&g, Pose2::new(1.5, 0.8, 0.0), &table, None, &cfg, &lim)?;
        assert!(goal.pose.y < 2.0, "{goal:?}");
        assert!(goal.pose.x < 2.5, "nearest part of the side: {goal:?}");
        assert!(
            (goal.pose.yaw - std::f64::consts::FRAC_PI_2).abs() < 0.2,
            "faces +y: {goal:?}"
        );
        let clearance = w.boxes[0].distance_xy(goal.pose.x, goal.pose.y);
        assert!(
            clearance > cfg.robot_radius_m + cfg.goal_standoff_m - 0.05,
            "{clearance}"
        );
        assert!(
            clearance < cfg.inflation_radius_m() + cfg.goal_standoff_m + 0.1,
            "{clearance}"
        );
        assert!(!g.is_blocked(goal.cell));
        // From above: the north side.
        let goal = select_goal(&g, Pose2::new(3.0, 4.3, 0.0), &table, None, &cfg, &lim)?;
        assert!(goal.pose.y > 2.8, "{goal:?}");
        Ok(())
    }

    #[test]
    fn relative_to_pulls_the_goal_towards_the_reference() -> Result<(), NavError> {
        let w = world();
        let g = grid(&w)?;
        let cfg = NavigationConfig::default();
        let table = w.box_voxels(0, 0.02);
        let cabinet = w.box_voxels(1, 0.02);
        let lim = SearchLimits::unlimited();
        let plain = select_goal(&g, Pose2::new(1.5, 0.8, 0.0), &table, None, &cfg, &lim)?;
        let near = select_goal(
            &g,
            Pose2::new(1.5, 0.8, 0.0),
            &table,
            Some(&cabinet),
            &cfg,
            &lim,
        )?;
        assert!(
            near.pose.x > 3.5,
            "the table's end nearest the cabinet: {near:?} vs {plain:?}"
        );
        Ok(())
    }

    #[test]
    fn unreachable_and_degenerate_targets_are_typed() -> Result<(), NavError> {
        let w = world();
        let g = grid(&w)?;
        let cfg = NavigationConfig::default();
        let lim = SearchLimits::unlimited();
        let start = Pose2::new(1.5, 0.8, 0.0);
        assert_eq!(
            select_goal(&g, start, &[], None, &cfg, &lim),
            Err(NavError::NoReachableGoal { target_cells: 0 })
        );
        // An object in the middle of the table is beyond the arm's reach from every side.
        let mug = vec![Point3::new(3.0, 2.4, 0.8); 4];
        let tight = NavigationConfig {
            arm_reach_m: 0.3,
            ..cfg.clone()
        };
        assert!(matches!(
            select_goal(&g, start, &mug, None, &tight, &lim),
            Err(NavError::NoReachableGoal { target_cells: 1 })
        ));
        // ... but within the default 0.7 m reach.
        let goal = select_goal(&g, start, &mug, None, &cfg, &lim)?;
        assert!(goal.arm_distance_m <= 0.7);
        assert!(matches!(
            select_goal(&g, Pose2::new(3.0, 2.05, 0.0), &mug, None, &cfg, &lim),
            Err(NavError::StartOccupied { .. })
        ));
        assert!(matches!(
            select_goal(&g, Pose2::new(30.0, 2.4, 0.0), &mug, None, &cfg, &lim),
            Err(NavError::OutsideMap { .. })
        ));
        Ok(())
    }
}
