"""Run logs as Foxglove needs them, checked with independent readers (the ``mcap`` reader and
rosbags' typestore, not twinnav's own reader): one wall-clock timeline across missions, compressed
chunks, retraining as it happens, a summary after SIGTERM, a kill -9 file repaired by the command.
"""

import json
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra
pytest.importorskip("mcap")  # the log extra
pytest.importorskip("rosbags")  # the dev extra

from mcap.reader import make_reader  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from twinnav.cli import main as cli_main  # noqa: E402
from twinnav.robots.base import Odometry, Scan  # noqa: E402
from twinnav.runlog import RunLog  # noqa: E402
from twinnav.runlog import schemas as s  # noqa: E402
from twinnav.sim.scenario import Circle  # noqa: E402

HERE = Path(__file__).parent
SRC = str(HERE.parents[1] / "src")
SEPARATOR = "=" * 80


def independent_messages(path: Path) -> tuple[object, list[tuple[str, int, object]]]:
    """(summary, [(topic, log_time, rosbags-decoded message)]) read by the mcap reader alone.

    Types the typestore lacks (twinnav_msgs) are registered from the schema text in the file.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.name not in store.types:
                own = schema.data.decode().split(SEPARATOR)[0]
                store.register(get_types_from_msg(own, schema.name))
            msg = store.deserialize_cdr(message.data, schema.name)
            out.append((channel.topic, message.log_time, msg))
    return summary, out


def per_channel_times(messages) -> dict[str, list[int]]:
    times = defaultdict(list)
    for topic, log_time, _ in messages:
        times[topic].append(log_time)
    return times


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def fake_cycle(log: RunLog, t: float) -> None:
    angles = np.linspace(-np.pi, np.pi, 36, endpoint=False)
    log.scan(Scan(stamp=t, angles=angles, ranges=np.full(36, 3.0)))
    log.odometry(Odometry(t, x=0.1 * t, y=0.0, yaw=0.0, v=0.1, omega=0.0))
    log.command(0.1, 0.0, t)
    log.obstacles([Circle(2.0, 1.0, 0.3)], t)
    log.mode("AUTONOMOUS", t)


# -- one timeline -------------------------------------------------------------------------------


def test_two_missions_follow_each_other_on_the_wall_clock(tmp_path):
    """Simulated missions run faster than real time: the second starts after the first's end,
    never back at 0, and each channel's log times never go back."""
    path = tmp_path / "two.mcap"
    starts, before = [], time.time()
    with RunLog(path) as log:
        for _ in range(2):
            starts.append(log.start_mission())
            for i in range(30):  # 3 s of mission clock, written in milliseconds
                fake_cycle(log, 0.1 * i)
    after = time.time()
    summary, messages = independent_messages(path)
    assert before <= starts[0] <= after  # the first mission starts at the real time
    assert starts[1] >= starts[0] + 2.9  # the second after the first's last message
    for topic, times in per_channel_times(messages).items():
        assert times == sorted(times), topic
        assert len(times) == 60
        first, second = times[:30], times[30:]
        assert min(second) > max(first), topic
    for topic, log_time, msg in messages:
        if hasattr(msg, "header"):  # header stamps on the same clock as the log times
            assert abs(stamp_ns(msg.header) - log_time) < 1000, topic
    assert abs(summary.statistics.message_start_time - starts[0] * 1e9) < 1000


def test_a_late_message_never_goes_back_in_time(tmp_path):
    path = tmp_path / "late.mcap"
    with RunLog(path) as log:
        log.start_mission(1_800_000_000.0)
        log.mode("AUTONOMOUS", 5.0)
        log.mode("HALTED", 4.0)  # stamped earlier than the last one on its channel
    _, messages = independent_messages(path)
    assert [t for _, t, _ in messages] == [1_800_000_005_000_000_000] * 2
    assert [m.data for _, _, m in messages] == ["AUTONOMOUS", "HALTED"]


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunks_are_compressed(tmp_path, compression):
    path = tmp_path / "c.mcap"
    with RunLog(path, compression=compression) as log:
        log.start_mission()
        for i in range(100):
            fake_cycle(log, 0.1 * i)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 1 and {c.compression for c in chunks} == {compression}
    assert sum(c.compressed_size for c in chunks) < 0.5 * sum(c.uncompressed_size for c in chunks)


