//! Shared test helpers: proptest strategies for every message type, and a synthetic RGB-D
//! bag whose frames, poses and intrinsics are known exactly.
#![allow(dead_code)]

use dovsg::msg::builtin_interfaces::{Duration, Time};
use dovsg::msg::geometry_msgs::*;
use dovsg::msg::nav_msgs::*;
use dovsg::msg::sensor_msgs::*;
use dovsg::msg::std_msgs::*;
use dovsg::msg::tf2_msgs::TFMessage;
use dovsg::msg::vision_msgs::*;
use dovsg::msg::visualization_msgs::*;
use proptest::collection::vec;
use proptest::prelude::*;

pub fn f64s() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e6f64..1e6,
        Just(0.0),
        Just(-0.0),
        Just(1e-300),
        Just(f64::MAX)
    ]
}

pub fn f32s() -> impl Strategy<Value = f32> {
    prop_oneof![-1e3f32..1e3, Just(0.0), Just(f32::MIN_POSITIVE)]
}

pub fn text() -> impl Strategy<Value = String> {
    "\\PC{0,10}"
}

pub fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    vec(any::<u8>(), 0..max)
}

prop_compose! {
    pub fn time()(sec in any::<i32>(), nanosec in 0u32..1_000_000_000) -> Time { Time { sec, nanosec } }
}
prop_compose! {
    pub fn duration()(sec in any::<i32>(), nanosec in any::<u32>()) -> Duration { Duration { sec, nanosec } }
}
prop_compose! {
    pub fn header()(stamp in time(), frame_id in text()) -> Header { Header { stamp, frame_id } }
}
prop_compose! {
    pub fn string_msg()(data in text()) -> StringMsg { StringMsg { data } }
}
prop_compose! {
    pub fn color()(r in f32s(), g in f32s(), b in f32s(), a in f32s()) -> ColorRGBA { ColorRGBA { r, g, b, a } }
}
prop_compose! {
    pub fn point()(x in f64s(), y in f64s(), z in f64s()) -> Point { Point { x, y, z } }
}
prop_compose! {
    pub fn vector3()(x in f64s(), y in f64s(), z in f64s()) -> Vector3 { Vector3 { x, y, z } }
}
prop_compose! {
    pub fn quaternion()(x in f64s(), y in f64s(), z in f64s(), w in f64s()) -> Quaternion { Quaternion { x, y, z, w } }
}
prop_compose! {
    pub fn pose()(position in point(), orientation in quaternion()) -> Pose { Pose { position, orientation } }
}
prop_compose! {
    pub fn pose_stamped()(header in header(), pose in pose()) -> PoseStamped { PoseStamped { header, pose } }
}
prop_compose! {
    pub fn cov()(v in vec(f64s(), 36)) -> [f64; 36] {
        let mut a = [0.0; 36];
        a.copy_from_slice(&v);
        a
    }
}
prop_compose! {
    pub fn pose_cov()(pose in pose(), covariance in cov()) -> PoseWithCovariance { PoseWithCovariance { pose, covariance } }
}
prop_compose! {
    pub fn transform()(translation in vector3(), rotation in quaternion()) -> Transform { Transform { translation, rotation } }
}
prop_compose! {
    pub fn transform_stamped()(header in header(), child_frame_id in text(), transform in transform()) -> TransformStamped {
        TransformStamped { header, child_frame_id, transform }
    }
}
prop_compose! {
    pub fn twist()(linear in vector3(), angular in vector3()) -> Twist { Twist { linear, angular } }
}
prop_compose! {
    pub fn twist_cov()(twist in twist(), covariance in cov()) -> TwistWithCovariance { TwistWithCovariance { twist, covariance } }
}
prop_compose! {
    pub fn image()(header in header(), height in 0u32..5, width in 0u32..5, encoding in text(),
                   is_bigendian in 0u8..2, step in any::<u32>(), data in bytes(64)) -> Image {
        Image { header, height, width, encoding, is_bigendian, step, data }
    }
}
prop_compose! {
    pub fn compressed_image()(header in header(), format in text(), data in bytes(32)) -> CompressedImage {
        CompressedImage { header, format, data }
    }
}
prop_compose! {
    pub fn roi()(x_offset in any::<u32>(), y_offset in any::<u32>(), height in any::<u32>(),
                 width in any::<u32>(), do_rectify in any::<bool>()) -> RegionOfInterest {
        RegionOfInterest { x_offset, y_offset, height, width, do_rectify }
    }
}
prop_compose! {
    pub fn camera_info()(header in header(), height in any::<u32>(), width in any::<u32>(),
                         distortion_model in text(), d in vec(f64s(), 0..6),
                         k in prop::array::uniform9(f64s()), r in prop::array::uniform9(f64s()),
                         p in prop::array::uniform12(f64s()), binning_x in any::<u32>(),
                         binning_y in any::<u32>(), roi in roi()) -> CameraInfo {
        CameraInfo { header, height, width, distortion_model, d, k, r, p, binning_x, binning_y, roi }
    }
}
prop_compose! {
    pub fn joint_state()(header in header(), name in vec(text(), 0..4), position in vec(f64s(), 0..4),
                         velocity in vec(f64s(), 0..4), effort in vec(f64s(), 0..4)) -> JointState {
        JointState { header, name, position, velocity, effort }
    }
}
prop_compose! {
    pub fn tf_message()(transforms in vec(transform_stamped(), 0..4)) -> TFMessage { TFMessage { transforms } }
}
prop_compose! {
    pub fn odometry()(header in header(), child_frame_id in text(), pose in pose_cov(), twist in twist_cov()) -> Odometry {
        Odometry { header, child_frame_id, pose, twist }
    }
}
prop_compose! {
    pub fn map_meta()(map_load_time in time(), resolution in f32s(), width in any::<u32>(),
                      height in any::<u32>(), origin in pose()) -> MapMetaData {
        MapMetaData { map_load_time, resolution, width, height, origin }
    }
}
prop_compose! {
    pub fn occupancy_grid()(header in header(), info in map_meta(), data in vec(any::<i8>(), 0..50)) -> OccupancyGrid {
        OccupancyGrid { header, info, data }
    }
}
prop_compose! {
    pub fn path()(header in header(), poses in vec(pose_stamped(), 0..4)) -> Path { Path { header, poses } }
}
prop_compose! {
    pub fn point2d()(x in f64s(), y in f64s()) -> Point2D { Point2D { x, y } }
}
prop_compose! {
    pub fn pose2d()(position in point2d(), theta in f64s()) -> Pose2D { Pose2D { position, theta } }
}
prop_compose! {
    pub fn bbox2d()(center in pose2d(), size_x in f64s(), size_y in f64s()) -> BoundingBox2D { BoundingBox2D { center, size_x, size_y } }
}
prop_compose! {
    pub fn hypothesis()(class_id in text(), score in f64s()) -> ObjectHypothesis { ObjectHypothesis { class_id, score } }
}
prop_compose! {
    pub fn hypothesis_pose()(hypothesis in hypothesis(), pose in pose_cov()) -> ObjectHypothesisWithPose {
        ObjectHypothesisWithPose { hypothesis, pose }
    }
}
prop_compose! {
    pub fn detection2d()(header in header(), results in vec(hypothesis_pose(), 0..3), bbox in bbox2d(), id in text()) -> Detection2D {
        Detection2D { header, results, bbox, id }
    }
}
prop_compose! {
    pub fn detection2d_array()(header in header(), detections in vec(detection2d(), 0..3)) -> Detection2DArray {
        Detection2DArray { header, detections }
    }
}
prop_compose! {
    pub fn uv()(u in f32s(), v in f32s()) -> UVCoordinate { UVCoordinate { u, v } }
}
prop_compose! {
    pub fn mesh_file()(filename in text(), data in bytes(16)) -> MeshFile { MeshFile { filename, data } }
}
prop_compose! {
    pub fn marker()(
        (header, ns, id, r#type, action) in (header(), text(), any::<i32>(), any::<i32>(), any::<i32>()),
        (pose, scale, color, lifetime, frame_locked) in (pose(), vector3(), color(), duration(), any::<bool>()),
        (points, colors, texture_resource, texture) in (vec(point(), 0..3), vec(color(), 0..3), text(), compressed_image()),
        (uv_coordinates, text, mesh_resource, mesh_file, mesh_use_embedded_materials) in
            (vec(uv(), 0..3), text(), text(), mesh_file(), any::<bool>()),
    ) -> Marker {
        Marker { header, ns, id, r#type, action, pose, scale, color, lifetime, frame_locked, points,
                 colors, texture_resource, texture, uv_coordinates, text, mesh_resource, mesh_file,
                 mesh_use_embedded_materials }
    }
}
prop_compose! {
    pub fn marker_array()(markers in vec(marker(), 0..3)) -> MarkerArray { MarkerArray { markers } }
}
