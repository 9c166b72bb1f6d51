//! The synthetic homes section.

use super::{ConfigError, in_range, invalid, positive};
use serde::{Deserialize, Serialize};

/// Synthetic homes (`sim`): generator, renderer and noise models. Rates are probabilities in
/// [0, 1]; a noise kind is applied only when selected (`dovsg synth --noise depth,labels,pose`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Shortest side a generated room may have, metres.
    pub room_min_m: f32,
    /// Longest side a generated room may have, metres.
    pub room_max_m: f32,
    /// Small objects the generator tries to place (some inside cabinets); objects the scan
    /// would not see are dropped, so a home holds somewhat fewer.
    pub small_objects: u32,
    /// Frames of the scan loop.
    pub scan_frames: u32,
    /// Frame rate of scan and observation frames, Hz (stamps are 1/rate apart).
    pub frame_rate_hz: f32,
    /// Image width, pixels.
    pub image_width: u32,
    /// Image height, pixels.
    pub image_height: u32,
    /// Horizontal focal length, pixels (D455 colour at 640x480: about 385).
    pub fx_px: f32,
    /// Vertical focal length, pixels.
    pub fy_px: f32,
    /// Classes never emitted as detections (structure such as `wall` or `ceiling`).
    pub exclude_classes: Vec<String>,
    /// Smallest mask emitted as a detection, pixels (DovSG's detector keeps >= 25).
    pub min_mask_px: u32,
    /// Depth noise: sigma = k z^2 with z in metres; unit 1/m (D455-like: 0.0012).
    pub depth_noise_k_per_m: f32,
    /// Fraction of depth pixels dropped to 0.
    pub depth_dropout_rate: f32,
    /// Fraction of depth-edge pixels that get a "flying" depth between the two sides.
    pub flying_pixel_rate: f32,
    /// Probability that an object's detection is missed in a frame.
    pub label_miss_rate: f32,
    /// Probability that a detection carries a similar wrong class (mug/cup, phone/remote...).
    pub label_confusion_rate: f32,
    /// Probability that an object's mask is split into two detections.
    pub label_over_segment_rate: f32,
    /// Probability that two small objects whose masks touch come out as one detection.
    pub label_under_segment_rate: f32,
    /// Standard deviation of the reported camera position per axis, metres.
    pub pose_noise_trans_m: f32,
    /// Standard deviation of the reported camera rotation per axis, radians.
    pub pose_noise_rot_rad: f32,
    /// Horizontal distance of wrist observations from the observed region, metres.
    pub wrist_distance_m: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            room_min_m: 3.0,
            room_max_m: 8.0,
            small_objects: 24,
            scan_frames: 300,
            frame_rate_hz: 15.0,
            image_width: 640,
            image_height: 480,
            fx_px: 385.0,
            fy_px: 385.0,
            exclude_classes: vec!["ceiling".to_string()],
            min_mask_px: 25,
            depth_noise_k_per_m: 0.0012,
            depth_dropout_rate: 0.01,
            flying_pixel_rate: 0.3,
            label_miss_rate: 0.05,
            label_confusion_rate: 0.05,
            label_over_segment_rate: 0.03,
            label_under_segment_rate: 0.3,
            pose_noise_trans_m: 0.005,
            pose_noise_rot_rad: 0.003,
            wrist_distance_m: 1.35,
        }
    }
}

impl SimConfig {
    /// Range checks of the `[sim]` section (public: `sim` checks a config it is handed).
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("sim.room_min_m", self.room_min_m as f64, 3.0, 20.0)?;
        in_range("sim.room_max_m", self.room_max_m as f64, 3.0, 20.0)?;
        if self.room_max_m < self.room_min_m {
            return Err(invalid(
                "sim.room_max_m",
                format!(
                    "{} must be >= sim.room_min_m = {}",
                    self.room_max_m, self.room_min_m
                ),
            ));
        }
        in_range("sim.small_objects", self.small_objects as f64, 0.0, 200.0)?;
        in_range("sim.scan_frames", self.scan_frames as f64, 3.0, 100_000.0)?;
        in_range("sim.frame_rate_hz", self.frame_rate_hz as f64, 0.1, 1000.0)?;
        in_range("sim.image_width", self.image_width as f64, 16.0, 8192.0)?;
        in_range("sim.image_height", self.image_height as f64, 16.0, 8192.0)?;
        positive("sim.fx_px", self.fx_px as f64)?;
        positive("sim.fy_px", self.fy_px as f64)?;
        in_range("sim.min_mask_px", self.min_mask_px as f64, 1.0, 1e7)?;
        in_range(
            "sim.depth_noise_k_per_m",
            self.depth_noise_k_per_m as f64,
            0.0,
            1.0,
        )?;
        for (key, rate) in [
            ("sim.depth_dropout_rate", self.depth_dropout_rate),
            ("sim.flying_pixel_rate", self.flying_pixel_rate),
            ("sim.label_miss_rate", self.label_miss_rate),
            ("sim.label_confusion_rate", self.label_confusion_rate),
            ("sim.label_over_segment_rate", self.label_over_segment_rate),
            (
                "sim.label_under_segment_rate",
                self.label_under_segment_rate,
            ),
        ] {
            in_range(key, rate as f64, 0.0, 1.0)?;
        }
        in_range(
            "sim.pose_noise_trans_m",
            self.pose_noise_trans_m as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "sim.pose_noise_rot_rad",
            self.pose_noise_rot_rad as f64,
            0.0,
            1.0,
        )?;
        in_range(
            "sim.wrist_distance_m",
            self.wrist_distance_m as f64,
            0.5,
            3.0,
        )?;
        Ok(())
    }
}
