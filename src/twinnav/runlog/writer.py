"""The run log writer: ``RunLog`` writes a twin run as MCAP of ROS 2 messages, as it happens.

Topics, all CDR-encoded, each channel with its type's full ``ros2msg`` schema:

- ``/scan`` (``sensor_msgs/msg/LaserScan``): the lidar sweep, frame ``base_link``.
- ``/odom`` (``nav_msgs/msg/Odometry``): pose in ``odom``, twist in ``base_link``.
- ``/tf`` (``tf2_msgs/msg/TFMessage``): ``odom -> base_link`` from each odometry, so Foxglove's
  3D panel can place the scan (``base_link``) among the obstacles (``odom``).
- ``/cmd_vel`` (``geometry_msgs/msg/TwistStamped``): the velocity command sent, ``base_link``.
- ``/twin/obstacles`` (``visualization_msgs/msg/MarkerArray``): a DELETEALL, then one CYLINDER
  per circle and one CUBE per box, frame ``odom``, red within ``NEAR_DISTANCE`` of the robot.
- ``/twin/mode`` (``std_msgs/msg/String``): the mode name (AUTONOMOUS, HALTED, RETRAINING, ...).
- ``/twin/events`` (``std_msgs/msg/String``): JSON of each mode change and mission event.
- ``/twin/lookahead`` (``nav_msgs/msg/Path``): the points the policy aims at, frame ``odom``.

and, registered when first written:

- ``/twin/world`` (``visualization_msgs/msg/MarkerArray``): the arena's walls and the goal.
- ``/twin/map`` (``nav_msgs/msg/OccupancyGrid``): a remembered map, when the twin has one.
- ``/twin/path`` (``nav_msgs/msg/Path``): a plan, when there is one (the operator's, say).
- ``/twin/retraining`` (``twinnav_msgs/msg/RetrainingStatus``): progress at each episode's end.
- ``/twin/teleop`` (``geometry_msgs/msg/Twist``): each command a human gave the virtual robot.
- ``/twin/clearance`` (``std_msgs/msg/Float64``): the robot's clearance [m] in the twin.
- ``/twin/virtual_pose`` (``geometry_msgs/msg/PoseStamped``): the virtual robot during a
  retraining (the world the human drives, or the agent's first).

Times. Every method takes ``stamp`` [s] on the *mission clock*; the message's log time, publish
time and header stamp are the mission's start plus it. ``start_mission(wall_start)`` puts the
start at a wall-clock time (default now), or just after the last message written if that is
later, so several missions (or episodes) in one file follow one another on one timeline, each
channel's log times never going back (a later log time is also clamped to the channel's last).
Before any ``start_mission`` the start is 0: stamps are taken as absolute times (say a ROS
clock). Stamps must be finite and >= 0 (MCAP times are unsigned).

Files. By default the log is *chunked* (``DEFAULT_CHUNK_SIZE``) and zstd-compressed, and a chunk
is also closed once it is ``flush_interval`` [s] old, so a run killed with ``SIGKILL`` loses at
most about that much: ``twinnav log repair`` (``reader.repair_log``) makes the rest a complete
file. ``close()`` (also on ``with`` exit, so on Ctrl-C and on SIGTERM turned into
``KeyboardInterrupt``) writes the summary and footer that Foxglove and ``make_reader`` read by
index. ``chunk_size=None`` writes unchunked instead: every message one record flushed to the
operating system at once, so a killed run's file is readable up to the last whole record
(``read_log`` reads it, Foxglove reads such a file front to back); larger, no compression.

Writes never raise into the control loop: a message that cannot be encoded (say a non-finite stamp
or unevenly spaced beam angles) is dropped and counted (``dropped``), logged the first time per
topic; an I/O error (disk full, file gone) is logged once and disables the log for the rest of the
run (``enabled`` turns False, ``error`` holds the cause). Only opening the file raises.
Each method returns whether its message went into the file. The methods may be called from more
than one thread (a lock orders the records).

Needs the ``log`` extra (``mcap``, ``mcap-ros2-support``, ``zstandard``) and the ``ros2`` extra
(``cyclonedds``, whose IDL structs encode the CDR).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cyclonedds.idl import IdlStruct
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from twinnav import __version__
from twinnav.interrupts import deferred
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2 import messages as ros
from twinnav.robots.ros2.messages import NANOSEC_PER_SEC
from twinnav.runlog import schemas
from twinnav.runlog.markers import (
    event_json,
    lookahead_path,
    obstacle_markers,
    occupancy_grid,
    odom_transform,
    pose_stamped,
    retraining_status,
    stamp_to_nanoseconds,
    world_markers,
)
from twinnav.runlog.schemas import Float64, String

logger = logging.getLogger("twinnav.runlog.mcap_log")  # one logger for the run log

TOPIC_SCAN = "/scan"
TOPIC_ODOM = "/odom"
TOPIC_TF = "/tf"
TOPIC_CMD_VEL = "/cmd_vel"
TOPIC_OBSTACLES = "/twin/obstacles"
TOPIC_MODE = "/twin/mode"
TOPIC_EVENTS = "/twin/events"
TOPIC_LOOKAHEAD = "/twin/lookahead"
TOPIC_WORLD = "/twin/world"
TOPIC_MAP = "/twin/map"
TOPIC_PLAN = "/twin/path"
TOPIC_RETRAINING = "/twin/retraining"
TOPIC_TELEOP = "/twin/teleop"
TOPIC_CLEARANCE = "/twin/clearance"
TOPIC_VIRTUAL = "/twin/virtual_pose"

# ROS 2 type of each topic registered when the log opens, in that order.
TOPIC_TYPES: dict[str, str] = {
    TOPIC_SCAN: "sensor_msgs/msg/LaserScan",
    TOPIC_ODOM: "nav_msgs/msg/Odometry",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_CMD_VEL: "geometry_msgs/msg/TwistStamped",
    TOPIC_OBSTACLES: "visualization_msgs/msg/MarkerArray",
    TOPIC_MODE: "std_msgs/msg/String",
    TOPIC_EVENTS: "std_msgs/msg/String",
    TOPIC_LOOKAHEAD: "nav_msgs/msg/Path",
}
# ... and of each topic registered when its first message comes.
LATE_TOPIC_TYPES: dict[str, str] = {
    TOPIC_WORLD: "visualization_msgs/msg/MarkerArray",
    TOPIC_MAP: "nav_msgs/msg/OccupancyGrid",
    TOPIC_PLAN: "nav_msgs/msg/Path",
    TOPIC_RETRAINING: "twinnav_msgs/msg/RetrainingStatus",
    TOPIC_TELEOP: "geometry_msgs/msg/Twist",
    TOPIC_CLEARANCE: "std_msgs/msg/Float64",
    TOPIC_VIRTUAL: "geometry_msgs/msg/PoseStamped",
}

# Size of a chunk: about ten 0.1 s cycles of a 360-beam scan before compression.
DEFAULT_CHUNK_SIZE = 32 * 1024  # [bytes]
# A chunk is closed at this age even if not full: what a SIGKILL can lose, at most.
DEFAULT_FLUSH_INTERVAL = 1.0  # [s] wall clock
# A new mission starts at least this long after the last message of the one before.
MISSION_GAP_NS = 1_000_000  # [ns]

_COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class RunLog:
    """An MCAP run log at ``path`` (truncated if it exists); use as a context manager.

    ``chunk_size`` [bytes] (default ``DEFAULT_CHUNK_SIZE``) writes chunks compressed with
    ``compression`` ("zstd", "lz4" or "none"), each closed when full or ``flush_interval`` [s]
    old; None writes unchunked, every message flushed as it comes (see the module docstring).
    ``tf`` adds ``/tf`` with each odometry. ``scan_period`` [s] goes into each LaserScan's
    ``scan_time`` (0 = unknown).

    Opening raises (``OSError`` if the file cannot be created, ``ValueError`` for an unknown
    compression); nothing after that does.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int | None = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        tf: bool = True,
        scan_period: float = 0.0,
        flush_interval: float = DEFAULT_FLUSH_INTERVAL,
    ):
        self.filename = Path(path)  # the method path() logs a Path message
        self.counts: Counter[str] = Counter()  # messages written, by topic
        self.dropped: Counter[str] = Counter()  # messages that could not be encoded, by topic
        self.error: BaseException | None = None  # the I/O error that disabled the log
        self.flush_interval = float(flush_interval)
        self._tf = tf
        self._scan_period = float(scan_period)
        self._robot_xy: tuple[float, float] | None = None
        self._lock = threading.Lock()
        self._offset_ns = 0  # the mission clock's zero on the log's timeline
        self._last_ns: dict[str, int] = {}  # each channel's last log time
        self._chunked = chunk_size is not None
        self._flushed_at = time.monotonic()
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSIONS)}: {compression!r}")
        compression_type = _COMPRESSIONS[compression if self._chunked else "none"]
        self._file = open(self.filename, "wb")  # closed by close()
        try:
            self._writer: Writer | None = Writer(
                self._file,
                chunk_size=chunk_size or DEFAULT_CHUNK_SIZE,
                compression=compression_type,
                use_chunking=self._chunked,
            )
            self._writer.start(profile=Profile.ROS2, library=f"twinnav {__version__}")
            self._channels: dict[str, int] = {}
            self._schema_ids: dict[str, int] = {}
            for topic, type_name in TOPIC_TYPES.items():
                if topic != TOPIC_TF or tf:
                    self._register(topic, type_name)
            self._file.flush()
        except BaseException:
            self._file.close()
            raise

    # -- the timeline -------------------------------------------------------------------------

    def start_mission(self, wall_start: float | None = None) -> float:
        """Put mission time 0 at ``wall_start`` [s since the Unix epoch] (default now), or
        ``MISSION_GAP_NS`` after the last message written if that is later; returns it [s]."""
        wall_ns = time.time_ns() if wall_start is None else round(float(wall_start) * 1e9)
        with self._lock:
            last = max(self._last_ns.values(), default=None)
            self._offset_ns = wall_ns if last is None else max(wall_ns, last + MISSION_GAP_NS)
            return self._offset_ns / NANOSEC_PER_SEC

    @property
    def mission_start(self) -> float:
        """The current mission's time 0 on the log's timeline [s] (0 before ``start_mission``)."""
        return self._offset_ns / NANOSEC_PER_SEC

    # -- the topics ---------------------------------------------------------------------------

    def scan(self, scan: Scan, stamp: float | None = None) -> bool:
        """Log a lidar sweep on ``/scan`` (``nan``/``inf`` ranges kept) at ``stamp`` [s, mission
        clock], default the scan's own stamp."""
        at = scan.stamp if stamp is None else stamp
        return self._write(
            TOPIC_SCAN,
            at,
            lambda t: ros.scan_to_msg(
                dataclasses.replace(scan, stamp=t), scan_time=self._scan_period
            ),
        )

    def odometry(self, odometry: Odometry, stamp: float | None = None) -> bool:
        """Log odometry on ``/odom`` (and ``odom -> base_link`` on ``/tf``) at ``stamp`` [s,
        mission clock], default its own stamp.

        Its position becomes the robot position that colours later obstacles.
        """
        if math.isfinite(odometry.x) and math.isfinite(odometry.y):
            self._robot_xy = (float(odometry.x), float(odometry.y))
        at = odometry.stamp if stamp is None else stamp

        def restamped(t: float) -> Odometry:
            return dataclasses.replace(odometry, stamp=t)

        written = self._write(TOPIC_ODOM, at, lambda t: ros.odometry_to_msg(restamped(t)))
        if self._tf:
            written &= self._write(TOPIC_TF, at, lambda t: odom_transform(restamped(t)))
        return written

    def command(self, v: float, omega: float, stamp: float) -> bool:
        """Log the velocity command sent, ``v`` [m/s] and ``omega`` [rad/s], on ``/cmd_vel``."""
        return self._write(
            TOPIC_CMD_VEL, stamp, lambda t: ros.velocity_to_twist_stamped(v, omega, t)
        )

    def obstacles(
        self,
        obstacles: Sequence[Any],
        stamp: float,
        robot_xy: tuple[float, float] | None = None,
    ) -> bool:
        """Log the mirrored obstacles (``odom`` frame) as markers on ``/twin/obstacles``.

        Coloured by distance from ``robot_xy`` [m], or from the last logged odometry if None.
        """
        xy = self._robot_xy if robot_xy is None else (float(robot_xy[0]), float(robot_xy[1]))
        return self._write(
            TOPIC_OBSTACLES, stamp, lambda t: obstacle_markers(list(obstacles), t, xy)
        )

    def mode(self, mode: str, stamp: float) -> bool:
        """Log the twin's mode (a name or a ``Mode`` StrEnum) on ``/twin/mode``.

        Call it every cycle for a continuous trace in Foxglove, and on each change.
        """
        return self._write(TOPIC_MODE, stamp, lambda t: String(data=str(mode)))

    def event(self, event: Mapping[str, Any] | Any, stamp: float) -> bool:
        """Log a mode change (``{"time", "from", "to", "reason"}``) or another mission event
        (a mapping or a dataclass) as JSON on ``/twin/events``."""
        return self._write(TOPIC_EVENTS, stamp, lambda t: String(data=event_json(event)))

    def path(self, points: Iterable[Sequence[float]], stamp: float) -> bool:
        """Log lookahead points (x, y) [m] in ``odom`` as a Path on ``/twin/lookahead``."""
        return self._write(TOPIC_LOOKAHEAD, stamp, lambda t: lookahead_path(points, t))

    def plan(self, points: Iterable[Sequence[float]], stamp: float) -> bool:
        """Log a plan, (x, y) points [m] in ``odom``, as a Path on ``/twin/path``."""
        return self._write(TOPIC_PLAN, stamp, lambda t: lookahead_path(points, t))

    def world(
        self, width: float, height: float, goal: Sequence[float], stamp: float, goal_radius=0.5
    ) -> bool:
        """Log the arena [0, width] x [0, height] m and the goal as markers on ``/twin/world``."""
        return self._write(
            TOPIC_WORLD, stamp, lambda t: world_markers(width, height, goal, t, goal_radius)
        )

    def occupancy(
        self, cells: Any, resolution: float, origin: Sequence[float], stamp: float
    ) -> bool:
        """Log a remembered map (``markers.occupancy_grid``'s cells, resolution [m/cell], origin
        (x, y[, yaw]) in ``odom``) as ``nav_msgs/OccupancyGrid`` on ``/twin/map``."""
        return self._write(TOPIC_MAP, stamp, lambda t: occupancy_grid(cells, resolution, origin, t))

    def retraining(self, status: Mapping[str, Any], stamp: float) -> bool:
        """Log a retraining's progress (episodes, updates, budget used, ...) on
        ``/twin/retraining``."""
        return self._write(TOPIC_RETRAINING, stamp, lambda t: retraining_status(status, t))

    def teleop(self, v: float, omega: float, stamp: float) -> bool:
        """Log a human's command to the virtual robot, ``v`` [m/s], ``omega`` [rad/s], as a
        ``geometry_msgs/Twist`` on ``/twin/teleop``."""
        return self._write(TOPIC_TELEOP, stamp, lambda t: ros.velocity_to_twist(v, omega))

    def clearance(self, metres: float, stamp: float) -> bool:
        """Log the robot's clearance [m] (surface to nearest obstacle) on ``/twin/clearance``."""
        return self._write(TOPIC_CLEARANCE, stamp, lambda t: Float64(data=float(metres)))

    def virtual_pose(self, pose: Sequence[float], stamp: float) -> bool:
        """Log the virtual robot's (x, y, yaw) [m, m, rad] in ``odom`` on
        ``/twin/virtual_pose``."""
        return self._write(TOPIC_VIRTUAL, stamp, lambda t: pose_stamped(pose, t))

    # -- state and ending ---------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """False once the log is closed or an I/O error disabled it."""
        return self._writer is not None

    def flush(self) -> None:
        """Close the chunk being filled (if any) and hand the file's data to the OS."""
        with self._lock:
            if self._writer is not None:
                try:
                    self._flush_chunk()
                except Exception as error:
                    self._writer = None
                    self._report_io_error(error)

    def close(self) -> None:
        """Write the summary and footer and close the file; idempotent, never raises."""
        with deferred(), self._lock:
            writer, self._writer = self._writer, None
            if writer is not None:
                try:
                    writer.finish()
                except Exception as error:  # the data written so far stays readable
                    self._report_io_error(error)
            try:
                self._file.close()
            except Exception as error:
                self._report_io_error(error)

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------

    def _register(self, topic: str, type_name: str) -> int:
        """The channel of ``topic``, registered (with its schema) the first time."""
        if topic not in self._channels:
            if type_name not in self._schema_ids:
                text = schemas.schema_text(type_name).encode()
                self._schema_ids[type_name] = self._writer.register_schema(
                    name=type_name, encoding=SchemaEncoding.ROS2, data=text
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic,
                message_encoding=MessageEncoding.CDR,
                schema_id=self._schema_ids[type_name],
            )
        return self._channels[topic]

    def _write(self, topic: str, stamp: float, build: Callable[[float], IdlStruct]) -> bool:
        """Encode ``build(absolute stamp [s])`` and add it at the mission start + ``stamp``."""
        if self._writer is None:
            return False
        try:
            offset = self._offset_ns
            log_time = offset + stamp_to_nanoseconds(stamp)
            data = build(offset / NANOSEC_PER_SEC + float(stamp)).serialize()
        except Exception as error:  # bad data: drop this message, keep logging
            with self._lock:
                self.dropped[topic] += 1
                first = self.dropped[topic] == 1
            if first:
                logger.warning("run log %s: dropped a %s message (%s)", self.filename, topic, error)
            return False
        with deferred(), self._lock:  # a stop signal waits until the record is whole
            if self._writer is None:
                return False
            try:
                channel = self._register(topic, TOPIC_TYPES.get(topic) or LATE_TOPIC_TYPES[topic])
                log_time = max(log_time, self._last_ns.get(topic, 0))  # never back in time
                self._writer.add_message(
                    channel_id=channel,
                    log_time=log_time,
                    data=data,
                    publish_time=log_time,
                    sequence=self.counts[topic] + 1,
                )
                self._last_ns[topic] = log_time
                if self._chunked and time.monotonic() - self._flushed_at >= self.flush_interval:
                    self._flush_chunk()
                self._file.flush()  # into the OS: survives the process being killed
            except Exception as error:
                self._writer = None
                self._report_io_error(error)
                try:
                    self._file.close()
                except Exception:
                    pass  # already reported; the file may be half gone
                return False
            self.counts[topic] += 1
        return True

    def _flush_chunk(self) -> None:
        """Write the chunk being filled (mcap >= 1.2 ``Writer.flush``); lock held."""
        self._flushed_at = time.monotonic()
        flush = getattr(self._writer, "flush", None)
        if flush is not None:
            flush()
        self._file.flush()

    def _report_io_error(self, error: BaseException) -> None:
        if self.error is None:
            self.error = error
            logger.error("run log %s disabled: %s", self.filename, error)
