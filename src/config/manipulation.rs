//! The `manipulation` section: IK, collision, grasp, place and motion parameters of the xArm6
//! (issue 16; DovSG values where DovSG has one, DESIGN.md section 5).

use super::{ConfigError, in_range, invalid, positive};
use serde::{Deserialize, Serialize};

/// DovSG's ready pose, `init_servo_angle = [0, -45, -90, 0, 135, 0]` degrees
/// (DovSG `hardcode/arm/xarm6.py`), in radians.
pub const DOVSG_READY_JOINTS_RAD: [f64; 6] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    -std::f64::consts::FRAC_PI_2,
    0.0,
    3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
];

/// Everything the manipulation core is tuned by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManipulationConfig {
    /// The arm's ready pose, radians (DovSG's `init_servo_angle`): an IK seed, the reference of
    /// the grasp cost and the carry pose.
    pub ready_joints_rad: [f64; 6],
    /// Height of the arm's `link_base` above the floor, metres. The base pose puts
    /// `link_base` `navigation.arm_base_offset_m` ahead of the base centre, axes along the
    /// base's; the height is not in DovSG's code (its arm stands on the Ranger Mini's top
    /// plate): 0.30 m is an assumption to measure on the robot.
    pub arm_mount_height_m: f64,
    pub ik: IkConfig,
    pub collision: CollisionConfig,
    pub grasp: GraspConfig,
    pub place: PlaceConfig,
    pub motion: MotionConfig,
}

impl Default for ManipulationConfig {
    fn default() -> Self {
        Self {
            ready_joints_rad: DOVSG_READY_JOINTS_RAD,
            arm_mount_height_m: 0.30,
            ik: IkConfig::default(),
            collision: CollisionConfig::default(),
            grasp: GraspConfig::default(),
            place: PlaceConfig::default(),
            motion: MotionConfig::default(),
        }
    }
}

impl ManipulationConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.ready_joints_rad.iter().any(|v| !v.is_finite()) {
            return Err(invalid("manipulation.ready_joints_rad", "must be finite"));
        }
        in_range(
            "manipulation.arm_mount_height_m",
            self.arm_mount_height_m,
            0.0,
            2.0,
        )?;
        self.ik.validate()?;
        self.collision.validate()?;
        self.grasp.validate()?;
        self.place.validate()?;
        self.motion.validate()
    }
}

/// Inverse kinematics: damped least squares as one QP per step (clarabel).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    /// QP steps per seed before the next seed is tried.
    pub max_iterations: usize,
    /// Random seeds tried after the current joints and the ready pose.
    pub random_seeds: usize,
    /// Seed of the random-seed generator (determinism).
    pub seed: u64,
    /// A step stops when the position error is below this, metres.
    pub position_tolerance_m: f64,
    /// ... and the rotation error below this, radians.
    pub rotation_tolerance_rad: f64,
    /// A solution is accepted up to this position error, metres (issue 16: 0.1 mm).
    pub accept_position_m: f64,
    /// ... and this rotation error, radians (issue 16: 0.05 deg).
    pub accept_rotation_rad: f64,
    /// λ of the damping term λ‖dq‖² (rad⁻² m², keeps steps bounded near singularities).
    pub damping: f64,
    /// Weight of the rotation error against the position error, metres per radian.
    pub rotation_weight_m_per_rad: f64,
    /// Time step of one IK iteration, seconds: joint steps are bounded by the URDF velocity
    /// limit times this (the "velocity bounds" of the QP).
    pub step_dt_s: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            max_iterations: 60,
            random_seeds: 16,
            seed: 0,
            position_tolerance_m: 1e-6,
            rotation_tolerance_rad: 1e-6,
            accept_position_m: 1e-4,
            accept_rotation_rad: 0.05_f64.to_radians(),
            damping: 1e-6,
            rotation_weight_m_per_rad: 0.2,
            step_dt_s: 0.2,
        }
    }
}