def test_map_plan_world_retraining_and_teleop_decode_as_their_types(tmp_path):
    path = tmp_path / "extra.mcap"
    cells = np.zeros((4, 6), dtype=float)
    cells[1, 2], cells[3, 5] = 1.0, np.nan
    status = {"driver": "human", "episodes": 3, "successes": 1, "updates": 40,
              "budget_used": 0.25, "seconds": 1.5, "last_outcome": "collision"}  # fmt: skip
    with RunLog(path) as log:
        log.start_mission(1_800_000_000.0)
        assert log.world(10.0, 8.0, (9.0, 4.0), 0.0, goal_radius=0.5)
        assert log.occupancy(cells, 0.5, (1.0, 2.0), 0.0)
        assert log.plan([(1.0, 1.0), (2.0, 1.5)], 0.1)
        assert log.retraining(status, 0.2)
        assert log.teleop(0.3, -0.4, 0.3)
        assert not log.occupancy(np.zeros(3), 0.5, (0.0, 0.0), 0.4)  # not 2-D: dropped
    _, messages = independent_messages(path)
    got = {topic: msg for topic, _, msg in messages}
    grid = got["/twin/map"]
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (6, 4, 0.5)
    assert grid.info.origin.position.x == 1.0 and grid.info.origin.position.y == 2.0
    data = np.asarray(grid.data).reshape(4, 6)
    assert data[1, 2] == 100 and data[3, 5] == -1 and data[0, 0] == 0
    walls = [m for m in got["/twin/world"].markers if m.ns == "walls" and m.action == 0]
    goal = [m for m in got["/twin/world"].markers if m.ns == "goal" and m.type == 3]
    assert len(walls) == 4 and max(m.pose.position.x for m in walls) == 10.0
    assert (goal[0].pose.position.x, goal[0].scale.x) == (9.0, 1.0)
    assert [(p.pose.position.x, p.pose.position.y) for p in got["/twin/path"].poses] == [
        (1.0, 1.0),
        (2.0, 1.5),
    ]
    progress = got["/twin/retraining"]
    assert (progress.episodes, progress.updates, progress.driver) == (3, 40, "human")
    assert progress.budget_used == 0.25 and progress.last_outcome == "collision"
    teleop = got["/twin/teleop"]
    assert (teleop.linear.x, teleop.angular.z) == (0.3, -0.4)


# -- a retraining mission -----------------------------------------------------------------------


def retraining_mission(path: Path, attach: bool):
    """test-close with a tiny untrained agent: it halts at once and retrains (hitl, scripted
    operator, a budget of 4 episodes); ``attach`` hooks the log in before the first cycle."""
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.envs.config import NavConfig
    from twinnav.experiments.missions import rehearsal_buffers
    from twinnav.experiments.recording import MissionRecorder
    from twinnav.human.operators import ScriptedHuman
    from twinnav.robots.simulated import SimulatedRobot
    from twinnav.sim.scenario import load_scenario
    from twinnav.twin.retrain import RetrainSettings
    from twinnav.twin.runtime import TwinRuntime, TwinSettings

    config = TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000, torch_threads=1)
    agent = TD3(24, 2, config)
    sc = load_scenario("test-close")
    retrain = RetrainSettings(max_episodes=4, max_seconds=30, worlds=2, episode_steps=20,
                              human_episodes=1)  # fmt: skip
    st = TwinSettings(method="hitl", max_steps=40, max_retrainings=1, retrain=retrain)
    occupancy = None
    if attach:  # a remembered map with one sweep in it: a wall 2 m ahead of (5, 5)
        from twinnav.twin.occupancy import OccupancyMap

        occupancy = OccupancyMap(sc.width, sc.height)
        angles = np.linspace(-0.3, 0.3, 31)
        occupancy.update((5.0, 5.0, 0.0), angles, 2.0 / np.cos(angles), range_max=10.0)
    recorder = MissionRecorder(sc, log=str(path), grid=lambda rt: occupancy)
    rt = TwinRuntime(SimulatedRobot(sc, "ideal", seed=0), sc.width, sc.height, sc.goal, agent, st,
                     nav=NavConfig(), buffers=rehearsal_buffers(agent, NavConfig(), steps=200),
                     human=ScriptedHuman(sc.width, sc.height, seed=0),
                     on_cycle=recorder.on_cycle)  # fmt: skip
    if attach:
        recorder.attach(rt)
    try:
        result = rt.run()
    finally:
        recorder.close()
    return result, occupancy


