//! Section `[navigation]`: the occupancy grid from memory, the A* planner, goal selection
//! beside an object and the path follower (DESIGN.md §5 "Navigation", issue 15).

use super::{ConfigError, in_range, invalid, positive};
use serde::{Deserialize, Serialize};

/// The grid, planner and goal selection. Defaults are DovSG's unless marked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationConfig {
    /// Edge of a grid cell, metres (DovSG: 0.05).
    pub cell_size_m: f64,
    /// Lowest voxel centre height that counts as an obstacle, metres (DovSG: 0.1; below it lie
    /// the floor, rugs and thresholds the base drives over).
    pub obstacle_z_min_m: f64,
    /// Highest voxel centre height that counts as an obstacle, metres (DovSG: 1.3; above it the
    /// base and the folded arm pass under).
    pub obstacle_z_max_m: f64,
    /// Voxels a cell needs in the height band to be an obstacle, counted at 1 cm voxels.
    /// Not DovSG's 100: the memory holds each surface voxel once, so a table top seen from
    /// above fills only 25 voxels of a 5 cm cell, and at 100 only the legs and sides block: the
    /// base planned under tables (on seed 3, 293 of 1326 free cells lay under furniture tops).
    /// At 20 the tops block; the base then stands beside the table's edge, and the place
    /// searches the whole top for the reachable spot nearest Eq. 13's anchor
    /// (`manipulation.place.search_whole_top`). Scaled to the map's voxel size `v` by surface
    /// area, `N(v) = max(1, round(N_1cm * (0.01 / v)^2))`, because a depth camera sees
    /// surfaces: the same patch of surface holds a quarter as many voxels at twice the edge.
    pub obstacle_voxels_at_1cm: u32,
    /// Cells that no observation fell in are blocked (DovSG's default: the robot does not
    /// drive where it has never looked).
    pub conservative: bool,
    /// Every unseen cell (when `conservative`) is inflated like an obstacle. Off by default:
    /// then only unseen space reached from the map's edge through unseen cells (behind walls,
    /// beyond the scan) is inflated, and unseen pockets enclosed by seen floor are blocked but
    /// not inflated, as in nav2's costmaps. A camera never sees the floor just in front of and
    /// under the robot nor the middle of a loop it scanned facing outwards; those pockets,
    /// inflated, closed the free space (seed 3 of the synthetic homes: the start enclosed).
    pub inflate_unknown: bool,
    /// Radius of the robot's footprint, metres (DovSG: 0.2). Used when the rectangular
    /// footprint below is not set.
    pub robot_radius_m: f64,
    /// Length (along base x) of a rectangular footprint, metres; 0 = use `robot_radius_m`.
    /// The AgileX Ranger Mini 2.0 is 0.738 x 0.500 m. (Not DovSG: from the robot's datasheet.)
    pub footprint_length_m: f64,
    /// Width (along base y) of a rectangular footprint, metres; 0 = use `robot_radius_m`.
    pub footprint_width_m: f64,
    /// Padding of the grid around the observed points, metres (grid extent only).
    pub map_margin_m: f64,
    /// Largest extra cost factor of the proximity cost, at the inflation edge (dimensionless,
    /// not DovSG's: its cost had no documented scale). Edge cost = length x (1 + mean penalty).
    pub proximity_weight: f64,
    /// Distance beyond the inflation radius over which the proximity penalty falls linearly to
    /// zero, metres (not DovSG's).
    pub proximity_range_m: f64,
    /// Wall-clock budget of one A* search, seconds (nav2's planner `expected_planner_frequency`
    /// plays the same role; measured by the injected clock).
    pub planner_time_budget_s: f64,
    /// Standoff of the goal beyond the inflated object footprint, metres (DovSG: about 0.2).
    pub goal_standoff_m: f64,
    /// The arm base (xArm6 `link_base`) sits this far ahead of the base centre, metres.
    pub arm_base_offset_m: f64,
    /// Horizontal reach of the arm from its base, metres (xArm6: 0.7); goals whose arm base is
    /// farther from the target are discarded.
    pub arm_reach_m: f64,
    /// Weight of the arm base's distance to the `relative_to` object in the goal score,
    /// metres of travel per metre of distance (dimensionless). Large by default: "the pen on
    /// the cabinet" should be approached from the cabinet's side even if that is farther.
    pub relative_to_weight: f64,
    /// The path follower.
    pub follower: FollowerConfig,
}

