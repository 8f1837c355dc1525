"""The twin's live topics and its map, across processes, read back by an independent decoder.

A child process runs a twin (method td3dt, a go-to-goal stand-in policy) on a simulated robot in
a world loaded from a map_server YAML + PGM written here, with ``LiveTopics`` attached. This
process subscribes through Cyclone DDS (the transport) and decodes every sample's CDR bytes with
rosbags' typestore: ``twin/markers``, ``twin/mode``, ``twin/path`` and ``/tf`` must be valid ROS 2
messages, and the walls marker must be the map's known area, in the map frame.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

sys.path.append(str(Path(__file__).parent))  # tests are not a package: ros2_wire sits here
from cyclonedds.domain import DomainParticipant  # noqa: E402
from ros2_wire import Child, RawReader, room_cells, write_map  # noqa: E402

from twinnav.robots.ros2.config import QosProfile, dds_topic, domain_id_for_process  # noqa: E402
from twinnav.robots.ros2.stack_messages import TFMessage  # noqa: E402
from twinnav.runlog.schemas import MarkerArray, String  # noqa: E402
from twinnav.runlog.schemas import Path as PathMsg  # noqa: E402
from twinnav.sim.rosmap import load_map, world_from_map  # noqa: E402

DOMAIN = domain_id_for_process(offset=61)
NS = "/t_live"
RES, ORIGIN = 0.1, (-2.0, -1.5)  # [m] the map's cells and its lower-left corner
START, GOAL = (-0.5, 0.6, 0.0), (2.0, 0.6)  # [m] in the map frame

CHILD = """
import math, sys, time
from twinnav.envs.config import NavConfig
from twinnav.experiments.live import LiveTopics
from twinnav.robots.ros2.config import Ros2Config
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.rosmap import load_map, world_from_map
from twinnav.twin.runtime import TwinRuntime, TwinSettings

class GoToGoal:
    def __init__(self, nav):
        self.nav = nav
    def act(self, obs, noise_sigma=0.0, rng=None):
        phi = float(obs[self.nav.n_sectors + 1]) * math.pi
        v = 0.6 if abs(phi) < 0.3 else 0.0
        return self.nav.twist_to_action(v, max(-1.0, min(1.0, 2.0 * phi)))

world = world_from_map(load_map({map!r}), {start!r}, {goal!r})
sc, nav = world.scenario, NavConfig()
live = LiveTopics(Ros2Config(namespace={ns!r}, domain_id={domain}), offset=world.offset,
                  odom_tf=True)
deadline = time.monotonic() + 20
while min(live.matched().values()) < 1 and time.monotonic() < deadline:
    time.sleep(0.02)
rt = TwinRuntime(SimulatedRobot(sc, "ideal", seed=0, config=nav), sc.width, sc.height, sc.goal,
                 GoToGoal(nav), TwinSettings(method="td3dt", max_steps=120), nav=nav,
                 buffers=(None, None, None))
