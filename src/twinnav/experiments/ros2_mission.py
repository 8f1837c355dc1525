"""``twinnav twin`` next to a ROS 2 stack: the world from a map, the goal from rviz2, live topics.

``Ros2Session`` gathers what the ``twin`` command's ROS 2 options ask for, inside one
``ros2_setup`` (the Cyclone config), before the mission starts:

- ``--robot ros2``: the link (``Ros2Robot``), connected, with its command type known;
- ``--map FILE.yaml`` (map_server / SLAM Toolbox) or ``--map ros`` (the latched ``/map``): the
  known world is the map's (``twinnav.sim.rosmap.world_from_map``), with the robot's start pose
  in the map frame from ``--start X,Y,YAW`` (default 0,0,0: where SLAM Toolbox starts its map);
- ``--goal X,Y`` (map frame) or ``--goal ros``: the goal, the latter the next ``goal_pose``
  (rviz2's "2D Goal Pose", in ``map`` or ``odom``); with ``--map`` and no ``--goal`` the twin
  waits for one;
- ``--operator ros2``: a ``Ros2Human`` reading ``twin/teleop``;
- live topics (``LiveTopics``) whenever the robot is a ROS 2 one, and with ``--publish`` for a
  simulated one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

from twinnav.errors import UserError
from twinnav.robots.frames import compose
from twinnav.sim.rosmap import MapWorld, load_map, world_from_map
from twinnav.sim.scenario import Scenario

CONNECT_TIMEOUT = 10.0  # [s] for the robot's topics to match
MAP_TIMEOUT = 10.0  # [s] for a latched /map


def parse_pose(text: str, option: str, n: int) -> tuple[float, ...]:
    """``"x,y[,yaw]"`` -> floats; ``UserError`` naming ``option`` otherwise."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) not in (n, 2) or not all(math.isfinite(v) for v in values):
        want = "X,Y,YAW" if n == 3 else "X,Y"
        raise UserError(f"{option} {text!r}: expected {want} in metres (and radians)")
    return values + (0.0,) * (n - len(values))


def wants_ros2(args) -> bool:
    """Whether the command's options need DDS at all (a map file with ``--goal X,Y`` does not)."""
    map_, goal = getattr(args, "map", None), getattr(args, "goal", None)
    return (
        args.robot == "ros2" or getattr(args, "publish", False)
        or getattr(args, "operator", None) == "ros2" or map_ == "ros" or goal == "ros"
        or bool(map_ and not goal)  # with a map the goal comes from goal_pose by default
    )  # fmt: skip


def file_world(args, scenario: Scenario) -> Scenario:
    """The mission's scenario without DDS: ``--map FILE`` with ``--goal X,Y``, else ``scenario``."""
    if not getattr(args, "map", None):
        return scenario
    start = parse_pose(args.start, "--start", 3) if args.start else (0.0, 0.0, 0.0)
    goal = parse_pose(args.goal, "--goal", 2)[:2]
    world = world_from_map(load_map(args.map), start, goal, max_steps=scenario.max_steps)
    sc = world.scenario
    if not (0.0 < sc.goal[0] < sc.width and 0.0 < sc.goal[1] < sc.height):
        raise UserError(f"--goal {args.goal}: outside the map's known area")
    return sc


