"""The robot's side of the ROS 2 link: ``RobotServer`` (used by a simulated robot process).

It publishes the body's scans and odometry at set rates, applies received ``cmd_vel`` to the body,
and stops the body when no command arrived for ``cmd_timeout_s`` (0.5 s, the A200
``cmd_vel_timeout``). Stamped commands already older than the timeout on arrival are dropped (the
ros2_control convention). Stamps are on the robot's clock (``clock``, default ``time.time``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Protocol

from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2.config import Ros2Config
from twinnav.robots.ros2.messages import (
    BASE_FRAME,
    LaserScan,
    OdometryMsg,
    Twist,
    TwistStamped,
    check_twist,
    odometry_to_msg,
    scan_to_msg,
    time_to_stamp,
    twist_to_velocity,
)
from twinnav.robots.ros2.node import (
    DEFAULT_CMD_TIMEOUT,
    DEFAULT_LOG_INTERVAL,
    DEFAULT_MAX_ANGULAR,
    DEFAULT_MAX_LINEAR,
    MAX_IDLE_WAIT,
    SCHEDULE_SLACK,
    DropLog,
    Node,
    clamp_velocity,
    logger,
    matched_publications,
    matched_subscriptions,
    wait_until,
)


class RobotBody(Protocol):
    """What ``RobotServer`` drives: a simulated (or real) robot's sensors and actuators."""

    def scan(self) -> Scan | None:
        """The current sweep (``None``: nothing to publish this time)."""

    def odometry(self) -> Odometry | None:
        """The current odometry (``None``: nothing to publish this time)."""

    def apply_velocity(self, v: float, omega: float) -> None:
        """Drive at ``v`` [m/s] and ``omega`` [rad/s] until told otherwise."""


CommandHook = Callable[[float, float, float | None, float], None]


