"""The robot's own stack, across processes: the lidar's mount from /tf_static, the cmd_vel type
from discovery, and ``ros_discovery_info`` as ROS's tools read it (decoded by rosbags).

Child processes stand in for the robot: a lidar driver that publishes its mounting pose on
``/tf_static`` and scans in its own frame, and ``twinnav robot-sim`` (Twist, then TwistStamped).
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

sys.path.append(str(Path(__file__).parent))  # tests are not a package: ros2_wire sits here
from cyclonedds.builtin import (  # noqa: E402
    BuiltinDataReader,
    BuiltinTopicDcpsParticipant,
    BuiltinTopicDcpsPublication,
)
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.qos import Policy  # noqa: E402
from ros2_wire import Child, RawReader, wait_for  # noqa: E402

from twinnav.robots.base import Scan  # noqa: E402
from twinnav.robots.ros2.client import Ros2Robot  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    LATCHED_QOS,
    Ros2Config,
    domain_id_for_process,
)
from twinnav.robots.ros2.node import DISCOVERY_TOPIC  # noqa: E402
from twinnav.robots.ros2.stack_messages import discovery_types  # noqa: E402
from twinnav.robots.ros2.tf import Frame3D, StaticFrames, transform_scan  # noqa: E402

DOMAIN = domain_id_for_process(offset=67)
MOUNT = (0.3, 0.1)  # [m] the lidar ahead of and left of base_link, via a top plate

LIDAR = """
import math, time
from twinnav.robots.ros2 import messages as m
from twinnav.robots.ros2 import stack_messages as sm
from twinnav.robots.ros2.config import LATCHED_QOS, TF_STATIC_QOS, Ros2Config
from twinnav.robots.ros2.node import DropLog, Node, logger
from twinnav.robots.ros2.config import DEFAULT_QOS, SENSOR_DATA_QOS
cfg = Ros2Config(namespace={ns!r}, domain_id={domain})
node = Node(cfg, DropLog(logger), name="lidar_driver")
tf = node.writer(cfg.tf_static, sm.TFMessage, TF_STATIC_QOS)
def link(parent, child, x, y, roll):
    q = m.Quaternion(x=math.sin(roll / 2), w=math.cos(roll / 2))
    return sm.TransformStamped(header=m.Header(frame_id=parent), child_frame_id=child,
        transform=sm.Transform(translation=m.Vector3(x=x, y=y, z=0.2), rotation=q))
tf.write(sm.TFMessage(transforms=[link("base_link", "top_plate", 0.2, 0.1, 0.0),
                                  link("top_plate", "laser", 0.1, 0.0, {roll})]))
scan = node.writer(cfg.scan, m.LaserScan, SENSOR_DATA_QOS)
odom = node.writer(cfg.odom, m.OdometryMsg, DEFAULT_QOS)
end = time.monotonic() + {seconds}
while time.monotonic() < end:
    now = time.time()
    # four beams: ahead 1 m, left 1 m, behind 2 m, right: no return
    scan.write(m.LaserScan(header=m.Header(stamp=m.stamp_to_time(now), frame_id="laser"),
        angle_min=-math.pi / 2, angle_max=math.pi, angle_increment=math.pi / 2,
        range_min=0.05, range_max=10.0, ranges=[float("inf"), 1.0, 1.0, 2.0]))
    odom.write(m.OdometryMsg(header=m.Header(stamp=m.stamp_to_time(now), frame_id="odom")))
    time.sleep(0.05)