impl Default for NavigationConfig {
    fn default() -> Self {
        Self {
            cell_size_m: 0.05,
            obstacle_z_min_m: 0.1,
            obstacle_z_max_m: 1.3,
            obstacle_voxels_at_1cm: 20,
            conservative: true,
            inflate_unknown: false,
            robot_radius_m: 0.2,
            footprint_length_m: 0.0,
            footprint_width_m: 0.0,
            map_margin_m: 0.25,
            proximity_weight: 2.0,
            proximity_range_m: 0.5,
            planner_time_budget_s: 0.5,
            goal_standoff_m: 0.2,
            arm_base_offset_m: 0.183,
            arm_reach_m: 0.7,
            relative_to_weight: 10.0,
            follower: FollowerConfig::default(),
        }
    }
}

impl NavigationConfig {
    /// Radius the obstacles are inflated by, metres: the footprint's circumscribed radius
    /// (the holonomic base may turn anywhere along a path, so no heading can be assumed and the
    /// inscribed radius would let a corner of a rectangular base hit), plus half a cell because
    /// an obstacle cell's centre may lie up to half a cell behind the surface that filled it.
    /// (Up to a corner, half a diagonal, is possible: a free cell's centre then keeps the
    /// radius less 1 cm at 5 cm cells. The full diagonal moves every goal beside an object
    /// back and, measured, loses the arm's reach for places; `bench nav` counts contacts.)
    pub fn inflation_radius_m(&self) -> f64 {
        self.footprint_circumscribed_radius_m() + 0.5 * self.cell_size_m
    }

    /// Radius of the circle that contains the footprint, metres.
    pub fn footprint_circumscribed_radius_m(&self) -> f64 {
        if self.has_rectangular_footprint() {
            0.5 * self.footprint_length_m.hypot(self.footprint_width_m)
        } else {
            self.robot_radius_m
        }
    }

    /// Radius of the largest circle inside the footprint, metres: the nearest an obstacle can
    /// be to the base centre at any heading without touching it (nav2's "inscribed radius").
    pub fn footprint_inscribed_radius_m(&self) -> f64 {
        if self.has_rectangular_footprint() {
            0.5 * self.footprint_length_m.min(self.footprint_width_m)
        } else {
            self.robot_radius_m
        }
    }

    fn has_rectangular_footprint(&self) -> bool {
        self.footprint_length_m > 0.0 && self.footprint_width_m > 0.0
    }

    /// Obstacle voxel count per cell for the map's voxel size (see `obstacle_voxels_at_1cm`).
    pub fn obstacle_min_voxels(&self, voxel_size_m: f64) -> u32 {
        let scale = (0.01 / voxel_size_m).powi(2);
        let n = (f64::from(self.obstacle_voxels_at_1cm) * scale).round();
        // Bounded by the config range (<= 1e6) times a scale of at most 1e4 for voxels >= 0.1 mm.
        n.clamp(1.0, f64::from(u32::MAX)) as u32
    }

