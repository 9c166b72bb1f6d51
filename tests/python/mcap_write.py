"""Writes a ROS 2 MCAP bag with mcap_ros2.writer (independent of dovsg: message definitions
typed from the ROS .msg files here) and prints the written messages as JSON, so a Rust test
can check that dovsg reads the same values.

Usage: python3 mcap_write.py OUT.mcap {zstd|lz4|none}
"""
import json
import sys

from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

SEP = "=" * 80 + "\n"
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
DEFS = {
    "std_msgs/msg/String": "string data\n",
    "sensor_msgs/msg/Image": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n"
        + SEP + "MSG: std_msgs/Header\n" + HEADER
        + SEP + "MSG: builtin_interfaces/Time\n" + TIME
    ),
    "sensor_msgs/msg/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nRegionOfInterest roi\n"
        + SEP + "MSG: std_msgs/Header\n" + HEADER
        + SEP + "MSG: builtin_interfaces/Time\n" + TIME
        + SEP + "MSG: sensor_msgs/RegionOfInterest\n"
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
    ),
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped[] transforms\n"
        + SEP + "MSG: geometry_msgs/TransformStamped\n"
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        + SEP + "MSG: std_msgs/Header\n" + HEADER
        + SEP + "MSG: builtin_interfaces/Time\n" + TIME
        + SEP + "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n"
        + SEP + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + SEP + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    ),
    "vision_msgs/msg/Detection2DArray": (
        "std_msgs/Header header\nDetection2D[] detections\n"
        + SEP + "MSG: std_msgs/Header\n" + HEADER
        + SEP + "MSG: builtin_interfaces/Time\n" + TIME
        + SEP + "MSG: vision_msgs/Detection2D\n"
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox2D bbox\nstring id\n"
        + SEP + "MSG: vision_msgs/ObjectHypothesisWithPose\n"
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
        + SEP + "MSG: vision_msgs/ObjectHypothesis\nstring class_id\nfloat64 score\n"
        + SEP + "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n"
        + SEP + "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
        + SEP + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + SEP + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
        + SEP + "MSG: vision_msgs/BoundingBox2D\nvision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n"
        + SEP + "MSG: vision_msgs/Pose2D\nvision_msgs/Point2D position\nfloat64 theta\n"
        + SEP + "MSG: vision_msgs/Point2D\nfloat64 x\nfloat64 y\n"
    ),
}


def header(sec, nsec, frame):
    return {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame}


def messages():
    yield "/chatter", "std_msgs/msg/String", 10, {"data": "hello ü"}
    yield "/chatter", "std_msgs/msg/String", 11, {"data": ""}
    # 3x2 rgb8 with 2 bytes of row padding (step 11).
    img = {
        "header": header(1, 500, "camera_color_optical_frame"),
        "height": 2, "width": 3, "encoding": "rgb8", "is_bigendian": 0, "step": 11,
        "data": bytes(range(22)),
    }
    yield "/camera/camera/color/image_raw", "sensor_msgs/msg/Image", 20, img
    ci = {
        "header": header(1, 500, "camera_color_optical_frame"),
        "height": 2, "width": 3, "distortion_model": "plumb_bob",
        "d": [0.1, -0.2, 0.0, 0.0, 0.05],
        "k": [385.5, 0.0, 320.25, 0.0, 385.5, 240.75, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [385.5, 0.0, 320.25, 0.0, 0.0, 385.5, 240.75, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0, "binning_y": 0,
        "roi": {"x_offset": 1, "y_offset": 2, "height": 3, "width": 4, "do_rectify": True},
    }
    yield "/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", 21, ci
    tf = {"transforms": [
        {"header": header(1, 0, "map"), "child_frame_id": "base_link",
         "transform": {"translation": {"x": 1.0, "y": -2.5, "z": 0.125},
                       "rotation": {"x": 0.0, "y": 0.0, "z": 0.6, "w": 0.8}}},
        {"header": header(1, 0, "base_link"), "child_frame_id": "camera_color_optical_frame",
         "transform": {"translation": {"x": 0.0, "y": 0.0, "z": 1.5},
                       "rotation": {"x": 0.5, "y": -0.5, "z": 0.5, "w": -0.5}}},
    ]}
    yield "/tf", "tf2_msgs/msg/TFMessage", 22, tf
    det = {
        "header": header(1, 500, "camera_color_optical_frame"),
        "detections": [{
            "header": header(1, 500, "camera_color_optical_frame"),
            "results": [{
                "hypothesis": {"class_id": "mug", "score": 0.875},
                "pose": {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                  "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                         "covariance": [float(i) for i in range(36)]},
            }],
            "bbox": {"center": {"position": {"x": 1.5, "y": 0.5}, "theta": 0.0},
                     "size_x": 2.0, "size_y": 1.0},
            "id": "7",
        }],
    }
    yield "/dovsg/detections", "vision_msgs/msg/Detection2DArray", 23, det


def main(path, compression):
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]
    written = []
    with open(path, "wb") as f:
        w = Writer(f, compression=comp)
        schemas = {name: w.register_msgdef(name, text) for name, text in DEFS.items()}
        for topic, ty, t, msg in messages():
            w.write_message(topic, schemas[ty], msg, log_time=t, publish_time=t)
            plain = json.loads(json.dumps(msg, default=lambda b: list(b)))
            written.append({"topic": topic, "type": ty, "log_time": t, "msg": plain})
        w.finish()
    json.dump(written, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
