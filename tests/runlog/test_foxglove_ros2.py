"""A twin mission over ROS 2 (a real robot-sim process, loopback DDS) logs events and modes too.

Read back with the mcap reader and rosbags' typestore only.
"""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra
pytest.importorskip("mcap")  # the log extra
pytest.importorskip("rosbags")  # the dev extra

from mcap.reader import make_reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from twinnav.envs.config import NavConfig  # noqa: E402
from twinnav.experiments.recording import MissionRecorder  # noqa: E402
from twinnav.robots.frames import ArenaFrame  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    Ros2Config,
    domain_id_for_process,
)
from twinnav.robots.ros2.link import Ros2Robot  # noqa: E402
from twinnav.sim.scenario import load_scenario  # noqa: E402
from twinnav.twin.runtime import TwinRuntime, TwinSettings  # noqa: E402

DOMAIN = domain_id_for_process(offset=71)  # robot tests use 0, 37 and 53
NAMESPACE = "/t_runlog_ros2"
SRC = str(Path(__file__).parents[2] / "src")


class Still:
    """A policy that stands still: the mission times out, its modes and events are logged."""

    def __init__(self, nav: NavConfig):
        self.action = nav.twist_to_action(0.0, 0.0)

    def act(self, obs):
        return np.broadcast_to(self.action, np.asarray(obs).shape[:-1] + (2,)).copy()


def start_robot_sim(dds_uri: str) -> tuple[subprocess.Popen, dict]:
    argv = ["--scenario", "easy", "--reality", "ideal", "--domain-id", str(DOMAIN),
            "--namespace", NAMESPACE, "--json", "--status-every", "1"]  # fmt: skip
    code = f"import sys; from twinnav.robots.robot_sim import main; sys.exit(main({argv!r}))"
    env = dict(os.environ, CYCLONEDDS_URI=dds_uri)
    env["PYTHONPATH"] = os.pathsep.join([SRC, env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)  # fmt: skip
    found: dict = {}
    ready = threading.Event()

    def pump():
        for line in proc.stdout:
            event = json.loads(line)
            if event.get("event") == "start":
                found.update(event)
                ready.set()

    threading.Thread(target=pump, daemon=True).start()
    if not ready.wait(60):
        proc.kill()
        raise AssertionError("robot-sim did not start")
    return proc, found


def test_a_ros2_mission_logs_its_events_and_modes(dds_uri, tmp_path):
    proc, start = start_robot_sim(dds_uri)
    path = tmp_path / "ros2.mcap"
    try:
        robot = Ros2Robot(Ros2Config(namespace=NAMESPACE, domain_id=DOMAIN))
        assert robot.wait_connected(20.0)
        try:
            nav = NavConfig()
            width, height = start["arena"]
            recorder = MissionRecorder(load_scenario("easy"), log=str(path))
            settings = TwinSettings(method="td3", realtime=True, max_steps=15)
            rt = TwinRuntime(ArenaFrame(robot, start["start_pose"]), width, height,
                             start["goal"], Still(nav), settings, nav=nav,
                             on_cycle=recorder.on_cycle)  # fmt: skip
            before = time.time()
            result = rt.run()
            recorder.close()
        finally:
            robot.close()
    finally:
        proc.terminate()
        proc.wait(20)
    assert result.outcome == "timeout"
    store = get_typestore(Stores.ROS2_JAZZY)
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        messages = [
            (c.topic, m.log_time, store.deserialize_cdr(m.data, s.name))
            for s, c, m in reader.iter_messages(log_time_order=False)
        ]
    events = [json.loads(msg.data) for topic, _, msg in messages if topic == "/twin/events"]
    assert events[0]["event"] == "mission start" and events[-1]["to"] == "DONE"
    modes = [msg.data for topic, _, msg in messages if topic == "/twin/mode"]
    assert modes[-1] == "DONE" and "AUTONOMOUS" in modes
    first = min(t for _, t, _ in messages) * 1e-9
    assert before - 5.0 <= first <= time.time()  # the robot's run on the wall clock
    scans = [(t, msg) for topic, t, msg in messages if topic == "/scan"]
    assert scans and all(msg.header.frame_id == "base_link" for _, msg in scans)
    for t, msg in scans:  # stamped on the log's clock, at most 1 s older than its cycle
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert abs(stamp - t) < 1000
