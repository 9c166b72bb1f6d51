//! `vision_msgs` 4.x (the layout of Humble and Jazzy): 2D detections, as `/dovsg/detections`
//! carries them (`class_id` = class name, `Detection2D.id` = the value of its mask pixels).
//!
//! Humble note: vision_msgs 3.x (Foxy, Galactic) differs on the wire: its
//! `ObjectHypothesisWithPose` has `string id; float64 score` inline and `BoundingBox2D.center`
//! is a `geometry_msgs/Pose2D`. Only the 4.x layout is supported here.

use super::geometry_msgs::PoseWithCovariance;
use super::ros_message;
use super::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// A 2D point in pixels (`vision_msgs/msg/Point2D`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point2D {
    pub x: f64,
    pub y: f64,
}

ros_message!(
    Point2D,
    "vision_msgs/msg/Point2D",
    "# This describes a 2D point.\n\nfloat64 x\nfloat64 y\n",
    []
);

/// A 2D position (pixels) and orientation (rad) (`vision_msgs/msg/Pose2D`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2D {
    pub position: Point2D,
    pub theta: f64,
}

ros_message!(
    Pose2D,
    "vision_msgs/msg/Pose2D",
    "# Represents a 2D pose (coordinates and a radian rotation).\n\n\
     vision_msgs/Point2D position\nfloat64 theta\n",
    [Point2D]
);

/// An axis-aligned (when `theta = 0`) box: centre and full size in pixels
/// (`vision_msgs/msg/BoundingBox2D`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox2D {
    pub center: Pose2D,
    pub size_x: f64,
    pub size_y: f64,
}

ros_message!(
    BoundingBox2D,
    "vision_msgs/msg/BoundingBox2D",
    "# A 2D bounding box that can be rotated about its center.\n\
     # All dimensions are in pixels, but represented using floating-point\n\
     #   values to allow sub-pixel precision.\n\n\
     # The 2D position and orientation of the bounding box center\n\
     vision_msgs/Pose2D center\n\n\
     # The total size (in pixels) of the bounding box surrounding the object relative\n\
     #   to the pose of its center.\n\
     float64 size_x\n\
     float64 size_y\n",
    [Pose2D]
);

/// A class and its score (`vision_msgs/msg/ObjectHypothesis`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesis {
    pub class_id: String,
    pub score: f64,
}

ros_message!(
    ObjectHypothesis,
    "vision_msgs/msg/ObjectHypothesis",
    "# An object hypothesis that contains no pose information.\n\n\
     # The unique ID of the object class.\n\
     string class_id\n\n\
     # The probability or confidence value of the detected object.\n\
     float64 score\n",
    []
);

/// A class hypothesis with a 6D pose (`vision_msgs/msg/ObjectHypothesisWithPose`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesisWithPose {
    pub hypothesis: ObjectHypothesis,
    pub pose: PoseWithCovariance,
}

ros_message!(
    ObjectHypothesisWithPose,
    "vision_msgs/msg/ObjectHypothesisWithPose",
    "# An object hypothesis that contains pose information.\n\
     # If you would like to define an array of ObjectHypothesisWithPose messages,\n\
     #   please see the Detection2D or Detection3D message types.\n\n\
     # The object hypothesis (ID and score).\n\
     vision_msgs/ObjectHypothesis hypothesis\n\n\
     # The 6D pose of the object hypothesis.\n\
     geometry_msgs/PoseWithCovariance pose\n",
    [ObjectHypothesis, PoseWithCovariance]
);

/// One detection: hypotheses, box and an id (`vision_msgs/msg/Detection2D`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection2D {
    pub header: Header,
    pub results: Vec<ObjectHypothesisWithPose>,
    pub bbox: BoundingBox2D,
    pub id: String,
}

ros_message!(
    Detection2D,
    "vision_msgs/msg/Detection2D",
    "# Defines a 2D detection result.\n\n\
     std_msgs/Header header\n\n\
     # Class probabilities\n\
     ObjectHypothesisWithPose[] results\n\n\
     # 2D bounding box surrounding the object.\n\
     BoundingBox2D bbox\n\n\
     # ID used for consistency across multiple detection messages.\n\
     # This field may be empty.\n\
     string id\n",
    [Header, ObjectHypothesisWithPose, BoundingBox2D]
);

/// The detections of one image (`vision_msgs/msg/Detection2DArray`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection2DArray {
    pub header: Header,
    pub detections: Vec<Detection2D>,
}

ros_message!(
    Detection2DArray,
    "vision_msgs/msg/Detection2DArray",
    "# A list of 2D detections, for a multi-object 2D detector.\n\n\
     std_msgs/Header header\n\n\
     # A list of the detected proposals.\n\
     Detection2D[] detections\n",
    [Header, Detection2D]
);