impl IkConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "manipulation.ik.max_iterations",
            self.max_iterations,
            1.0,
            10_000.0,
        )?;
        in_range(
            "manipulation.ik.random_seeds",
            self.random_seeds,
            0.0,
            1_000.0,
        )?;
        positive(
            "manipulation.ik.position_tolerance_m",
            self.position_tolerance_m,
        )?;
        positive(
            "manipulation.ik.rotation_tolerance_rad",
            self.rotation_tolerance_rad,
        )?;
        positive("manipulation.ik.accept_position_m", self.accept_position_m)?;
        positive(
            "manipulation.ik.accept_rotation_rad",
            self.accept_rotation_rad,
        )?;
        if self.accept_position_m < self.position_tolerance_m {
            return Err(invalid(
                "manipulation.ik.accept_position_m",
                format!(
                    "{} must be >= manipulation.ik.position_tolerance_m = {}",
                    self.accept_position_m, self.position_tolerance_m
                ),
            ));
        }
        in_range("manipulation.ik.damping", self.damping, 0.0, 1.0)?;
        positive(
            "manipulation.ik.rotation_weight_m_per_rad",
            self.rotation_weight_m_per_rad,
        )?;
        in_range("manipulation.ik.step_dt_s", self.step_dt_s, 1e-3, 10.0)?;
        Ok(())
    }
}

/// Collision checks of the arm's capsules against the memory's voxels and against itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionConfig {
    /// Every capsule of the arm is grown by this much, metres (map noise and capsule-fit
    /// error).
    pub padding_m: f64,
    /// The capsules of the gripper's moving links (knuckles and fingers) are grown by this
    /// much instead, metres. The fingertips work next to surfaces by design: a flat object on
    /// a table is only reached with the pads within its height of the table top, and a voxel
    /// already bounds the surface it holds (it lies within the voxel), so the fingers need no
    /// margin beyond it in a noise-free map; with 1 cm voxels and a 1 cm phone, 5 mm leaves
    /// the pads above the phone in half the cases.
    pub finger_padding_m: f64,
    /// The smallest obstacle a joint path check may not skip, metres (issue 16: 5 cm); the
    /// path step bounds every link point's travel to half of it.
    pub min_obstacle_m: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        Self {
            padding_m: 0.005,
            finger_padding_m: 0.0,
            min_obstacle_m: 0.05,
        }
    }
}

impl CollisionConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("manipulation.collision.padding_m", self.padding_m, 0.0, 0.2)?;
        in_range(
            "manipulation.collision.finger_padding_m",
            self.finger_padding_m,
            0.0,
            0.2,
        )?;
        in_range(
            "manipulation.collision.min_obstacle_m",
            self.min_obstacle_m,
            0.005,
            1.0,
        )?;
        Ok(())
    }
}

