"""The ROS 2 link over real Cyclone DDS on the loopback interface: no mocks.

The whole module runs on one DDS domain derived from the pid, with a loopback-only Cyclone
configuration put in ``CYCLONEDDS_URI`` before the first participant exists; every test uses its
own ROS namespace, so entities of different tests never match. Child processes get the same
configuration through their environment.
"""

import dataclasses
import json
import logging
import math
import os
import queue
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from twinnav.robots.base import Odometry, Robot, Scan

pytest.importorskip("cyclonedds")  # the ros2 extra

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from twinnav.robots.ros2 import messages as m  # noqa: E402
from twinnav.robots.ros2.bench import bench_latency  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    DEFAULT_QOS,
    Ros2Config,
    dds_topic,
    domain_id_for_process,
)
from twinnav.robots.ros2.link import (  # noqa: E402
    DropLog,
    RobotServer,
    Ros2Robot,
    clamp_velocity,
)

DOMAIN = domain_id_for_process()
TIMEOUT = 5.0  # [s] generous bound for anything that should take milliseconds


# -- fixtures and helpers --------------------------------------------------------------------


@pytest.fixture
def config(dds_uri, request):
    namespace = "/t_" + re.sub(r"\W", "_", request.node.name)[:60]
    return Ros2Config(namespace=namespace, domain_id=DOMAIN)


@pytest.fixture
def participant(dds_uri):
    return DomainParticipant(DOMAIN)


def wait_for(predicate, timeout=TIMEOUT, poll=0.005):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for a condition")
        time.sleep(poll)


class Child:
    """A Python subprocess on the same loopback DDS setup, talking JSON lines on stdout."""

    def __init__(self, code: str, dds_uri: str) -> None:
        env = dict(os.environ, CYCLONEDDS_URI=dds_uri)
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(json.loads(line))

    def next(self, timeout=TIMEOUT):
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"child said nothing: {self.proc.stderr.read()}") from None

    def finish(self) -> int:
        self.proc.stdin.close()
        try:
            return self.proc.wait(timeout=TIMEOUT)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def filled(cls, seed: int = 1):
    """An instance of message struct ``cls`` with every field set to a non-default value.

    Floats are multiples of 1/4 (exact in float32 too); sequences hold NaN and infinities.
    """
    msg = cls()
    for f in dataclasses.fields(msg):
        value = getattr(msg, f.name)
        seed += 1
        if isinstance(value, IdlStruct):
            value = filled(type(value), seed)
        elif isinstance(value, str):
            value = f"frame_{seed}"
        elif isinstance(value, int):
            value = 1000 + seed
        elif isinstance(value, float):
            value = seed * 0.25
        elif isinstance(value, list):
            value = [0.5 * i + seed for i in range(len(value))] or [1.5, math.nan, math.inf, -2.0]
        setattr(msg, f.name, value)
    return msg


def same(a, b) -> bool:
    """Equality of message structs, NaN equal to NaN: their CDR bytes agree."""
    return a.serialize() == b.serialize()


class Body:
    """A stand-in robot: a fixed scan with no-return beams, a pose, and a log of commands."""

    def __init__(self, clock=time.time, beams=181) -> None:
        self.clock = clock
        self.angles = np.linspace(-math.pi / 2, math.pi / 2, beams)
        self.ranges = np.linspace(0.5, 9.5, beams)
        self.ranges[[0, 7, 8]] = [math.nan, math.inf, -math.inf]
        self.applied: list[tuple[float, float, float]] = []  # (monotonic time [s], v, omega)

    def scan(self) -> Scan:
        return Scan(stamp=self.clock(), angles=self.angles, ranges=self.ranges, range_max=10.0)

    def odometry(self) -> Odometry:
        return Odometry(stamp=self.clock(), x=1.25, y=-0.5, yaw=0.75, v=0.25, omega=-0.125)

    def apply_velocity(self, v: float, omega: float) -> None:
        self.applied.append((time.monotonic(), v, omega))


# -- pieces without a peer -------------------------------------------------------------------


def test_clamp_velocity():
    assert clamp_velocity(2.0, -3.0, 1.0, 1.0) == (1.0, -1.0)
    assert clamp_velocity(-0.5, 0.25, 1.0, 1.0) == (-0.5, 0.25)
    with pytest.raises(ValueError):
        clamp_velocity(math.inf, 0.0, 1.0, 1.0)


