"""IR-SIM as the physical world behind the twin (``--robot irsim``), seen through a reality gap.

:class:`IrsimRobot` offers the surface of :class:`~twinnav.robots.simulated.SimulatedRobot`
(the :class:`~twinnav.robots.base.Robot` protocol plus ``advance``, ``truth`` and ``goal``), but
its true world is IR-SIM's (:class:`~twinnav.robots.irsim_world.IrsimWorld`): IR-SIM moves the
robot (its diff-drive kinematics), casts the lidar, moves the moving obstacles (its own ``dash``
and ``wander`` behaviours and its own seeded generator) and flags contact. twinnav's simulator is
not involved at all, so a policy trained on twinnav's worlds meets a second, unrelated one.

The reality gap is :class:`~twinnav.robots.gap.GapRobot`'s, as for ``SimulatedRobot`` (the drive
train, slip and traction noise, odometry drift, lidar corruption, sensor rates and latency; its
module doc walks through one physics step of ``config.dt``, 0.1 s, which is also IR-SIM's step).
What is this backend's own:

- the body's twist is handed to ``IrsimWorld.step`` (IR-SIM clips it to the Husky's +-1 m/s,
  +-1 rad/s);
- odometry integrates the wheels' velocity with IR-SIM's own integrator (forward Euler, yaw
  wrapped): with the ``ideal`` profile odometry equals IR-SIM's pose;
- a scan is IR-SIM's, taken after every object moved (a miss reads ``lidar_range``).

Collision semantics (``truth()["collided"]``, sticky): IR-SIM's contact flag (the robot's circle
of ``robot_radius`` = 0.35 m overlaps a wall or obstacle) OR twinnav's own criterion, the
clearance of the robot centre (at the middle and at the end of the step) under
``config.collision_distance`` (0.7 m). With the defaults twinnav's criterion always fires first
(0.7 m > 0.35 m), so missions count collisions exactly as on the ``sim`` backend and stay
comparable; IR-SIM's flag is the backstop for a ``collision_distance`` under the robot radius.
``truth()["contact"]`` reports IR-SIM's flag alone. On a collision the robot stops for good and
ignores commands (as ``SimulatedRobot``; IR-SIM itself freezes a robot only while it touches).

The clearance is computed from the episode's geometry (walls, static circles and boxes via
:func:`~twinnav.sim.geometry.surface_distance`) and the moving circles at IR-SIM's current
positions; IR-SIM draws circles as inscribed 64-gons, so its surfaces lie up to 0.12 % of a radius
inside twinnav's. ``reached_goal`` (sticky) is twinnav's: the true position within
``config.goal_radius`` of the goal and no collision in that step.

Seeding is ``GapRobot``'s (one ``SeedSequence``: layout, world, noise), so a seed gives the same
episode layout on both backends; the world stream seeds IR-SIM's own generator (the
wanderers). numpy's global generator is never touched. Frames: the ``odom`` frame is the world
frame at the start. ``truth()`` and ``goal`` are for metrics and the scripted set-up only.

Cost (2-core shared machine, 180 beams, per CPU-second): about 530 physics steps/s in
``test-static`` and 500 in ``test-dynamic``, against 660 and 580 for ``IrsimWorld`` alone: IR-SIM's
ray cast dominates; the gap, the clearance and the odometry add about 15 %.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.robots.gap import CMD_TIMEOUT, GapRobot, Pose
from twinnav.robots.irsim_world import IrsimWorld
from twinnav.robots.reality import RealityProfile
from twinnav.sim.geometry import surface_distance
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Circle, MovingCircle, Scenario

IRSIM_ROBOT_RADIUS = 0.35  # [m] IR-SIM's collision circle: about half a Husky's 0.67 m width


def _irsim_moves(m: MovingCircle) -> bool:
    """Whether IR-SIM moves this circle (irsim_world makes a pathless one a static circle)."""
    return not (m.wander is None and (len(m.waypoints) < 2 or m.speed == 0.0))


def _euler(x: float, y: float, yaw: float, v: float, omega: float, dt: float) -> Pose:
    """IR-SIM's diff-drive step: forward Euler over dt [s], yaw wrapped to [-pi, pi)."""
    return x + math.cos(yaw) * v * dt, y + math.sin(yaw) * v * dt, _wrap(yaw + omega * dt)


