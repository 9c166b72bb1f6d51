//! The in-process simulated base behind [`Base`]: `sim::SimBase` (holonomic kinematics, limits,
//! command delay, drifting odometry) whose clock advances when the caller waits.

use super::{Base, Odometry, RobotError};
use crate::navigation::Twist;
use crate::sim::base::SimBase;

/// Integration step of [`SimulatedBase::wait_until`], seconds (100 Hz, finer than the 20 Hz
/// control loop so the command delay and acceleration limits are resolved).
const SUBSTEP_S: f64 = 0.01;

/// A [`SimBase`] as a [`Base`]. Its odometry frame is the map frame (the simulation's
/// odometry starts at the true pose).
#[derive(Clone, Debug)]
pub struct SimulatedBase {
    sim: SimBase,
}

impl SimulatedBase {
    pub fn new(sim: SimBase) -> Self {
        Self { sim }
    }

    /// The simulation, for its true pose.
    pub fn sim(&self) -> &SimBase {
        &self.sim
    }
}

impl Base for SimulatedBase {
    fn now_s(&self) -> f64 {
        self.sim.time_s()
    }

    fn odometry(&mut self) -> Result<Option<Odometry>, RobotError> {
        Ok(Some(Odometry {
            received_s: self.sim.time_s(),
            pose: self.sim.odom_pose(),
        }))
    }

    fn command(&mut self, cmd: Twist) -> Result<(), RobotError> {
        self.sim.command(cmd);
        Ok(())
    }

    fn wait_until(&mut self, t_s: f64) -> Result<(), RobotError> {
        while self.sim.time_s() + 1e-9 < t_s {
            let dt = (t_s - self.sim.time_s()).min(SUBSTEP_S);
            self.sim.step(dt);
        }
        Ok(())
    }
}
