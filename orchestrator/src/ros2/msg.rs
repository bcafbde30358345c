//! The ROS 2 message types the node publishes and subscribes to, as serde structs in the
//! field order of their `.msg` files (jazzy), which is the order CDR writes them in; and
//! each type's `.msg` text with its dependencies, in the rosbag2 (`ros2msg`) form, for
//! the schemas of `trajectory.ros2.mcap`.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds of simulated time (a step's `k dt`).
    pub fn from_ns(t_ns: u64) -> Time {
        let sec = i32::try_from(t_ns / 1_000_000_000).unwrap_or(i32::MAX);
        Time { sec, nanosec: (t_ns % 1_000_000_000) as u32 }
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point` (also the layout of `geometry_msgs/msg/Vector3`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Point {
    fn from(p: [f64; 3]) -> Point {
        Point { x: p[0], y: p[1], z: p[2] }
    }
}

/// `geometry_msgs/msg/Vector3`.
pub type Vector3 = Point;

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `nav_msgs/msg/Path`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `sensor_msgs/msg/CompressedImage` (a marker's texture; empty here).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (jazzy: with the texture and mesh-file fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub const LINE_STRIP: i32 = 4;
    pub const SPHERE_LIST: i32 = 7;
    pub const ADD: i32 = 0;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f64>,
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

/// `rcl_interfaces/msg/Log` (the `/rosout` record; ros2-client's own type on the wire).
pub use ros2_client::log::Log;

/// A message type: its ROS 2 package and name (`geometry_msgs`, `PoseArray`) and its
/// `.msg` text with every dependency, as rosbag2 writes a schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypeInfo {
    pub package: &'static str,
    pub name: &'static str,
    /// The rosbag2 schema: the type's own definition, then `MSG: pkg/Type` blocks.
    pub definition: &'static str,
}

impl TypeInfo {
    /// `geometry_msgs/msg/PoseArray`: the schema name in a rosbag2 MCAP.
    pub fn full_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }
}

/// The separator of the blocks of a rosbag2 schema.
macro_rules! sep {
    () => {
        "================================================================================\n"
    };
}

macro_rules! defs {
    (time) => {
        "int32 sec\nuint32 nanosec\n"
    };
    (header) => {
        concat!("builtin_interfaces/Time stamp\nstring frame_id\n")
    };
    (header_deps) => {
        concat!(sep!(), "MSG: std_msgs/Header\n", defs!(header), sep!(), "MSG: builtin_interfaces/Time\n", defs!(time))
    };
    (pose_deps) => {
        concat!(
            sep!(),
            "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n",
            sep!(),
            "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n",
            sep!(),
            "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
        )
    };
}

pub const POSE_ARRAY: TypeInfo = TypeInfo {
    package: "geometry_msgs",
    name: "PoseArray",
    definition: concat!("std_msgs/Header header\nPose[] poses\n", defs!(header_deps), defs!(pose_deps)),
};

pub const PATH: TypeInfo = TypeInfo {
    package: "nav_msgs",
    name: "Path",
    definition: concat!(
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        defs!(header_deps),
        sep!(),
        "MSG: geometry_msgs/PoseStamped\nstd_msgs/Header header\nPose pose\n",
        defs!(pose_deps)
    ),
};

pub const MARKER_ARRAY: TypeInfo = TypeInfo {
    package: "visualization_msgs",
    name: "MarkerArray",
    definition: concat!(
        "Marker[] markers\n",
        sep!(),
        "MSG: visualization_msgs/Marker\n",
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\n",
        "int32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\n",
        "int32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n",
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n",
        "geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n",
        "bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n",
        "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n",
        "MeshFile mesh_file\nbool mesh_use_embedded_materials\n",
        defs!(header_deps),
        defs!(pose_deps),
        sep!(),
        "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
        sep!(),
        "MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        sep!(),
        "MSG: builtin_interfaces/Duration\n",
        defs!(time),
        sep!(),
        "MSG: sensor_msgs/CompressedImage\nstd_msgs/Header header\nstring format\nuint8[] data\n",
        sep!(),
        "MSG: visualization_msgs/UVCoordinate\nfloat32 u\nfloat32 v\n",
        sep!(),
        "MSG: visualization_msgs/MeshFile\nstring filename\nuint8[] data\n"
    ),
};

pub const FLOAT64_MULTI_ARRAY: TypeInfo = TypeInfo {
    package: "std_msgs",
    name: "Float64MultiArray",
    definition: concat!(
        "MultiArrayLayout layout\nfloat64[] data\n",
        sep!(),
        "MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset\n",
        sep!(),
        "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n"
    ),
};

pub const CLOCK: TypeInfo = TypeInfo {
    package: "rosgraph_msgs",
    name: "Clock",
    definition: concat!("builtin_interfaces/Time clock\n", sep!(), "MSG: builtin_interfaces/Time\n", defs!(time)),
};

pub const LOG: TypeInfo = TypeInfo {
    package: "rcl_interfaces",
    name: "Log",
    definition: concat!(
        "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n",
        "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n",
        sep!(),
        "MSG: builtin_interfaces/Time\n",
        defs!(time)
    ),
};
