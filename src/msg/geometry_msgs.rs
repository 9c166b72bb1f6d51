//! `geometry_msgs`: points, rotations, poses, transforms and velocities.

use super::ros_message;
use super::std_msgs::Header;
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A position in free space (`geometry_msgs/msg/Point`), metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

ros_message!(
    Point,
    "geometry_msgs/msg/Point",
    "# This contains the position of a point in free space\nfloat64 x\nfloat64 y\nfloat64 z\n",
    []
);

/// A free vector (`geometry_msgs/msg/Vector3`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

ros_message!(
    Vector3,
    "geometry_msgs/msg/Vector3",
    "# This represents a vector in free space.\nfloat64 x\nfloat64 y\nfloat64 z\n",
    []
);

/// A rotation as a quaternion (`geometry_msgs/msg/Quaternion`); the default is the identity
/// (`w = 1`), as the `.msg` file declares.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

ros_message!(
    Quaternion,
    "geometry_msgs/msg/Quaternion",
    "# This represents an orientation in free space in quaternion form.\n\n\
     float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    []
);

/// Position and orientation (`geometry_msgs/msg/Pose`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

ros_message!(
    Pose,
    "geometry_msgs/msg/Pose",
    "# A representation of pose in free space, composed of position and orientation.\n\n\
     Point position\nQuaternion orientation\n",
    [Point, Quaternion]
);

/// A pose with a header (`geometry_msgs/msg/PoseStamped`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

ros_message!(
    PoseStamped,
    "geometry_msgs/msg/PoseStamped",
    "# A Pose with reference coordinate frame and timestamp\n\n\
     std_msgs/Header header\nPose pose\n",
    [Header, Pose]
);

/// A pose with its 6x6 covariance, row-major in (x, y, z, rot x, rot y, rot z)
/// (`geometry_msgs/msg/PoseWithCovariance`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(
    PoseWithCovariance,
    "geometry_msgs/msg/PoseWithCovariance",
    "# This represents a pose in free space with uncertainty.\n\n\
     Pose pose\n\n\
     # Row-major representation of the 6x6 covariance matrix\n\
     # The orientation parameters use a fixed-axis representation.\n\
     # In order, the parameters are:\n\
     # (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)\n\
     float64[36] covariance\n",
    [Pose]
);

/// A rigid transform (`geometry_msgs/msg/Transform`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

ros_message!(
    Transform,
    "geometry_msgs/msg/Transform",
    "# This represents the transform between two coordinate frames in free space.\n\n\
     Vector3 translation\nQuaternion rotation\n",
    [Quaternion, Vector3]
);

/// The transform `header.frame_id <- child_frame_id` at `header.stamp`
/// (`geometry_msgs/msg/TransformStamped`): it maps points in the child frame to the parent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

ros_message!(
    TransformStamped,
    "geometry_msgs/msg/TransformStamped",
    "# This expresses a transform from coordinate frame header.frame_id\n\
     # to the coordinate frame child_frame_id at the time of header.stamp\n\n\
     std_msgs/Header header\n\
     string child_frame_id # the frame id of the child frame\n\
     Transform transform\n",
    [Header, Transform]
);

/// Linear and angular velocity (`geometry_msgs/msg/Twist`), m/s and rad/s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

ros_message!(
    Twist,
    "geometry_msgs/msg/Twist",
    "# This expresses velocity in free space broken into its linear and angular parts.\n\n\
     Vector3  linear\nVector3  angular\n",
    [Vector3]
);

/// A velocity with its 6x6 covariance (`geometry_msgs/msg/TwistWithCovariance`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_message!(
    TwistWithCovariance,
    "geometry_msgs/msg/TwistWithCovariance",
    "# This expresses velocity in free space with uncertainty.\n\n\
     Twist twist\n\n\
     # Row-major representation of the 6x6 covariance matrix\n\
     # The orientation parameters use a fixed-axis representation.\n\
     # In order, the parameters are:\n\
     # (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)\n\
     float64[36] covariance\n",
    [Twist]
);
