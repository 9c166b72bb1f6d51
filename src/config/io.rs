//! Sections of the inputs: topic names and the frame synchroniser.

use super::{ConfigError, in_range, invalid};
use serde::{Deserialize, Serialize};

/// The ROS 2 participant (DESIGN §9).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosConfig {
    /// DDS domain id of our nodes; `ROS_DOMAIN_ID`, when set, wins (as in every ROS 2 tool).
    pub domain_id: u16,
}

impl RosConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        // The RTPS port formula leaves the 16-bit port range above 232 (`ros::MAX_DOMAIN_ID`).
        if self.domain_id > crate::ros::MAX_DOMAIN_ID {
            return Err(invalid(
                "ros.domain_id",
                format!(
                    "{} is above {}, the largest domain id DDS ports allow",
                    self.domain_id,
                    crate::ros::MAX_DOMAIN_ID
                ),
            ));
        }
        Ok(())
    }
}

/// ROS topic names (DESIGN §4; defaults match realsense-ros 4.55+ with
/// `align_depth.enable:=true`, ranger_ros2 and xarm_ros2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsConfig {
    /// Colour image (sensor_msgs/Image, rgb8 or bgr8).
    pub color: String,
    /// Depth aligned to colour (sensor_msgs/Image, 16UC1 mm or 32FC1 m).
    pub depth: String,
    /// Calibration of the colour camera (sensor_msgs/CameraInfo).
    pub camera_info: String,
    /// Dynamic transforms (tf2_msgs/TFMessage).
    pub tf: String,
    /// Static transforms (tf2_msgs/TFMessage, transient local).
    pub tf_static: String,
    /// Base odometry (nav_msgs/Odometry).
    pub odom: String,
    /// Arm joint states (sensor_msgs/JointState).
    pub joint_states: String,
    /// Detections from an external detector or a labelled bag (vision_msgs/Detection2DArray).
    pub detections: String,
    /// Instance masks of the detections (sensor_msgs/Image 16UC1 or mono16, pixel = id).
    pub detection_masks: String,
    /// Natural-language tasks in (std_msgs/String).
    pub task: String,
    /// Cancel requests in (std_msgs/String: a task id, or empty for the current task).
    pub cancel: String,
    /// Base velocity commands out (geometry_msgs/Twist).
    pub cmd_vel: String,
    /// Status events out (std_msgs/String, JSON).
    pub status: String,
    /// Scene graph out (std_msgs/String, JSON).
    pub scene_graph: String,
    /// Occupancy grid out (nav_msgs/OccupancyGrid).
    pub map: String,
    /// Planned path out (nav_msgs/Path).
    pub path: String,
    /// RViz markers out (visualization_msgs/MarkerArray).
    pub markers: String,
}

impl Default for TopicsConfig {
    fn default() -> Self {
        Self {
            color: "/camera/camera/color/image_raw".to_string(),
            depth: "/camera/camera/aligned_depth_to_color/image_raw".to_string(),
            camera_info: "/camera/camera/color/camera_info".to_string(),
            tf: "/tf".to_string(),
            tf_static: "/tf_static".to_string(),
            odom: "/odom".to_string(),
            joint_states: "/xarm/joint_states".to_string(),
            detections: "/dovsg/detections".to_string(),
            detection_masks: "/dovsg/detection_masks".to_string(),
            task: "/dovsg/task".to_string(),
            cancel: "/dovsg/cancel".to_string(),
            cmd_vel: "/cmd_vel".to_string(),
            status: "/dovsg/status".to_string(),
            scene_graph: "/dovsg/scene_graph".to_string(),
            map: "/map".to_string(),
            path: "/dovsg/path".to_string(),
            markers: "/dovsg/markers".to_string(),
        }
    }
}

impl TopicsConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let all = [
            ("color", &self.color),
            ("depth", &self.depth),
            ("camera_info", &self.camera_info),
            ("tf", &self.tf),
            ("tf_static", &self.tf_static),
            ("odom", &self.odom),
            ("joint_states", &self.joint_states),
            ("detections", &self.detections),
            ("detection_masks", &self.detection_masks),
            ("task", &self.task),
            ("cancel", &self.cancel),
            ("cmd_vel", &self.cmd_vel),
            ("status", &self.status),
            ("scene_graph", &self.scene_graph),
            ("map", &self.map),
            ("path", &self.path),
            ("markers", &self.markers),
        ];
        for (name, topic) in all {
            let ok = topic.starts_with('/')
                && topic.len() > 1
                && !topic.ends_with('/')
                && !topic.contains("//")
                && topic
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/' || c == '~');
            if !ok {
                return Err(invalid(
                    &format!("topics.{name}"),
                    format!("`{topic}` is not an absolute ROS topic name"),
                ));
            }
        }
        Ok(())
    }
}

/// Pairing of colour, depth, detections and tf into frames (`input::FrameAssembler`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyncConfig {
    /// Largest stamp difference between a colour image and its depth partner, milliseconds
    /// (aligned depth carries the colour stamp; a 30 Hz stream is 33 ms apart).
    pub depth_tolerance_ms: f64,
    /// Largest stamp difference between a colour image and its detections and mask,
    /// milliseconds (they carry the image's stamp).
    pub detection_tolerance_ms: f64,
    /// How long (bag time after its stamp) a colour image waits for its depth, detections and
    /// tf samples before it is resolved, milliseconds.
    pub max_delay_ms: f64,
    /// Dynamic tf history kept, milliseconds (tf2's default buffer is 10 s).
    pub tf_cache_ms: f64,
    /// Attach `/dovsg/detections` + masks to frames when the bag has them.
    pub use_detections: bool,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            depth_tolerance_ms: 15.0,
            detection_tolerance_ms: 1.0,
            max_delay_ms: 500.0,
            tf_cache_ms: 10_000.0,
            use_detections: true,
        }
    }
}

impl SyncConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "sync.depth_tolerance_ms",
            self.depth_tolerance_ms,
            0.0,
            10_000.0,
        )?;
        in_range(
            "sync.detection_tolerance_ms",
            self.detection_tolerance_ms,
            0.0,
            10_000.0,
        )?;
        in_range("sync.max_delay_ms", self.max_delay_ms, 0.0, 60_000.0)?;
        in_range("sync.tf_cache_ms", self.tf_cache_ms, 1.0, 3_600_000.0)?;
        if self.max_delay_ms < self.depth_tolerance_ms {
            return Err(invalid(
                "sync.max_delay_ms",
                format!(
                    "{} must be at least sync.depth_tolerance_ms = {}",
                    self.max_delay_ms, self.depth_tolerance_ms
                ),
            ));
        }
        Ok(())
    }
}