@pytest.mark.parametrize("attach", [True, False], ids=["attached", "first-cycle"])
def test_a_retraining_mission_logs_retraining_and_the_human(tmp_path, attach):
    path = tmp_path / "retrain.mcap"
    result, occupancy = retraining_mission(path, attach)
    assert result.retrainings and result.human_steps > 0
    summary, messages = independent_messages(path)
    assert summary is not None
    for topic, times in per_channel_times(messages).items():
        assert times == sorted(times), topic
    modes = [msg.data for topic, _, msg in messages if topic == "/twin/mode"]
    assert "RETRAINING" in modes and "HUMAN" in modes and modes[-1] == "DONE"
    first = modes.index("RETRAINING")
    assert modes.index("HUMAN") > first and "HALTED" in modes[:first]
    events = [json.loads(msg.data) for topic, _, msg in messages if topic == "/twin/events"]
    assert events[0]["event"] == "mission start"
    assert [e["to"] for e in events if "to" in e] == [str(t.target) for t in result.transitions]
    progress = [msg for topic, _, msg in messages if topic == "/twin/retraining"]
    assert progress and progress[-1].episodes == result.retrainings[0]["episodes"]
    assert progress[-1].updates == result.retrainings[0]["updates"]
    teleop = [msg for topic, _, msg in messages if topic == "/twin/teleop"]
    if attach:  # live: every command the operator gave, as a Twist
        assert len(teleop) == result.human_steps
        assert all(abs(m.linear.x) <= 1.0 for m in teleop)
        assert [e for e in progress if e.driver] and len(progress) >= 1
        virtual = [m for topic, _, m in messages if topic == "/twin/virtual_pose"]
        assert len(virtual) >= result.human_steps  # the world the human drives, each step
        assert all(m.header.frame_id == "odom" for m in virtual)
        xs = [m.pose.position.x for m in virtual]
        assert 0.0 <= min(xs) and max(xs) <= 20.0 and len(set(xs)) > 1  # in the arena, moving
        (grid,) = [m for topic, _, m in messages if topic == "/twin/map"][:1]
        rows, cols = occupancy.spec.shape
        assert (grid.info.height, grid.info.width) == (rows, cols)
        assert grid.info.resolution == pytest.approx(0.1)  # float32
        cells = np.asarray(grid.data).reshape(rows, cols)
        r, c = occupancy.spec.cell(7.0, 5.0)
        assert cells[r, c] > 50 > cells[occupancy.spec.cell(6.0, 5.0)] >= 0  # wall, free
        assert cells[occupancy.spec.cell(15.0, 12.0)] == -1  # never seen
    else:  # joined after the retraining: its result, but not the commands
        assert not teleop
    mode_times = {m.data: t for topic, t, m in messages if topic == "/twin/mode"}
    retraining_s = result.retrainings[0]["seconds"]
    done_after = (mode_times["DONE"] - min(t for _, t, _ in messages)) / 1e9
    assert done_after >= retraining_s - 0.05  # the retraining's wall time is on the timeline
    assert any(topic == "/twin/world" for topic, _, _ in messages)


# -- stopping: SIGTERM, kill -9 -----------------------------------------------------------------


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([SRC, env.get("PYTHONPATH", "")])
    return env


def readable(path: Path) -> int:
    from twinnav.runlog import read_raw  # to wait for the first chunk; the checks are mcap's

    return sum(1 for _ in read_raw(path)) if path.exists() else 0


