//! `tf2_msgs`: the message of `/tf` and `/tf_static`.

use super::geometry_msgs::TransformStamped;
use super::ros_message;
use serde::{Deserialize, Serialize};

/// A batch of transforms (`tf2_msgs/msg/TFMessage`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

ros_message!(
    TFMessage,
    "tf2_msgs/msg/TFMessage",
    "geometry_msgs/TransformStamped[] transforms\n",
    [TransformStamped]
);
