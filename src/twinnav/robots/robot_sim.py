"""The simulated physical robot as its own ROS 2 process: ``twinnav robot-sim``.

A :class:`~twinnav.robots.simulated.SimulatedRobot` (the true world plus a reality gap) runs in REAL
time behind a :class:`~twinnav.robots.ros2.link.RobotServer`, so that a twin in another process (or
on another machine) drives it exactly as it would drive a Husky: it subscribes to the scan and
odometry topics and publishes ``cmd_vel``, nothing else.

One loop turn, every ``tick`` (1/50 s by default, a whole fraction of the 0.1 s physics step):

1. advance the simulated world to the wall clock (``SimulatedRobot.advance``: the physics steps
   that fell due run; after a stall it catches up in one turn rather than lagging for good);
2. publish every scan and odometry sample the world produced since the last turn, at once;
3. ``RobotServer.spin_once``: take the newest valid ``cmd_vel`` (malformed ones are dropped and
   counted), apply it with ``send_velocity``, and run the on-board watchdog: no accepted command
   for 0.5 s (the A200's ``cmd_vel_timeout``) -> zero velocity.

Clocks: every stamp this process publishes is ``epoch + simulated time``, where ``epoch`` is the
wall time (``time.time()``) at simulated time 0, and the simulated time follows ``time.monotonic``.
So stamps are wall time, the clock ``Ros2Robot.now()`` uses by default, and the twin's staleness
check (``SafetyCheck.stale``: older than 0.3 s -> halt) and the robot side's check of stamped
commands (older than 0.5 s on arrival -> dropped) compare like with like. Across two machines the
clocks must agree (NTP or chrony), as with a real robot.

Sensors are sampled at physics-step ends (see ``simulated.py``), so no stream is published faster
than the physics rate (10 Hz with the 0.1 s step); the ``default`` profile's 50 Hz odometry comes
out at 10 Hz.

:func:`run_robot_sim` is the library entry point; :func:`main` the command line (``argparse``
inside); :func:`add_arguments` + :func:`run_from_args` embed it as a sub-command of another parser.
:func:`add_ros2_arguments` + :func:`ros2_setup` (from ``twinnav.robots.ros2.setup``) are the DDS
options (domain, namespace, network interface) on their own, for a twin command that talks to the
same robot.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TextIO

from twinnav.errors import TwinnavError
from twinnav.io import dumps_strict
from twinnav.robots.frames import relative
from twinnav.robots.ros2.setup import add_ros2_arguments, ros2_setup
from twinnav.sim.rosmap import load_map, world_from_map

if TYPE_CHECKING:  # cyclonedds is an optional extra: imported only where it is used
    from twinnav.envs.config import NavConfig
    from twinnav.robots.base import Odometry, Scan
    from twinnav.robots.ros2.config import Ros2Config
    from twinnav.robots.simulated import SimulatedRobot

# [Hz] loop turns: a command takes effect, and the watchdog fires, at most 20 ms late
DEFAULT_RATE_HZ = 50.0
CMD_TIMEOUT_S = 0.5  # [s] on-board watchdog: the Clearpath A200's cmd_vel_timeout
EXIT_USER_ERROR = 2  # as twinnav's CLI: a bad scenario, profile, namespace or domain id
_TIME_EPS = 1e-9  # [s] slack when comparing sums of ticks with a duration


class WallClockBody:
    """A ``SimulatedRobot`` as a ``RobotServer`` body, its stamps moved onto the wall clock.

    ``scan()`` and ``odometry()`` hand out each sample once (``None`` until the world produced a
    newer one), restamped ``epoch + simulated stamp`` [s]; ``apply_velocity`` is ``send_velocity``.
    """

    def __init__(self, robot: SimulatedRobot, epoch: float = 0.0) -> None:
        self.robot = robot
        self.epoch = float(epoch)  # [s] wall time at simulated time 0
        self._scan_stamp: float | None = None  # [s] simulated stamp of the last scan handed out
        self._odom_stamp: float | None = None  # [s] same for odometry
        self.start = tuple(float(v) for v in robot.layout.robot)  # odom origin in the arena

    def now(self) -> float:
        """The robot's clock [s]: wall time, as the published stamps."""
        return self.epoch + self.robot.now()

    def scan(self) -> Scan | None:
        scan = self.robot.latest_scan()
        if scan is None or scan.stamp == self._scan_stamp:
            return None
        self._scan_stamp = scan.stamp
        return dataclasses.replace(scan, stamp=self.epoch + scan.stamp)

    def odometry(self) -> Odometry | None:
        odom = self.robot.latest_odometry()
        if odom is None or odom.stamp == self._odom_stamp:
            return None
        self._odom_stamp = odom.stamp
        # REP 105: a robot's odom frame starts where it was switched on, as on a real Husky
        x, y, yaw = relative(self.start, odom.x, odom.y, odom.yaw)
        return dataclasses.replace(odom, x=x, y=y, yaw=yaw, stamp=self.epoch + odom.stamp)

    def apply_velocity(self, v: float, omega: float) -> None:
        self.robot.send_velocity(v, omega)


