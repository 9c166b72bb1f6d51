//! The `executive` section: the daemon's long-term task loop (issue 17): where the wrist camera
//! sits, DovSG's observation postures, and how often a failed step is tried again.

use super::{ConfigError, in_range, invalid};
use serde::{Deserialize, Serialize};

/// Everything the task loop is tuned by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutiveConfig {
    /// The wrist camera's `camera_link` in `link_eef`, metres: ahead of the flange along the
    /// flange's x (the gripper's opening side faces away from it), and back along its axis.
    /// Not in DovSG's code (its D455 is bolted to the gripper by hand): to measure on the robot.
    pub wrist_camera_offset_m: [f64; 3],
    /// The camera's optical axis leans this far from the flange's x towards its z (the
    /// tool axis), radians. At DovSG's ready pose (tool pointing down) 0.61 rad looks 35 deg
    /// below the horizon, ahead of the base.
    pub wrist_camera_tilt_rad: f64,
    /// Observation postures (DovSG `observe`): the ready pose with joint 1 at each of these,
    /// degrees ...
    pub observe_j1_deg: Vec<f64>,
    /// ... and joint 5 at each of these, degrees (3 x 3 = DovSG's 9 wrist views).
    pub observe_j5_deg: Vec<f64>,
    /// A drive that fails (the path blocked ahead, stuck) is planned again to its goal from
    /// where the base stopped at most this many times before the task fails. A plan that
    /// fails is final: the same grid and start would fail the same way.
    pub max_replans: usize,
    /// A pick whose gripper closes on nothing is tried again (observe, re-ground, re-plan) at
    /// most this many times.
    pub max_pick_retries: usize,
    /// The gripper holds something when it stops more than this short of its fully closed
    /// drive angle, radians (the driver reports where the fingers stopped).
    pub holding_margin_rad: f64,
    /// Tasks waiting behind the current one; a task beyond this is refused with a status.
    pub queue_capacity: usize,
    /// Before driving to an object it will pick up, the loop checks for a grasp from up to
    /// this many of the navigation goal's candidates (best first, at least
    /// `pick_base_spacing_m` apart) and drives to the first with one (0: the best goal, as
    /// DovSG does).
    pub pick_base_candidates: usize,
    pub pick_base_spacing_m: f64,
    /// ... taken from the goal cells up to this much farther from the object than the
    /// nearest ones, metres (nearest first).
    pub pick_base_band_m: f64,
}

impl Default for ExecutiveConfig {
    fn default() -> Self {
        Self {
            wrist_camera_offset_m: [0.07, 0.0, 0.02],
            wrist_camera_tilt_rad: 0.61,
            observe_j1_deg: vec![0.0, 15.0, -15.0],
            observe_j5_deg: vec![135.0, 145.0, 155.0],
            max_replans: 2,
            max_pick_retries: 1,
            holding_margin_rad: 0.02,
            queue_capacity: 16,
            pick_base_candidates: 8,
            pick_base_spacing_m: 0.15,
            pick_base_band_m: 0.3,
        }
    }
}

impl ExecutiveConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (i, v) in self.wrist_camera_offset_m.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 0.5) {
                return Err(invalid(
                    "executive.wrist_camera_offset_m",
                    format!("element {i} must be finite and within 0.5 m of the flange"),
                ));
            }
        }
        in_range(
            "executive.wrist_camera_tilt_rad",
            self.wrist_camera_tilt_rad,
            -std::f64::consts::PI,
            std::f64::consts::PI,
        )?;
        for (key, list) in [
            ("executive.observe_j1_deg", &self.observe_j1_deg),
            ("executive.observe_j5_deg", &self.observe_j5_deg),
        ] {
            if list.is_empty() {
                return Err(invalid(key, "needs at least one angle"));
            }
            if list.iter().any(|v| !(v.is_finite() && v.abs() <= 360.0)) {
                return Err(invalid(key, "angles must be finite, within +-360 deg"));
            }
        }
        in_range("executive.max_replans", self.max_replans, 0.0, 100.0)?;
        in_range(
            "executive.max_pick_retries",
            self.max_pick_retries,
            0.0,
            100.0,
        )?;
        in_range(
            "executive.holding_margin_rad",
            self.holding_margin_rad,
            0.0,
            0.5,
        )?;
        in_range(
            "executive.queue_capacity",
            self.queue_capacity,
            1.0,
            10_000.0,
        )?;
        in_range(
            "executive.pick_base_candidates",
            self.pick_base_candidates,
            0.0,
            1_000.0,
        )?;
        in_range(
            "executive.pick_base_band_m",
            self.pick_base_band_m,
            0.0,
            5.0,
        )?;
        in_range(
            "executive.pick_base_spacing_m",
            self.pick_base_spacing_m,
            0.0,
            5.0,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_their_key() {
        assert!(ExecutiveConfig::default().validate().is_ok());
        let cases: Vec<(ExecutiveConfig, &str)> = vec![
            (
                ExecutiveConfig {
                    observe_j1_deg: vec![],
                    ..Default::default()
                },
                "executive.observe_j1_deg",
            ),
            (
                ExecutiveConfig {
                    observe_j5_deg: vec![f64::NAN],
                    ..Default::default()
                },
                "executive.observe_j5_deg",
            ),
            (
                ExecutiveConfig {
                    wrist_camera_offset_m: [0.0, 2.0, 0.0],
                    ..Default::default()
                },
                "executive.wrist_camera_offset_m",
            ),
            (
                ExecutiveConfig {
                    queue_capacity: 0,
                    ..Default::default()
                },
                "executive.queue_capacity",
            ),
        ];
        for (c, key) in cases {
            match c.validate() {
                Err(e) => assert_eq!(e.key(), key),
                Ok(()) => panic!("{key}: accepted"),
            }
        }
    }
}