class RobotServer:
    """The robot side of the link: publishes scans and odometry, obeys ``cmd_vel``, has a watchdog.

    Drive it either from a background thread (``start()``) or by calling ``spin_once(now)`` from
    the caller's own loop; not both.

    Parameters
    ----------
    config
        Topics, domain and QoS; ``twist_stamped`` selects the command type it subscribes to.
    body
        Provides ``scan()``, ``odometry()`` and ``apply_velocity(v, omega)`` (see ``RobotBody``;
        ``from_callables`` builds one from three functions).
    scan_rate_hz, odom_rate_hz
        Publication rates [Hz] on the server's clock; 0 disables that stream.
    cmd_timeout_s
        Watchdog [s]: with no accepted command for this long the body gets zero velocity; stamped
        commands older than this on arrival are dropped.
    max_linear, max_angular
        The controller's limits [m/s], [rad/s]; commands are clamped to them.
    clock
        The robot's clock [s]: scan and odometry stamps should use it.
    scan_frame
        ``frame_id`` of published scans (the lidar frame).
    on_command
        Called as ``on_command(v, omega, stamp, now)`` for every accepted command (``stamp`` is
        ``None`` for an unstamped Twist), from the thread that spins the server.
    node_name
        The ROS node name ``ros2 node list`` shows for this robot (under its namespace).
    """

    def __init__(
        self,
        config: Ros2Config | None = None,
        body: RobotBody | None = None,
        *,
        scan_rate_hz: float = 10.0,
        odom_rate_hz: float = 50.0,
        cmd_timeout_s: float = DEFAULT_CMD_TIMEOUT,
        max_linear: float = DEFAULT_MAX_LINEAR,
        max_angular: float = DEFAULT_MAX_ANGULAR,
        clock: Callable[[], float] = time.time,
        scan_frame: str = BASE_FRAME,
        on_command: CommandHook | None = None,
        log_interval_s: float = DEFAULT_LOG_INTERVAL,
        node_name: str = "robot_sim",
    ) -> None:
        if body is None:
            raise ValueError("RobotServer needs a body (scan, odometry, apply_velocity)")
        if scan_rate_hz < 0 or odom_rate_hz < 0 or cmd_timeout_s <= 0:
            raise ValueError("rates must be >= 0 and cmd_timeout_s > 0")
        self.config = config or Ros2Config()
        self.body = body
        self.cmd_timeout_s = float(cmd_timeout_s)
        self.max_linear = float(max_linear)
        self.max_angular = float(max_angular)
        self.scan_frame = scan_frame
        self._scan_period = 1.0 / scan_rate_hz if scan_rate_hz > 0 else None  # [s]
        self._odom_period = 1.0 / odom_rate_hz if odom_rate_hz > 0 else None  # [s]
        self._clock = clock
        self._on_command = on_command
        self._drops = DropLog(logger, log_interval_s)
        self._spin_lock = threading.Lock()
        self._next_scan: float | None = None  # [s] server clock
        self._next_odom: float | None = None  # [s] server clock
        self._last_cmd_at: float | None = None  # [s] server clock, last accepted command
        self._last_command: tuple[float, float] | None = None
        self._stopped = True  # the body is assumed at rest until the first command
        self._watchdog_trips = 0
        self._thread: threading.Thread | None = None
        self._closing = False
        self._closed = False

        self._node = Node(self.config, self._drops, name=node_name)
        cmd_type = TwistStamped if self.config.twist_stamped else Twist
        self._cmd_reader = self._node.reader(self.config.cmd_vel, cmd_type, self.config.cmd_vel_qos)
        self._scan_writer = self._node.writer(self.config.scan, LaserScan, self.config.scan_qos)
        self._odom_writer = self._node.writer(self.config.odom, OdometryMsg, self.config.odom_qos)

    @classmethod
    def from_callables(
        cls,
        config: Ros2Config | None = None,
        *,
        scan: Callable[[], Scan | None],
        odometry: Callable[[], Odometry | None],
        apply_velocity: Callable[[float, float], None],
        **options,
    ) -> RobotServer:
        """A server over three plain functions instead of a body object."""
        body = SimpleNamespace(scan=scan, odometry=odometry, apply_velocity=apply_velocity)
        return cls(config, body, **options)

    # -- Driving -------------------------------------------------------------------------------

    def start(self) -> RobotServer:
        """Spin from a background thread on ``clock`` until ``close()``; returns ``self``."""
        if self._thread is not None or self._closed:
            raise RuntimeError("RobotServer already started or closed")
        self._thread = threading.Thread(target=self._run, name="twinnav-ros2-server", daemon=True)
        self._thread.start()
        return self

    def spin_once(self, now: float | None = None) -> None:
        """One turn at time ``now`` [s, server clock; default ``clock()``].

        Applies the newest valid command that arrived since the last turn, runs the watchdog, and
        publishes a scan and/or odometry if their period has elapsed. Non-blocking.
        """
        if self._thread is not None and threading.current_thread() is not self._thread:
            raise RuntimeError("spin_once() while the background thread spins the server")
        if self._closed:
            raise RuntimeError("RobotServer is closed")
        with self._spin_lock:
            now = self._clock() if now is None else float(now)
            self._take_commands(now)
            self._watchdog(now)
            self._publish_due(now)

    def publish_scan(self, scan: Scan) -> None:
        """Publish one scan now (stamped with ``scan.stamp``), outside the rate schedule."""
        self._scan_writer.write(scan_to_msg(scan, self.scan_frame))

    def publish_odometry(self, odometry: Odometry) -> None:
        """Publish one odometry message now (stamped with ``odometry.stamp``)."""
        self._odom_writer.write(odometry_to_msg(odometry))

    # -- State ---------------------------------------------------------------------------------

    @property
    def last_command(self) -> tuple[float, float] | None:
        """The last command applied to the body (v [m/s], omega [rad/s]), zero after a trip."""
        return self._last_command

    @property
    def watchdog_trips(self) -> int:
        """How many times the watchdog stopped the body."""
        return self._watchdog_trips

    @property
    def drop_counts(self) -> dict[str, int]:
        """Dropped commands so far, by ``"cmd_vel/<kind>"`` (e.g. ``"cmd_vel/stale_command"``)."""
        return self._drops.snapshot()

    def wait_connected(self, timeout_s: float = 5.0) -> bool:
        """Block until cmd_vel, scan and odometry each have a matched peer; ``False`` on timeout."""

        def matched() -> bool:
            return (
                matched_publications(self._cmd_reader) > 0
                and (self._scan_period is None or matched_subscriptions(self._scan_writer) > 0)
                and (self._odom_period is None or matched_subscriptions(self._odom_writer) > 0)
            )

        return wait_until(matched, timeout_s)

    def close(self) -> None:
        """Stop spinning, stop the body, leave the DDS domain. Idempotent."""
        if self._closed:
            return
        self._closing = True
        self._node.guard.set(True)
        if self._thread is not None:
            self._thread.join()
        with self._spin_lock:
            self._closed = True
            try:
                self.body.apply_velocity(0.0, 0.0)
            except Exception as exc:
                logger.warning("body.apply_velocity(0, 0) failed on close: %r", exc)
            del self._cmd_reader, self._scan_writer, self._odom_writer
            self._node.close()

    def __enter__(self) -> RobotServer:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- Internals -----------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._closing:
            try:
                now = self._clock()
                self.spin_once(now)
                wait = self._next_deadline(now) - self._clock()
                self._node.wait(min(max(wait, 0.0), MAX_IDLE_WAIT))
            except Exception as exc:  # keep the robot side alive
                self._drops.drop("server_error", repr(exc))
                time.sleep(MAX_IDLE_WAIT)

    def _next_deadline(self, now: float) -> float:
        deadlines = [d for d in (self._next_scan, self._next_odom) if d is not None]
        if not self._stopped and self._last_cmd_at is not None:
            deadlines.append(self._last_cmd_at + self.cmd_timeout_s)
        return min(deadlines, default=now + MAX_IDLE_WAIT)

    def _take_commands(self, now: float) -> None:
        accepted: list[tuple[float, float]] = []

        def handle(msg: Twist | TwistStamped) -> None:
            reason = check_twist(msg)
            if reason:
                self._drops.drop(f"cmd_vel/{reason}")
                return
            stamp = None
            if isinstance(msg, TwistStamped):
                stamp = time_to_stamp(msg.header.stamp)
                if now - stamp > self.cmd_timeout_s:
                    self._drops.drop("cmd_vel/stale_command", f"{now - stamp:.3f} s old")
                    return
            v, omega = clamp_velocity(*twist_to_velocity(msg), self.max_linear, self.max_angular)
            accepted.append((v, omega))
            if self._on_command is not None:
                self._on_command(v, omega, stamp, now)

        self._node.drain(self._cmd_reader, "cmd_vel", handle)
        if accepted:
            self._apply(*accepted[-1])
            self._last_cmd_at = now
            self._stopped = False

    def _watchdog(self, now: float) -> None:
        if self._stopped or self._last_cmd_at is None:
            return
        if now - self._last_cmd_at >= self.cmd_timeout_s:
            self._apply(0.0, 0.0)
            self._stopped = True
            self._watchdog_trips += 1
            logger.info("watchdog: no cmd_vel for %.2f s, body stopped", now - self._last_cmd_at)

    def _apply(self, v: float, omega: float) -> None:
        self.body.apply_velocity(v, omega)
        self._last_command = (v, omega)

    def _publish_due(self, now: float) -> None:
        if self._scan_period is not None:
            self._next_scan = self._due(self._next_scan, self._scan_period, now, self._send_scan)
        if self._odom_period is not None:
            self._next_odom = self._due(self._next_odom, self._odom_period, now, self._send_odom)

    @staticmethod
    def _due(next_at: float | None, period: float, now: float, send: Callable[[], None]) -> float:
        """Send if due; the next deadline [s] keeps the phase, resyncs after a lag or clock jump."""
        if next_at is not None and now < next_at - SCHEDULE_SLACK and next_at - now <= period:
            return next_at
        send()
        following = (now if next_at is None else next_at) + period
        return following if now < following <= now + period else now + period

    def _send_scan(self) -> None:
        try:
            scan = self.body.scan()
            if scan is not None:
                self.publish_scan(scan)
        except Exception as exc:
            self._drops.drop("scan/body_error", repr(exc))

    def _send_odom(self) -> None:
        try:
            odometry = self.body.odometry()
            if odometry is not None:
                self.publish_odometry(odometry)
        except Exception as exc:
            self._drops.drop("odom/body_error", repr(exc))