/// Grasp candidates and DovSG's cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspConfig {
    /// Weight of the rotation term of the cost (DovSG `rot_cost_rate` 0.7; the translation
    /// term gets 1 - this), rotation in radians, translation in metres.
    pub rotation_cost_weight: f64,
    /// Largest opening between the pads, metres (xArm gripper: 0.085).
    pub max_opening_m: f64,
    /// The heuristic top grasp is lowered by min(this, H/3) below the object's top, metres
    /// (DovSG: 0.05).
    pub top_grasp_max_depth_m: f64,
    /// A side grasp is used when H > this times max(W) (DovSG: 2).
    pub side_grasp_aspect: f64,
    /// Antipodal pairs are sampled from this many seed voxels.
    pub antipodal_samples: usize,
    /// Two normals are antipodal when they are within this angle of opposite, radians.
    pub antipodal_max_angle_rad: f64,
    /// Rotations about the closing axis tried per antipodal pair.
    pub antipodal_approaches: usize,
    /// A fitted top-down grasp is kept only when the faces its pads press
    /// lie within this angle of the pads and the line between them within this angle of the
    /// closing axis, radians (a flat pad's friction cone; pi/2 turns the check off).
    pub pad_contact_max_angle_rad: f64,
    /// Seed of the antipodal sampler (determinism).
    pub seed: u64,
    /// Top-down candidates at this many closing directions, evenly spaced over half a turn
    /// about the vertical (the finger swap covers the other half), besides DovSG's heuristic
    /// (which only tries the box's two axes: an object lying at 30 deg needs the others).
    pub top_down_yaws: usize,
    /// Each top-down candidate is also tried leaning about its closing axis by up to
    /// `top_max_tilt_rad`, in this many steps each way (0: vertical only): from the navigation
    /// goal an object deep on a table can be beyond a vertical hand's reach. 0 by default:
    /// not yet measured by `eval --grasp`.
    pub top_tilt_steps: usize,
    /// The largest lean of a top-down candidate from the vertical, radians.
    pub top_max_tilt_rad: f64,
    /// When the arm at a candidate's IK solution touches the map, IK is solved again from
    /// this many seeded random postures (a pose reached in another posture may be free). 0 by
    /// default: not yet measured by `eval --grasp`.
    pub ik_posture_retries: usize,
    /// The open gripper keeps at least this distance, metres, between its bare capsules and the
    /// object's own voxel centres: the true surface lies within half a voxel of them (about
    /// v/4 on average), so the fingers straddle it without brushing it.
    pub object_clearance_m: f64,
    /// A candidate whose closing sweep touches something is retried backed off along its
    /// approach by this step, metres (the pads dip up to 13 mm deeper as the xArm gripper's
    /// four-bar closes: a pen on a table needs the fingertips higher than its mid line).
    pub backoff_step_m: f64,
    /// ... at most this many steps.
    pub backoff_steps: usize,
    /// Fits and the open gripper's clearance treat the object as solid below its seen surface
    /// (columns filled down to its lowest voxel): the memory sees an object's skin, not its
    /// inside or the underside it rests on. False uses the seen voxels alone.
    pub solid_below_surface: bool,
    /// The closing sweep (open to a voxel past the predicted contact) is checked at this drive
    /// step, radians (0.05 rad moves a pad by at most 3 mm, under a voxel).
    pub closing_step_rad: f64,
}

impl Default for GraspConfig {
    fn default() -> Self {
        Self {
            rotation_cost_weight: 0.7,
            max_opening_m: 0.085,
            top_grasp_max_depth_m: 0.05,
            side_grasp_aspect: 2.0,
            antipodal_samples: 64,
            antipodal_max_angle_rad: 20f64.to_radians(),
            antipodal_approaches: 5,
            pad_contact_max_angle_rad: 20f64.to_radians(),
            seed: 0,
            top_down_yaws: 8,
            top_tilt_steps: 0,
            top_max_tilt_rad: 60f64.to_radians(),
            ik_posture_retries: 0,
            object_clearance_m: 0.003,
            backoff_step_m: 0.005,
            backoff_steps: 6,
            solid_below_surface: true,
            closing_step_rad: 0.05,
        }
    }
}

