"""A twin run as an MCAP file of ROS 2 messages, written as it happens, that Foxglove opens.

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

import dataclasses
import io
import json
import logging
import math
import os
import struct
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from cyclonedds.idl import IdlStruct
from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader
from mcap.records import Channel, Message, Schema
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from twinnav import __version__
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2 import messages as ros
from twinnav.robots.ros2.messages import (
    BASE_FRAME,
    NANOSEC_PER_SEC,
    ODOM_FRAME,
    Header,
    Point,
    Pose,
    Vector3,
)
from twinnav.runlog import schemas
from twinnav.runlog.schemas import (
    MARKER_ADD,
    MARKER_CUBE,
    MARKER_CYLINDER,
    MARKER_DELETEALL,
    ColorRGBA,
    Marker,
    MarkerArray,
    PoseStamped,
    String,
    TFMessage,
    Transform,
    TransformStamped,
)
from twinnav.sim.geometry import surface_distance

logger = logging.getLogger(__name__)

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

# An obstacle whose surface is this close to the robot's centre is drawn red, others green.
NEAR_DISTANCE = 1.5  # [m]
# The twin's obstacles are 2D; they are drawn as solids this tall, standing on the ground.
OBSTACLE_HEIGHT = 0.5  # [m] display only
OBSTACLE_NAMESPACE = "obstacles"
# Translucent, so the scan points inside an obstacle's outline stay visible.
NEAR_COLOR = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.8)
FAR_COLOR = ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8)
# Before any robot position is known an obstacle's distance is unknown: neither red nor green.
UNKNOWN_COLOR = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.8)

# Size of a chunk in a chunked log: small enough that a crash loses about a second of data.
DEFAULT_CHUNK_SIZE = 32 * 1024  # [bytes]

MCAP_MAGIC = b"\x89MCAP0\r\n"  # starts and ends every MCAP file
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length of the record's body [bytes]


# --------------------------------------------------------------------------------------------
# Converting twin data to ROS 2 messages


def stamp_to_nanoseconds(stamp: float) -> int:
    """Stamp [s] -> MCAP log time [ns], rounded as message headers are (``stamp_to_time``).

    ``ValueError`` for a non-finite or negative stamp.
    """
    time = ros.stamp_to_time(stamp)
    if time.sec < 0:
        raise ValueError(f"stamp {stamp!r} s is negative; MCAP log times are unsigned")
    return time.sec * NANOSEC_PER_SEC + time.nanosec


def _header(stamp: float, frame_id: str) -> Header:
    return Header(stamp=ros.stamp_to_time(stamp), frame_id=frame_id)


def obstacle_markers(
    obstacles: Sequence[Any], stamp: float, robot_xy: tuple[float, float] | None
) -> MarkerArray:
    """Obstacles in ``odom`` -> a MarkerArray: a DELETEALL, then marker i for obstacle i.

    The DELETEALL (namespace ``obstacles``) clears the previous cycle's markers, so an obstacle
    that is gone disappears. Circles become CYLINDERs, boxes CUBEs turned by their yaw, all
    ``OBSTACLE_HEIGHT`` tall on the ground; each red if its surface is within ``NEAR_DISTANCE``
    of ``robot_xy`` [m], green if farther, grey when ``robot_xy`` is None.
    """
    header = _header(stamp, ODOM_FRAME)
    markers = [Marker(header=header, ns=OBSTACLE_NAMESPACE, action=MARKER_DELETEALL)]
    for index, obstacle in enumerate(obstacles):
        if hasattr(obstacle, "radius"):
            kind, yaw = MARKER_CYLINDER, 0.0
            diameter = 2.0 * float(obstacle.radius)
            scale = Vector3(x=diameter, y=diameter, z=OBSTACLE_HEIGHT)
        elif hasattr(obstacle, "length") and hasattr(obstacle, "width"):
            kind, yaw = MARKER_CUBE, float(obstacle.yaw)
            scale = Vector3(x=float(obstacle.length), y=float(obstacle.width), z=OBSTACLE_HEIGHT)
        else:
            raise TypeError(f"not a circle or a box: {obstacle!r}")
        if robot_xy is None:
            color = UNKNOWN_COLOR
        else:
            near = surface_distance(obstacle, *robot_xy) <= NEAR_DISTANCE
            color = NEAR_COLOR if near else FAR_COLOR
        position = Point(x=float(obstacle.x), y=float(obstacle.y), z=OBSTACLE_HEIGHT / 2)
        markers.append(
            Marker(
                header=header,
                ns=OBSTACLE_NAMESPACE,
                id=index,
                type=kind,
                action=MARKER_ADD,
                pose=Pose(position=position, orientation=ros.yaw_to_quaternion(yaw)),
                scale=scale,
                color=color,
            )
        )
    return MarkerArray(markers=markers)


def odom_transform(odometry: Odometry) -> TFMessage:
    """Odometry -> ``/tf``'s ``odom -> base_link`` (planar: z = 0, rotation about z only)."""
    return TFMessage(
        transforms=[
            TransformStamped(
                header=_header(odometry.stamp, ODOM_FRAME),
                child_frame_id=BASE_FRAME,
                transform=Transform(
                    translation=Vector3(x=float(odometry.x), y=float(odometry.y)),
                    rotation=ros.yaw_to_quaternion(float(odometry.yaw)),
                ),
            )
        ]
    )