live.attach(rt)
print(rt.run().outcome, flush=True)
time.sleep(1.0)  # reliable samples still on their way
live.close()
"""


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    folder = tmp_path_factory.mktemp("map")
    return write_map(folder, room_cells(60, 40), RES, ORIGIN)


def test_a_map_file_becomes_the_arena_and_its_walls(room):
    world = world_from_map(load_map(room), START, GOAL)
    sc = world.scenario
    # the known area: everything but the unknown ring round the grid
    assert world.offset == pytest.approx((ORIGIN[0] + RES, ORIGIN[1] + RES))
    assert (sc.width, sc.height) == pytest.approx((62 * RES, 42 * RES))
    assert sc.robot == pytest.approx((START[0] - world.offset[0], START[1] - world.offset[1], 0))
    assert world.to_map(*sc.goal) == pytest.approx(GOAL)
    # the wall cells: two long boxes (bottom and top rows) and two sides
    assert len(sc.obstacles) == 4
    lengths = sorted(round(b.length, 3) for b in sc.obstacles)
    assert lengths == [0.1, 0.1, 6.2, 6.2]


def test_markers_mode_path_and_tf_decode_as_ros2_messages(room, dds_uri):
    participant = DomainParticipant(DOMAIN)
    keep = QosProfile(reliable=True, depth=1000, latched=True)  # all of it, read at the end
    markers = RawReader(participant, dds_topic(f"{NS}/twin/markers"), MarkerArray,
                        "visualization_msgs/msg/MarkerArray", keep)  # fmt: skip
    mode = RawReader(participant, dds_topic(f"{NS}/twin/mode"), String, "std_msgs/msg/String",
                     keep)  # fmt: skip
    path = RawReader(participant, dds_topic(f"{NS}/twin/path"), PathMsg, "nav_msgs/msg/Path",
                     keep)  # fmt: skip
    tf = RawReader(participant, "rt/tf", TFMessage, "tf2_msgs/msg/TFMessage",
                   QosProfile(reliable=True, depth=1000))  # fmt: skip
    code = CHILD.format(map=str(room), start=START, goal=GOAL, ns=NS, domain=DOMAIN)
    child = Child(code, dds_uri)
    try:
        assert child.finish() == 0, child.text()
    finally:
        child.kill()
    assert "success" in child.text()
    modes = [m.data for m in mode.wait(lambda ms: ms and ms[-1].data == "DONE")]
    assert modes[0] == "AUTONOMOUS" and modes[-1] == "DONE"

    arrays = markers.wait()
    last = arrays[-1].markers
    by_ns = {m.ns: m for m in last}
    assert {"obstacles", "walls", "goal", "lookahead", "robot"} <= set(by_ns)
    assert all(m.header.frame_id == "map" for m in last)
    world = world_from_map(load_map(room), START, GOAL)
    x0, y0 = world.offset
    walls = [v for p in by_ns["walls"].points for v in (p.x, p.y)]
    w, h = world.scenario.width, world.scenario.height
    expected = [x0, y0, x0 + w, y0, x0 + w, y0 + h, x0, y0 + h, x0, y0]
    assert walls == pytest.approx(expected)  # the map's known area, in the map frame
    goal = by_ns["goal"].pose.position
    assert (goal.x, goal.y) == pytest.approx(GOAL)
    ahead = [a for a in arrays if any(m.ns == "lookahead" and len(m.points) > 1 for m in a.markers)]
    assert ahead, "no look-ahead line was drawn"

    paths = path.wait()
    long_paths = [p for p in paths if len(p.poses) > 1]
    assert long_paths and all(p.header.frame_id == "map" for p in paths)
    first = long_paths[0].poses[0].pose.position
    assert math.hypot(first.x - START[0], first.y - START[1]) < 1.0  # starts at the robot

    messages = tf.wait()
    pairs = {(t.header.frame_id, t.child_frame_id) for m in messages for t in m.transforms}
    assert pairs == {("map", "odom"), ("odom", "base_link")}
    map_odom = [t for m in messages for t in m.transforms if t.child_frame_id == "odom"]
    # a simulated robot's odometry is the arena frame: map -> odom is the map's offset
    shift = map_odom[0].transform.translation
    assert (shift.x, shift.y) == pytest.approx((x0, y0), abs=0.05)
    q = map_odom[-1].transform.rotation
    assert np.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0)


def test_the_shipped_rviz_config_shows_the_live_topics_in_the_map_frame():
    import yaml

    from twinnav.experiments.live import RVIZ_CONFIG, TOPICS
    from twinnav.robots.ros2.config import GOAL_TOPIC, HUSKY_NAMESPACE, HUSKY_SCAN

    manager = yaml.safe_load(RVIZ_CONFIG.read_text())["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "map"
    topics = {d["Topic"]["Value"]: d for d in manager["Displays"] if "Topic" in d}
    for name in ("twin/markers", "twin/path"):
        assert name in TOPICS
        shown = topics[f"{HUSKY_NAMESPACE}/{name}"]
        assert shown["Topic"]["Durability Policy"] == "Transient Local"  # they are latched
    assert topics[f"{HUSKY_NAMESPACE}/{HUSKY_SCAN}"]["Topic"]["Reliability Policy"] == "Best Effort"
    goal_tool = [t for t in manager["Tools"] if t["Class"].endswith("SetGoal")]
    assert goal_tool[0]["Topic"]["Value"] == GOAL_TOPIC