class RobotSimNode:
    """A ``SimulatedRobot`` served over ROS 2 and advanced in real time (see the module doc).

    Parameters
    ----------
    robot
        The simulated physical robot; its clock should still be at 0 (``epoch`` maps it).
    config
        Topics, domain, QoS and the command type (``twist_stamped``).
    rate_hz
        Loop turns per second [Hz], rounded so that a whole number of turns (at least one) makes a
        physics step.
    cmd_timeout_s
        The on-board watchdog [s].

    Create it after ``CYCLONEDDS_URI`` is set: the constructor creates the DDS participant.
    """

    def __init__(
        self,
        robot: SimulatedRobot,
        config: Ros2Config,
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        cmd_timeout_s: float = CMD_TIMEOUT_S,
    ) -> None:
        from twinnav.robots.ros2.link import RobotServer

        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.robot = robot
        self.config = config
        step = robot.h  # [s] physics step
        turns = round(step * rate_hz)
        # [s] one loop turn: a whole fraction of the step, or a whole number of steps
        self.tick = step / turns if turns >= 1 else step * round(1.0 / (step * rate_hz))
        self.body = WallClockBody(robot, time.time() - robot.now())
        # Rates 0: the server's own schedule is off, this loop publishes each sample as it appears.
        self.server = RobotServer(
            config, self.body, scan_rate_hz=0.0, odom_rate_hz=0.0, cmd_timeout_s=cmd_timeout_s,
            clock=self.body.now,
        )  # fmt: skip
        self._stop_reason: str | None = None
        self._collision_reported = False
        self.published = {"scan": 0, "odom": 0}

    # -- control -------------------------------------------------------------------------------

    def request_stop(self, reason: str = "stop requested") -> None:
        """Make ``run`` return after the current turn (safe from a signal handler or a thread)."""
        if self._stop_reason is None:
            self._stop_reason = reason

    def run(
        self,
        duration: float | None = None,
        status_every: float | None = None,
        on_event: Callable[[dict], None] | None = None,
    ) -> dict:
        """Run in real time until ``request_stop`` or ``duration`` [s] of simulated time.

        ``on_event`` receives a status dict every ``status_every`` [s] (when given) and once when
        the robot collides. Returns the final status with ``"reason"`` (why it stopped).
        """
        robot = self.robot
        sim0 = robot.now()
        mono0 = time.monotonic()
        self.body.epoch = time.time() - sim0
        self._publish_new()  # the samples of simulated time 0
        next_status = None if status_every is None else sim0 + status_every
        turn = 0
        while self._stop_reason is None:
            turn += 1
            wait = mono0 + turn * self.tick - time.monotonic()
            if wait > 0:
                time.sleep(wait)  # a signal runs its handler and the sleep resumes (PEP 475)
            # After a stall, jump to the turn that is due now (catch up, don't lag behind for good).
            turn = max(turn, math.floor((time.monotonic() - mono0) / self.tick))
            target = sim0 + turn * self.tick
            if duration is not None:
                target = min(target, sim0 + duration)
            if target > robot.now() + _TIME_EPS:
                robot.advance(target - robot.now())
            self._publish_new()
            self.server.spin_once(self.body.now())
            truth = robot.truth()
            if truth["collided"] and not self._collision_reported:
                self._collision_reported = True
                if on_event is not None:
                    on_event(self.status("collision"))
            if next_status is not None and robot.now() >= next_status - _TIME_EPS:
                next_status += status_every
                if on_event is not None:
                    on_event(self.status("status"))
            if duration is not None and robot.now() - sim0 >= duration - _TIME_EPS:
                self.request_stop("duration reached")
        result = self.status("stop")
        result["reason"] = self._stop_reason
        return result

    def close(self) -> None:
        """E-stop the simulated robot and leave the DDS domain. Idempotent."""
        self.robot.stop()
        self.server.close()

    def __enter__(self) -> RobotSimNode:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- state ---------------------------------------------------------------------------------

    def status(self, event: str = "status") -> dict:
        """What a status line shows: clocks, odometry, ground truth, link counters."""
        robot = self.robot
        odom = robot.latest_odometry()
        truth = robot.truth()
        command = self.server.last_command
        pose = None if odom is None else _rounded(odom.x, odom.y, odom.yaw, odom.v, odom.omega)
        return {
            "event": event,
            "sim_time_s": round(robot.now(), 3),
            "stamp": round(self.body.now(), 6),  # [s] wall time, as published
            "odom": pose,  # x [m], y [m], yaw [rad], v [m/s], omega [rad/s]
            "true_pose": _rounded(*truth["pose"]),
            "clearance_m": round(truth["clearance"], 3),
            "min_clearance_m": round(truth["min_clearance_so_far"], 3),
            "collided": truth["collided"],
            "reached_goal": truth["reached_goal"],
            "command": None if command is None else _rounded(*command),
            "watchdog_trips": self.server.watchdog_trips,
            "drops": self.server.drop_counts,
            "published": dict(self.published),
        }

    # -- internals -----------------------------------------------------------------------------

    def _publish_new(self) -> None:
        scan = self.body.scan()
        if scan is not None:
            self.server.publish_scan(scan)
            self.published["scan"] += 1
        odom = self.body.odometry()
        if odom is not None:
            self.server.publish_odometry(odom)
            self.published["odom"] += 1


