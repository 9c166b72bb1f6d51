//! `sensor_msgs`: camera images, their calibration, joint states and point clouds.

use super::ros_message;
use super::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// An uncompressed image (`sensor_msgs/msg/Image`). `data` holds `height` rows of `step`
/// bytes; `encoding` names the pixel layout (`rgb8`, `bgr8`, `16UC1`, `32FC1`, `mono16`, ...).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

ros_message!(
    Image,
    "sensor_msgs/msg/Image",
    "# This message contains an uncompressed image\n\
     # (0, 0) is at top-left corner of image\n\n\
     std_msgs/Header header # Header timestamp should be acquisition time of image\n\
     # Header frame_id should be optical frame of camera\n\n\
     uint32 height                # image height, that is, number of rows\n\
     uint32 width                 # image width, that is, number of columns\n\n\
     # The legal values for encoding are in file include/sensor_msgs/image_encodings.hpp\n\
     string encoding       # Encoding of pixels -- channel meaning, ordering, size\n\n\
     uint8 is_bigendian    # is this data bigendian?\n\
     uint32 step           # Full row length in bytes\n\
     uint8[] data          # actual matrix data, size is (step * rows)\n",
    [Header]
);

/// A compressed image (`sensor_msgs/msg/CompressedImage`), used as a marker texture.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

ros_message!(
    CompressedImage,
    "sensor_msgs/msg/CompressedImage",
    "# This message contains a compressed image.\n\n\
     std_msgs/Header header\n\n\
     string format # Specifies the format of the data (e.g. jpeg, png)\n\n\
     uint8[] data # Compressed image buffer\n",
    [Header]
);

/// A sub-window of an image (`sensor_msgs/msg/RegionOfInterest`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

ros_message!(
    RegionOfInterest,
    "sensor_msgs/msg/RegionOfInterest",
    "# This message is used to specify a region of interest within an image.\n\n\
     uint32 x_offset  # Leftmost pixel of the ROI\n\
     uint32 y_offset  # Topmost pixel of the ROI\n\
     uint32 height    # Height of ROI\n\
     uint32 width     # Width of ROI\n\n\
     # True if a distinct rectified ROI should be calculated from the \"raw\" ROI.\n\
     bool do_rectify\n",
    []
);

/// Calibration of a camera (`sensor_msgs/msg/CameraInfo`). `k` is the row-major 3x3
/// intrinsic matrix of the raw image, which `geometry::camera::Pinhole::from_k` reads.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

ros_message!(
    CameraInfo,
    "sensor_msgs/msg/CameraInfo",
    "# This message defines meta information for a camera.\n\n\
     std_msgs/Header header # Header timestamp should be acquisition time of image\n\n\
     uint32 height\n\
     uint32 width\n\n\
     # The distortion model used. Supported models are listed in\n\
     # sensor_msgs/distortion_models.hpp.\n\
     string distortion_model\n\n\
     # The distortion parameters, size depending on the distortion model.\n\
     float64[] d\n\n\
     # Intrinsic camera matrix for the raw (distorted) images, row-major.\n\
     float64[9]  k # 3x3 row-major matrix\n\n\
     # Rectification matrix (stereo cameras only), row-major.\n\
     float64[9]  r # 3x3 row-major matrix\n\n\
     # Projection/camera matrix, row-major.\n\
     float64[12] p # 3x4 row-major matrix\n\n\
     uint32 binning_x\n\
     uint32 binning_y\n\n\
     RegionOfInterest roi\n",
    [Header, RegionOfInterest]
);

/// Joint positions (rad or m), velocities and efforts by name (`sensor_msgs/msg/JointState`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

ros_message!(
    JointState,
    "sensor_msgs/msg/JointState",
    "# This is a message that holds data to describe the state of a set of torque controlled joints.\n\n\
     std_msgs/Header header\n\n\
     string[] name\n\
     float64[] position\n\
     float64[] velocity\n\
     float64[] effort\n",
    [Header]
);

/// One field of a point's bytes (`sensor_msgs/msg/PointField`).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

impl PointField {
    pub const INT8: u8 = 1;
    pub const UINT8: u8 = 2;
    pub const INT16: u8 = 3;
    pub const UINT16: u8 = 4;
    pub const INT32: u8 = 5;
    pub const UINT32: u8 = 6;
    pub const FLOAT32: u8 = 7;
    pub const FLOAT64: u8 = 8;
}

ros_message!(
    PointField,
    "sensor_msgs/msg/PointField",
    "# This message holds the description of one point entry in the\n\
     # PointCloud2 message format.\n\
     uint8 INT8    = 1\n\
     uint8 UINT8   = 2\n\
     uint8 INT16   = 3\n\
     uint8 UINT16  = 4\n\
     uint8 INT32   = 5\n\
     uint8 UINT32  = 6\n\
     uint8 FLOAT32 = 7\n\
     uint8 FLOAT64 = 8\n\n\
     # Common PointField names are x, y, z, intensity, rgb, rgba\n\
     string name      # Name of field\n\
     uint32 offset    # Offset from start of point struct\n\
     uint8  datatype  # Datatype enumeration, see above\n\
     uint32 count     # How many elements in the field\n",
    []
);

/// Points as a binary blob laid out by `fields` (`sensor_msgs/msg/PointCloud2`): the memory's
/// voxels for RViz and Foxglove.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    pub is_dense: bool,
}

ros_message!(
    PointCloud2,
    "sensor_msgs/msg/PointCloud2",
    "# This message holds a collection of N-dimensional points, which may\n\
     # contain additional information such as normals, intensity, etc. The\n\
     # point data is stored as a binary blob, its layout described by the\n\
     # contents of the \"fields\" array.\n\n\
     # Time of sensor data acquisition, and the coordinate frame ID (for 3d points).\n\
     std_msgs/Header header\n\n\
     # 2D structure of the point cloud. If the cloud is unordered, height is\n\
     # 1 and width is the length of the point cloud.\n\
     uint32 height\n\
     uint32 width\n\n\
     # Describes the channels and their layout in the binary data blob.\n\
     PointField[] fields\n\n\
     bool    is_bigendian # Is this data bigendian?\n\
     uint32  point_step   # Length of a point in bytes\n\
     uint32  row_step     # Length of a row in bytes\n\
     uint8[] data         # Actual point data, size is (row_step*height)\n\n\
     bool is_dense        # True if there are no invalid points\n",
    [Header, PointField]
);
