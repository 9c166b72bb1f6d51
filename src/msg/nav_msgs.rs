//! `nav_msgs`: odometry in, occupancy grid and path out.

use super::builtin_interfaces::Time;
use super::geometry_msgs::{Pose, PoseStamped, PoseWithCovariance, TwistWithCovariance};
use super::ros_message;
use super::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// Pose of `child_frame_id` in `header.frame_id` and its velocity (`nav_msgs/msg/Odometry`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

ros_message!(
    Odometry,
    "nav_msgs/msg/Odometry",
    "# This represents an estimate of a position and velocity in free space.\n\
     # The pose in this message should be specified in the coordinate frame given by header.frame_id\n\
     # The twist in this message should be specified in the coordinate frame given by the child_frame_id\n\n\
     std_msgs/Header header\n\n\
     string child_frame_id\n\n\
     geometry_msgs/PoseWithCovariance pose\n\n\
     geometry_msgs/TwistWithCovariance twist\n",
    [Header, PoseWithCovariance, TwistWithCovariance]
);

/// Size, resolution (m/cell) and origin of a grid (`nav_msgs/msg/MapMetaData`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

ros_message!(
    MapMetaData,
    "nav_msgs/msg/MapMetaData",
    "# This hold basic information about the characteristics of the OccupancyGrid\n\n\
     builtin_interfaces/Time map_load_time\n\n\
     float32 resolution\n\n\
     uint32 width\n\n\
     uint32 height\n\n\
     geometry_msgs/Pose origin\n",
    [Time, Pose]
);

/// A 2D occupancy grid, row-major from the origin cell; values are probabilities in
/// [0, 100], -1 unknown (`nav_msgs/msg/OccupancyGrid`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

ros_message!(
    OccupancyGrid,
    "nav_msgs/msg/OccupancyGrid",
    "# This represents a 2-D grid map\n\
     std_msgs/Header header\n\n\
     # MetaData for the map\n\
     MapMetaData info\n\n\
     # The map data, in row-major order, starting with (0,0).\n\
     # Cell (1, 0) will be listed second, representing the next cell in the x direction.\n\
     # Occupancy probabilities are in the range [0,100].  Unknown is -1.\n\
     int8[] data\n",
    [Header, MapMetaData]
);

/// A path of poses (`nav_msgs/msg/Path`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

ros_message!(
    Path,
    "nav_msgs/msg/Path",
    "# An array of poses that represents a Path for a robot to follow.\n\n\
     # Indicates the frame_id of the path.\n\
     std_msgs/Header header\n\n\
     # Array of poses to follow.\n\
     geometry_msgs/PoseStamped[] poses\n",
    [Header, PoseStamped]
);