def lookahead_path(points: Iterable[Sequence[float]], stamp: float) -> schemas.Path:
    """(x, y) points [m] in ``odom`` -> ``nav_msgs/Path`` (identity orientations, z = 0)."""
    header = _header(stamp, ODOM_FRAME)
    poses = [
        PoseStamped(header=header, pose=Pose(position=Point(x=float(p[0]), y=float(p[1]))))
        for p in points
    ]
    return schemas.Path(header=header, poses=poses)


def event_json(event: Mapping[str, Any] | Any) -> str:
    """A mode change (a mapping, or a dataclass such as ``twin.modes.Transition``) -> JSON.

    Values JSON cannot hold (enums, paths) are written as ``str(value)``.
    """
    if dataclasses.is_dataclass(event) and not isinstance(event, type):
        event = dataclasses.asdict(event)
    return json.dumps(dict(event), default=str)


# --------------------------------------------------------------------------------------------
# Writing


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


# --------------------------------------------------------------------------------------------
# Reading


def complete_length(stream: io.BufferedIOBase | io.RawIOBase | Any) -> int:
    """Bytes at the start of an MCAP file that hold only whole records (all of a complete file).

    Walks the record framing (1-byte opcode, 8-byte length) from the magic on and stops before a
    record that runs past the end of the file; after the footer it counts the closing magic.
    0 for a file shorter than the magic; ``InvalidMagic`` for a file that is not MCAP.
    """
    size = stream.seek(0, io.SEEK_END)
    stream.seek(0)
    magic = stream.read(len(MCAP_MAGIC))
    if len(magic) < len(MCAP_MAGIC):
        return 0
    if magic != MCAP_MAGIC:
        raise InvalidMagic(tuple(magic))
    position = len(MCAP_MAGIC)
    while position + _RECORD_HEAD.size <= size:
        stream.seek(position)
        opcode, length = _RECORD_HEAD.unpack(stream.read(_RECORD_HEAD.size))
        end = position + _RECORD_HEAD.size + length
        if end > size:
            break
        position = end
        if opcode == Opcode.FOOTER:
            stream.seek(position)
            if stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
                position += len(MCAP_MAGIC)
            break
    return position


class _Prefix(io.RawIOBase):
    """The first ``end`` bytes of a binary file, read front to back."""

    def __init__(self, stream: Any, end: int):
        self._stream = stream
        self._left = end
        stream.seek(0)

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        count = min(len(buffer), self._left)
        if count <= 0:
            return 0
        data = self._stream.read(count)
        buffer[: len(data)] = data
        self._left -= len(data)
        return len(data)


def read_raw(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """The (schema, channel, message) records of an MCAP file, in file order.

    Reads complete and cut files alike: it stops before the first incomplete record, so a file
    from a killed run yields every message that was fully written. ``topics`` filters.
    """
    with open(path, "rb") as stream:
        end = complete_length(stream)
        if end == 0:
            return
        prefix = io.BufferedReader(_Prefix(stream, end))
        reader = NonSeekingReader(prefix)
        wanted = None if topics is None else list(topics)
        try:
            yield from reader.iter_messages(topics=wanted, log_time_order=False)
        except EndOfFile:
            return  # a cut file: the whole records ended where the footer would have been


def read_log(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time [ns], decoded message) for each message of an MCAP file, in file order.

    Messages are decoded by ``mcap_ros2`` from the file's own ``ros2msg`` schemas (attribute
    access, as in ROS: ``msg.header.stamp.sec``, ``msg.ranges``). Cut files are read up to the
    last whole record (see ``read_raw``). File order is the order they were logged.
    """
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[int, Callable[[bytes], Any]] = {}
    for schema, channel, message in read_raw(path, topics):
        decoder = decoders.get(channel.id)
        if decoder is None:
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise ValueError(f"{channel.topic}: not a ROS 2 CDR channel")
            decoders[channel.id] = decoder
        yield channel.topic, message.log_time, decoder(message.data)


def repair_log(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str],
    *,
    chunk_size: int = 1024 * 1024,
) -> int:
    """Rewrite ``source`` (cut or complete) as a complete, chunked, indexed MCAP at ``target``.

    For a killed run's log: the result has a summary and footer, so ``make_reader`` and
    Foxglove read it by index (and past Foxglove's 1 GB limit for unindexed files). Returns the
    number of messages copied.
    """
    copied = 0
    with open(target, "wb") as out:
        writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile=Profile.ROS2, library=f"twinnav {__version__} (repaired)")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in read_raw(source):
            if channel.id not in channel_ids:
                schema_id = 0
                if schema is not None:
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = writer.register_schema(
                            name=schema.name, encoding=schema.encoding, data=schema.data
                        )
                    schema_id = schema_ids[schema.id]
                channel_ids[channel.id] = writer.register_channel(
                    topic=channel.topic,
                    message_encoding=channel.message_encoding,
                    schema_id=schema_id,
                    metadata=dict(channel.metadata),
                )
            writer.add_message(
                channel_id=channel_ids[channel.id],
                log_time=message.log_time,
                data=message.data,
                publish_time=message.publish_time,
                sequence=message.sequence,
            )
            copied += 1
        writer.finish()
    return copied
