//! Time for the task loop. Nothing in the loop reads the system time directly: live it is the
//! wall clock, in simulation the robot's own clock (which advances only as the robot moves),
//! in a replay the bag's.

use crate::robot::Base;

/// Seconds on some monotone clock.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// The wall clock, from when it was made.
#[derive(Clone, Copy, Debug)]
pub struct WallClock {
    start: std::time::Instant,
}

impl WallClock {
    pub fn new() -> Self {
        Self {
            start: std::time::Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

/// A robot's clock: simulated time for the simulated robot, its driver's for a real one.
impl<B: Base + ?Sized> Clock for B {
    fn now_s(&self) -> f64 {
        Base::now_s(self)
    }
}
