"""The run log writer: ``RunLog`` writes a twin run as MCAP of ROS 2 messages, as it happens.

Topics, all CDR-encoded, each channel with its type's full ``ros2msg`` schema:

- ``/scan`` (``sensor_msgs/msg/LaserScan``): the lidar sweep, frame ``base_link``.
- ``/odom`` (``nav_msgs/msg/Odometry``): pose in ``odom``, twist in ``base_link``.
- ``/tf`` (``tf2_msgs/msg/TFMessage``): ``odom -> base_link`` from each odometry, so Foxglove's
  3D panel can place the scan (``base_link``) among the obstacles (``odom``).
- ``/cmd_vel`` (``geometry_msgs/msg/TwistStamped``): the velocity command sent, ``base_link``.
- ``/twin/obstacles`` (``visualization_msgs/msg/MarkerArray``): a DELETEALL, then one CYLINDER
  per circle and one CUBE per box, frame ``odom``, red within ``NEAR_DISTANCE`` of the robot.
- ``/twin/mode`` (``std_msgs/msg/String``): the mode name (AUTONOMOUS, HALTED, ...).
- ``/twin/events`` (``std_msgs/msg/String``): JSON of each mode change (time, from, to, reason).
- ``/twin/lookahead`` (``nav_msgs/msg/Path``): the points the policy aims at, frame ``odom``.

A message's log time (and publish time) is its stamp [s] in nanoseconds: the robot's clock, the one
the twin runs on. Stamps must be finite and >= 0 (MCAP times are unsigned).

Crash safety. By default the file is *unchunked*: every message is one record appended to the
file and flushed to the operating system at once, so a run killed at any point (``SIGKILL``
included; not a power cut, which needs an fsync this class does not do) leaves a file whose
every message up to the kill is readable -- the last record may be cut in half, nothing earlier.
Such a file has no summary or footer. ``read_log`` / ``read_raw`` read it anyway (they stop
before the first incomplete record); ``mcap.reader.make_reader(f).iter_messages()`` does *not*
(its seeking reader looks for the footer and raises), and mcap's ``NonSeekingReader`` yields the
messages and then raises ``EndOfFile`` (or hands back a half-written last message).
Foxglove opens it: when its indexed reader finds no footer (or no chunk index) it falls back to
reading the file front to back, which stops quietly at an incomplete record (files of up to 1 GB).
``repair_log`` rewrites a cut file into a complete, chunked, indexed one (like ``mcap recover``).
For the same reason ``read_log`` can read the log of a run still in progress.

``RunLog(path, chunk_size=...)`` writes chunked and compressed instead: smaller files that
Foxglove and ``make_reader`` read by index when the run ends normally, but a crash loses the chunk
being filled (up to ``chunk_size`` bytes: at 32 KiB about ten 0.1 s cycles of a 360-beam scan).

Writes never raise into the control loop: a message that cannot be encoded (say a non-finite stamp
or unevenly spaced beam angles) is dropped and counted (``dropped``), logged the first time per
topic; an I/O error (disk full, file gone) is logged once and disables the log for the rest of the
run (``enabled`` turns False, ``error`` holds the cause). Only opening the file raises.
Each method returns whether its message went into the file. The methods may be called from more
than one thread (a lock orders the records).

Needs the ``log`` extra (``mcap``, ``mcap-ros2-support``) and the ``ros2`` extra (``cyclonedds``,
whose IDL structs encode the CDR).
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cyclonedds.idl import IdlStruct
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from twinnav import __version__
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2 import messages as ros
from twinnav.runlog import schemas
from twinnav.runlog.markers import (
    event_json,
    lookahead_path,
    obstacle_markers,
    odom_transform,
    stamp_to_nanoseconds,
)
from twinnav.runlog.schemas import String

logger = logging.getLogger("twinnav.runlog.mcap_log")  # one logger for the run log

TOPIC_SCAN = "/scan"
TOPIC_ODOM = "/odom"
TOPIC_TF = "/tf"
TOPIC_CMD_VEL = "/cmd_vel"
TOPIC_OBSTACLES = "/twin/obstacles"
TOPIC_MODE = "/twin/mode"
TOPIC_EVENTS = "/twin/events"
TOPIC_LOOKAHEAD = "/twin/lookahead"

# ROS 2 type of each topic, in the order the channels are registered.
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

# Size of a chunk in a chunked log: small enough that a crash loses about a second of data.
DEFAULT_CHUNK_SIZE = 32 * 1024  # [bytes]


class RunLog:
    """An MCAP run log at ``path`` (truncated if it exists); use as a context manager.

    ``chunk_size`` None (the default) writes unchunked, every message flushed as it comes (see
    the module docstring); a size [bytes] writes chunks of about that size, compressed with
    ``compression`` ("zstd", "lz4" or "none"). ``tf`` adds ``/tf`` with each odometry.
    ``scan_period`` [s] goes into each LaserScan's ``scan_time`` (0 = unknown).

    Opening raises (``OSError`` if the file cannot be created, ``ValueError`` for an unknown
    compression); nothing after that does.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int | None = None,
        compression: str = "zstd",
        tf: bool = True,
        scan_period: float = 0.0,
    ):
        self.filename = Path(path)  # the method path() logs a Path message
        self.counts: Counter[str] = Counter()  # messages written, by topic
        self.dropped: Counter[str] = Counter()  # messages that could not be encoded, by topic
        self.error: BaseException | None = None  # the I/O error that disabled the log
        self._tf = tf
        self._scan_period = float(scan_period)
        self._robot_xy: tuple[float, float] | None = None
        self._lock = threading.Lock()
        chunked = chunk_size is not None
        compressions = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in compressions:
            raise ValueError(f"compression must be one of {sorted(compressions)}: {compression!r}")
        compression_type = compressions[compression if chunked else "none"]
        self._file = open(self.filename, "wb")  # closed by close()
        try:
            self._writer: Writer | None = Writer(
                self._file,
                chunk_size=chunk_size or DEFAULT_CHUNK_SIZE,
                compression=compression_type,
                use_chunking=chunked,
            )
            self._writer.start(profile=Profile.ROS2, library=f"twinnav {__version__}")
            self._channels: dict[str, int] = {}
            schema_ids: dict[str, int] = {}
            for topic, type_name in TOPIC_TYPES.items():
                if topic == TOPIC_TF and not tf:
                    continue
                if type_name not in schema_ids:
                    text = schemas.schema_text(type_name).encode()
                    schema_ids[type_name] = self._writer.register_schema(
                        name=type_name, encoding=SchemaEncoding.ROS2, data=text
                    )
                self._channels[topic] = self._writer.register_channel(
                    topic=topic,
                    message_encoding=MessageEncoding.CDR,
                    schema_id=schema_ids[type_name],
                )
            self._file.flush()
        except BaseException:
            self._file.close()
            raise

    # -- the topics ---------------------------------------------------------------------------

    def scan(self, scan: Scan) -> bool:
        """Log a lidar sweep on ``/scan`` (``nan``/``inf`` ranges kept)."""
        return self._write(
            TOPIC_SCAN, scan.stamp, lambda: ros.scan_to_msg(scan, scan_time=self._scan_period)
        )

    def odometry(self, odometry: Odometry) -> bool:
        """Log odometry on ``/odom`` (and ``odom -> base_link`` on ``/tf``).

        Its position becomes the robot position that colours later obstacles.
        """
        if math.isfinite(odometry.x) and math.isfinite(odometry.y):
            self._robot_xy = (float(odometry.x), float(odometry.y))
        written = self._write(TOPIC_ODOM, odometry.stamp, lambda: ros.odometry_to_msg(odometry))
        if self._tf:
            written &= self._write(TOPIC_TF, odometry.stamp, lambda: odom_transform(odometry))
        return written

    def command(self, v: float, omega: float, stamp: float) -> bool:
        """Log the velocity command sent, ``v`` [m/s] and ``omega`` [rad/s], on ``/cmd_vel``."""
        return self._write(
            TOPIC_CMD_VEL, stamp, lambda: ros.velocity_to_twist_stamped(v, omega, stamp)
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
            TOPIC_OBSTACLES, stamp, lambda: obstacle_markers(list(obstacles), stamp, xy)
        )

    def mode(self, mode: str, stamp: float) -> bool:
        """Log the twin's mode (a name or a ``Mode`` StrEnum) on ``/twin/mode``.

        Call it every cycle for a continuous trace in Foxglove, or only on changes.
        """
        return self._write(TOPIC_MODE, stamp, lambda: String(data=str(mode)))

    def event(self, event: Mapping[str, Any] | Any, stamp: float) -> bool:
        """Log a mode change (``{"time", "from", "to", "reason"}``) as JSON on ``/twin/events``."""
        return self._write(TOPIC_EVENTS, stamp, lambda: String(data=event_json(event)))

    def path(self, points: Iterable[Sequence[float]], stamp: float) -> bool:
        """Log lookahead points (x, y) [m] in ``odom`` as a Path on ``/twin/lookahead``."""
        return self._write(TOPIC_LOOKAHEAD, stamp, lambda: lookahead_path(points, stamp))

    # -- state and ending ---------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """False once the log is closed or an I/O error disabled it."""
        return self._writer is not None

    def close(self) -> None:
        """Write the summary and footer and close the file; idempotent, never raises."""
        with self._lock:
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

    def _write(self, topic: str, stamp: float, build: Callable[[], IdlStruct]) -> bool:
        if self._writer is None:
            return False
        try:
            log_time = stamp_to_nanoseconds(stamp)
            data = build().serialize()
        except Exception as error:  # bad data: drop this message, keep logging
            with self._lock:
                self.dropped[topic] += 1
                first = self.dropped[topic] == 1
            if first:
                logger.warning("run log %s: dropped a %s message (%s)", self.filename, topic, error)
            return False
        with self._lock:
            if self._writer is None:
                return False
            try:
                self._writer.add_message(
                    channel_id=self._channels[topic],
                    log_time=log_time,
                    data=data,
                    publish_time=log_time,
                    sequence=self.counts[topic] + 1,
                )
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

    def _report_io_error(self, error: BaseException) -> None:
        if self.error is None:
            self.error = error
            logger.error("run log %s disabled: %s", self.filename, error)
