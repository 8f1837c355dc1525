"""MCAP run logs: real files read back by the mcap reader and decoded by two independent decoders.

rosbags' typestore (its own CDR code and .msg definitions) and mcap_ros2 (which decodes from the
schema text inside the file) both have to agree with what the twin logged. Killed runs are real:
a child process writes until it gets SIGKILL.
"""

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra
pytest.importorskip("mcap")  # the log extra
pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")  # the dev extra

from cyclonedds.idl import IdlStruct  # noqa: E402
from mcap.exceptions import EndOfFile, InvalidMagic  # noqa: E402
from mcap.reader import NonSeekingReader, make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from rosbags.typesys.store import Nodetype  # noqa: E402

from twinnav.robots.base import Odometry, Scan  # noqa: E402
from twinnav.robots.ros2 import messages as ros  # noqa: E402
from twinnav.runlog import RunLog, read_log, read_raw, repair_log  # noqa: E402
from twinnav.runlog import mcap_log as ml  # noqa: E402
from twinnav.runlog import schemas as s  # noqa: E402
from twinnav.sim.scenario import Box, Circle  # noqa: E402
from twinnav.twin.modes import Mode, Transition  # noqa: E402

CHILD = Path(__file__).with_name("writer_child.py")
CHILD_MESSAGES_PER_CYCLE = 7
STORES = [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY]
JAZZY = get_typestore(Stores.ROS2_JAZZY)

BEAMS = 36
CYCLES = 8
CYCLE = 0.1  # [s]
START = 1_700_000_000.25  # [s] a Unix-like stamp, as a real robot's clock gives


@pytest.fixture(scope="module", params=STORES, ids=lambda store: store.name)
def typestore(request):
    return get_typestore(request.param)


# -- the new structs against rosbags' definitions and CDR -------------------------------------

NEW_STRUCTS = [
    s.Duration,
    s.String,
    s.ColorRGBA,
    s.PoseStamped,
    s.Transform,
    s.TransformStamped,
    s.TFMessage,
    s.Path,
    s.CompressedImage,
    s.UVCoordinate,
    s.MeshFile,
    s.Marker,
    s.MarkerArray,
]


def to_rosbags(msg: IdlStruct, store):
    """The rosbags object of the same ROS type and field values, built field by field."""
    typename = s.ROS_TYPE_NAMES[type(msg)]
    values = {}
    for name, (nodetype, spec) in store.fielddefs[typename][1]:
        value = getattr(msg, name)
        if nodetype in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            (element_kind, element), _ = spec
            if element_kind == Nodetype.BASE:
                values[name] = np.array(value, dtype=np.dtype(element[0]))
            else:
                values[name] = [to_rosbags(item, store) for item in value]
        elif isinstance(value, IdlStruct):
            values[name] = to_rosbags(value, store)
        else:
            values[name] = value
    return store.types[typename](**values)


def sample_marker() -> s.Marker:
    """A marker with every field non-default; odd-length strings and byte blobs test alignment."""
    header = ros.Header(stamp=ros.Time(sec=1_700_000_001, nanosec=5), frame_id="odo")
    return s.Marker(
        header=header,
        ns="abc",
        id=-7,
        type=s.MARKER_CYLINDER,
        action=s.MARKER_ADD,
        pose=ros.Pose(ros.Point(1.0, -2.0, 0.25), ros.yaw_to_quaternion(0.3)),
        scale=ros.Vector3(1.0, 2.0, 3.0),
        color=s.ColorRGBA(0.25, 0.5, 0.75, 1.0),
        lifetime=s.Duration(sec=2, nanosec=500),
        frame_locked=True,
        points=[ros.Point(1.0, 2.0, 3.0), ros.Point(-1.0, 0.5, 0.0)],
        colors=[s.ColorRGBA(1.0, 0.0, 0.0, 0.5)],
        texture_resource="t",
        texture=s.CompressedImage(header=header, format="png", data=[1, 2, 3]),
        uv_coordinates=[s.UVCoordinate(0.5, 0.25)],
        text="hello",
        mesh_resource="m://x",
        mesh_file=s.MeshFile(filename="a.dae", data=[9, 8, 7, 6, 5]),
        mesh_use_embedded_materials=True,
    )


