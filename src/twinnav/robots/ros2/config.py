"""Where the ROS 2 link finds the robot: topic names, domain, QoS, Cyclone DDS network setup.

Defaults are a Clearpath Husky A200 running Clearpath's ROS 2 stack (namespace ``/a200_<serial>``):
``cmd_vel`` (``geometry_msgs/Twist``; newer releases take ``TwistStamped``), ``platform/odom``
(wheel odometry; ``platform/odom/filtered`` is the EKF's), ``sensors/lidar2d_0/scan``.

A ROS topic ``/ns/name`` is the DDS topic ``rt/ns/name``. QoS follows ROS's profiles: sensor data
is best effort, keep last 5 (a reliable reader would never match a best-effort lidar driver);
odometry and commands use the ROS default, reliable, keep last 10.

Cyclone DDS reads its XML configuration from the ``CYCLONEDDS_URI`` environment variable when the
first ``DomainParticipant`` of a domain id is created in a process, so set it (see
``write_dds_config`` and ``use_dds_config``) before constructing a ``Ros2Robot`` or ``RobotServer``.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cyclonedds.qos import Policy, Qos
from cyclonedds.util import duration

HUSKY_NAMESPACE = "/a200_0000"
HUSKY_CMD_VEL = "cmd_vel"
HUSKY_ODOM = "platform/odom"
HUSKY_ODOM_FILTERED = "platform/odom/filtered"
HUSKY_SCAN = "sensors/lidar2d_0/scan"
GOAL_TOPIC = "/goal_pose"  # rviz2's "2D Goal Pose" tool publishes here by default
MAP_TOPIC = "/map"  # map_server / SLAM Toolbox
TF_STATIC_TOPIC = "/tf_static"

# DDS domain ids whose RTPS ports (7400 + 250 * id + ...) stay below Linux's ephemeral port range
# (32768 and up); ROS 2 recommends 0-101 for this reason.
MAX_SAFE_DOMAIN_ID = 101
# A reliable writer waits at most this long for room in a full history before write() gives up;
# keep-last histories never fill, so this only bounds pathological cases.
MAX_BLOCKING_TIME_S = 0.1  # [s]

_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_IFACE_NAME = re.compile(r"^[A-Za-z0-9_.:@-]{1,64}$")


@dataclass(frozen=True, slots=True)
class QosProfile:
    """The QoS a ROS 2 topic uses: reliability, keep-last depth, and durability.

    ``latched`` is ROS's transient local: a writer keeps its last ``depth`` samples for readers
    that join later (``/tf_static``, ``/map``, a mode), and a latched reader asks for them.
    """

    reliable: bool
    depth: int  # samples kept per reader/writer
    latched: bool = False  # transient local instead of volatile

    def to_dds(self, *, writer: bool = False) -> Qos:
        """The Cyclone ``Qos``; writers also pin the XCDR1 data representation ROS 2 uses."""
        policies = [
            Policy.Reliability.Reliable(max_blocking_time=duration(seconds=MAX_BLOCKING_TIME_S))
            if self.reliable
            else Policy.Reliability.BestEffort,
            Policy.History.KeepLast(self.depth),
            Policy.Durability.TransientLocal if self.latched else Policy.Durability.Volatile,
        ]
        if writer:
            policies.append(Policy.DataRepresentation(use_cdrv0_representation=True))
        return Qos(*policies)


SENSOR_DATA_QOS = QosProfile(reliable=False, depth=5)  # rclpy's qos_profile_sensor_data
DEFAULT_QOS = QosProfile(reliable=True, depth=10)  # ROS 2's default profile
LATCHED_QOS = QosProfile(reliable=True, depth=1, latched=True)  # /map, a mode: the last one
TF_STATIC_QOS = QosProfile(reliable=True, depth=100, latched=True)  # tf2's static broadcaster
TF_QOS = QosProfile(reliable=True, depth=100)  # tf2's dynamic broadcaster


def resolve_topic(namespace: str, name: str) -> str:
    """The fully qualified ROS topic: ``name`` under ``namespace`` unless ``name`` is absolute.

    ``resolve_topic("/a200_0000", "cmd_vel") == "/a200_0000/cmd_vel"``;
    ``resolve_topic("/a200_0000", "/cmd_vel") == "/cmd_vel"``. ``ValueError`` for names ROS
    rejects (empty tokens, tokens starting with a digit, characters other than ``[A-Za-z0-9_/]``).
    """
    full = name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"
    if not full.startswith("/"):
        full = "/" + full
    tokens = full[1:].split("/")
    if not all(_NAME_TOKEN.match(token) for token in tokens):
        raise ValueError(
            f"invalid ROS topic name {full!r} (namespace {namespace!r}, name {name!r})"
        )
    return full


def dds_topic(ros_topic: str) -> str:
    """ROS topic -> DDS topic: ``/a200_0000/cmd_vel`` -> ``rt/a200_0000/cmd_vel``."""
    if not ros_topic.startswith("/"):
        raise ValueError(f"expected a fully qualified ROS topic, got {ros_topic!r}")
    return "rt" + ros_topic


@dataclass(frozen=True, slots=True)
class Ros2Config:
    """Topics, domain and QoS of one robot's ROS 2 interface.

    Topic names are relative to ``namespace`` unless they start with ``/``.
    """

    namespace: str = HUSKY_NAMESPACE
    cmd_vel_topic: str = HUSKY_CMD_VEL  # geometry_msgs/Twist or TwistStamped
    odom_topic: str = HUSKY_ODOM  # nav_msgs/Odometry
    scan_topic: str = HUSKY_SCAN  # sensor_msgs/LaserScan
    domain_id: int = 0  # ROS_DOMAIN_ID
    # cmd_vel carries TwistStamped (True, newer Clearpath releases) or Twist (False); None: the
    # twin's side takes the type the robot's cmd_vel subscriber is discovered with, a robot's
    # side (RobotServer) takes Twist
    twist_stamped: bool | None = None
    goal_topic: str = GOAL_TOPIC  # geometry_msgs/PoseStamped: rviz2's "2D Goal Pose"
    map_topic: str = MAP_TOPIC  # nav_msgs/OccupancyGrid (map_server, SLAM Toolbox), latched
    tf_static_topic: str = TF_STATIC_TOPIC  # tf2_msgs/TFMessage: where the lidar is mounted
    base_frame: str = "base_link"  # REP 105 body frame scans are brought into
    distro: str = "humble"  # ROS 2 distribution of the peers: the ros_discovery_info Gid size
    scan_qos: QosProfile = field(default=SENSOR_DATA_QOS)
    odom_qos: QosProfile = field(default=DEFAULT_QOS)
    cmd_vel_qos: QosProfile = field(default=DEFAULT_QOS)

    def __post_init__(self) -> None:
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"domain_id must be in [0, 232], got {self.domain_id}")
        if self.distro not in ("humble", "jazzy"):
            raise ValueError(f"distro must be humble or jazzy, got {self.distro!r}")
        for name in (self.cmd_vel_topic, self.odom_topic, self.scan_topic, self.goal_topic,
                     self.map_topic, self.tf_static_topic):  # fmt: skip
            resolve_topic(self.namespace, name)

    def topic(self, name: str) -> str:
        """Any topic ``name`` resolved under this robot's namespace (absolute names kept)."""
        return resolve_topic(self.namespace, name)

    @property
    def goal(self) -> str:
        """Fully qualified ROS topic of navigation goals."""
        return resolve_topic(self.namespace, self.goal_topic)

    @property
    def map(self) -> str:
        """Fully qualified ROS topic of the static map."""
        return resolve_topic(self.namespace, self.map_topic)

    @property
    def tf_static(self) -> str:
        """Fully qualified ROS topic of static transforms."""
        return resolve_topic(self.namespace, self.tf_static_topic)

    @classmethod
    def husky(
        cls,
        serial: str = "0000",
        *,
        filtered_odom: bool = False,
        twist_stamped: bool | None = None,
        domain_id: int = 0,
    ) -> Ros2Config:
        """A Clearpath Husky A200 ``a200_<serial>``; ``filtered_odom`` picks the EKF's odometry."""
        return cls(
            namespace=f"/a200_{serial}",
            odom_topic=HUSKY_ODOM_FILTERED if filtered_odom else HUSKY_ODOM,
            twist_stamped=twist_stamped,
            domain_id=domain_id,
        )

    @classmethod
    def from_env(cls, **overrides) -> Ros2Config:
        """Defaults with ``domain_id`` from ``ROS_DOMAIN_ID`` (0 when unset), then ``overrides``."""
        overrides.setdefault("domain_id", int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
        return cls(**overrides)

    @property
    def cmd_vel(self) -> str:
        """Fully qualified ROS topic of velocity commands."""
        return resolve_topic(self.namespace, self.cmd_vel_topic)

    @property
    def odom(self) -> str:
        """Fully qualified ROS topic of odometry."""
        return resolve_topic(self.namespace, self.odom_topic)

    @property
    def scan(self) -> str:
        """Fully qualified ROS topic of laser scans."""
        return resolve_topic(self.namespace, self.scan_topic)


# --------------------------------------------------------------------------------------------
# Cyclone DDS network configuration


def dds_config_xml(
    interface: str = "lo",
    *,
    peers: Sequence[str] | None = None,
    multicast: bool = False,
    max_participant_index: int = 32,
) -> str:
    """A Cyclone DDS XML configuration that binds to one network ``interface``.

    The default, for tests and CI, keeps all traffic on the loopback interface: multicast off,
    discovery by unicast to peer 127.0.0.1. For a real robot pass its interface (``"eth0"``,
    ``"wlan0"``) and either ``multicast=True`` (ROS 2's usual discovery) or the robot's address in
    ``peers``. Without multicast each process on a host takes a participant index, which fixes its
    ports; ``max_participant_index`` bounds how many processes per host and domain find each other.
    """
    if not _IFACE_NAME.match(interface):
        raise ValueError(f"invalid network interface name {interface!r}")
    if peers is None:
        peers = ("127.0.0.1",) if interface == "lo" else ()
    if not multicast and not peers:
        raise ValueError("without multicast, discovery needs at least one unicast peer")
    root = ET.Element("CycloneDDS", xmlns="https://cdds.io/config")
    domain = ET.SubElement(root, "Domain", Id="any")
    general = ET.SubElement(domain, "General")
    interfaces = ET.SubElement(general, "Interfaces")
    ET.SubElement(interfaces, "NetworkInterface", name=interface)
    ET.SubElement(general, "AllowMulticast").text = "true" if multicast else "false"
    discovery = ET.SubElement(domain, "Discovery")
    ET.SubElement(discovery, "ParticipantIndex").text = "auto"
    ET.SubElement(discovery, "MaxAutoParticipantIndex").text = str(int(max_participant_index))
    if peers:
        peers_el = ET.SubElement(discovery, "Peers")
        for address in peers:
            ET.SubElement(peers_el, "Peer", address=str(address))
    return ET.tostring(root, encoding="unicode")


def write_dds_config(path: str | os.PathLike, interface: str = "lo", **options) -> str:
    """Write ``dds_config_xml(interface, **options)`` to ``path``; returns its ``file://`` URI.

    Put the URI in ``CYCLONEDDS_URI`` (``use_dds_config``) before any participant is created.
    """
    target = Path(path).resolve()
    target.write_text(dds_config_xml(interface, **options), encoding="utf-8")
    return target.as_uri()


def use_dds_config(uri: str, environ: dict[str, str] | None = None) -> dict[str, str]:
    """Set ``CYCLONEDDS_URI`` in ``environ`` (default ``os.environ``); returns that mapping.

    Cyclone reads it when a process creates the first participant of a domain id, so this only
    affects domains created afterwards. Pass a copy of ``os.environ`` to prepare a subprocess.
    """
    target = os.environ if environ is None else environ
    target["CYCLONEDDS_URI"] = uri
    return target


def domain_id_for_process(pid: int | None = None, offset: int = 0) -> int:
    """A domain id in [1, 101] derived from a process id, so parallel test runs do not mix.

    ``offset`` shifts the choice, for a second isolated domain in the same process.
    """
    return 1 + ((os.getpid() if pid is None else pid) + offset) % MAX_SAFE_DOMAIN_ID
