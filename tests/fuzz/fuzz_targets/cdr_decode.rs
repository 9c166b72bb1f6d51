//! Decodes arbitrary bytes as every message type; whatever decodes must re-encode to bytes
//! that decode to the same encoding again (no panics, no unbounded allocation).
#![no_main]

use dovsg::msg::{self, RosMessage};
use libfuzzer_sys::fuzz_target;

fn check<M: RosMessage>(data: &[u8]) {
    if let Ok(m) = msg::decode::<M>(data) {
        let once = msg::encode(&m).expect("a decoded message encodes");
        let again: M = msg::decode(&once).expect("an encoded message decodes");
        assert_eq!(msg::encode(&again).expect("encodes"), once, "{}", M::TYPE_NAME);
    }
}

fuzz_target!(|data: &[u8]| {
    use dovsg::msg::builtin_interfaces::*;
    use dovsg::msg::geometry_msgs::*;
    use dovsg::msg::nav_msgs::*;
    use dovsg::msg::sensor_msgs::*;
    use dovsg::msg::std_msgs::*;
    use dovsg::msg::tf2_msgs::*;
    use dovsg::msg::vision_msgs::*;
    use dovsg::msg::visualization_msgs::*;
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    match which % 36 {
        0 => check::<Time>(rest),
        1 => check::<Duration>(rest),
        2 => check::<Header>(rest),
        3 => check::<StringMsg>(rest),
        4 => check::<ColorRGBA>(rest),
        5 => check::<Point>(rest),
        6 => check::<Vector3>(rest),
        7 => check::<Quaternion>(rest),
        8 => check::<Pose>(rest),
        9 => check::<PoseStamped>(rest),
        10 => check::<PoseWithCovariance>(rest),
        11 => check::<Transform>(rest),
        12 => check::<TransformStamped>(rest),
        13 => check::<Twist>(rest),
        14 => check::<TwistWithCovariance>(rest),
        15 => check::<Image>(rest),
        16 => check::<CompressedImage>(rest),
        17 => check::<RegionOfInterest>(rest),
        18 => check::<CameraInfo>(rest),
        19 => check::<JointState>(rest),
        20 => check::<TFMessage>(rest),
        21 => check::<Odometry>(rest),
        22 => check::<MapMetaData>(rest),
        23 => check::<OccupancyGrid>(rest),
        24 => check::<Path>(rest),
        25 => check::<Point2D>(rest),
        26 => check::<Pose2D>(rest),
        27 => check::<BoundingBox2D>(rest),
        28 => check::<ObjectHypothesis>(rest),
        29 => check::<ObjectHypothesisWithPose>(rest),
        30 => check::<Detection2D>(rest),
        31 => check::<Detection2DArray>(rest),
        32 => check::<UVCoordinate>(rest),
        33 => check::<MeshFile>(rest),
        34 => check::<Marker>(rest),
        _ => check::<MarkerArray>(rest),
    }
});