def samples() -> list[IdlStruct]:
    header = ros.Header(stamp=ros.Time(sec=12, nanosec=345), frame_id="odom")
    pose = ros.Pose(ros.Point(1.5, -0.5, 0.0), ros.yaw_to_quaternion(-1.0))
    transform = s.TransformStamped(
        header=header,
        child_frame_id="base_link",
        transform=s.Transform(ros.Vector3(1.0, 2.0, 0.0), ros.yaw_to_quaternion(0.5)),
    )
    return [
        s.Duration(sec=-3, nanosec=7),
        s.String(data="HALTED"),
        s.ColorRGBA(0.1, 0.2, 0.3, 0.4),
        s.PoseStamped(header=header, pose=pose),
        transform.transform,
        transform,
        s.TFMessage(transforms=[transform, transform]),
        s.Path(header=header, poses=[s.PoseStamped(header, pose), s.PoseStamped(header, pose)]),
        sample_marker().texture,
        s.UVCoordinate(0.125, 0.875),
        sample_marker().mesh_file,
        sample_marker(),
        s.MarkerArray(markers=[sample_marker(), s.Marker(ns="odd", action=s.MARKER_DELETEALL)]),
    ]


@pytest.mark.parametrize("cls", NEW_STRUCTS, ids=lambda cls: cls.__name__)
def test_fields_match_ros_definitions(cls, typestore):
    ros_fields = [name for name, _ in typestore.fielddefs[s.ROS_TYPE_NAMES[cls]][1]]
    assert [f.name for f in dataclasses.fields(cls)] == ros_fields


@pytest.mark.parametrize("sample", samples(), ids=lambda msg: type(msg).__name__)
def test_cdr_bytes_identical_to_rosbags(sample, typestore):
    typename = s.ROS_TYPE_NAMES[type(sample)]
    theirs = bytes(typestore.serialize_cdr(to_rosbags(sample, typestore), typename))
    assert sample.serialize() == theirs
    assert type(sample).deserialize(theirs).serialize() == theirs  # float32 fields: compare bytes


@pytest.mark.parametrize("type_name", sorted(set(ml.TOPIC_TYPES.values())))
def test_schema_text_is_the_concatenated_ros2msg(type_name, typestore):
    """Jazzy's text exactly; Humble's Marker lacks only the ARROW_STRIP constant."""
    theirs = typestore.generate_msgdef(type_name, ros_version=2)[0]
    ours = s.schema_text(type_name)
    marker_constants = [
        name for name, _, _ in typestore.fielddefs["visualization_msgs/msg/Marker"][0]
    ]
    if "ARROW_STRIP" not in marker_constants:
        ours = ours.replace("int32 ARROW_STRIP=12\n", "")
    assert ours.strip() == theirs.strip()


# -- a short run, read back ---------------------------------------------------------------------


def scan_at(i: int) -> Scan:
    ranges = np.linspace(0.5, 9.5, BEAMS)
    ranges[i % BEAMS] = np.inf  # no return
    ranges[(i + 5) % BEAMS] = np.nan  # invalid return
    angles = np.linspace(-np.pi, np.pi, BEAMS, endpoint=False)
    return Scan(stamp=START + i * CYCLE, angles=angles, ranges=ranges, range_max=10.0)


def odom_at(i: int) -> Odometry:
    return Odometry(START + i * CYCLE, x=0.2 * i, y=-0.1 * i, yaw=0.3 * i - 1.0, v=0.4, omega=-0.2)


OBSTACLES = [
    Circle(1.0, 0.0, 0.4),  # robot at the origin: surface 0.6 m away -> near
    Circle(5.0, 0.0, 0.5),  # 4.5 m -> far
    Box(0.0, 2.0, 1.0, 1.0, 0.7),  # nearest side about 1.5 m minus a little when turned -> near
    Box(-6.0, 0.0, 2.0, 0.5, 0.0),  # 5 m -> far
]
NEAR = [True, False, True, False]
MODES = [Mode.AUTONOMOUS] * 3 + [Mode.HALTED] * 2 + ["RETRAINING"] * 2 + [Mode.HUMAN]


def write_run(path: Path, **options) -> RunLog:
    with RunLog(path, **options) as log:
        for i in range(CYCLES):
            stamp = START + i * CYCLE
            assert log.scan(scan_at(i))
            assert log.odometry(odom_at(i))
            assert log.command(0.1 * i, -0.05 * i, stamp)
            assert log.obstacles(OBSTACLES, stamp, robot_xy=(0.0, 0.0))
            assert log.mode(MODES[i], stamp)
            if i and MODES[i] != MODES[i - 1]:
                change = {"time": stamp, "from": MODES[i - 1], "to": MODES[i], "reason": f"r{i}"}
                assert log.event(change, stamp)
            assert log.path([(0.2 * i + 1.0, 0.5), (0.2 * i + 2.0, 1.0)], stamp)
    return log


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("runlog") / "run.mcap"
    log = write_run(path, chunk_size=None)  # unchunked: the cut tests find each record
    assert not log.enabled and log.error is None and not log.dropped
    return path