class Ros2Session(contextlib.ExitStack):
    """Link, world, goal, operator and live topics of one ROS 2 mission; closes them all."""

    def __init__(self, args, scenario: Scenario, config, say=print) -> None:
        super().__init__()
        self.args, self.config, self.say = args, config, say
        self.link = None
        self.human = None
        self.live = None
        self.world = MapWorld(scenario, (0.0, 0.0))
        self._probe = None  # a link used only to read /map or goal_pose (simulated robots)

    def open(self) -> Ros2Session:
        args = self.args
        if args.map and args.map != "ros":  # a bad file fails before anything waits on DDS
            self.world = self._map_world()
        if args.robot == "ros2":
            self.link = self._connect()
        if args.map == "ros":
            self.world = self._map_world()
        goal = args.goal or ("ros" if args.map else None)
        if goal == "ros":
            self._goal_from_ros()
        elif goal:
            gx, gy = parse_pose(goal, "--goal", 2)[:2]
            self._set_goal(*self.world.to_arena(gx, gy))
        if getattr(args, "operator", None) == "ros2" and args.method == "hitl":
            from twinnav.human.ros2_operator import Ros2Human

            self.human = Ros2Human(self.config)
            self.callback(self.human.close)
            self.say(f"ROS 2 operator: Twist on {self.human.topics['teleop']}, hand back with "
                     f"std_msgs/Empty on {self.human.topics['hand_back']}")  # fmt: skip
        if args.robot == "ros2" or getattr(args, "publish", False):
            from twinnav.experiments.live import RVIZ_CONFIG, LiveTopics

            self.live = LiveTopics(self.config, offset=self.world.offset,
                                   odom_tf=args.robot != "ros2")  # fmt: skip
            self.callback(self.live.close)
            self.say("live topics: " + ", ".join(self.live.topics.values()) + ", /tf "
                     f"(rviz2 -d {RVIZ_CONFIG})")  # fmt: skip
        return self

    @property
    def scenario(self) -> Scenario:
        return self.world.scenario

    def _connect(self):
        from twinnav.robots.ros2.client import Ros2Robot

        link = Ros2Robot(self.config)
        self.callback(link.close)
        if not link.wait_connected(CONNECT_TIMEOUT):
            raise UserError(
                f"no robot on ROS 2 (namespace {self.config.namespace}, domain "
                f"{self.config.domain_id}: {self.config.scan}, {self.config.odom}, "
                f"{self.config.cmd_vel}) within {CONNECT_TIMEOUT:g} s"
            )
        kind = "TwistStamped" if link.twist_stamped else "Twist"
        self.say(f"ROS 2 robot connected; cmd_vel takes {kind}")
        return link

    def _reader(self):
        """The link, or a link-less reader of /map and goal_pose for a simulated robot."""
        if self.link is not None:
            return self.link
        if self._probe is None:
            from twinnav.robots.ros2.client import Ros2Robot

            self._probe = Ros2Robot(self.config, node_name="twinnav_twin")
            self.callback(self._probe.close)
        return self._probe

    def _map_world(self) -> MapWorld:
        args = self.args
        start = parse_pose(args.start, "--start", 3) if args.start else (0.0, 0.0, 0.0)
        if args.map == "ros":
            self.say(f"waiting for a map on {self.config.map} ...")
            grid = self._reader().wait_for_map(MAP_TIMEOUT)
            if grid is None:
                raise UserError(f"--map ros: no nav_msgs/OccupancyGrid on {self.config.map} "
                                f"within {MAP_TIMEOUT:g} s")  # fmt: skip
        else:
            grid = load_map(args.map)
        world = world_from_map(grid, start, max_steps=self.scenario.max_steps)
        sc = world.scenario
        self.say(f"map {grid.source}: arena {sc.width:.2f} x {sc.height:.2f} m, "
                 f"{len(sc.obstacles)} static boxes, origin at {world.offset} in map")  # fmt: skip
        return world

    def _goal_from_ros(self) -> None:
        reader = self._reader()
        topic = self.config.goal
        self.say(f"waiting for a goal on {topic} (rviz2: 2D Goal Pose) ...")
        goal = None
        while goal is None:
            goal = reader.wait_for_goal(1.0)
        if goal.frame_id == "odom":  # the robot's odom: it started at the scenario's start
            x, y, _ = compose(self.scenario.robot, goal.x, goal.y, 0.0)
        elif goal.frame_id in ("map", ""):
            x, y = self.world.to_arena(goal.x, goal.y)
        else:
            raise UserError(f"goal on {topic} is in frame {goal.frame_id!r}; send it in map or "
                            "odom (rviz2's Fixed Frame)")  # fmt: skip
        self.say(f"goal ({goal.x:.2f}, {goal.y:.2f}) in {goal.frame_id or 'map'}")
        self._set_goal(x, y)

    def _set_goal(self, x: float, y: float) -> None:
        sc = self.scenario
        if not (0.0 < x < sc.width and 0.0 < y < sc.height):
            raise UserError(f"the goal ({x:.2f}, {y:.2f}) m in the arena frame lies outside the "
                            f"known area 0..{sc.width:.2f} x 0..{sc.height:.2f} m")  # fmt: skip
        self.world = dataclasses.replace(self.world, scenario=dataclasses.replace(sc, goal=(x, y)))
