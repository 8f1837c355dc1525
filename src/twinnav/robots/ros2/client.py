"""The twin's side of the ROS 2 link: ``Ros2Robot``, a ``twinnav.robots.base.Robot`` over DDS.

A background thread takes scans and odometry as they arrive and keeps the newest of each with its
local receive time; ``send_velocity`` clamps and publishes ``cmd_vel``. Messages that are malformed
or older than the last accepted one from the same publisher are dropped; each kind of drop logs one
warning line, then at most one summary line per ``log_interval_s``, and is counted in
``drop_counts``.

A restarted robot (a new DDS publisher on a stream) is not filtered: its first message is taken
as it comes, even if stamped before the last one seen, so the twin sees the pose jump (a fresh
robot's odometry starts again at its own origin) and can halt on it. Each change of publisher is
counted in ``publisher_changes`` and logged once.

Ages and ``link_age`` are measured with the local monotonic clock, so they do not depend on the
two machines' clocks agreeing; stamps are on the robot's clock (``clock``, default ``time.time``).

From the robot's own stack (:mod:`.stack`) it also takes ``/tf_static``: a scan whose
``frame_id`` is a frame other than ``base_link`` is brought into ``base_link`` by the lidar's
mounting pose (:func:`.tf.transform_scan`; scans of a frame not yet in the tree are dropped as
``scan/unknown_frame`` until its transform arrives), the latest ``goal_pose`` (``latest_goal``,
``wait_for_goal``) and the latest ``/map`` (``latest_map``, ``wait_for_map``). With
``config.twist_stamped`` None, the command type is the one the robot's ``cmd_vel`` subscriber is
discovered with; commands sent before it is known go nowhere and are counted as
``cmd_vel/no_subscriber``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from cyclonedds.util import duration

from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2.config import Ros2Config
from twinnav.robots.ros2.messages import (
    DEFAULT_MAX_BEAMS,
    LaserScan,
    OdometryMsg,
    Twist,
    TwistStamped,
    check_odometry,
    check_scan,
    msg_to_odometry,
    msg_to_scan,
    velocity_to_twist,
    velocity_to_twist_stamped,
)
from twinnav.robots.ros2.node import (
    CLOSE_ACK_TIMEOUT,
    DEFAULT_LOG_INTERVAL,
    DEFAULT_MAX_ANGULAR,
    DEFAULT_MAX_LINEAR,
    MAX_IDLE_WAIT,
    DropLog,
    Node,
    clamp_velocity,
    logger,
    matched_publications,
    matched_subscriptions,
    wait_until,
)
from twinnav.robots.ros2.stack import CmdTypeProbe, Goal, StackInputs
from twinnav.robots.ros2.tf import transform_scan
from twinnav.sim.rosmap import OccupancyMap


class Ros2Robot:
    """A robot reached over ROS 2: implements ``twinnav.robots.base.Robot``.

    Parameters
    ----------
    config
        Topics, domain and QoS (default: a Husky A200 ``/a200_0000`` on domain 0).
    max_linear, max_angular
        Command limits [m/s], [rad/s]; ``send_velocity`` clamps to them.
    max_beams
        Scans with more ranges are dropped as ``oversized``.
    clock
        The robot's clock [s] (``now()``, and the stamp of ``TwistStamped`` commands).
    log_interval_s
        Minimum time [s] between two log lines about the same kind of dropped message.
    node_name
        The ROS node name ``ros2 node list`` shows (under the config's namespace).
    """

    def __init__(
        self,
        config: Ros2Config | None = None,
        *,
        max_linear: float = DEFAULT_MAX_LINEAR,
        max_angular: float = DEFAULT_MAX_ANGULAR,
        max_beams: int = DEFAULT_MAX_BEAMS,
        clock: Callable[[], float] = time.time,
        log_interval_s: float = DEFAULT_LOG_INTERVAL,
        node_name: str = "twinnav_twin",
    ) -> None:
        if max_linear < 0 or max_angular < 0:
            raise ValueError("velocity limits must be >= 0")
        self.config = config or Ros2Config()
        self.max_linear = float(max_linear)
        self.max_angular = float(max_angular)
        self.max_beams = int(max_beams)
        self._clock = clock
        self._drops = DropLog(logger, log_interval_s)
        self._cond = threading.Condition()
        self._scan: Scan | None = None
        self._scan_rx: float | None = None  # [s] monotonic receive time
        self._odom: Odometry | None = None
        self._odom_rx: float | None = None  # [s] monotonic receive time
        self._closed = False
        self._close_lock = threading.Lock()
        self._publisher: dict[str, int] = {}  # stream -> DDS publication handle of the last sample
        self._publisher_changes = {"scan": 0, "odom": 0}

        self._node = Node(self.config, self._drops, name=node_name)
        self._stack = StackInputs(self._node, self.config, self._cond)
        self._scan_reader = self._node.reader(self.config.scan, LaserScan, self.config.scan_qos)
        self._odom_reader = self._node.reader(self.config.odom, OdometryMsg, self.config.odom_qos)
        self._cmd_writer = None
        self._stamped: bool | None = self.config.twist_stamped
        self._probe = None
        if self._stamped is None:  # the robot's subscriber tells, once discovered
            self._probe = CmdTypeProbe(self._node, self.config.cmd_vel)
            self._node.waitset.attach(self._probe.condition)
            self._probe_attached = True
        else:
            self._make_cmd_writer(self._stamped)
        self._thread = threading.Thread(
            target=self._receive_loop, name="twinnav-ros2-robot", daemon=True
        )
        self._thread.start()

    # -- Robot protocol ------------------------------------------------------------------------

    def latest_scan(self) -> Scan | None:
        """The newest valid scan received, or ``None`` before the first one."""
        with self._cond:
            return self._scan

    def latest_odometry(self) -> Odometry | None:
        """The newest valid odometry received, or ``None`` before the first one."""
        with self._cond:
            return self._odom

    def send_velocity(self, v: float, omega: float, *, stamp: float | None = None) -> None:
        """Publish a body velocity command, ``v`` [m/s] forward and ``omega`` [rad/s] left.

        Clamped to ``max_linear``/``max_angular``; a non-finite value sends zero instead (and is
        logged as a drop of kind ``cmd_vel/non_finite``). With ``twist_stamped`` the header stamp
        is ``stamp`` [s, robot clock], default ``now()``. ``RuntimeError`` after ``close()``.
        """
        if self._closed:
            raise RuntimeError("Ros2Robot is closed")
        try:
            v, omega = clamp_velocity(v, omega, self.max_linear, self.max_angular)
        except ValueError as exc:
            self._drops.drop("cmd_vel/non_finite", str(exc))
            v, omega = 0.0, 0.0
        self._publish_command(v, omega, stamp)

    def stop(self) -> None:
        """Command zero velocity at once (a no-op after ``close()``)."""
        if not self._closed:
            self._publish_command(0.0, 0.0, None)

    def now(self) -> float:
        """The robot's clock [s], the one its stamps use."""
        return self._clock()

    # -- Link health ---------------------------------------------------------------------------

    def scan_age(self) -> float:
        """Seconds since the last valid scan arrived [s]; ``inf`` before the first."""
        with self._cond:
            rx = self._scan_rx
        return math.inf if rx is None else time.monotonic() - rx

    def odometry_age(self) -> float:
        """Seconds since the last valid odometry arrived [s]; ``inf`` before the first."""
        with self._cond:
            rx = self._odom_rx
        return math.inf if rx is None else time.monotonic() - rx

    def link_age(self) -> float:
        """Seconds since the staler of the two streams (scan, odometry) last arrived [s].

        ``inf`` until both have arrived. The twin treats its view as stale above its threshold.
        """
        return max(self.scan_age(), self.odometry_age())

    @property
    def drop_counts(self) -> dict[str, int]:
        """Dropped messages so far, by ``"<stream>/<kind>"`` (e.g. ``"scan/out_of_order"``)."""
        return self._drops.snapshot()

    @property
    def publisher_changes(self) -> dict[str, int]:
        """How often each stream (``"scan"``, ``"odom"``) came from a new publisher (a restart)."""
        with self._cond:
            return dict(self._publisher_changes)

    @property
    def twist_stamped(self) -> bool | None:
        """The command type in use: TwistStamped (True), Twist (False), None until discovered."""
        return self._stamped

    @property
    def static_frames(self):
        """The robot's static TF tree as received on ``/tf_static`` (:class:`.tf.StaticFrames`)."""
        return self._stack.frames

    def latest_goal(self) -> Goal | None:
        """The newest goal received on ``goal_pose``, or ``None``."""
        with self._cond:
            return self._stack.goal

    def wait_for_goal(self, timeout_s: float, after: int = 0) -> Goal | None:
        """Block until a goal numbered above ``after`` (``Goal.count``) arrives; else ``None``."""

        def newer() -> Goal | None:
            goal = self._stack.goal
            return goal if goal is not None and goal.count > after else None

        return self._wait(newer, timeout_s)

    def latest_map(self) -> OccupancyMap | None:
        """The newest occupancy grid received on ``/map``, or ``None``."""
        with self._cond:
            return self._stack.grid

    def wait_for_map(self, timeout_s: float) -> OccupancyMap | None:
        """Block until an occupancy grid has arrived on ``/map``; ``None`` on timeout."""
        return self._wait(lambda: self._stack.grid, timeout_s)

    def _wait(self, get, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while (value := get()) is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return None
                self._cond.wait(remaining)
            return value

    def wait_connected(self, timeout_s: float = 5.0) -> bool:
        """Block until scan, odometry and cmd_vel each have a matched peer; ``False`` on timeout."""

        def matched() -> bool:
            writer = self._cmd_writer
            return (
                matched_publications(self._scan_reader) > 0
                and matched_publications(self._odom_reader) > 0
                and writer is not None
                and matched_subscriptions(writer) > 0
            )

        return wait_until(matched, timeout_s)

    def wait_for_scan(self, timeout_s: float, newer_than: float = -math.inf) -> Scan | None:
        """Block until the latest scan's stamp is > ``newer_than`` [s]; ``None`` on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._scan is None or self._scan.stamp <= newer_than:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closed:
                    return None
                self._cond.wait(remaining)
            return self._scan

    def close(self) -> None:
        """Send a final zero command, stop receiving and leave the DDS domain. Idempotent."""
        with self._close_lock:
            if self._closed:
                return
            try:
                self._publish_command(0.0, 0.0, None)
                if self._cmd_writer is not None:
                    self._cmd_writer.wait_for_acks(duration(seconds=CLOSE_ACK_TIMEOUT))
            except Exception as exc:  # closing must not fail on a dead link
                logger.debug("final zero command failed: %r", exc)
            self._closed = True
            self._node.guard.set(True)
            self._thread.join()
            with self._cond:
                self._cond.notify_all()
            if self._probe is not None and self._probe_attached:
                self._node.waitset.detach(self._probe.condition)
            del self._scan_reader, self._odom_reader, self._cmd_writer, self._stack, self._probe
            self._node.close()

    def __enter__(self) -> Ros2Robot:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- Internals -----------------------------------------------------------------------------

    def _make_cmd_writer(self, stamped: bool) -> None:
        cmd_type = TwistStamped if stamped else Twist
        writer = self._node.writer(self.config.cmd_vel, cmd_type, self.config.cmd_vel_qos)
        self._stamped, self._cmd_writer = stamped, writer

    def _discover_cmd_type(self) -> None:
        stamped = self._probe.poll()
        if stamped is not None and self._cmd_writer is None:
            logger.info("cmd_vel takes %s (discovered)", "TwistStamped" if stamped else "Twist")
            self._make_cmd_writer(stamped)
            # no more reading discovery: its unread samples would keep waking the loop
            self._node.waitset.detach(self._probe.condition)
            self._probe_attached = False
        elif stamped is None and self._probe.seen:
            self._drops.drop("cmd_vel/unknown_type", ", ".join(self._probe.seen))

    def _publish_command(self, v: float, omega: float, stamp: float | None) -> None:
        writer = self._cmd_writer
        if writer is None:
            self._drops.drop("cmd_vel/no_subscriber", "the robot's cmd_vel type is not known yet")
            return
        if self._stamped:
            msg = velocity_to_twist_stamped(v, omega, self.now() if stamp is None else stamp)
        else:
            msg = velocity_to_twist(v, omega)
        writer.write(msg)

    def _receive_loop(self) -> None:
        while not self._closed:
            try:
                self._node.wait(1.0)
                if self._closed:
                    return
                if self._probe is not None and self._cmd_writer is None:
                    self._discover_cmd_type()
                self._stack.drain()  # the mounting pose first: scans may need it
                self._node.drain(self._scan_reader, "scan", self._on_scan)
                self._node.drain(self._odom_reader, "odom", self._on_odom)
            except Exception as exc:  # keep receiving whatever happens to one turn
                self._drops.drop("receive_error", repr(exc))
                time.sleep(MAX_IDLE_WAIT)

    def _new_publisher(self, stream: str, msg: object) -> bool:
        """Whether ``msg`` comes from another DDS writer than the last one (caller holds the lock).

        The first publisher of a stream is not a change; a later one is counted and logged.
        """
        info = getattr(msg, "sample_info", None)
        handle = getattr(info, "publication_handle", None)
        if handle is None:
            return False
        previous = self._publisher.get(stream)
        self._publisher[stream] = handle
        if previous is None or previous == handle:
            return False
        self._publisher_changes[stream] += 1
        logger.warning(
            "%s now comes from a new publisher (robot restarted?): its first message is taken "
            "as is, the pose may jump", stream,
        )  # fmt: skip
        return True

    def _on_scan(self, msg: LaserScan) -> None:
        reason = check_scan(msg, self.max_beams)
        if reason:
            self._drops.drop(f"scan/{reason}", f"{len(msg.ranges)} ranges")
            return
        scan = msg_to_scan(msg)
        frame = msg.header.frame_id.lstrip("/")
        if frame and frame != self.config.base_frame:
            with self._cond:
                matrix = self._stack.frames.matrix(frame, self.config.base_frame)
            if matrix is None:
                self._drops.drop(
                    "scan/unknown_frame", f"no /tf_static {self.config.base_frame} <- {frame}"
                )
                return
            scan = transform_scan(scan, matrix)
        with self._cond:
            fresh = self._new_publisher("scan", msg)
            if not fresh and self._scan is not None and scan.stamp < self._scan.stamp:
                self._drops.drop("scan/out_of_order", f"stamp {scan.stamp:.6f} s")
                return
            self._scan = scan
            self._scan_rx = time.monotonic()
            self._cond.notify_all()

    def _on_odom(self, msg: OdometryMsg) -> None:
        reason = check_odometry(msg)
        if reason:
            self._drops.drop(f"odom/{reason}")
            return
        odometry = msg_to_odometry(msg)
        with self._cond:
            fresh = self._new_publisher("odom", msg)
            if not fresh and self._odom is not None and odometry.stamp < self._odom.stamp:
                self._drops.drop("odom/out_of_order", f"stamp {odometry.stamp:.6f} s")
                return
            self._odom = odometry
            self._odom_rx = time.monotonic()
            self._cond.notify_all()
