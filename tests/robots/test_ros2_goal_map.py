"""``twinnav twin --robot ros2 --map ros --goal ros``: the known world from ``/map``, the goal from
``goal_pose``, driven to, all across processes.

robot-sim serves the true world from a map_server file; this process stands in for map_server
(a latched ``nav_msgs/OccupancyGrid`` of the same map on ``/map``) and for rviz2 (a
``PoseStamped`` in ``map`` on ``/goal_pose``); the twin is the ``twinnav twin`` command, with the
shipped policy (method td3).
"""

import json
import math
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

sys.path.append(str(Path(__file__).parent))  # tests are not a package: ros2_wire sits here
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from ros2_wire import TIMEOUT, Child, room_cells, wait_for, write_map  # noqa: E402

from twinnav.robots.ros2 import messages as m  # noqa: E402
from twinnav.robots.ros2 import stack_messages as sm  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    DEFAULT_QOS,
    LATCHED_QOS,
    dds_topic,
    domain_id_for_process,
)
from twinnav.sim.rosmap import load_map, world_from_map  # noqa: E402

DOMAIN = domain_id_for_process(offset=79)
NS = "/t_goal"
RES, ORIGIN = 0.1, (-2.0, -1.5)
START, GOAL = (-0.5, 0.6, 0.0), (2.0, 0.6)  # [m] map frame

CLI = "import sys; from twinnav.cli import main; sys.exit(main({argv!r}))"


def _grid_msg(cells) -> sm.OccupancyGrid:
    rows, cols = cells.shape
    info = sm.MapMetaData(resolution=RES, width=cols, height=rows,
                          origin=m.Pose(position=m.Point(x=ORIGIN[0], y=ORIGIN[1])))  # fmt: skip
    return sm.OccupancyGrid(header=m.Header(frame_id="map"), info=info,
                            data=[int(v) for v in cells.ravel()])  # fmt: skip


def test_the_twin_takes_map_and_goal_from_ros_and_drives_to_the_goal(
    shipped_model, dds_uri, tmp_path
):
    cells = room_cells(60, 40)
    room = write_map(tmp_path, cells, RES, ORIGIN)
    dds = ["--domain-id", str(DOMAIN), "--namespace", NS]
    start = "--start=" + ",".join(map(str, START))  # "=": the value starts with a minus
    sim_argv = ["robot-sim", "--map", str(room), start, "--reality", "ideal", "--json",
                "--duration", "90", *dds]  # fmt: skip
    sim = Child(CLI.format(argv=sim_argv), dds_uri)
    participant = DomainParticipant(DOMAIN)
    grid = DataWriter(participant, Topic(participant, "rt/map", sm.OccupancyGrid),
                      qos=LATCHED_QOS.to_dds(writer=True))  # fmt: skip
    grid.write(_grid_msg(cells))  # latched: the twin, started later, still gets it
    goals = DataWriter(participant, Topic(participant, dds_topic("/goal_pose"), sm.PoseStamped),
                       qos=DEFAULT_QOS.to_dds(writer=True))  # fmt: skip
    report = tmp_path / "twin.json"
    twin = Child(CLI.format(argv=["twin", "--robot", "ros2", "--method", "td3", "--map", "ros",
                                  start, "--goal", "ros", "--json", str(report),
                                  *dds]), dds_uri)  # fmt: skip
    try:
        goal = sm.PoseStamped(header=m.Header(frame_id="map"),
                              pose=m.Pose(position=m.Point(x=GOAL[0], y=GOAL[1])))  # fmt: skip

        def goal_taken() -> bool:  # rviz2 sends once; the test re-sends until it is taken
            goal.header.stamp = m.stamp_to_time(time.time())
            goals.write(goal)
            return "goal (" in twin.text() or twin.proc.poll() is not None

        wait_for(goal_taken, timeout=3 * TIMEOUT, poll=0.2)
        assert twin.finish() == 0, twin.text()
    finally:
        twin.kill()
        sim.kill()
    out = twin.text()
    assert "map /map: arena 6.20 x 4.20 m" in out  # the grid became the twin's walls
    rep = json.loads(report.read_text())
    assert rep["outcome"] == "success", out
    assert rep["scenario"] == "map"  # the world came from the /map topic, not the file
    # the goal taken is rviz2's, in the arena frame of that map
    world = world_from_map(load_map(room), START, GOAL)
    assert world.scenario.name == "room" and f"goal ({GOAL[0]:.2f}, {GOAL[1]:.2f}) in map" in out
    assert math.isfinite(rep["travel_time_s"]) and rep["travel_time_s"] < 20.0


def test_pose_options_and_when_dds_is_needed():
    from argparse import Namespace

    from twinnav.errors import UserError
    from twinnav.experiments.ros2_mission import parse_pose, wants_ros2

    assert parse_pose("1.5,-2", "--start", 3) == (1.5, -2.0, 0.0)
    assert parse_pose("1,2,0.5", "--start", 3) == (1.0, 2.0, 0.5)
    for bad in ("1", "a,b", "1,2,3,4", "nan,1"):
        with pytest.raises(UserError, match="--goal"):
            parse_pose(bad, "--goal", 2)

    def args(**kw):
        base = dict(robot="sim", publish=False, operator="scripted", map=None, goal=None)
        return Namespace(**{**base, **kw})

    assert not wants_ros2(args())
    assert not wants_ros2(args(map="room.yaml", goal="1,2"))  # a file and a goal: no DDS
    assert wants_ros2(args(map="room.yaml"))  # the goal then comes from goal_pose
    assert wants_ros2(args(robot="ros2")) and wants_ros2(args(publish=True))
    assert wants_ros2(args(operator="ros2")) and wants_ros2(args(goal="ros"))