def test_drop_log_is_rate_limited(caplog):
    log = logging.getLogger("twinnav.test.droplog")
    drops = DropLog(log, interval_s=0.05)
    with caplog.at_level(logging.WARNING, logger=log.name):
        for _ in range(3):
            drops.drop("scan/oversized")
        drops.drop("odom/bad_stamp")
        assert len(caplog.records) == 2  # one line per kind
        time.sleep(0.06)
        drops.drop("scan/oversized")
    assert len(caplog.records) == 3
    assert "dropped 3 message(s) [scan/oversized], 4 in total" in caplog.records[-1].getMessage()
    assert drops.snapshot() == {"scan/oversized": 4, "odom/bad_stamp": 1}


def test_server_publishes_on_schedule(config):
    taken = {"scan": 0, "odom": 0}

    def count(kind, value):
        taken[kind] += 1
        return value

    body = Body()
    server = RobotServer.from_callables(
        config,
        scan=lambda: count("scan", body.scan()),
        odometry=lambda: count("odom", body.odometry()),
        apply_velocity=body.apply_velocity,
        scan_rate_hz=10,
        odom_rate_hz=40,
    )
    with server:
        now = 200.0
        for _ in range(11):  # 0.0 .. 1.0 s in 0.1 s steps: 11 scans, 11 odometries
            server.spin_once(now)
            now += 0.1 - 1e-9  # a stepped clock a hair behind the deadlines, as rounding makes it
        assert taken == {"scan": 11, "odom": 11}  # odometry cannot outpace the caller's steps
        server.spin_once(250.0)  # after a long pause: one of each, no burst to catch up
        assert taken == {"scan": 12, "odom": 12}
        server.spin_once(250.01)
        assert taken == {"scan": 12, "odom": 12}
    assert body.applied[-1][1:] == (0.0, 0.0)  # close() leaves the body stopped


# -- raw message round trips -------------------------------------------------------------------

TYPES = list(m.ROS_TYPE_NAMES)


def test_every_message_type_round_trips_in_process(participant, config):
    pairs = []
    for cls in TYPES:
        topic = Topic(participant, dds_topic(f"{config.namespace}/{cls.__name__}"), cls)
        reader = DataReader(participant, topic, qos=DEFAULT_QOS.to_dds())
        writer = DataWriter(participant, topic, qos=DEFAULT_QOS.to_dds(writer=True))
        pairs.append((cls, reader, writer))
    for cls, reader, writer in pairs:
        sent = filled(cls)
        writer.write(sent)
        received = []
        wait_for(lambda r=reader, out=received: out.extend(r.take(N=1)) or out)
        assert same(received[0], sent), cls.__name__


ECHO_CHILD = """
import json, sys
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.core import WaitSet, ReadCondition, SampleState, ViewState, InstanceState
from twinnav.robots.ros2 import messages as m
from twinnav.robots.ros2.config import DEFAULT_QOS, dds_topic

domain, namespace = DOMAIN, NAMESPACE
p = DomainParticipant(domain)
ws = WaitSet(p)
routes = []
for cls in m.ROS_TYPE_NAMES:
    t_in = Topic(p, dds_topic(f"{namespace}/{cls.__name__}"), cls)
    t_out = Topic(p, dds_topic(f"{namespace}/{cls.__name__}_echo"), cls)
    reader = DataReader(p, t_in, qos=DEFAULT_QOS.to_dds())
    ws.attach(ReadCondition(reader, SampleState.NotRead | ViewState.Any | InstanceState.Any))
    routes.append((reader, DataWriter(p, t_out, qos=DEFAULT_QOS.to_dds(writer=True))))
print(json.dumps("ready"), flush=True)
echoed = 0
while echoed < len(routes):
    ws.wait(10**9)
    for reader, writer in routes:
        for sample in reader.take(N=10):
            writer.write(sample)
            echoed += 1
for _, writer in routes:
    writer.wait_for_acks(10**9)
print(json.dumps(echoed), flush=True)
sys.stdin.read()
"""


