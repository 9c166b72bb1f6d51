//! The drive loop: the [`Follower`] against a [`Base`] at the follower's rate. It reads the
//! newest odometry, puts it in the map frame, steps the follower and sends its command, and it
//! stops the base (a zero Twist) on every way out: goal reached, a typed navigation failure,
//! odometry that stopped coming, a robot error, or the caller's cancel flag.
//!
//! The map frame comes from where the base starts: the first odometry reading is taken to be
//! at `start` (the pose the plan starts from), so `map_from_odom = start ∘ odom_first⁻¹`. A
//! relocaliser that corrects `map -> odom` while driving is the daemon's (issue 17).

use super::{Control, Follower, NavError, NavGrid, Pose2, Twist};
use crate::config::FollowerConfig;
use crate::robot::{Base, RobotError, compose, inverse};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why driving stopped short of the goal. The base has been sent a stop in every case.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    #[error(
        "no odometry within {waited_s:.1} s (navigation.follower.first_odom_timeout_s): is the \
         base driver running and publishing on the odometry topic?"
    )]
    NoOdometry { waited_s: f64 },
    #[error(
        "odometry stopped: the newest reading is {age_s:.2} s old (limit {limit_s:.2} s, \
         navigation.follower.odom_timeout_s)"
    )]
    StaleOdometry { age_s: f64, limit_s: f64 },
    #[error("cancelled {remaining_m:.2} m from the goal")]
    Cancelled { remaining_m: f64 },
    #[error(transparent)]
    Nav(#[from] NavError),
    #[error(transparent)]
    Robot(#[from] RobotError),
}

/// How a drive that reached its goal went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Driven {
    /// Where odometry (in the map frame) put the base when it stopped.
    pub final_pose: Pose2,
    /// Time from the first odometry to the stop, seconds on the base's clock.
    pub time_s: f64,
    /// Velocity commands sent (the final stop included).
    pub commands: usize,
    /// Path length driven according to odometry, metres.
    pub travelled_m: f64,
}

/// Drives `base` along `follower`'s path from `start` (map frame), checking the path ahead in
/// `grid`. `on_pose` sees each map-frame pose the follower is given (for a live display or a
/// log). Returns when the goal is reached or on the first failure, with the base stopped.
pub fn drive<B: Base + ?Sized>(
    base: &mut B,
    start: Pose2,
    follower: &mut Follower,
    grid: &NavGrid,
    cfg: &FollowerConfig,
    cancel: &AtomicBool,
    mut on_pose: impl FnMut(f64, Pose2),
) -> Result<Driven, DriveError> {
    let r = drive_inner(base, start, follower, grid, cfg, cancel, &mut on_pose);
    if r.is_err() {
        // Stop whatever went wrong; a failing stop is logged, the first error is the answer.
        if let Err(e) = base.command(Twist::ZERO) {
            tracing::error!("cannot stop the base after a failed drive: {e}");
        }
    }
    r
}