def test_a_twin_stopped_by_sigterm_leaves_a_log_with_a_summary(tmp_path):
    """A real ``twinnav twin --log`` process, sent SIGTERM once its log holds messages."""
    path = tmp_path / "twin.mcap"
    # the paper's td3dt inside the U (seed 1) halts at 8.7 s and retrains for its whole budget
    # (about a minute): the stop lands in the mission, not after it (on test-dense, over in
    # 15 s, a fresh-clone CI run once sent the stop only as the mission was ending)
    command = [sys.executable, "-m", "twinnav.cli", "twin", "--scenario", "test-u-trap",
               "--method", "td3dt", "--planner", "none", "--seed", "1",
               "--log", str(path)]  # fmt: skip
    child = subprocess.Popen(command, env=child_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while readable(path) == 0 and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert child.poll() is None, "the mission ended before it could be stopped"
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode in (130, 143), err  # the Ctrl-C path (143: 128 + SIGTERM)
    summary, messages = independent_messages(path)
    assert summary is not None and summary.statistics.message_count == len(messages) > 0
    events = [json.loads(m.data) for topic, _, m in messages if topic == "/twin/events"]
    assert events[-1]["event"] == "stopped"  # the log says the mission did not end by itself


def test_a_file_from_kill_9_is_repaired_by_the_log_command(tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, str(HERE / "writer_child.py"), str(path), "chunked"],
                             stdout=subprocess.PIPE, text=True, env=child_env())  # fmt: skip
    try:
        flushed = -1
        for line in child.stdout:
            flushed = int(line)
            if flushed >= 39:
                break
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait(timeout=20)
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017  no footer: no index
        make_reader(f).get_summary()

    assert cli_main(["log", "info", str(path)]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out
    assert cli_main(["log", "repair", str(path)]) == 0
    fixed = tmp_path / "killed.repaired.mcap"
    assert f"wrote {fixed}" in capsys.readouterr().out
    summary, messages = independent_messages(fixed)
    assert summary.statistics.message_count == len(messages)
    assert len(messages) >= (flushed + 1) * 7  # every cycle up to the last flush
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    scans = [m for topic, _, m in messages if topic == "/scan"]
    assert scans[flushed].ranges[flushed % 90] == np.inf  # the child's cycle i, decoded
    assert cli_main(["log", "repair", str(path)]) == 2  # the output exists: refused
    assert "exists" in capsys.readouterr().err
    assert cli_main(["log", "info", str(fixed)]) == 0
    assert "complete (summary and footer)" in capsys.readouterr().out


def test_the_log_command_refuses_missing_and_foreign_files(tmp_path, capsys):
    foreign = tmp_path / "notes.txt"
    foreign.write_text("not a log")
    for target in (tmp_path / "missing.mcap", foreign, tmp_path):
        assert cli_main(["log", "repair", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(target) in err[0]


def test_new_structs_match_rosbags_definitions():
    store = get_typestore(Stores.ROS2_JAZZY)
    for cls in (s.MapMetaData, s.OccupancyGrid, s.Float64):
        names = [name for name, _ in store.fielddefs[s.ROS_TYPE_NAMES[cls]][1]]
        assert [f for f in cls.__dataclass_fields__] == names
        theirs = store.generate_msgdef(s.ROS_TYPE_NAMES[cls], ros_version=2)[0]
        assert s.schema_text(s.ROS_TYPE_NAMES[cls]).strip() == theirs.strip()


# -- the shipped layout and the preview ---------------------------------------------------------


def field_type(type_name: str, field: str) -> str:
    """The type of ``field`` in ``type_name``'s .msg definition ("pkg/msg/Name" or a base type)."""
    for line in s.DEFINITIONS[type_name].strip().splitlines():
        kind, name = line.split()[:2]
        if name == field and "=" not in line:
            kind = kind.split("[")[0]
            return f"{kind.split('/')[0]}/msg/{kind.split('/')[1]}" if "/" in kind else kind
    raise AssertionError(f"{type_name} has no field {field}")


def test_the_layout_names_only_topics_and_fields_the_log_writes(tmp_path, capsys):
    from twinnav.runlog import info, writer

    layout = json.loads(info.LAYOUT.read_text())
    panels, stack = set(), [layout["layout"]]
    while stack:
        node = stack.pop()
        if isinstance(node, str):
            panels.add(node)
        else:
            stack += [node["first"], node["second"]]
    assert panels == set(layout["configById"])
    assert {p.split("!")[0] for p in panels} >= {"3D", "Plot", "StateTransitions", "RawMessages"}
    types = {**writer.TOPIC_TYPES, **writer.LATE_TOPIC_TYPES}
    config = layout["configById"]
    assert set(config["3D!twin"]["topics"]) <= set(types)
    assert {"/scan", "/twin/obstacles", "/twin/world", "/twin/lookahead", "/twin/path"} <= set(
        config["3D!twin"]["topics"]
    )
    paths = [p["value"] for c in config.values() for p in c.get("paths", [])]
    assert "/twin/mode.data" in paths and "/twin/clearance.data" in paths
    for path in paths:  # every message path resolves in the schema the log writes
        topic, *fields = path.split(".")
        kind = types[topic]
        for field in fields:
            kind = field_type(kind, field)
        assert "/" not in kind, path  # ends on a number or string: plottable
    raw = [c["topicPath"] for c in config.values() if "topicPath" in c]
    assert raw and set(raw) <= set(types)
    assert cli_main(["log", "layout", "-o", str(tmp_path / "layout.json")]) == 0
    assert json.loads((tmp_path / "layout.json").read_text()) == layout


def test_preview_draws_what_the_log_holds(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from PIL import Image

    path = tmp_path / "p.mcap"
    with RunLog(path) as log:
        log.start_mission()
        log.world(10.0, 8.0, (9.0, 4.0), 0.0)
        for i in range(20):
            t = 0.1 * i
            fake_cycle(log, t)
            log.clearance(1.0 - 0.02 * i, t)
        log.mode("RETRAINING", 2.0)
        log.retraining({"episodes": 1, "budget_used": 0.5}, 2.5)
        log.teleop(0.2, 0.1, 2.6)
    assert cli_main(["log", "preview", str(path)]) == 0
    png = tmp_path / "p.png"
    assert f"wrote {png}" in capsys.readouterr().out
    image = np.asarray(Image.open(png).convert("L"), dtype=float)
    assert image.shape[0] > 400 and image.std() > 10  # drawn, not blank
    empty = tmp_path / "empty.mcap"
    RunLog(empty).close()
    assert cli_main(["log", "preview", str(empty)]) == 2
    assert "no messages" in capsys.readouterr().err