def test_every_message_type_round_trips_across_processes(participant, config, dds_uri):
    code = ECHO_CHILD.replace("DOMAIN", str(DOMAIN)).replace("NAMESPACE", repr(config.namespace))
    child = Child(code, dds_uri)
    try:
        routes = []
        for cls in TYPES:
            name = f"{config.namespace}/{cls.__name__}"
            writer = DataWriter(
                participant,
                Topic(participant, dds_topic(name), cls),
                qos=DEFAULT_QOS.to_dds(writer=True),
            )
            reader = DataReader(
                participant,
                Topic(participant, dds_topic(name + "_echo"), cls),
                qos=DEFAULT_QOS.to_dds(),
            )
            routes.append((cls, writer, reader))
        assert child.next() == "ready"
        wait_for(
            lambda: all(w.get_publication_matched_status().current_count for _, w, _ in routes)
        )
        wait_for(lambda: all(r.get_subscription_matched_status().current_count for *_, r in routes))
        for seed, (cls, writer, _) in enumerate(routes):
            writer.write(filled(cls, seed))
        assert child.next() == len(TYPES)
        for seed, (cls, _, reader) in enumerate(routes):
            received = []
            wait_for(lambda r=reader, out=received: out.extend(r.take(N=1)) or out)
            assert same(received[0], filled(cls, seed)), cls.__name__
    finally:
        assert child.finish() == 0


# -- the link, both sides in one process ---------------------------------------------------------


@pytest.mark.parametrize("twist_stamped", [False, True], ids=["Twist", "TwistStamped"])
def test_link_in_process(config, twist_stamped):
    config = dataclasses.replace(config, twist_stamped=twist_stamped)
    body = Body()
    with RobotServer(config, body, scan_rate_hz=50, odom_rate_hz=50) as server:
        with Ros2Robot(config, max_linear=0.5, max_angular=0.8) as robot:
            assert isinstance(robot, Robot)
            assert robot.link_age() == math.inf  # nothing published yet
            server.start()
            assert robot.wait_connected(TIMEOUT)
            scan = robot.wait_for_scan(TIMEOUT)
            np.testing.assert_allclose(scan.angles, body.angles, atol=1e-6)
            np.testing.assert_array_equal(scan.ranges, body.ranges.astype(np.float32))
            wait_for(lambda: robot.latest_odometry() is not None)
            odom = robot.latest_odometry()
            assert (odom.x, odom.y, odom.v, odom.omega) == (1.25, -0.5, 0.25, -0.125)
            assert odom.yaw == pytest.approx(0.75)
            assert robot.link_age() < 1.0
            assert abs(robot.now() - time.time()) < 1.0

            robot.send_velocity(2.0, -3.0)  # clamped by the twin side's limits
            wait_for(lambda: body.applied)
            assert body.applied[-1][1:] == (0.5, -0.8)
            robot.send_velocity(math.nan, 0.3)  # no safe clamp: zero goes out instead
            wait_for(lambda: body.applied[-1][1:] == (0.0, 0.0))
            assert robot.drop_counts == {"cmd_vel/non_finite": 1}
            robot.send_velocity(0.25, 0.5)
            wait_for(lambda: body.applied[-1][1:] == (0.25, 0.5))
            robot.stop()
            wait_for(lambda: body.applied[-1][1:] == (0.0, 0.0))
            assert server.last_command == (0.0, 0.0)
        assert server.drop_counts == {}


def test_close_is_idempotent_and_final(config):
    robot = Ros2Robot(config)
    robot.close()
    robot.close()
    robot.stop()  # the safety path never raises
    assert robot.wait_for_scan(0.01) is None
    with pytest.raises(RuntimeError):
        robot.send_velocity(0.1, 0.0)


# -- watchdog and stale commands ---------------------------------------------------------------


def test_watchdog_stops_body_after_timeout_spin_once(config):
    body = Body()
    server = RobotServer(config, body, scan_rate_hz=0, odom_rate_hz=0, cmd_timeout_s=0.5)
    with server, Ros2Robot(config) as robot:
        assert server.wait_connected(TIMEOUT)
        robot.send_velocity(0.4, 0.1)

        def applied() -> bool:
            server.spin_once(100.0)
            return bool(body.applied)

        wait_for(applied)
        assert body.applied[-1][1:] == (0.4, 0.1)
        server.spin_once(100.49)
        assert body.applied[-1][1:] == (0.4, 0.1) and server.watchdog_trips == 0
        server.spin_once(100.5)
        assert body.applied[-1][1:] == (0.0, 0.0) and server.watchdog_trips == 1
        server.spin_once(101.0)
        assert len(body.applied) == 2  # zero applied once per trip, not every turn


def test_watchdog_stops_body_within_timeout_threaded(config):
    body = Body()
    server = RobotServer(config, body, scan_rate_hz=20, odom_rate_hz=50, cmd_timeout_s=0.5)
    with server.start(), Ros2Robot(config) as robot:
        assert robot.wait_connected(TIMEOUT)
        for _ in range(6):  # 20 Hz for 0.3 s, then silence
            robot.send_velocity(0.5, 0.0)
            time.sleep(0.05)
        wait_for(lambda: body.applied and body.applied[-1][1:] == (0.0, 0.0), timeout=2.0)
        moving = [t for t, v, _ in body.applied if v != 0.0]
        stops = [t for t, v, _ in body.applied if v == 0.0]
        assert len(stops) == 1 and server.watchdog_trips == 1  # no false stop while commanded
        delay = stops[0] - moving[-1]  # last command received -> body stopped [s]
        assert 0.45 <= delay <= 0.5 + 0.05, delay