# --------------------------------------------------------------------------------------------
# The library entry point


def run_robot_sim(
    scenario,
    reality="default",
    seed: int = 0,
    config: Ros2Config | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    status_every: float | None = None,
    *,
    nav: NavConfig | None = None,
    json_lines: bool = False,
    out: TextIO | None = None,
    dds_note: str | None = None,
    handle_signals: bool = True,
) -> dict:
    """Serve a simulated Husky in ``scenario`` over ROS 2, in real time, until stopped.

    ``scenario`` and ``reality`` are names or paths (or a ``Scenario`` / ``RealityProfile``);
    ``seed`` draws the layout and every noise; ``config`` gives topics, domain and command type
    (default ``Ros2Config.from_env()``: the Husky topics under ``/a200_0000``, ``ROS_DOMAIN_ID``).
    Runs until SIGINT/SIGTERM (when ``handle_signals`` and called from the main thread) or for
    ``duration`` [s]. Prints one start line, a status line every ``status_every`` [s], one on
    collision and one at the end, to ``out`` (default stdout); JSON objects with ``json_lines``.
    On the way out the robot is e-stopped and the DDS participant deleted. Returns the final
    status. ``CYCLONEDDS_URI`` must be set (if at all) before this is called.
    """
    from twinnav.robots.ros2.config import Ros2Config
    from twinnav.robots.simulated import SimulatedRobot

    config = config or Ros2Config.from_env()
    stream = out or sys.stdout

    def emit(record: dict) -> None:
        line = event_line(record, json_lines)
        print(line, file=stream, flush=True)

    robot = SimulatedRobot(scenario, reality, seed=seed, config=nav)
    node = RobotSimNode(robot, config, rate_hz=rate_hz)
    previous: dict[int, object] = {}
    try:
        if handle_signals and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                previous[signum] = signal.signal(
                    signum, lambda s, _f: node.request_stop(f"signal {signal.Signals(s).name}")
                )
        emit(_start_record(node, robot, scenario, reality, seed, dds_note))
        final = node.run(duration, status_every, emit)
    finally:
        node.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    emit(final)
    return final