def _wrap(a: float) -> float:
    """Angle [rad] wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class IrsimRobot(GapRobot):
    """A Husky in an IR-SIM world built from a scenario, with the reality gap of ``profile``.

    Parameters are :class:`~twinnav.robots.gap.GapRobot`'s (``world_seed`` seeds IR-SIM's
    generator; ``config.dt`` is also IR-SIM's step), plus:

    robot_radius
        [m] the robot's circle in IR-SIM (its contact test).

    ``world`` is the :class:`IrsimWorld`; ``close()`` (or a ``with`` block) ends it.
    """

    # Odometry integrates as IR-SIM integrates: forward Euler, yaw wrapped.
    _kinematics = staticmethod(_euler)
    _wrap_yaw = staticmethod(_wrap)

    def __init__(
        self,
        scenario: Scenario | str | Path,
        profile: RealityProfile | str | Path = "default",
        seed: int = 0,
        config: NavConfig | None = None,
        layout: Layout | None = None,
        cmd_timeout: float = CMD_TIMEOUT,
        robot_radius: float = IRSIM_ROBOT_RADIUS,
    ):
        self._robot_radius = robot_radius  # read by _build_world, during GapRobot's set-up
        super().__init__(scenario, profile, seed, config, layout, cmd_timeout)

    def _build_world(self) -> Pose:
        c = self.config
        self.world = IrsimWorld(
            self.scenario, beams=c.lidar_beams, fov=c.lidar_fov, lidar_range=c.lidar_range,
            seed=self.world_seed, layout=self.layout, dt=c.dt, robot_radius=self._robot_radius,
        )  # fmt: skip

        # Geometry for the clearance: walls, statics, moving circles (the ones IR-SIM moves).
        self._statics = tuple(self.layout.circles) + tuple(self.layout.boxes)
        self._dynamic = tuple(self.layout.dynamic)
        self._moves = np.array([_irsim_moves(m) for m in self._dynamic], dtype=bool)
        n_moving = self.world.moving_positions().shape[0]
        if n_moving != int(self._moves.sum()):
            raise RuntimeError(
                f"IR-SIM moves {n_moving} circles, the layout expects {int(self._moves.sum())}"
            )

        # Ground truth for metrics.
        self._contact = False
        self._reached = False
        self._clearance = self._clearance_at(*self.world.pose()[:2])
        self._min_clearance = self._clearance
        return self.world.pose()

    def _step_world(self, v: float, omega: float) -> bool:
        x0, y0, _ = self.world.pose()
        self.world.step(v, omega)
        x1, y1, _ = self.world.pose()

        # Collision: IR-SIM's contact, or twinnav's clearance test at mid-step and step end
        # (IR-SIM moves the robot on a straight segment per step: its midpoint is exact).
        self._clearance = self._clearance_at(x1, y1)
        self._min_clearance = min(self._min_clearance, self._clearance)
        mid = self._clearance_at(0.5 * (x0 + x1), 0.5 * (y0 + y1))
        contact = self.world.collided()
        self._contact = self._contact or contact
        hit = contact or min(mid, self._clearance) < self.config.collision_distance
        gx, gy = self.goal
        got = math.hypot(x1 - gx, y1 - gy) < self.config.goal_radius and not hit
        self._reached = self._reached or got
        return hit

    def _true_ranges(self) -> np.ndarray:
        return self.world.scan()[1]

    def _clearance_at(self, x: float, y: float) -> float:
        """[m] from (x, y) to the nearest wall, static obstacle or moving circle (now)."""
        sc = self.scenario
        d = min(x, sc.width - x, y, sc.height - y)
        for ob in self._statics:
            d = min(d, surface_distance(ob, x, y))
        moving = iter(self.world.moving_positions())
        for m, moves in zip(self._dynamic, self._moves, strict=True):
            cx, cy = next(moving) if moves else (m.x, m.y)
            d = min(d, surface_distance(Circle(float(cx), float(cy), m.radius), x, y))
        return float(d)

    def truth(self) -> dict:
        """Ground truth, for metrics only: IR-SIM's pose, the clearance and the outcome so far."""
        return {
            "pose": self.world.pose(),  # (x [m], y [m], yaw [rad]) in IR-SIM
            "clearance": self._clearance,  # [m] robot centre to the nearest surface now
            "collided": self._collided,  # sticky: contact OR clearance < collision_distance
            "contact": self._contact,  # sticky: IR-SIM's own flag (shapes overlapping)
            "reached_goal": self._reached,  # sticky: came within goal_radius of the goal
            "min_clearance_so_far": self._min_clearance,  # [m] lowest at the step ends
        }

    @property
    def goal(self) -> tuple[float, float]:
        """The goal (x, y) [m] in the odom frame (= world frame at the start)."""
        return float(self.layout.goal[0]), float(self.layout.goal[1])

    def close(self) -> None:
        """End the IR-SIM environment (idempotent)."""
        self.world.close()

    def __enter__(self) -> IrsimRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