def test_stale_stamped_commands_are_dropped(config):
    config = dataclasses.replace(config, twist_stamped=True)
    now = 1_000.0  # [s] the robot's clock, shared by both sides
    body = Body(clock=lambda: now)
    server = RobotServer(config, body, scan_rate_hz=0, odom_rate_hz=0, clock=lambda: now)
    with server, Ros2Robot(config, clock=lambda: now) as robot:
        assert server.wait_connected(TIMEOUT)
        robot.send_velocity(0.3, 0.0, stamp=now - 0.6)  # older than the 0.5 s timeout
        wait_for(lambda: server.spin_once() or server.drop_counts)
        assert server.drop_counts == {"cmd_vel/stale_command": 1}
        assert body.applied == []
        robot.send_velocity(0.2, 0.1)  # stamped now
        wait_for(lambda: server.spin_once() or body.applied)
        assert body.applied[-1][1:] == (0.2, 0.1)


# -- malformed and out-of-order input --------------------------------------------------------------


def test_malformed_and_out_of_order_messages_are_dropped(participant, config, caplog):
    scan_writer = DataWriter(
        participant,
        Topic(participant, dds_topic(config.scan), m.LaserScan),
        qos=config.scan_qos.to_dds(writer=True),
    )
    odom_writer = DataWriter(
        participant,
        Topic(participant, dds_topic(config.odom), m.OdometryMsg),
        qos=config.odom_qos.to_dds(writer=True),
    )
    body = Body()
    good_scan = m.scan_to_msg(dataclasses.replace(body.scan(), stamp=50.0))
    good_odom = m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=50.0))

    def scan_variant(stamp=50.0, **changes):
        msg = m.LaserScan.deserialize(good_scan.serialize())
        changes.setdefault("header", m.Header(m.stamp_to_time(stamp)))
        return dataclasses.replace(msg, **changes)

    def odom_variant(stamp=50.0, x=1.0):
        return m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=stamp, x=x))

    bad = [
        (scan_writer, "scan/beam_count_mismatch", scan_variant(ranges=good_scan.ranges[:100])),
        (scan_writer, "scan/oversized", scan_variant(ranges=[1.0] * 5000, angle_increment=1e-3)),
        (scan_writer, "scan/bad_geometry", scan_variant(range_min=math.nan)),
        (scan_writer, "scan/bad_stamp", scan_variant(header=m.Header(m.Time(5, 2 * 10**9)))),
        (scan_writer, "scan/out_of_order", scan_variant(stamp=49.0)),
        (odom_writer, "odom/non_finite_pose", odom_variant(x=math.nan)),
        (odom_writer, "odom/out_of_order", odom_variant(stamp=49.0)),
    ]
    with caplog.at_level(logging.WARNING), Ros2Robot(config, max_beams=4096) as robot:
        wait_for(lambda: scan_writer.get_publication_matched_status().current_count > 0)
        wait_for(lambda: odom_writer.get_publication_matched_status().current_count > 0)
        scan_writer.write(good_scan)
        odom_writer.write(good_odom)
        wait_for(lambda: robot.latest_scan() is not None and robot.latest_odometry() is not None)
        for repeat in range(3):
            for writer, kind, msg in bad:
                writer.write(msg)
                wait_for(lambda k=kind, n=repeat + 1: robot.drop_counts.get(k) == n)
        assert robot.drop_counts == {kind: 3 for _, kind, _ in bad}
        assert robot.latest_scan().stamp == 50.0 and robot.latest_odometry().x == 1.25
        # Still receiving: newer good messages are taken, NaN/inf ranges and all.
        scan_writer.write(scan_variant(stamp=51.0))
        odom_writer.write(odom_variant(stamp=51.0, x=2.0))
        wait_for(lambda: robot.latest_scan().stamp == 51.0 and robot.latest_odometry().x == 2.0)
        ranges = robot.latest_scan().ranges
        assert np.isnan(ranges[0]) and ranges[7] == math.inf and ranges[8] == -math.inf
    lines = [r for r in caplog.records if r.name == "twinnav.robots.ros2.link"]
    for _, kind, _ in bad:  # one log line per kind, although each kind came three times
        assert sum(f"[{kind}]" in r.getMessage() for r in lines) == 1, kind