def _start_record(node, robot, scenario, reality, seed, dds_note) -> dict:
    cfg = node.config
    profile = robot.profile
    physics_hz = 1.0 / robot.h
    return {
        "event": "start",
        "scenario": robot.scenario.name,
        "reality": reality if isinstance(reality, str) else "custom",
        "seed": seed,
        "domain_id": cfg.domain_id,
        "namespace": cfg.namespace,
        "topics": {"scan": cfg.scan, "odom": cfg.odom, "cmd_vel": cfg.cmd_vel},
        "cmd_vel_type": "TwistStamped" if cfg.twist_stamped else "Twist",
        "scan_hz": round(min(profile.scan_rate, physics_hz), 3),
        "odom_hz": round(min(profile.odom_rate, physics_hz), 3),
        "loop_hz": round(1.0 / node.tick, 3),
        "cmd_timeout_s": node.server.cmd_timeout_s,
        "start_pose": _rounded(*robot.layout.robot),  # arena frame: where odom (0, 0, 0) is
        "goal": _rounded(*robot.goal),  # arena frame
        "arena": [robot.scenario.width, robot.scenario.height],
        "dds_config": dds_note or os.environ.get("CYCLONEDDS_URI") or "Cyclone default",
        "pid": os.getpid(),
    }


def _rounded(*values: float, digits: int = 4) -> list[float]:
    """Values rounded for a status line (0.1 mm, 0.1 mrad)."""
    return [round(float(v), digits) for v in values]


def event_line(record: dict, json_lines: bool) -> str:
    """One stdout line: strict JSON (NaN and infinities as null) or the readable form."""
    return dumps_strict(record) if json_lines else format_event(record)


def format_event(record: dict) -> str:
    """One human-readable line for a start, status, collision or stop record."""
    event = record["event"]
    if event == "start":
        t = record["topics"]
        x, y = record["goal"]
        return (
            f"robot-sim: {record['scenario']}, reality {record['reality']}, seed {record['seed']}"
            f" | ROS 2 domain {record['domain_id']}, namespace {record['namespace']}"
            f" | publishing {t['scan']} (LaserScan, {record['scan_hz']:g} Hz) and {t['odom']}"
            f" (Odometry, {record['odom_hz']:g} Hz), listening on {t['cmd_vel']}"
            f" ({record['cmd_vel_type']}, watchdog {record['cmd_timeout_s']:g} s)"
            f" | start {record['start_pose']} and goal ({x:.2f}, {y:.2f}) m in the arena frame"
            f" (odometry starts at 0 at the start) | DDS config {record['dds_config']}"
        )
    odom = record["odom"]
    pose = "no odometry" if odom is None else (
        f"odom ({odom[0]:.2f}, {odom[1]:.2f}, {odom[2]:+.2f} rad) v {odom[3]:+.2f} m/s"
        f" omega {odom[4]:+.2f} rad/s"
    )  # fmt: skip
    tx, ty, tyaw = record["true_pose"]
    drops = ", ".join(f"{k} {n}" for k, n in sorted(record["drops"].items())) or "none"
    line = (
        f"robot-sim {event}: t {record['sim_time_s']:.1f} s | {pose} | true ({tx:.2f}, {ty:.2f},"
        f" {tyaw:+.2f} rad), clearance {record['clearance_m']:.2f} m"
        f" (min {record['min_clearance_m']:.2f}) | collided {'YES' if record['collided'] else 'no'}"
        f", goal {'reached' if record['reached_goal'] else 'not reached'}"
        f" | watchdog trips {record['watchdog_trips']}, dropped {drops}"
    )
    if "reason" in record:
        line += f" | {record['reason']}"
    return line


