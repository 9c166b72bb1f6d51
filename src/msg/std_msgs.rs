//! `std_msgs`: the header of every stamped message, strings and colours.

use super::builtin_interfaces::Time;
use super::ros_message;
use serde::{Deserialize, Serialize};

/// Stamp and coordinate frame of the data (`std_msgs/msg/Header`).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

ros_message!(
    Header,
    "std_msgs/msg/Header",
    "# Standard metadata for higher-level stamped data types.\n\
     builtin_interfaces/Time stamp\n\
     string frame_id\n",
    [Time]
);

/// A string message (`std_msgs/msg/String`): tasks in, status and scene-graph JSON out.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

ros_message!(StringMsg, "std_msgs/msg/String", "string data\n", []);

/// An RGBA colour with components in [0, 1] (`std_msgs/msg/ColorRGBA`), used by markers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

ros_message!(
    ColorRGBA,
    "std_msgs/msg/ColorRGBA",
    "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    []
);
