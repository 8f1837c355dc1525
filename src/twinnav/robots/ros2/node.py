"""What both sides of the ROS 2 link share: one DDS participant (``Node``), drop counting, limits.

``Node`` owns a ``DomainParticipant`` and a WaitSet that wakes on new data or a guard; ``drain``
takes samples one at a time so that an undecodable one loses only itself. ``DropLog`` counts
dropped messages per kind and logs the first of a kind, then at most one line per interval.

A ``Node`` is a ROS 2 node to ROS's tools, as rmw_cyclonedds makes one: its participant carries
``enclave=/;`` in USER_DATA, and it publishes a ``ParticipantEntitiesInfo`` on
``ros_discovery_info`` (no ``rt/`` prefix; reliable, transient local, keep last 1) naming the node
(its name, the robot's namespace) with the GUIDs of its readers and writers, rewritten whenever it
makes one. So ``ros2 node list`` and ``ros2 topic info -v`` show it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

from cyclonedds.core import (
    GuardCondition,
    InstanceState,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from twinnav.robots.ros2.config import LATCHED_QOS, QosProfile, Ros2Config, dds_topic
from twinnav.robots.ros2.stack_messages import discovery_types, gid_bytes

logger = logging.getLogger("twinnav.robots.ros2.link")

DEFAULT_MAX_LINEAR = 1.0  # [m/s] A200 diff-drive controller limit
DEFAULT_MAX_ANGULAR = 1.0  # [rad/s] A200 diff-drive controller limit
DEFAULT_CMD_TIMEOUT = 0.5  # [s] A200 twist_mux / cmd_vel_timeout
DEFAULT_LOG_INTERVAL = 10.0  # [s] between repeated log lines of one drop kind
# Samples taken from one reader per wake-up; the rest wait for the next (bounds one loop turn).
MAX_TAKES_PER_WAKE = 64
# Longest a background thread sleeps without re-checking its deadlines [s].
MAX_IDLE_WAIT = 0.05
# How long close() waits for a final zero command to be acknowledged [s].
CLOSE_ACK_TIMEOUT = 0.2
# Slack [s] when comparing a caller-stepped clock with a deadline: 0.1 + 0.1 + 0.1 != 0.3.
SCHEDULE_SLACK = 1e-6
NEW_DATA = SampleState.NotRead | ViewState.Any | InstanceState.Any
DISCOVERY_TOPIC = "ros_discovery_info"  # rmw's graph topic: a DDS name, no "rt/" prefix
ENCLAVE_USER_DATA = b"enclave=/;"  # rmw adds a remote participant to its graph only with this


def clamp_velocity(
    v: float, omega: float, max_linear: float, max_angular: float
) -> tuple[float, float]:
    """Clamp v to [-max_linear, max_linear] [m/s] and omega to [-max_angular, max_angular] [rad/s].

    Raises ``ValueError`` for a non-finite input: there is no safe way to clamp NaN.
    """
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise ValueError(f"velocity must be finite, got v={v!r}, omega={omega!r}")
    return (
        min(max(float(v), -max_linear), max_linear),
        min(max(float(omega), -max_angular), max_angular),
    )


class DropLog:
    """Counts dropped messages per kind; logs the first of a kind, then one line per interval.

    ``interval_s`` [s] is measured on the monotonic clock.
    """

    def __init__(self, log: logging.Logger, interval_s: float = DEFAULT_LOG_INTERVAL) -> None:
        self._log = log
        self._interval = interval_s
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self._logged_at: dict[str, float] = {}
        self._logged_count: dict[str, int] = {}

    def drop(self, kind: str, detail: str = "") -> None:
        """Count one drop of ``kind``; log it if this kind was not logged within the interval."""
        now = time.monotonic()
        with self._lock:
            count = self.counts.get(kind, 0) + 1
            self.counts[kind] = count
            last = self._logged_at.get(kind)
            if last is not None and now - last < self._interval:
                return
            since = count - self._logged_count.get(kind, 0)
            self._logged_at[kind] = now
            self._logged_count[kind] = count
        suffix = f": {detail}" if detail else ""
        self._log.warning("dropped %d message(s) [%s], %d in total%s", since, kind, count, suffix)

    def snapshot(self) -> dict[str, int]:
        """A copy of the counts by kind."""
        with self._lock:
            return dict(self.counts)


class Node:
    """One DomainParticipant with a wake-up WaitSet, shared by both sides of the link."""

    def __init__(self, config: Ros2Config, drops: DropLog, name: str = "twinnav") -> None:
        self.drops = drops
        self.name = name
        self.namespace = config.namespace.rstrip("/") or "/"
        self._distro = config.distro
        self.participant = DomainParticipant(
            config.domain_id, qos=Qos(Policy.Userdata(ENCLAVE_USER_DATA))
        )
        self.waitset = WaitSet(self.participant)
        self.guard = GuardCondition(self.participant)
        self.waitset.attach(self.guard)
        self._conditions: list[ReadCondition] = []
        self._topics: dict[str, Topic] = {}
        self._reader_guids: list[bytes] = []
        self._writer_guids: list[bytes] = []
        self._info_lock = threading.Lock()
        info_type = discovery_types(self._distro)[2]
        info_topic = Topic(self.participant, DISCOVERY_TOPIC, info_type)
        self._info_writer = DataWriter(
            self.participant, info_topic, qos=LATCHED_QOS.to_dds(writer=True)
        )
        self._publish_info()

    def _topic(self, ros_topic: str, data_type: type) -> Topic:
        name = dds_topic(ros_topic)
        if name not in self._topics:  # one Topic per name and participant
            self._topics[name] = Topic(self.participant, name, data_type)
        return self._topics[name]

    def reader(self, ros_topic: str, data_type: type, qos: QosProfile) -> DataReader:
        reader = DataReader(self.participant, self._topic(ros_topic, data_type), qos=qos.to_dds())
        condition = ReadCondition(reader, NEW_DATA)
        self.waitset.attach(condition)
        self._conditions.append(condition)
        self._announce(self._reader_guids, reader)
        return reader

    def writer(self, ros_topic: str, data_type: type, qos: QosProfile) -> DataWriter:
        topic = self._topic(ros_topic, data_type)
        writer = DataWriter(self.participant, topic, qos=qos.to_dds(writer=True))
        self._announce(self._writer_guids, writer)
        return writer

    def _announce(self, guids: list[bytes], entity) -> None:
        with self._info_lock:
            guids.append(entity.guid.bytes)
        self._publish_info()

    def discovery_info(self):
        """This participant's ``ParticipantEntitiesInfo``: its one node and that node's GUIDs."""
        gid, node_info, info = discovery_types(self._distro)
        with self._info_lock:
            readers, writers = list(self._reader_guids), list(self._writer_guids)
        return info(
            gid=gid(data=gid_bytes(self.participant.guid.bytes, self._distro)),
            node_entities_info_seq=[
                node_info(
                    node_namespace=self.namespace, node_name=self.name,
                    reader_gid_seq=[gid(data=gid_bytes(g, self._distro)) for g in readers],
                    writer_gid_seq=[gid(data=gid_bytes(g, self._distro)) for g in writers],
                )
            ],
        )  # fmt: skip

    def _publish_info(self) -> None:
        self._info_writer.write(self.discovery_info())

    def wait(self, timeout_s: float) -> None:
        """Sleep until data arrives, the guard is set, or ``timeout_s`` [s] passes."""
        if timeout_s > 0:
            self.waitset.wait(duration(seconds=timeout_s))

    def drain(self, reader: DataReader, stream: str, handle: Callable[[object], None]) -> None:
        """Take the waiting samples one by one, so that an undecodable one loses only itself."""
        for _ in range(MAX_TAKES_PER_WAKE):
            try:
                samples = reader.take(N=1)
            except Exception as exc:  # the sample was taken, then failed to deserialize
                self.drops.drop(f"{stream}/undecodable", repr(exc))
                continue
            if not samples:
                return
            sample = samples[0]
            if isinstance(sample, InvalidSample):  # writer gone or instance disposed: no data
                continue
            try:
                handle(sample)
            except Exception as exc:  # a conversion bug must not kill the receive thread
                self.drops.drop(f"{stream}/handler_error", repr(exc))

    def close(self) -> None:
        """Delete the participant and, with it, every reader, writer and condition."""
        for condition in self._conditions:
            self.waitset.detach(condition)
        self.waitset.detach(self.guard)
        self._conditions.clear()
        self._topics.clear()
        participant = self.participant
        del self.participant, self.waitset, self.guard, self._info_writer
        participant.__del__()  # dds_delete now, recursively; Python's later __del__ is a no-op


def matched_subscriptions(writer: DataWriter) -> int:
    """How many readers this writer is matched with now."""
    return writer.get_publication_matched_status().current_count


def matched_publications(reader: DataReader) -> int:
    """How many writers this reader is matched with now."""
    return reader.get_subscription_matched_status().current_count


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
    """Poll ``predicate`` every ``poll_s`` [s] until it holds (True) or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)


_Node = Node  # the name before the split