"""

ROBOT_SIM = """
import sys
from twinnav.robots.robot_sim import main
sys.exit(main({argv!r}))
"""


def _scan(ranges, angles):
    return Scan(0.0, np.asarray(angles, float), np.asarray(ranges, float), 0.05, 10.0)


def test_a_lidar_ahead_sees_things_as_far_as_they_are_from_the_robot_centre():
    frames = StaticFrames()
    frames.set("laser", Frame3D("base_link", (0.3, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0)))
    out = transform_scan(_scan([1.0, 1.0, math.inf], [0.0, math.pi / 2, math.pi]),
                         frames.matrix("laser", "base_link"))  # fmt: skip
    by_angle = dict(zip(np.round(out.angles, 4), out.ranges, strict=True))
    assert by_angle[0.0] == pytest.approx(1.3)  # 1 m ahead of a lidar 0.3 m ahead
    assert by_angle[round(math.atan2(1.0, 0.3), 4)] == pytest.approx(math.hypot(1.0, 0.3))
    assert by_angle[round(math.pi, 4)] == math.inf  # no return stays none, turned with it
    assert out.range_max == pytest.approx(10.3)
    assert frames.matrix("nowhere", "base_link") is None


def _lidar_robot(dds_uri, ns, roll):
    child = Child(LIDAR.format(ns=ns, domain=DOMAIN, roll=roll, seconds=15), dds_uri)
    robot = Ros2Robot(Ros2Config(namespace=ns, domain_id=DOMAIN, twist_stamped=False))
    return child, robot


@pytest.mark.parametrize("roll", [0.0, math.pi], ids=["upright", "upside-down"])
def test_the_lidar_mount_from_tf_static_is_applied_to_its_scans(dds_uri, roll):
    child, robot = _lidar_robot(dds_uri, f"/t_lidar_{int(roll)}", roll)
    try:
        scan = wait_for(lambda: robot.latest_scan())
        assert robot.static_frames.matrix("laser", "base_link") is not None
        points = {
            (round(r * math.cos(a), 3), round(r * math.sin(a), 3))
            for a, r in zip(scan.angles, scan.ranges, strict=True)
            if math.isfinite(r)
        }
        side = 1.0 if roll == 0.0 else -1.0  # upside down, the lidar's left is the robot's right
        x, y = MOUNT
        assert points == {(x + 1.0, y), (x, round(y + side, 3)), (x - 2.0, y)}
        assert np.all(np.diff(scan.angles) >= 0)
    finally:
        robot.close()
        child.kill()


def _nodes(info: RawReader, namespace: str, name: str) -> list:
    """The ParticipantEntitiesInfo samples so far that list node ``namespace``/``name``."""
    return [m for m in info.poll() if any(
        n.node_namespace == namespace and n.node_name == name for n in m.node_entities_info_seq
    )]  # fmt: skip


def test_cmd_vel_type_and_ros_discovery_info_of_robot_sim(dds_uri):
    participant = DomainParticipant(DOMAIN)
    info = RawReader(participant, DISCOVERY_TOPIC, discovery_types("humble")[2],
                     "rmw_dds_common/msg/ParticipantEntitiesInfo", LATCHED_QOS)  # fmt: skip
    pubs = BuiltinDataReader(participant, BuiltinTopicDcpsPublication)
    parts = BuiltinDataReader(participant, BuiltinTopicDcpsParticipant)
    for stamped in (False, True):
        ns = f"/t_stack_{int(stamped)}"
        argv = ["--scenario", "test-static", "--reality", "ideal", "--domain-id", str(DOMAIN),
                "--namespace", ns, "--json", "--duration", "20"]  # fmt: skip
        sim = Child(ROBOT_SIM.format(argv=argv + ["--twist-stamped"] * stamped), dds_uri)
        try:
            with Ros2Robot(Ros2Config(namespace=ns, domain_id=DOMAIN)) as robot:
                assert robot.wait_connected(20.0), sim.text()
                assert robot.twist_stamped is stamped  # as robot-sim subscribes, no flag given
            mine = wait_for(lambda ns=ns: _nodes(info, ns, "robot_sim"))
        finally:
            sim.kill()
    # the gid is the participant's GUID (humble: then 8 zero bytes); writers are its writers'
    entry = mine[-1]
    gid = bytes(entry.gid.data)
    assert len(gid) == 24 and gid[16:] == bytes(8)
    qos = {p.key.bytes: p.qos for p in parts.take(N=256) if hasattr(p, "key")}
    assert gid[:16] in qos  # a participant rmw adds to its graph: USER_DATA names the enclave
    assert qos[gid[:16]][Policy.Userdata].data == b"enclave=/;"
    scan_topic = f"rt{ns}/sensors/lidar2d_0/scan"
    scan_writers = {
        p.key.bytes for p in pubs.take(N=256) if getattr(p, "topic_name", "") == scan_topic
    }
    node = entry.node_entities_info_seq[0]
    assert scan_writers and scan_writers <= {bytes(g.data)[:16] for g in node.writer_gid_seq}
    assert len(node.reader_gid_seq) >= 1  # cmd_vel


@pytest.mark.parametrize("distro", ["humble", "jazzy"])
def test_participant_entities_info_bytes_equal_rosbags(distro):
    from rosbags.typesys import Stores, get_typestore

    from twinnav.robots.ros2.stack_messages import GID_SIZE, gid_bytes

    store = get_typestore(Stores.ROS2_HUMBLE if distro == "humble" else Stores.ROS2_JAZZY)
    gid_t, node_t, info_t = discovery_types(distro)
    guids = [bytes(range(k, k + 16)) for k in (0, 16, 32)]
    ours = info_t(gid=gid_t(data=gid_bytes(guids[0], distro)), node_entities_info_seq=[
        node_t(node_namespace="/a200_0000", node_name="twinnav_twin",
               reader_gid_seq=[gid_t(data=gid_bytes(guids[1], distro))],
               writer_gid_seq=[gid_t(data=gid_bytes(guids[2], distro))])])  # fmt: skip
    Gid = store.types["rmw_dds_common/msg/Gid"]
    Node = store.types["rmw_dds_common/msg/NodeEntitiesInfo"]
    Info = store.types["rmw_dds_common/msg/ParticipantEntitiesInfo"]

    def gid(g):
        return Gid(data=np.frombuffer(g + bytes(GID_SIZE[distro] - 16), np.uint8))

    theirs = Info(gid=gid(guids[0]), node_entities_info_seq=[
        Node(node_namespace="/a200_0000", node_name="twinnav_twin",
             reader_gid_seq=[gid(guids[1])], writer_gid_seq=[gid(guids[2])])])  # fmt: skip
    typename = "rmw_dds_common/msg/ParticipantEntitiesInfo"
    assert ours.serialize() == bytes(store.serialize_cdr(theirs, typename))