def stamp_of(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def check_message(topic: str, log_time: int, msg, cycle: int, events_seen: list) -> None:
    """Field values of one decoded message (rosbags' or mcap_ros2's objects: same attributes)."""
    stamp = START + cycle * CYCLE
    if topic in (ml.TOPIC_SCAN, ml.TOPIC_ODOM, ml.TOPIC_CMD_VEL, ml.TOPIC_LOOKAHEAD):
        assert abs(stamp_of(msg.header) - stamp) < 1e-6
    assert abs(log_time * 1e-9 - stamp) < 1e-6
    if topic == ml.TOPIC_SCAN:
        assert msg.header.frame_id == "base_link"
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        expected = scan_at(cycle).ranges.astype(np.float32)
        assert ranges.shape == (BEAMS,)
        assert np.isposinf(ranges[cycle % BEAMS]) and np.isnan(ranges[(cycle + 5) % BEAMS])
        np.testing.assert_array_equal(ranges, expected)
        assert msg.angle_min == pytest.approx(-math.pi)
        assert msg.angle_increment == pytest.approx(2 * math.pi / BEAMS)
        assert msg.range_max == 10.0
    elif topic == ml.TOPIC_ODOM:
        odom = odom_at(cycle)
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        assert (p.x, p.y, p.z) == pytest.approx((odom.x, odom.y, 0.0))
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
        assert yaw == pytest.approx(odom.yaw)
        assert msg.twist.twist.linear.x == pytest.approx(0.4)
        assert msg.twist.twist.angular.z == pytest.approx(-0.2)
    elif topic == ml.TOPIC_TF:
        (tf,) = msg.transforms
        assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_link")
        assert abs(stamp_of(tf.header) - stamp) < 1e-6
        assert tf.transform.translation.x == pytest.approx(odom_at(cycle).x)
        assert 2 * math.atan2(tf.transform.rotation.z, tf.transform.rotation.w) == pytest.approx(
            odom_at(cycle).yaw
        )
    elif topic == ml.TOPIC_CMD_VEL:
        assert msg.header.frame_id == "base_link"
        assert msg.twist.linear.x == pytest.approx(0.1 * cycle)
        assert msg.twist.angular.z == pytest.approx(-0.05 * cycle)
    elif topic == ml.TOPIC_OBSTACLES:
        markers = msg.markers
        assert len(markers) == len(OBSTACLES) + 1
        assert markers[0].action == s.MARKER_DELETEALL
        for marker, obstacle, near in zip(markers[1:], OBSTACLES, NEAR, strict=True):
            assert marker.header.frame_id == "odom" and marker.action == s.MARKER_ADD
            assert marker.ns == ml.OBSTACLE_NAMESPACE
            color = (marker.color.r, marker.color.g, marker.color.b, marker.color.a)
            wanted = ml.NEAR_COLOR if near else ml.FAR_COLOR
            assert color == pytest.approx((wanted.r, wanted.g, wanted.b, wanted.a))
            assert (marker.pose.position.x, marker.pose.position.y) == (obstacle.x, obstacle.y)
            if isinstance(obstacle, Circle):
                assert marker.type == s.MARKER_CYLINDER
                assert marker.scale.x == marker.scale.y == 2 * obstacle.radius
            else:
                assert marker.type == s.MARKER_CUBE
                assert (marker.scale.x, marker.scale.y) == (obstacle.length, obstacle.width)
                q = marker.pose.orientation
                assert 2 * math.atan2(q.z, q.w) == pytest.approx(obstacle.yaw)
    elif topic == ml.TOPIC_MODE:
        assert msg.data == str(MODES[cycle])
    elif topic == ml.TOPIC_EVENTS:
        event = json.loads(msg.data)
        assert event["to"] == str(MODES[cycle]) and event["from"] == str(MODES[cycle - 1])
        assert event["reason"] == f"r{cycle}" and event["time"] == pytest.approx(stamp)
        events_seen.append(event)
    elif topic == ml.TOPIC_LOOKAHEAD:
        assert msg.header.frame_id == "odom"
        xy = [value for p in msg.poses for value in (p.pose.position.x, p.pose.position.y)]
        assert xy == pytest.approx([0.2 * cycle + 1.0, 0.5, 0.2 * cycle + 2.0, 1.0])
    else:
        raise AssertionError(f"unexpected topic {topic}")


def cycle_of(log_time: int) -> int:
    return round((log_time * 1e-9 - START) / CYCLE)


def test_run_decodes_with_rosbags_and_mcap_ros2(run_file):
    with open(run_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {schema.encoding for schema in summary.schemas.values()} == {"ros2msg"}
        for schema in summary.schemas.values():
            assert schema.data.decode() == s.schema_text(schema.name)
        topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert topics == ml.TOPIC_TYPES
        assert {ch.message_encoding for ch in summary.channels.values()} == {"cdr"}
        decoded = list(reader.iter_decoded_messages(log_time_order=False))

    per_cycle = 7  # scan, odom, tf, cmd_vel, obstacles, mode, lookahead
    changes = sum(a != b for a, b in zip(MODES, MODES[1:], strict=False))
    assert len(decoded) == CYCLES * per_cycle + changes == summary.statistics.message_count
    theirs_events, ours_events = [], []
    for schema, channel, message, ours in decoded:
        cycle = cycle_of(message.log_time)
        theirs = JAZZY.deserialize_cdr(message.data, schema.name)  # rosbags' own CDR decoder
        check_message(channel.topic, message.log_time, theirs, cycle, theirs_events)
        check_message(channel.topic, message.log_time, ours, cycle, ours_events)
    assert len(theirs_events) == len(ours_events) == changes


def test_read_log_gives_every_message_in_order(run_file):
    messages = list(read_log(run_file))
    with open(run_file, "rb") as f:
        raw = [
            (c.topic, m.log_time) for _, c, m in make_reader(f).iter_messages(log_time_order=False)
        ]
    assert [(topic, t) for topic, t, _ in messages] == raw
    events = []
    for topic, log_time, msg in messages:
        check_message(topic, log_time, msg, cycle_of(log_time), events)
    assert [topic for topic, _, _ in messages[:7]] == [
        "/scan",
        "/odom",
        "/tf",
        "/cmd_vel",
        "/twin/obstacles",
        "/twin/mode",
        "/twin/lookahead",
    ]
    only_modes = list(read_log(run_file, topics=["/twin/mode"]))
    assert [msg.data for _, _, msg in only_modes] == [str(mode) for mode in MODES]


def test_obstacle_colours_follow_the_robot(tmp_path):
    """From the last odometry when no position is passed; grey before any is known."""
    path = tmp_path / "colours.mcap"
    far = ml.FAR_COLOR
    with RunLog(path) as log:
        log.obstacles(OBSTACLES, 1.0)  # no pose yet
        log.odometry(Odometry(1.1, x=5.0, y=0.0, yaw=0.0, v=0.0, omega=0.0))
        log.obstacles(OBSTACLES, 1.2)  # from the odometry: only the circle at x=5 is near
        log.obstacles(OBSTACLES, 1.3, robot_xy=(-6.0, 1.5))  # the long box's side is 1.25 away
    arrays = [msg for topic, _, msg in read_log(path) if topic == ml.TOPIC_OBSTACLES]

    def colours(array):
        return [(m.color.r, m.color.g, m.color.b) for m in array.markers[1:]]

    def rgb(c):
        return pytest.approx((c.r, c.g, c.b))

    assert colours(arrays[0]) == [rgb(ml.UNKNOWN_COLOR)] * 4
    assert colours(arrays[1]) == [rgb(far), rgb(ml.NEAR_COLOR), rgb(far), rgb(far)]
    assert colours(arrays[2]) == [rgb(far), rgb(far), rgb(far), rgb(ml.NEAR_COLOR)]


def message_ends(data: bytes, messages) -> list[int]:
    """Offset just past each message's payload in an uncompressed file (its record's end)."""
    ends, start = [], 0
    for _, _, message in messages:
        at = data.index(message.data, start)
        start = at + len(message.data)
        ends.append(start)
    return ends


@pytest.mark.parametrize("chunk_size", [None, 4096], ids=["unchunked", "chunked"])
def test_any_cut_reads_every_whole_message(tmp_path, chunk_size):
    """Cut the file at many offsets: the reader gives exactly the messages wholly before the cut.

    Unchunked, a message is readable once its record is whole; chunked, once its chunk is.
    """
    full_path = tmp_path / "full.mcap"
    write_run(full_path, chunk_size=chunk_size, compression="none")
    data = full_path.read_bytes()
    everything = list(read_raw(full_path))
    ends = message_ends(data, everything)
    if chunk_size is not None:
        with open(full_path, "rb") as f:
            chunks = make_reader(f).get_summary().chunk_indexes
        assert len(chunks) > 3
        chunk_ends = sorted(c.chunk_start_offset + c.chunk_length for c in chunks)
        assert set(chunk_ends) <= set(ends)  # a chunk ends with its last message's payload
    else:
        chunk_ends = ends
    cuts = sorted({*range(0, len(data), 97), *ends, *(e - 1 for e in ends), len(data) - 1})
    cut_path = tmp_path / "cut.mcap"
    for n, cut in enumerate(cuts):
        cut_path.write_bytes(data[:cut])
        got = [(c.topic, m.log_time, m.data) for _, c, m in read_raw(cut_path)]
        whole = max([e for e in chunk_ends if e <= cut], default=0)
        expected = [
            (c.topic, m.log_time, m.data)
            for (_, c, m), e in zip(everything, ends, strict=True)
            if e <= whole
        ]
        assert got == expected, f"cut at {cut} of {len(data)}"
        if n % 25 == 0 or cut == len(data) - 1:  # mcap_ros2 decodes them (30 ms a file)
            assert len(list(read_log(cut_path))) == len(expected)


def test_mcap_readers_on_a_cut_file(tmp_path, run_file):
    """What the plain mcap readers do without a footer, and why read_raw exists."""
    data = run_file.read_bytes()
    everything = list(read_raw(run_file))
    cut = message_ends(data, everything)[20]  # right after the 21st message: no summary
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    with open(path, "rb") as f:
        with pytest.raises(Exception):  # the seeking reader needs the footer  # noqa: B017
            list(make_reader(f).iter_messages())
    with open(path, "rb") as f:
        streamed = []
        with pytest.raises(EndOfFile):
            for item in NonSeekingReader(f).iter_messages(log_time_order=False):
                streamed.append(item)
    assert len(streamed) == 21 == len(list(read_raw(path)))


def test_empty_file_has_no_messages_and_other_files_are_refused(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_log(empty)) == []
    not_mcap = tmp_path / "not.mcap"
    not_mcap.write_bytes(b"PK\x03\x04 a zip file, say")
    with pytest.raises(InvalidMagic):
        list(read_log(not_mcap))


def test_repair_gives_a_complete_indexed_file(tmp_path, run_file):
    data = run_file.read_bytes()
    cut_path, fixed_path = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    cut_path.write_bytes(data[: len(data) * 2 // 3])
    kept = [(c.topic, m.log_time, m.data) for _, c, m in read_raw(cut_path)]
    assert 0 < len(kept) < len(list(read_raw(run_file)))
    assert repair_log(cut_path, fixed_path) == len(kept)
    with open(fixed_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(kept) and summary.chunk_indexes
        assert {schema.encoding for schema in summary.schemas.values()} == {"ros2msg"}
        got = [(c.topic, m.log_time, m.data) for _, c, m, _ in reader.iter_decoded_messages()]
    assert got == kept


@pytest.mark.parametrize("options", [{"chunk_size": 8 * 1024}, {}], ids=["8KiB", "default"])
def test_chunked_log_reads_by_index(tmp_path, options):
    path = tmp_path / "chunked.mcap"
    write_run(path, **options)  # zstd
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
        decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == summary.statistics.message_count == len(list(read_log(path)))
    events = []
    for _, channel, message, msg in decoded:
        check_message(channel.topic, message.log_time, msg, cycle_of(message.log_time), events)


# -- a killed run and a full disk ---------------------------------------------------------------


def child_env() -> dict[str, str]:
    src = str(Path(ml.__file__).resolve().parents[2])  # the twinnav source tree
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    return env


def test_run_killed_with_sigkill_leaves_a_readable_file(tmp_path):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, str(CHILD), str(path), "loop"],
        stdout=subprocess.PIPE,
        text=True,
        env=child_env(),
    )
    try:
        reported = -1
        for line in child.stdout:
            reported = int(line)
            if reported >= 40:
                break
        os.kill(child.pid, signal.SIGKILL)  # mid-write, most likely: it never stops writing
    finally:
        child.wait(timeout=20)
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    assert reported >= 40

    records = list(read_raw(path))
    assert len(records) >= (reported + 1) * CHILD_MESSAGES_PER_CYCLE
    order = [topic for topic in ml.TOPIC_TYPES if topic != "/twin/events"]  # a cycle's, in order
    for k, (schema, channel, message) in enumerate(records):
        cycle, slot = divmod(k, CHILD_MESSAGES_PER_CYCLE)
        assert channel.topic == order[slot]
        assert schema.encoding == "ros2msg"
        assert message.log_time == ml.stamp_to_nanoseconds(1.0 + cycle * 0.1)
        msg = JAZZY.deserialize_cdr(message.data, schema.name)
        if channel.topic == "/scan":
            assert np.isposinf(msg.ranges[cycle % 90])
            assert msg.ranges[(cycle + 1) % 90] == np.float32(2.0 + 0.01 * cycle)
        elif channel.topic == "/odom":
            assert msg.pose.pose.position.x == pytest.approx(0.05 * cycle)
    decoded = list(read_log(path))
    assert len(decoded) == len(records)


def test_full_disk_disables_the_log_without_raising(tmp_path):
    path = tmp_path / "full.mcap"
    limit = 64 * 1024  # [bytes] about 20 cycles of the child's run
    result = subprocess.run(
        [sys.executable, str(CHILD), str(path), "fsize", str(limit)],
        capture_output=True,
        text=True,
        env=child_env(),
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["enabled"] is False and report["errno"] == 27  # EFBIG
    assert "disabled" in result.stderr  # logged, once
    assert result.stderr.count("disabled") == 1
    written = sum(report["counts"].values())
    assert 0 < written < 200 * CHILD_MESSAGES_PER_CYCLE
    assert len(list(read_raw(path))) == written  # all that was counted is in the file


# -- bad input, closing -------------------------------------------------------------------------


def test_bad_messages_are_dropped_and_logging_goes_on(tmp_path, caplog):
    path = tmp_path / "bad.mcap"
    uneven = Scan(1.0, np.array([0.0, 0.1, 0.5]), np.array([1.0, 2.0, 3.0]))
    with RunLog(path) as log:
        assert not log.command(0.1, 0.0, float("nan"))
        assert not log.command(0.1, 0.0, -1.0)  # before the clock's epoch
        assert not log.scan(uneven)  # a LaserScan needs even beam spacing
        assert not log.obstacles([object()], 1.0)
        assert not log.command(0.2, 0.0, float("inf"))
        assert log.command(0.3, 0.1, 2.0)
        assert log.mode(Mode.HALTED, 2.0)
        transition = Transition(2.0, Mode.AUTONOMOUS, Mode.HALTED, "risk")
        assert log.event(transition, 2.0)  # a dataclass works too
        assert log.enabled
    assert log.dropped == {"/cmd_vel": 3, "/scan": 1, "/twin/obstacles": 1}
    assert sum("dropped" in r.message for r in caplog.records) == 3  # once per topic
    messages = list(read_log(path))
    assert [topic for topic, _, _ in messages] == ["/cmd_vel", "/twin/mode", "/twin/events"]
    assert messages[1][2].data == "HALTED"
    event = json.loads(messages[2][2].data)
    assert event == {"time": 2.0, "source": "AUTONOMOUS", "target": "HALTED", "reason": "risk"}


def test_close_is_idempotent_and_later_writes_are_refused(tmp_path):
    path = tmp_path / "closed.mcap"
    log = RunLog(path, tf=False)
    assert log.odometry(odom_at(0))
    log.close()
    log.close()
    assert not log.enabled and log.error is None
    assert not log.scan(scan_at(1)) and not log.mode("HALTED", 2.0)
    assert [topic for topic, _, _ in read_log(path)] == ["/odom"]
    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
    assert ml.TOPIC_TF not in {c.topic for c in channels}


def test_a_run_in_progress_can_be_read(tmp_path):
    path = tmp_path / "live.mcap"
    with RunLog(path, chunk_size=None) as log:
        for i in range(3):
            log.scan(scan_at(i))
            log.mode("AUTONOMOUS", START + i * CYCLE)
        live = [topic for topic, _, _ in read_log(path)]
        assert live == ["/scan", "/twin/mode"] * 3
        log.command(0.0, 0.0, START + 1.0)
    assert len(list(read_log(path))) == 7


def test_opening_an_impossible_path_raises(tmp_path):
    with pytest.raises(OSError):
        RunLog(tmp_path / "no" / "such" / "dir" / "run.mcap")
    with pytest.raises(ValueError):
        RunLog(tmp_path / "run.mcap", chunk_size=1024, compression="gzip")
