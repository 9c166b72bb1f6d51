//! Navigation for the holonomic base (DESIGN.md §5, issue 15): an occupancy grid built from the
//! object memory, A* with a proximity cost, line-of-sight smoothing, goal selection beside an
//! object and a path follower. Pure: plain data in, plain data out; f64 poses. The one loop
//! that touches a robot, [`drive`], sees it only through `robot::Base`.

pub mod astar;
pub mod distance;
pub mod drive;
mod error;
pub mod follower;
pub mod goal;
pub mod grid;
pub mod memory_view;
pub mod messages;
pub mod plan;
pub mod smooth;

pub use astar::{SearchLimits, astar};
pub use drive::{DriveError, Driven, drive};
pub use error::NavError;
pub use follower::{Control, Follower};
pub use goal::{Goal, select_goal, select_goals};
pub use grid::{Cell, GridInput, NavGrid, OccupancyGridData};
pub use memory_view::{FloorSampling, MemoryView};
pub use messages::{occupancy_grid_msg, path_msg};
pub use plan::{PlannedPath, plan_path, plan_to_object};

/// A pose on the floor in the `map` frame: metres and radians (yaw about +z, REP-103).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Planar distance to another pose, metres.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A velocity command in the base frame (`geometry_msgs/Twist` linear.x, linear.y, angular.z):
/// metres per second and radians per second.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Twist {
    pub vx: f64,
    pub vy: f64,
    pub wz: f64,
}

impl Twist {
    /// The stop command.
    pub const ZERO: Twist = Twist {
        vx: 0.0,
        vy: 0.0,
        wz: 0.0,
    };
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}