impl GraspConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "manipulation.grasp.rotation_cost_weight",
            self.rotation_cost_weight,
            0.0,
            1.0,
        )?;
        in_range(
            "manipulation.grasp.max_opening_m",
            self.max_opening_m,
            0.001,
            0.5,
        )?;
        in_range(
            "manipulation.grasp.top_grasp_max_depth_m",
            self.top_grasp_max_depth_m,
            0.0,
            0.5,
        )?;
        positive(
            "manipulation.grasp.side_grasp_aspect",
            self.side_grasp_aspect,
        )?;
        in_range(
            "manipulation.grasp.antipodal_samples",
            self.antipodal_samples,
            0.0,
            100_000.0,
        )?;
        in_range(
            "manipulation.grasp.antipodal_max_angle_rad",
            self.antipodal_max_angle_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        in_range(
            "manipulation.grasp.pad_contact_max_angle_rad",
            self.pad_contact_max_angle_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        in_range(
            "manipulation.grasp.antipodal_approaches",
            self.antipodal_approaches,
            1.0,
            64.0,
        )?;
        in_range(
            "manipulation.grasp.top_down_yaws",
            self.top_down_yaws,
            0.0,
            360.0,
        )?;
        in_range(
            "manipulation.grasp.top_tilt_steps",
            self.top_tilt_steps,
            0.0,
            32.0,
        )?;
        in_range(
            "manipulation.grasp.top_max_tilt_rad",
            self.top_max_tilt_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        in_range(
            "manipulation.grasp.ik_posture_retries",
            self.ik_posture_retries,
            0.0,
            1_000.0,
        )?;
        in_range(
            "manipulation.grasp.object_clearance_m",
            self.object_clearance_m,
            0.0,
            0.04,
        )?;
        in_range(
            "manipulation.grasp.backoff_step_m",
            self.backoff_step_m,
            0.0,
            0.1,
        )?;
        in_range(
            "manipulation.grasp.backoff_steps",
            self.backoff_steps,
            0.0,
            100.0,
        )?;
        in_range(
            "manipulation.grasp.closing_step_rad",
            self.closing_step_rad,
            1e-3,
            1.0,
        )?;
        Ok(())
    }
}

/// Place poses (Eq. 13).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceConfig {
    /// Height above the target's top z_max the held object is released at, metres (Eq. 13
    /// buffer, DovSG: 0.1).
    pub buffer_m: f64,
    /// Spacing of the candidate spots searched around (x_m, y_m), metres.
    pub search_step_m: f64,
    /// Candidate spots go this far from (x_m, y_m), metres.
    pub search_radius_m: f64,
    /// Free margin around the held object's footprint, metres.
    pub footprint_margin_m: f64,
    /// Headings the held object may be released at, evenly spaced about the vertical (1 = only
    /// the heading it was grasped at). A base that places from the other side of a table than
    /// it picked from needs the hand turned; the object's footprint is then checked as the
    /// square that holds it at any heading.
    pub release_yaw_steps: u32,
    /// When true the search goes on past `search_radius_m`, over the target's whole top (still
    /// nearest Eq. 13's anchor first): a base beside a big table may not reach its centre, and
    /// the reachable spot nearest the centre is the spot DovSG's search would have picked had
    /// its radius been larger. False is DovSG's search alone.
    pub search_whole_top: bool,
}

impl Default for PlaceConfig {
    fn default() -> Self {
        Self {
            buffer_m: 0.1,
            search_step_m: 0.02,
            search_radius_m: 0.3,
            footprint_margin_m: 0.01,
            release_yaw_steps: 8,
            search_whole_top: true,
        }
    }
}

impl PlaceConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("manipulation.place.buffer_m", self.buffer_m, 0.0, 1.0)?;
        in_range(
            "manipulation.place.search_step_m",
            self.search_step_m,
            0.001,
            1.0,
        )?;
        in_range(
            "manipulation.place.search_radius_m",
            self.search_radius_m,
            0.0,
            5.0,
        )?;
        in_range(
            "manipulation.place.footprint_margin_m",
            self.footprint_margin_m,
            0.0,
            0.5,
        )?;
        in_range(
            "manipulation.place.release_yaw_steps",
            f64::from(self.release_yaw_steps),
            1.0,
            64.0,
        )?;
        Ok(())
    }
}

/// The pick sequence: pre-grasp, grasp, close, lift, carry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// The pre-grasp pose backs off along the approach axis by this, metres.
    pub pre_grasp_distance_m: f64,
    /// The lift raises the grasp pose by this along map z, metres.
    pub lift_m: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            pre_grasp_distance_m: 0.1,
            lift_m: 0.1,
        }
    }
}

