"""ROS 2 message types of a robot's own stack that the twin reads or offers beyond the link's.

``geometry_msgs/PoseStamped`` (rviz2's "2D Goal Pose" on ``goal_pose``), ``tf2_msgs/TFMessage``
(``/tf``, ``/tf_static``), ``nav_msgs/OccupancyGrid`` (``/map``), ``std_msgs/String``, ``Bool`` and
``Empty``, and ``rmw_dds_common/ParticipantEntitiesInfo`` (``ros_discovery_info``, what makes
``ros2 node list`` see a participant's nodes). Same conventions as :mod:`.messages`: DDS type
names ``<pkg>::msg::dds_::<Name>_``, fields in the order of the ``.msg`` files, XCDR1, no keys.

``Gid`` differs between distributions: ``char[24]`` on Humble, ``char[16]`` on Jazzy and later
(``RMW_GID_STORAGE_SIZE``); the two are separate classes with the same DDS type name, pick one
with :func:`discovery_types`.
"""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t

from twinnav.robots.ros2.messages import Header, Pose, Quaternion, Time, Vector3

GID_SIZE = {"humble": 24, "jazzy": 16}  # bytes of rmw_dds_common/Gid per ROS 2 distribution
DISTROS = tuple(GID_SIZE)
NODE_NAME_MAX = 256  # node_namespace and node_name are string<=256


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    """``std_msgs/String``."""

    data: str = ""


@dataclass
class Bool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
    """``std_msgs/Bool``."""

    data: bool = False


@dataclass
class Empty(IdlStruct, typename="std_msgs::msg::dds_::Empty_"):
    """``std_msgs/Empty``: rosidl gives an empty message this one placeholder byte on the wire."""

    structure_needs_at_least_one_member: t.uint8 = 0


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """``geometry_msgs/PoseStamped``: a pose [m] in ``header.frame_id``."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    """``geometry_msgs/Transform``: translation [m] and rotation of a child frame in its parent."""

    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    """``geometry_msgs/TransformStamped``: ``child_frame_id``'s pose in ``header.frame_id``."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    """``tf2_msgs/TFMessage``: what ``/tf`` and ``/tf_static`` carry."""

    transforms: t.sequence[TransformStamped] = field(default_factory=list)


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    """``nav_msgs/MapMetaData``: cell size [m], size in cells, pose of cell (0, 0)'s corner."""

    map_load_time: Time = field(default_factory=Time)
    resolution: t.float32 = 0.0  # [m/cell]
    width: t.uint32 = 0  # [cells] along x
    height: t.uint32 = 0  # [cells] along y
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    """``nav_msgs/OccupancyGrid``: row-major from (0, 0); -1 unknown, 0 free .. 100 occupied."""

    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: t.sequence[t.int8] = field(default_factory=list)


@dataclass
class GidHumble(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    """``rmw_dds_common/Gid`` on Humble: the 16-byte DDS GUID, then 8 zero bytes."""

    data: t.array[t.uint8, 24] = field(default_factory=lambda: [0] * 24)


@dataclass
class GidJazzy(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    """``rmw_dds_common/Gid`` on Jazzy and later: the 16-byte DDS GUID."""

    data: t.array[t.uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeInfoHumble(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    """``rmw_dds_common/NodeEntitiesInfo`` (Humble Gid)."""

    node_namespace: t.bounded_str[NODE_NAME_MAX] = ""
    node_name: t.bounded_str[NODE_NAME_MAX] = ""
    reader_gid_seq: t.sequence[GidHumble] = field(default_factory=list)
    writer_gid_seq: t.sequence[GidHumble] = field(default_factory=list)


@dataclass
class NodeInfoJazzy(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    """``rmw_dds_common/NodeEntitiesInfo`` (Jazzy Gid)."""

    node_namespace: t.bounded_str[NODE_NAME_MAX] = ""
    node_name: t.bounded_str[NODE_NAME_MAX] = ""
    reader_gid_seq: t.sequence[GidJazzy] = field(default_factory=list)
    writer_gid_seq: t.sequence[GidJazzy] = field(default_factory=list)


@dataclass
class ParticipantInfoHumble(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    """``rmw_dds_common/ParticipantEntitiesInfo`` (Humble Gid): a participant and its nodes."""

    gid: GidHumble = field(default_factory=GidHumble)
    node_entities_info_seq: t.sequence[NodeInfoHumble] = field(default_factory=list)


@dataclass
class ParticipantInfoJazzy(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    """``rmw_dds_common/ParticipantEntitiesInfo`` (Jazzy Gid): a participant and its nodes."""

    gid: GidJazzy = field(default_factory=GidJazzy)
    node_entities_info_seq: t.sequence[NodeInfoJazzy] = field(default_factory=list)


_DISCOVERY = {
    "humble": (GidHumble, NodeInfoHumble, ParticipantInfoHumble),
    "jazzy": (GidJazzy, NodeInfoJazzy, ParticipantInfoJazzy),
}

ROS_TYPE_NAMES: dict[type[IdlStruct], str] = {
    String: "std_msgs/msg/String",
    Bool: "std_msgs/msg/Bool",
    Empty: "std_msgs/msg/Empty",
    PoseStamped: "geometry_msgs/msg/PoseStamped",
    Transform: "geometry_msgs/msg/Transform",
    TransformStamped: "geometry_msgs/msg/TransformStamped",
    TFMessage: "tf2_msgs/msg/TFMessage",
    MapMetaData: "nav_msgs/msg/MapMetaData",
    OccupancyGrid: "nav_msgs/msg/OccupancyGrid",
}


def discovery_types(distro: str) -> tuple[type, type, type]:
    """``(Gid, NodeEntitiesInfo, ParticipantEntitiesInfo)`` structs of ROS 2 ``distro``."""
    if distro not in _DISCOVERY:
        raise ValueError(f"ROS 2 distribution must be one of {DISTROS}, got {distro!r}")
    return _DISCOVERY[distro]


def gid_bytes(guid: bytes, distro: str) -> list[int]:
    """A 16-byte DDS GUID as ``distro``'s Gid data: the GUID, zero-filled to the Gid's size."""
    size = GID_SIZE[distro]
    raw = bytes(guid)[:size]
    return list(raw + bytes(size - len(raw)))
