//! `visualization_msgs`: RViz markers for the scene graph and the path.
//!
//! Humble note: Humble (common_interfaces 4.x) already has the texture and mesh-file fields
//! (added in 3.0.0), so its `Marker` has the same wire layout as Jazzy's; Jazzy only adds the
//! `ARROW_STRIP` constant.

use super::builtin_interfaces::Duration;
use super::geometry_msgs::{Point, Pose, Vector3};
use super::ros_message;
use super::sensor_msgs::CompressedImage;
use super::std_msgs::{ColorRGBA, Header};
use serde::{Deserialize, Serialize};

/// A texture coordinate in [0, 1] (`visualization_msgs/msg/UVCoordinate`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

ros_message!(
    UVCoordinate,
    "visualization_msgs/msg/UVCoordinate",
    "# Location of the pixel as a ratio of the width of a 2D texture.\n\
     # Values should be in range: [0.0-1.0].\n\
     float32 u\nfloat32 v\n",
    []
);

/// A mesh file carried in the message (`visualization_msgs/msg/MeshFile`).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

ros_message!(
    MeshFile,
    "visualization_msgs/msg/MeshFile",
    "# Used to send raw mesh files.\n\n\
     # The filename is used for both debug purposes and to provide a file extension\n\
     # for whatever parser is used.\n\
     string filename\n\n\
     # This stores the raw text of the mesh file.\n\
     uint8[] data\n",
    []
);

/// One RViz marker (`visualization_msgs/msg/Marker`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    pub r#type: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

ros_message!(
    Marker,
    "visualization_msgs/msg/Marker",
    "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n\
     int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
     int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n\
     int32 ARROW_STRIP=12\n\n\
     int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\n\
     std_msgs/Header header\n\
     string ns\n\
     int32 id\n\
     int32 type\n\
     int32 action\n\
     geometry_msgs/Pose pose\n\
     geometry_msgs/Vector3 scale\n\
     std_msgs/ColorRGBA color\n\
     builtin_interfaces/Duration lifetime\n\
     bool frame_locked\n\n\
     geometry_msgs/Point[] points\n\
     std_msgs/ColorRGBA[] colors\n\n\
     string texture_resource\n\
     sensor_msgs/CompressedImage texture\n\
     UVCoordinate[] uv_coordinates\n\n\
     string text\n\n\
     string mesh_resource\n\
     MeshFile mesh_file\n\
     bool mesh_use_embedded_materials\n",
    [
        Header,
        Pose,
        Vector3,
        ColorRGBA,
        Duration,
        Point,
        CompressedImage,
        UVCoordinate,
        MeshFile
    ]
);

/// A batch of markers (`visualization_msgs/msg/MarkerArray`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

ros_message!(
    MarkerArray,
    "visualization_msgs/msg/MarkerArray",
    "Marker[] markers\n",
    [Marker]
);