impl MotionConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "manipulation.motion.pre_grasp_distance_m",
            self.pre_grasp_distance_m,
            0.0,
            0.5,
        )?;
        in_range("manipulation.motion.lift_m", self.lift_m, 0.0, 0.5)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `[manipulation]` section of `config/default.toml`, as TOML text.
    fn section_text() -> String {
        let mut all: toml::Table =
            toml::from_str(crate::config::DEFAULT_TOML).expect("defaults parse");
        let mut out = toml::Table::new();
        out.insert(
            "manipulation".to_string(),
            all.remove("manipulation").expect("section present"),
        );
        toml::to_string(&out).expect("section serialises")
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Root {
        manipulation: ManipulationConfig,
    }

    #[test]
    fn fragment_equals_default_and_is_valid() -> Result<(), ConfigError> {
        let root: Root =
            toml::from_str(&section_text()).map_err(|e| invalid("manipulation", e.to_string()))?;
        assert_eq!(root.manipulation, ManipulationConfig::default());
        // Every key is spelled out in the fragment.
        let dump = toml::to_string(&ManipulationConfig::default())
            .map_err(|e| invalid("manipulation", e.to_string()))?;
        let file: toml::Table =
            toml::from_str(&section_text()).map_err(|e| invalid("manipulation", e.to_string()))?;
        let dump: toml::Table =
            toml::from_str(&dump).map_err(|e| invalid("manipulation", e.to_string()))?;
        assert_eq!(file.get("manipulation"), Some(&toml::Value::Table(dump)));
        ManipulationConfig::default().validate()
    }

    #[test]
    fn unknown_key_is_rejected() {
        let r: Result<Root, _> = toml::from_str("[manipulation.ik]\nmax_iteration = 3\n");
        assert!(r.is_err_and(|e| e.to_string().contains("max_iteration")));
    }

    #[test]
    fn invalid_values_name_their_key() {
        type Edit = Box<dyn Fn(&mut ManipulationConfig)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|c| c.ik.max_iterations = 0),
                "manipulation.ik.max_iterations",
            ),
            (
                Box::new(|c| c.ik.accept_position_m = 1e-9),
                "manipulation.ik.accept_position_m",
            ),
            (
                Box::new(|c| c.ik.step_dt_s = f64::NAN),
                "manipulation.ik.step_dt_s",
            ),
            (
                Box::new(|c| c.grasp.rotation_cost_weight = 1.5),
                "manipulation.grasp.rotation_cost_weight",
            ),
            (
                Box::new(|c| c.collision.min_obstacle_m = 0.0),
                "manipulation.collision.min_obstacle_m",
            ),
            (
                Box::new(|c| c.place.buffer_m = -0.1),
                "manipulation.place.buffer_m",
            ),
            (
                Box::new(|c| c.motion.lift_m = 2.0),
                "manipulation.motion.lift_m",
            ),
            (
                Box::new(|c| c.ready_joints_rad[2] = f64::INFINITY),
                "manipulation.ready_joints_rad",
            ),
        ];
        for (set, key) in cases {
            let mut c = ManipulationConfig::default();
            set(&mut c);
            let e = c.validate().err().map(|e| e.key().to_string());
            assert_eq!(e.as_deref(), Some(key));
        }
    }

    proptest::proptest! {
        #[test]
        fn toml_round_trip_keeps_every_value(
            iters in 1usize..10_000,
            w in 0.0f64..1.0,
            buffer in 0.0f64..1.0,
            // TOML integers are i64: larger seeds cannot be written in a config file at all.
            seed in 0u64..=i64::MAX as u64,
            q0 in -6.0f64..6.0,
        ) {
            let mut c = ManipulationConfig::default();
            c.ik.max_iterations = iters;
            c.grasp.rotation_cost_weight = w;
            c.place.buffer_m = buffer;
            c.ik.seed = seed;
            c.ready_joints_rad[0] = q0;
            let text = toml::to_string(&Root2 { manipulation: c.clone() }).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let back: Root = toml::from_str(&text).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            proptest::prop_assert_eq!(back.manipulation, c);
        }
    }

    #[derive(Serialize)]
    struct Root2 {
        manipulation: ManipulationConfig,
    }
}
