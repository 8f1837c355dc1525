"""ROS 2 message types a run log needs beyond the robot link's, and their ``ros2msg`` schemas.

The structs reuse ``twinnav.robots.ros2.messages`` (Header, Pose, LaserScan, Odometry, ...) and add
the visualisation and bookkeeping types: ``std_msgs/String``, ``std_msgs/ColorRGBA``,
``geometry_msgs/PoseStamped``/``TransformStamped``, ``nav_msgs/Path``, ``tf2_msgs/TFMessage`` and
``visualization_msgs/Marker``/``MarkerArray``, ``nav_msgs/OccupancyGrid``, and twinnav's own
``twinnav_msgs/RetrainingStatus`` (retraining progress; its ``.msg`` text travels in the file, so
Foxglove decodes and plots it without any package installed). Field order follows the ``.msg``
files of ROS 2 Humble and Jazzy (the same fields; the schema texts are Jazzy's, whose Marker has
one more constant, ARROW_STRIP), so ``IdlStruct.serialize()`` gives the CDR bytes a ROS 2 node or
rosbag2 would write (4-byte encapsulation header, then little-endian XCDR1).

An MCAP ``ros2msg`` schema is the type's own ``.msg`` text followed by every type it depends on,
each after a line of 80 ``=`` and a ``MSG: pkg/Type`` line (the layout rosbag2's MCAP plugin
writes and that Foxglove and ``mcap_ros2`` parse). ``schema_text`` builds it from the per-type
definitions in ``DEFINITIONS``, depth-first in field order, each dependency once.
"""

import re
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t

from twinnav.robots.ros2 import messages as ros
from twinnav.robots.ros2.messages import Header, Point, Pose, Vector3
from twinnav.robots.ros2.stack_messages import (
    MapMetaData,
    OccupancyGrid,
    PoseStamped,
    String,
    TFMessage,
    Transform,
    TransformStamped,
)

# --------------------------------------------------------------------------------------------
# Structs


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    """``builtin_interfaces/Duration``; a marker lifetime of 0 means "forever"."""

    sec: t.int32 = 0  # [s]
    nanosec: t.uint32 = 0  # [ns] in [0, 1e9)


@dataclass
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    """``std_msgs/Float64``: one number (a plot's series in Foxglove)."""

    data: t.float64 = 0.0


@dataclass
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    """``std_msgs/ColorRGBA``: each channel in [0, 1]; a = 1 is opaque."""

    r: t.float32 = 0.0
    g: t.float32 = 0.0
    b: t.float32 = 0.0
    a: t.float32 = 0.0


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    """``nav_msgs/Path``: poses to follow, in order."""

    header: Header = field(default_factory=Header)
    poses: t.sequence[PoseStamped] = field(default_factory=list)


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    """``sensor_msgs/CompressedImage`` (only ever empty here: a marker's texture)."""

    header: Header = field(default_factory=Header)
    format: str = ""
    data: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    """``visualization_msgs/UVCoordinate``: a texture coordinate."""

    u: t.float32 = 0.0
    v: t.float32 = 0.0


@dataclass
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    """``visualization_msgs/MeshFile``: an embedded mesh (only ever empty here)."""

    filename: str = ""
    data: t.sequence[t.uint8] = field(default_factory=list)


# visualization_msgs/Marker type and action constants (the .msg file's).
MARKER_ARROW = 0
MARKER_CUBE = 1
MARKER_CYLINDER = 3
MARKER_LINE_STRIP = 4
MARKER_TEXT = 9  # TEXT_VIEW_FACING
MARKER_ADD = 0
MARKER_DELETEALL = 3