    /// Distances beyond this are not needed by any consumer (penalty zero, no slow-down), so
    /// the distance field is capped here, metres; the cap is what makes local rebuilds exact.
    pub fn distance_cap_m(&self) -> f64 {
        self.inflation_radius_m() + self.proximity_range_m.max(self.follower.slow_distance_m)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("navigation.cell_size_m", self.cell_size_m, 0.005, 1.0)?;
        in_range(
            "navigation.obstacle_z_min_m",
            self.obstacle_z_min_m,
            -1.0,
            5.0,
        )?;
        in_range(
            "navigation.obstacle_z_max_m",
            self.obstacle_z_max_m,
            -1.0,
            5.0,
        )?;
        if self.obstacle_z_max_m <= self.obstacle_z_min_m {
            return Err(invalid(
                "navigation.obstacle_z_max_m",
                format!(
                    "{} must be greater than navigation.obstacle_z_min_m = {}",
                    self.obstacle_z_max_m, self.obstacle_z_min_m
                ),
            ));
        }
        in_range(
            "navigation.obstacle_voxels_at_1cm",
            self.obstacle_voxels_at_1cm,
            1.0,
            1e6,
        )?;
        in_range("navigation.robot_radius_m", self.robot_radius_m, 0.01, 2.0)?;
        in_range(
            "navigation.footprint_length_m",
            self.footprint_length_m,
            0.0,
            4.0,
        )?;
        in_range(
            "navigation.footprint_width_m",
            self.footprint_width_m,
            0.0,
            4.0,
        )?;
        if (self.footprint_length_m > 0.0) != (self.footprint_width_m > 0.0) {
            return Err(invalid(
                "navigation.footprint_width_m",
                "set both footprint_length_m and footprint_width_m, or neither",
            ));
        }
        in_range("navigation.map_margin_m", self.map_margin_m, 0.0, 10.0)?;
        in_range(
            "navigation.proximity_weight",
            self.proximity_weight,
            0.0,
            100.0,
        )?;
        in_range(
            "navigation.proximity_range_m",
            self.proximity_range_m,
            0.0,
            5.0,
        )?;
        positive(
            "navigation.planner_time_budget_s",
            self.planner_time_budget_s,
        )?;
        in_range("navigation.goal_standoff_m", self.goal_standoff_m, 0.0, 2.0)?;
        in_range(
            "navigation.arm_base_offset_m",
            self.arm_base_offset_m,
            -1.0,
            1.0,
        )?;
        positive("navigation.arm_reach_m", self.arm_reach_m)?;
        in_range(
            "navigation.relative_to_weight",
            self.relative_to_weight,
            0.0,
            1000.0,
        )?;
        self.follower.validate()
    }
}

/// The path follower for a holonomic base (Ranger Mini: vx, vy, wz on `/cmd_vel`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowerConfig {
    /// Control rate, hertz (DovSG: 20).
    pub rate_hz: f64,
    /// Linear PID proportional gain, 1/s (DovSG: 0.8).
    pub linear_kp: f64,
    /// Linear PID integral gain, 1/s^2 (DovSG: 0.1).
    pub linear_ki: f64,
    /// Linear PID derivative gain (dimensionless; DovSG: 0.05).
    pub linear_kd: f64,
    /// Angular PID proportional gain, 1/s (DovSG: 0.85).
    pub angular_kp: f64,
    /// Angular PID integral gain, 1/s^2 (DovSG: 0.05).
    pub angular_ki: f64,
    /// Angular PID derivative gain (dimensionless; DovSG: 0.05).
    pub angular_kd: f64,
    /// Speed limit, metres per second (DovSG: 0.3).
    pub max_linear_mps: f64,
    /// Turn rate limit, degrees per second (DovSG: 20).
    pub max_angular_deg_s: f64,
    /// Linear acceleration limit, metres per second squared (not DovSG's: it had none).
    pub max_linear_accel_mps2: f64,
    /// Angular acceleration limit, degrees per second squared (not DovSG's).
    pub max_angular_accel_deg_s2: f64,
    /// Goal position tolerance, metres (issue 15: 0.05).
    pub goal_tolerance_m: f64,
    /// Goal heading tolerance, degrees (issue 15: 3).
    pub goal_yaw_tolerance_deg: f64,
    /// The follower drives on until the error is below this fraction of both tolerances
    /// (aiming at the centre of the tolerance, so localisation error keeps the true pose
    /// inside it); within the full tolerance but making no progress still counts as reached.
    pub settle_fraction: f64,
    /// Distance of the pursued point ahead of the nearest path point, metres. With the P gain
    /// it sets the cruise speed: `linear_kp x lookahead_m` = 0.3 m/s at the defaults.
    pub lookahead_m: f64,
    /// The integral term accumulates only while the position error is below this, metres
    /// (an integration zone, so the carrot's constant lead never winds it up).
    pub integral_zone_m: f64,
    /// Below this clearance beyond the inflation radius the speed is scaled down, metres.
    pub slow_distance_m: f64,
    /// Smallest speed factor near obstacles (0..1].
    pub min_speed_factor: f64,
    /// Length of path ahead checked for blocked cells in each fresh grid, metres.
    pub collision_check_m: f64,
    /// No progress for this long is `Stuck`, seconds (nav2's progress checker: 10 s).
    pub stuck_timeout_s: f64,
    /// Progress means the remaining distance shrank by this much, metres (nav2: 0.5 m; ours is
    /// smaller because the last approach is slow).
    pub stuck_progress_m: f64,
    /// ... or the heading error shrank by this much, degrees.
    pub stuck_progress_deg: f64,
    /// While driving, odometry older than this stops the base, seconds (the driver or the
    /// link is gone; nav2's controller has the same guard as `transform_tolerance`).
    pub odom_timeout_s: f64,
    /// How long to wait for the first odometry before giving up, seconds (discovery of the
    /// driver over DDS takes about 0.1 s; a driver that is not running never answers).
    pub first_odom_timeout_s: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            linear_kp: 0.8,
            linear_ki: 0.1,
            linear_kd: 0.05,
            angular_kp: 0.85,
            angular_ki: 0.05,
            angular_kd: 0.05,
            max_linear_mps: 0.3,
            max_angular_deg_s: 20.0,
            max_linear_accel_mps2: 0.5,
            max_angular_accel_deg_s2: 60.0,
            goal_tolerance_m: 0.05,
            goal_yaw_tolerance_deg: 3.0,
            settle_fraction: 0.5,
            lookahead_m: 0.375,
            integral_zone_m: 0.1,
            slow_distance_m: 0.3,
            min_speed_factor: 0.3,
            collision_check_m: 0.5,
            stuck_timeout_s: 10.0,
            stuck_progress_m: 0.05,
            stuck_progress_deg: 5.0,
            odom_timeout_s: 0.5,
            first_odom_timeout_s: 5.0,
        }
    }
}

