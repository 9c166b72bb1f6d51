//! Ties the DDS-free `msg` structs to ros2-client: its `Message` trait and the DDS type name.
//! The impls live here, not in `msg`, so that `msg` and `bag` never depend on DDS (DESIGN §2).

use super::RosError;
use crate::msg::{
    RosMessage, builtin_interfaces, geometry_msgs, nav_msgs, sensor_msgs, std_msgs, tf2_msgs,
    vision_msgs, visualization_msgs,
};
use ros2_client::{Message, MessageTypeName};

/// A `msg` type that can go on a DDS topic. Every type that `msg` defines is one (see the list
/// below); the bound lets the rest of the crate name it without naming ros2-client.
pub trait DdsMessage: RosMessage + Message + 'static {}

impl<T: RosMessage + Message + 'static> DdsMessage for T {}

/// Implements ros2-client's `Message` for `msg` types. A blanket
/// `impl<T: RosMessage> Message for T` is ruled out by the orphan rule (`Message` is foreign
/// and `T` uncovered), so the types are listed; a unit test checks the list against `msg`.
macro_rules! dds_messages {
    ($($ty:ty),* $(,)?) => {
        $(impl Message for $ty {})*

        /// `TYPE_NAME` of every type given ros2-client's `Message` here, in listing order.
        #[cfg(test)]
        pub(crate) const DDS_TYPE_NAMES: &[&str] = &[$(<$ty as RosMessage>::TYPE_NAME),*];
    };
}

dds_messages!(
    builtin_interfaces::Time,
    builtin_interfaces::Duration,
    geometry_msgs::Point,
    geometry_msgs::Vector3,
    geometry_msgs::Quaternion,
    geometry_msgs::Pose,
    geometry_msgs::PoseStamped,
    geometry_msgs::PoseWithCovariance,
    geometry_msgs::Transform,
    geometry_msgs::TransformStamped,
    geometry_msgs::Twist,
    geometry_msgs::TwistWithCovariance,
    nav_msgs::Odometry,
    nav_msgs::MapMetaData,
    nav_msgs::OccupancyGrid,
    nav_msgs::Path,
    sensor_msgs::Image,
    sensor_msgs::CompressedImage,
    sensor_msgs::RegionOfInterest,
    sensor_msgs::CameraInfo,
    sensor_msgs::JointState,
    sensor_msgs::PointField,
    sensor_msgs::PointCloud2,
    std_msgs::Header,
    std_msgs::StringMsg,
    std_msgs::ColorRGBA,
    tf2_msgs::TFMessage,
    vision_msgs::Point2D,
    vision_msgs::Pose2D,
    vision_msgs::BoundingBox2D,
    vision_msgs::ObjectHypothesis,
    vision_msgs::ObjectHypothesisWithPose,
    vision_msgs::Detection2D,
    vision_msgs::Detection2DArray,
    visualization_msgs::UVCoordinate,
    visualization_msgs::MeshFile,
    visualization_msgs::Marker,
    visualization_msgs::MarkerArray,
);

/// The ROS type name of `M` as ros2-client wants it: `sensor_msgs/msg/Image` becomes
/// package `sensor_msgs`, type `Image` (on the wire `sensor_msgs::msg::dds_::Image_`).
pub fn message_type_name<M: RosMessage>() -> Result<MessageTypeName, RosError> {
    let (package, type_name) = split_type_name(M::TYPE_NAME)?;
    Ok(MessageTypeName::new(package, type_name))
}

/// `pkg/msg/Type` -> (`pkg`, `Type`); anything else (a service or action type) is refused.
pub(crate) fn split_type_name(
    full: &'static str,
) -> Result<(&'static str, &'static str), RosError> {
    let mut parts = full.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(package), Some("msg"), Some(type_name), None)
            if !package.is_empty() && !type_name.is_empty() =>
        {
            Ok((package, type_name))
        }
        _ => Err(RosError::TypeName { type_name: full }),
    }
}