fn drive_inner<B: Base + ?Sized>(
    base: &mut B,
    start: Pose2,
    follower: &mut Follower,
    grid: &NavGrid,
    cfg: &FollowerConfig,
    cancel: &AtomicBool,
    on_pose: &mut impl FnMut(f64, Pose2),
) -> Result<Driven, DriveError> {
    let period = 1.0 / cfg.rate_hz;
    let t_begin = base.now_s();
    let first = loop {
        if let Some(o) = base.odometry()? {
            break o;
        }
        let waited_s = base.now_s() - t_begin;
        if waited_s > cfg.first_odom_timeout_s {
            return Err(DriveError::NoOdometry { waited_s });
        }
        if cancel.load(Ordering::Relaxed) {
            return Err(DriveError::Cancelled {
                remaining_m: follower.remaining_m(),
            });
        }
        base.wait_until(base.now_s() + period)?;
    };
    let map_from_odom = compose(&start, &inverse(&first.pose));
    let t0 = base.now_s();
    let mut next = t0;
    let mut commands = 0;
    let mut travelled_m = 0.0;
    let mut last: Option<Pose2> = None;
    loop {
        let now = base.now_s();
        if cancel.load(Ordering::Relaxed) {
            return Err(DriveError::Cancelled {
                remaining_m: follower.remaining_m(),
            });
        }
        let odom = base.odometry()?.unwrap_or(first);
        let age_s = now - odom.received_s;
        if age_s > cfg.odom_timeout_s {
            return Err(DriveError::StaleOdometry {
                age_s,
                limit_s: cfg.odom_timeout_s,
            });
        }
        let pose = compose(&map_from_odom, &odom.pose);
        if let Some(p) = last {
            travelled_m += p.distance(&pose);
        }
        last = Some(pose);
        on_pose(now, pose);
        match follower.step(now, pose, grid)? {
            Control::Drive(tw) => base.command(tw)?,
            Control::Reached => {
                base.command(Twist::ZERO)?;
                return Ok(Driven {
                    final_pose: pose,
                    time_s: now - t0,
                    commands: commands + 1,
                    travelled_m,
                });
            }
        }
        commands += 1;
        // Fixed-rate ticks; after an overrun the loop picks up from now instead of bursting.
        next = (next + period).max(base.now_s());
        base.wait_until(next)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NavigationConfig;
    use crate::navigation::{GridInput, SearchLimits, plan_path};
    use crate::robot::{Odometry, SimulatedBase};
    use crate::sim::base::{SimBase, SimBaseConfig};
    use crate::sim::box_world::{Box3, BoxWorld};

    /// A 4 x 3 m room with a table in the middle.
    fn room() -> Result<(NavGrid, NavigationConfig), NavError> {
        let w = BoxWorld {
            size: [4.0, 3.0],
            boxes: vec![Box3 {
                min: [1.6, 0.8, 0.0],
                max: [2.4, 2.2, 0.75],
            }],
        };
        let voxels = w.object_voxels(0.02);
        let floor = w.floor_points(0.04);
        let nav = NavigationConfig::default();
        let grid = NavGrid::build(
            &GridInput {
                object_voxels: &voxels,
                voxel_size_m: 0.02,
                observed_points: &floor,
            },
            &nav,
        )?;
        Ok((grid, nav))
    }

    fn plan(grid: &NavGrid, start: Pose2, goal: Pose2) -> Result<Vec<Pose2>, NavError> {
        Ok(plan_path(grid, start, goal, &SearchLimits::unlimited())?.waypoints)
    }

    #[test]
    fn the_simulated_base_is_driven_round_the_table_to_the_goal() -> Result<(), DriveError> {
        let (grid, nav) = room()?;
        let start = Pose2::new(0.6, 1.5, 0.0);
        let goal = Pose2::new(3.4, 1.5, std::f64::consts::PI);
        let path = plan(&grid, start, goal)?;
        let mut follower = Follower::new(&path, &nav.follower)?;
        let sim = SimBase::new(start, SimBaseConfig::default());
        let mut base = SimulatedBase::new(sim);
        let mut poses = 0;
        let done = drive(
            &mut base,
            start,
            &mut follower,
            &grid,
            &nav.follower,
            &AtomicBool::new(false),
            |_, _| poses += 1,
        )?;
        let truth = base.sim().true_pose();
        assert!(truth.distance(&goal) < nav.follower.goal_tolerance_m + 0.02);
        assert!(done.final_pose.distance(&goal) <= nav.follower.goal_tolerance_m);
        assert!(done.travelled_m > 2.8 && done.commands == poses);
        // The base is at rest once it reports the goal.
        base.wait_until(base.now_s() + 0.5)?;
        assert!(base.sim().true_pose().distance(&truth) < 0.01);
        Ok(())
    }

    /// A base whose odometry never comes, or stops after `good_for_s`.
    struct Silent {
        t: f64,
        good_for_s: f64,
        pose: Pose2,
        sent: Vec<Twist>,
    }

    impl Base for Silent {
        fn now_s(&self) -> f64 {
            self.t
        }
        fn odometry(&mut self) -> Result<Option<Odometry>, RobotError> {
            Ok((self.t <= self.good_for_s).then_some(Odometry {
                received_s: self.t.min(self.good_for_s),
                pose: self.pose,
            }))
        }
        fn command(&mut self, cmd: Twist) -> Result<(), RobotError> {
            self.sent.push(cmd);
            Ok(())
        }
        fn wait_until(&mut self, t_s: f64) -> Result<(), RobotError> {
            self.t = self.t.max(t_s);
            Ok(())
        }
    }

    #[test]
    fn no_or_stale_odometry_stops_the_base_with_the_reason() -> Result<(), NavError> {
        let (grid, nav) = room()?;
        let start = Pose2::new(0.6, 1.5, 0.0);
        let path = plan(&grid, start, Pose2::new(0.6, 0.4, 0.0))?;
        for (good_for_s, stale) in [(-1.0, false), (1.0, true)] {
            let mut base = Silent {
                t: 0.0,
                good_for_s,
                pose: Pose2::new(5.0, 5.0, 1.0),
                sent: Vec::new(),
            };
            let mut follower = Follower::new(&path, &nav.follower)?;
            let r = drive(
                &mut base,
                start,
                &mut follower,
                &grid,
                &nav.follower,
                &AtomicBool::new(false),
                |_, _| {},
            );
            match r {
                Err(DriveError::NoOdometry { waited_s }) if !stale => {
                    assert!(waited_s > nav.follower.first_odom_timeout_s);
                    assert!(base.sent.iter().all(|c| *c == Twist::ZERO));
                }
                Err(DriveError::StaleOdometry { age_s, .. }) if stale => {
                    assert!(age_s > nav.follower.odom_timeout_s);
                    // It drove while odometry came, then stopped.
                    assert!(base.sent.iter().any(|c| *c != Twist::ZERO));
                }
                other => panic!("good_for_s {good_for_s}: unexpected {other:?}"),
            }
            assert_eq!(base.sent.last(), Some(&Twist::ZERO));
        }
        Ok(())
    }

    #[test]
    fn a_raised_cancel_flag_stops_the_base() -> Result<(), NavError> {
        let (grid, nav) = room()?;
        let start = Pose2::new(0.6, 1.5, 0.0);
        let path = plan(&grid, start, Pose2::new(3.4, 1.5, 0.0))?;
        let mut follower = Follower::new(&path, &nav.follower)?;
        let mut base = SimulatedBase::new(SimBase::new(start, SimBaseConfig::default()));
        let cancel = AtomicBool::new(false);
        let r = drive(
            &mut base,
            start,
            &mut follower,
            &grid,
            &nav.follower,
            &cancel,
            |t, _| {
                if t > 2.0 {
                    cancel.store(true, Ordering::Relaxed);
                }
            },
        );
        assert!(matches!(r, Err(DriveError::Cancelled { remaining_m }) if remaining_m > 1.0));
        let here = base.sim().true_pose();
        base.wait_until(base.now_s() + 2.0)
            .map_err(|_| NavError::InvalidInput {
                name: "wait",
                value: 0.0,
                reason: "simulated base failed",
            })?;
        assert!(
            base.sim().true_pose().distance(&here) < 0.1,
            "it stops within a braking distance"
        );
        Ok(())
    }
}