# --------------------------------------------------------------------------------------------
# DDS options, shared with any command that talks to the same robot: see twinnav.robots.ros2.setup


# --------------------------------------------------------------------------------------------
# The command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``twinnav robot-sim`` (see :func:`main`)."""
    parser.add_argument(
        "--scenario", default="test-static",
        help="a built-in scenario name (see `twinnav scenarios`) or a scenario YAML file",
    )  # fmt: skip
    parser.add_argument(
        "--reality", default="default",
        help="the reality gap: ideal, default, harsh, or a profile YAML file (default: default)",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="layout and noise seed (default 0)")
    parser.add_argument(
        "--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
        help=f"loop turns per second: command and watchdog resolution ({DEFAULT_RATE_HZ:g})",
    )  # fmt: skip
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S",
        help="stop after this many seconds (default: run until Ctrl-C / SIGTERM)",
    )  # fmt: skip
    parser.add_argument(
        "--status-every", type=float, default=None, metavar="S",
        help="print a status line (pose, true clearance, collided) every S seconds",
    )  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print JSON lines instead of text")
    parser.add_argument(
        "--map", metavar="FILE.yaml",
        help="the true world from a ROS map (map_server YAML + PGM) instead of --scenario",
    )  # fmt: skip
    parser.add_argument(
        "--start", metavar="X,Y,YAW", default="0,0,0",
        help="with --map: the start pose in the map frame (default 0,0,0)",
    )  # fmt: skip
    add_ros2_arguments(parser)


def run_from_args(args: argparse.Namespace) -> int:
    """Run ``twinnav robot-sim`` from parsed :func:`add_arguments` options; the exit code.

    User errors (an unknown scenario or profile, a bad namespace or domain id, a missing
    ``cyclonedds``) print one line on stderr and return 2.
    """
    try:
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be positive, got {args.duration}")
        if args.status_every is not None and not args.status_every > 0:
            raise ValueError(f"--status-every must be positive, got {args.status_every}")
        if not args.rate > 0:
            raise ValueError(f"--rate must be positive, got {args.rate}")
        scenario = args.scenario
        if getattr(args, "map", None):
            start = tuple(float(v) for v in args.start.split(","))
            if len(start) != 3:
                raise ValueError(f"--start {args.start!r}: expected X,Y,YAW")
            scenario = world_from_map(load_map(args.map), start).scenario
        with ros2_setup(args) as (config, note):
            run_robot_sim(
                scenario, args.reality, args.seed, config, rate_hz=args.rate,
                duration=args.duration, status_every=args.status_every, json_lines=args.json,
                dds_note=note,
            )  # fmt: skip
    except ModuleNotFoundError as exc:
        if exc.name != "cyclonedds":
            raise
        print("twinnav: error: robot-sim needs cyclonedds: pip install 'twinnav[ros2]'",
              file=sys.stderr)  # fmt: skip
        return EXIT_USER_ERROR
    except (TwinnavError, ValueError) as exc:  # a bad option, scenario, profile, namespace
        print(f"twinnav: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    return 0


def build_parser(prog: str = "twinnav robot-sim") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            "Run the simulated physical Husky as a ROS 2 robot in real time: it publishes laser "
            "scans and odometry and obeys cmd_vel (0.5 s watchdog), like a Clearpath A200. "
            "Drive it from another terminal with `twinnav twin --robot ros2`."
        ),
    )
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``twinnav robot-sim [options]``: parse ``argv`` (default ``sys.argv[1:]``); exit code."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    return run_from_args(args)


if __name__ == "__main__":
    sys.exit(main())