@dataclass
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    """``visualization_msgs/Marker`` (Humble and later: with texture, UV and mesh-file fields).

    A CUBE or CYLINDER is centred on ``pose`` with extents ``scale`` [m] (a cylinder's x and y
    are its diameter).
    """

    header: Header = field(default_factory=Header)
    ns: str = ""
    id: t.int32 = 0
    type: t.int32 = 0
    action: t.int32 = 0
    pose: Pose = field(default_factory=Pose)
    scale: Vector3 = field(default_factory=Vector3)  # [m]
    color: ColorRGBA = field(default_factory=ColorRGBA)
    lifetime: Duration = field(default_factory=Duration)  # 0 = until replaced or deleted
    frame_locked: bool = False
    points: t.sequence[Point] = field(default_factory=list)
    colors: t.sequence[ColorRGBA] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage = field(default_factory=CompressedImage)
    uv_coordinates: t.sequence[UVCoordinate] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = field(default_factory=MeshFile)
    mesh_use_embedded_materials: bool = False


@dataclass
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    """``visualization_msgs/MarkerArray``: markers applied in order (a DELETEALL first clears)."""

    markers: t.sequence[Marker] = field(default_factory=list)


@dataclass
class RetrainingStatus(IdlStruct, typename="twinnav_msgs::msg::dds_::RetrainingStatus_"):
    """``twinnav_msgs/RetrainingStatus``: a retraining's progress, sent at each episode's end."""

    header: Header = field(default_factory=Header)
    driver: str = ""  # who drives world 0: "agent" or "human"
    episodes: t.uint32 = 0  # episodes finished so far
    successes: t.uint32 = 0  # of which reached the goal
    updates: t.uint64 = 0  # network updates so far
    budget_used: t.float64 = 0.0  # share of the experience budget spent, 0..1
    seconds: t.float64 = 0.0  # [s] wall time since the retraining began
    last_outcome: str = ""  # the last episode's end: success, collision, timeout
    last_return: t.float64 = 0.0  # the last episode's return


# ROS 2 type name ("pkg/msg/Name") of every struct a run log writes or nests.
ROS_TYPE_NAMES: dict[type[IdlStruct], str] = {
    **ros.ROS_TYPE_NAMES,
    Duration: "builtin_interfaces/msg/Duration",
    String: "std_msgs/msg/String",
    Float64: "std_msgs/msg/Float64",
    ColorRGBA: "std_msgs/msg/ColorRGBA",
    PoseStamped: "geometry_msgs/msg/PoseStamped",
    Transform: "geometry_msgs/msg/Transform",
    TransformStamped: "geometry_msgs/msg/TransformStamped",
    TFMessage: "tf2_msgs/msg/TFMessage",
    Path: "nav_msgs/msg/Path",
    CompressedImage: "sensor_msgs/msg/CompressedImage",
    UVCoordinate: "visualization_msgs/msg/UVCoordinate",
    MeshFile: "visualization_msgs/msg/MeshFile",
    Marker: "visualization_msgs/msg/Marker",
    MarkerArray: "visualization_msgs/msg/MarkerArray",
    MapMetaData: "nav_msgs/msg/MapMetaData",
    OccupancyGrid: "nav_msgs/msg/OccupancyGrid",
    RetrainingStatus: "twinnav_msgs/msg/RetrainingStatus",
}


# --------------------------------------------------------------------------------------------
# ros2msg definitions: the fields (and constants) of each .msg file, comments left out. A field
# type naming another message is written "pkg/Type", as in the concatenated schema.

DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/msg/Time": """
int32 sec
uint32 nanosec
""",
    "builtin_interfaces/msg/Duration": """
int32 sec
uint32 nanosec
""",
    "std_msgs/msg/Header": """
builtin_interfaces/Time stamp
string frame_id
""",
    "std_msgs/msg/String": """
string data
""",
    "std_msgs/msg/Float64": """
float64 data
""",
    "std_msgs/msg/ColorRGBA": """
float32 r
float32 g
float32 b
float32 a
""",
    "geometry_msgs/msg/Vector3": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/msg/Point": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/msg/Quaternion": """