def test_a_new_publishers_first_message_is_taken_even_if_stamped_earlier(config, caplog):
    """A restarted robot: its odometry starts over (stamps and pose); the twin must see it."""
    body = Body()

    def odom_writer(participant):
        topic = Topic(participant, dds_topic(config.odom), m.OdometryMsg)
        return DataWriter(participant, topic, qos=config.odom_qos.to_dds(writer=True))

    first, second = DomainParticipant(DOMAIN), DomainParticipant(DOMAIN)
    with caplog.at_level(logging.WARNING), Ros2Robot(config) as robot:
        old = odom_writer(first)
        wait_for(lambda: old.get_publication_matched_status().current_count > 0)
        old.write(m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=100.0, x=4.5)))
        wait_for(lambda: robot.latest_odometry() is not None)
        old.write(m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=99.0, x=4.4)))
        wait_for(lambda: robot.drop_counts.get("odom/out_of_order") == 1)  # same publisher
        assert robot.publisher_changes == {"scan": 0, "odom": 0}
        first.__del__()  # the robot process dies ...
        new = odom_writer(second)  # ... and a new one starts, its clock behind, its pose at 0
        wait_for(lambda: new.get_publication_matched_status().current_count > 0)
        new.write(m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=10.0, x=0.0)))
        wait_for(lambda: robot.latest_odometry().x == 0.0)
        assert robot.latest_odometry().stamp == 10.0
        assert robot.publisher_changes == {"scan": 0, "odom": 1}
        assert robot.drop_counts == {"odom/out_of_order": 1}
        new.write(m.odometry_to_msg(dataclasses.replace(body.odometry(), stamp=9.0, x=0.1)))
        wait_for(lambda: robot.drop_counts.get("odom/out_of_order") == 2)  # ordered again
    second.__del__()
    assert sum("new publisher" in r.getMessage() for r in caplog.records) == 1


# -- the link across two processes -------------------------------------------------------------

SERVER_CHILD = """
import json, math, sys, time
import numpy as np
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2.config import Ros2Config
from twinnav.robots.ros2.link import RobotServer

angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
ranges = np.full(360, 4.0)
ranges[[0, 90, 180]] = [math.nan, math.inf, -math.inf]

def apply_velocity(v, omega):
    print(json.dumps([v, omega]), flush=True)

config = Ros2Config(namespace=NAMESPACE, domain_id=DOMAIN, twist_stamped=True)
server = RobotServer.from_callables(
    config,
    scan=lambda: Scan(stamp=time.time(), angles=angles, ranges=ranges, range_max=8.0),
    odometry=lambda: Odometry(time.time(), 3.0, 4.0, -1.0, 0.5, 0.25),
    apply_velocity=apply_velocity,
    scan_rate_hz=20,
)
with server.start():
    print(json.dumps("ready"), flush=True)
    sys.stdin.read()
"""


def test_link_across_processes(config, dds_uri):
    code = SERVER_CHILD.replace("NAMESPACE", repr(config.namespace)).replace("DOMAIN", str(DOMAIN))
    child = Child(code, dds_uri)
    try:
        config = dataclasses.replace(config, twist_stamped=True)
        with Ros2Robot(config) as robot:
            assert child.next() == "ready"
            assert robot.wait_connected(TIMEOUT)
            scan = robot.wait_for_scan(TIMEOUT)
            assert scan.ranges.shape == (360,) and scan.range_max == 8.0
            assert np.isnan(scan.ranges[0]) and scan.ranges[90] == math.inf
            assert scan.ranges[180] == -math.inf and scan.ranges[1] == 4.0
            wait_for(lambda: robot.latest_odometry() is not None)
            odom = robot.latest_odometry()
            assert (odom.x, odom.y, odom.v, odom.omega) == (3.0, 4.0, 0.5, 0.25)
            assert odom.yaw == pytest.approx(-1.0)
            robot.send_velocity(0.75, -0.5)
            assert child.next() == [0.75, -0.5]
        assert child.next() == [0.0, 0.0]  # close() sends a final zero
    finally:
        assert child.finish() == 0


def test_bench_latency_smoke(dds_uri):
    result = bench_latency(n=20, beams=360, rate_hz=50)
    assert result["answered"] == 20
    assert 0 < result["latency_p50_ms"] <= result["latency_p99_ms"] < 500