impl FollowerConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let k = |name: &str| format!("navigation.follower.{name}");
        in_range(&k("rate_hz"), self.rate_hz, 1.0, 1000.0)?;
        for (name, v) in [
            ("linear_kp", self.linear_kp),
            ("linear_ki", self.linear_ki),
            ("linear_kd", self.linear_kd),
            ("angular_kp", self.angular_kp),
            ("angular_ki", self.angular_ki),
            ("angular_kd", self.angular_kd),
        ] {
            in_range(&k(name), v, 0.0, 100.0)?;
        }
        positive(&k("linear_kp"), self.linear_kp)?;
        positive(&k("angular_kp"), self.angular_kp)?;
        in_range(&k("max_linear_mps"), self.max_linear_mps, 0.01, 5.0)?;
        in_range(&k("max_angular_deg_s"), self.max_angular_deg_s, 1.0, 360.0)?;
        positive(&k("max_linear_accel_mps2"), self.max_linear_accel_mps2)?;
        positive(
            &k("max_angular_accel_deg_s2"),
            self.max_angular_accel_deg_s2,
        )?;
        in_range(&k("goal_tolerance_m"), self.goal_tolerance_m, 0.001, 1.0)?;
        in_range(
            &k("goal_yaw_tolerance_deg"),
            self.goal_yaw_tolerance_deg,
            0.01,
            180.0,
        )?;
        if !(self.settle_fraction > 0.0 && self.settle_fraction <= 1.0) {
            return Err(invalid(
                &k("settle_fraction"),
                format!("{} must be in (0, 1]", self.settle_fraction),
            ));
        }
        in_range(&k("lookahead_m"), self.lookahead_m, 0.01, 5.0)?;
        in_range(&k("integral_zone_m"), self.integral_zone_m, 0.0, 5.0)?;
        in_range(&k("slow_distance_m"), self.slow_distance_m, 0.0, 5.0)?;
        if !(self.min_speed_factor > 0.0 && self.min_speed_factor <= 1.0) {
            return Err(invalid(
                &k("min_speed_factor"),
                format!("{} must be in (0, 1]", self.min_speed_factor),
            ));
        }
        in_range(&k("collision_check_m"), self.collision_check_m, 0.0, 10.0)?;
        positive(&k("stuck_timeout_s"), self.stuck_timeout_s)?;
        positive(&k("stuck_progress_m"), self.stuck_progress_m)?;
        positive(&k("stuck_progress_deg"), self.stuck_progress_deg)?;
        // At least two control periods, or a reading that is merely not yet due would stop it.
        in_range(
            &k("odom_timeout_s"),
            self.odom_timeout_s,
            2.0 / self.rate_hz,
            10.0,
        )?;
        in_range(
            &k("first_odom_timeout_s"),
            self.first_odom_timeout_s,
            0.1,
            600.0,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `[navigation]` section of `config/default.toml`, as TOML text.
    fn section_text() -> String {
        let mut all: toml::Table =
            toml::from_str(crate::config::DEFAULT_TOML).expect("defaults parse");
        let mut out = toml::Table::new();
        out.insert(
            "navigation".to_string(),
            all.remove("navigation").expect("section present"),
        );
        toml::to_string(&out).expect("section serialises")
    }

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Fragment {
        navigation: NavigationConfig,
    }

    fn parse(text: &str) -> Result<NavigationConfig, ConfigError> {
        toml::from_str::<Fragment>(text)
            .map(|f| f.navigation)
            .map_err(|e| ConfigError::Parse {
                key: String::new(),
                message: e.to_string(),
            })
    }

    #[test]
    fn default_matches_shipped_fragment() -> Result<(), ConfigError> {
        assert_eq!(parse(&section_text())?, NavigationConfig::default());
        // Every key is spelled out in the fragment, not left to serde's defaults.
        let file: toml::Table =
            toml::from_str(&section_text()).map_err(|e| invalid("", e.to_string()))?;
        let dump = toml::Table::try_from(Fragment {
            navigation: NavigationConfig::default(),
        })
        .map_err(|e| invalid("", e.to_string()))?;
        assert_eq!(
            file, dump,
            "config/default.toml must list every [navigation] key"
        );
        NavigationConfig::default().validate()
    }

    #[test]
    fn unknown_key_is_rejected() {
        assert!(parse("[navigation]\ncell_size = 0.05\n").is_err());
        assert!(parse("[navigation.follower]\nrate = 20.0\n").is_err());
    }

    #[test]
    fn invalid_values_name_their_key() {
        let cases: Vec<(NavigationConfig, &str)> = vec![
            (
                NavigationConfig {
                    cell_size_m: 0.0,
                    ..Default::default()
                },
                "navigation.cell_size_m",
            ),
            (
                NavigationConfig {
                    obstacle_z_max_m: 0.05,
                    ..Default::default()
                },
                "navigation.obstacle_z_max_m",
            ),
            (
                NavigationConfig {
                    footprint_length_m: 0.738,
                    ..Default::default()
                },
                "navigation.footprint_width_m",
            ),
            (
                NavigationConfig {
                    follower: FollowerConfig {
                        min_speed_factor: 0.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
                "navigation.follower.min_speed_factor",
            ),
            (
                NavigationConfig {
                    follower: FollowerConfig {
                        max_linear_mps: -1.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
                "navigation.follower.max_linear_mps",
            ),
        ];
        for (c, key) in cases {
            let e = c.validate().expect_err(key);
            assert_eq!(e.key(), key);
        }
    }

    #[test]
    fn voxel_count_scales_with_surface_area() {
        assert_eq!(NavigationConfig::default().obstacle_min_voxels(0.01), 20);
        let c = NavigationConfig {
            obstacle_voxels_at_1cm: 100,
            ..Default::default()
        };
        assert_eq!(c.obstacle_min_voxels(0.01), 100);
        assert_eq!(c.obstacle_min_voxels(0.02), 25);
        assert_eq!(c.obstacle_min_voxels(0.005), 400);
        assert_eq!(c.obstacle_min_voxels(0.5), 1);
    }

    #[test]
    fn ranger_mini_footprint_radii() {
        let c = NavigationConfig {
            footprint_length_m: 0.738,
            footprint_width_m: 0.5,
            ..Default::default()
        };
        assert!((c.footprint_circumscribed_radius_m() - 0.4457).abs() < 1e-3);
        assert!((c.footprint_inscribed_radius_m() - 0.25).abs() < 1e-12);
        assert!((c.inflation_radius_m() - (0.4457 + 0.025)).abs() < 1e-3);
        let d = NavigationConfig::default();
        assert!((d.inflation_radius_m() - 0.225).abs() < 1e-12);
    }
}