float64 x
float64 y
float64 z
float64 w
""",
    "geometry_msgs/msg/Pose": """
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
""",
    "geometry_msgs/msg/PoseStamped": """
std_msgs/Header header
geometry_msgs/Pose pose
""",
    "geometry_msgs/msg/PoseWithCovariance": """
geometry_msgs/Pose pose
float64[36] covariance
""",
    "geometry_msgs/msg/Twist": """
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
""",
    "geometry_msgs/msg/TwistStamped": """
std_msgs/Header header
geometry_msgs/Twist twist
""",
    "geometry_msgs/msg/TwistWithCovariance": """
geometry_msgs/Twist twist
float64[36] covariance
""",
    "geometry_msgs/msg/Transform": """
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
""",
    "geometry_msgs/msg/TransformStamped": """
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
""",
    "tf2_msgs/msg/TFMessage": """
geometry_msgs/TransformStamped[] transforms
""",
    "nav_msgs/msg/Odometry": """
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
""",
    "nav_msgs/msg/Path": """
std_msgs/Header header
geometry_msgs/PoseStamped[] poses
""",
    "sensor_msgs/msg/LaserScan": """
std_msgs/Header header
float32 angle_min
float32 angle_max
float32 angle_increment
float32 time_increment
float32 scan_time
float32 range_min
float32 range_max
float32[] ranges
float32[] intensities
""",
    "sensor_msgs/msg/CompressedImage": """
std_msgs/Header header
string format
uint8[] data
""",
    "visualization_msgs/msg/UVCoordinate": """
float32 u
float32 v
""",
    "visualization_msgs/msg/MeshFile": """
string filename
uint8[] data
""",
    "visualization_msgs/msg/Marker": """
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials
""",
    "visualization_msgs/msg/MarkerArray": """
visualization_msgs/Marker[] markers
""",
    "nav_msgs/msg/MapMetaData": """
builtin_interfaces/Time map_load_time
float32 resolution
uint32 width
uint32 height
geometry_msgs/Pose origin
""",
    "nav_msgs/msg/OccupancyGrid": """
std_msgs/Header header
nav_msgs/MapMetaData info
int8[] data
""",
    "twinnav_msgs/msg/RetrainingStatus": """
std_msgs/Header header
string driver
uint32 episodes
uint32 successes
uint64 updates
float64 budget_used
float64 seconds
string last_outcome
float64 last_return
""",
}

SCHEMA_SEPARATOR = "=" * 80

# "pkg/Name", optionally followed by an array suffix ("[]", "[36]", "[<=8]").
_MESSAGE_FIELD_TYPE = re.compile(r"^([A-Za-z0-9_]+)/([A-Za-z0-9_]+)(\[[^\]]*\])?$")


def _dependencies(type_name: str) -> list[str]:
    """The message types ``type_name``'s fields name, as "pkg/msg/Name", in field order."""
    found = []
    for line in DEFINITIONS[type_name].strip().splitlines():
        field_type = line.split()[0]
        match = _MESSAGE_FIELD_TYPE.match(field_type)
        if match and "=" not in line:
            found.append(f"{match.group(1)}/msg/{match.group(2)}")
    return found


def schema_text(type_name: str) -> str:
    """The full ``ros2msg`` schema of ``type_name`` ("pkg/msg/Name"): it, then its dependencies.

    ``KeyError`` for a type (or dependency) that ``DEFINITIONS`` does not hold.
    """
    order: list[str] = []

    def visit(name: str) -> None:
        for dependency in _dependencies(name):
            if dependency not in order and dependency != type_name:
                order.append(dependency)
                visit(dependency)

    visit(type_name)
    parts = [DEFINITIONS[type_name].strip()]
    for name in order:
        package, _, short = name.split("/")
        parts.append(f"{SCHEMA_SEPARATOR}\nMSG: {package}/{short}\n{DEFINITIONS[name].strip()}")
    return "\n".join(parts) + "\n"
