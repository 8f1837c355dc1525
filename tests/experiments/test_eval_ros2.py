"""``twinnav eval --robot ros2`` against a real robot-sim process over Cyclone DDS on loopback.

The robot-sim runs a fixed room (no random placement), so its start pose is the scenario's and
the twin's arena frame matches it. Missions are 15 control steps (1.5 s of wall clock).
"""

import json
import os
import subprocess
import sys
import threading

import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra

from twinnav.cli import main  # noqa: E402
from twinnav.errors import UserError  # noqa: E402
from twinnav.experiments.physical import open_robot  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    Ros2Config,
    domain_id_for_process,
)
from twinnav.sim.scenario import load_scenario  # noqa: E402

DOMAIN = domain_id_for_process(offset=71)  # link tests use 0, robot-sim tests 37, the bench 53
NAMESPACE = "/t_eval_ros2"
ROOM = """\
name: ros2-room
arena: {width: 8.0, height: 6.0}
robot: {x: 1.5, y: 3.0, yaw: 0.0}
goal: {x: 6.5, y: 3.0}
obstacles: []
max_steps: 15
"""


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    path = tmp_path_factory.mktemp("room") / "room.yaml"
    path.write_text(ROOM)
    return path


@pytest.fixture(scope="module")
def robot_sim(dds_uri, room):
    """``twinnav robot-sim`` on the room, in its own process; yields its start record."""
    argv = ["--scenario", str(room), "--reality", "ideal", "--domain-id", str(DOMAIN)]
    argv += ["--namespace", NAMESPACE, "--json"]
    code = f"import sys; from twinnav.robots.robot_sim import main; sys.exit(main({argv!r}))"
    env = dict(os.environ, CYCLONEDDS_URI=dds_uri)
    proc = subprocess.Popen(
        [sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True
    )
    started = threading.Event()
    start = {}

    def pump():
        for line in proc.stdout:
            event = json.loads(line)
            if event["event"] == "start":
                start.update(event)
                started.set()

    threading.Thread(target=pump, daemon=True).start()
    try:
        assert started.wait(60), "robot-sim did not start"
        yield start
    finally:
        proc.terminate()
        proc.wait(10)


def test_eval_drives_a_robot_sim_over_ros2(tiny_model, room, robot_sim, tmp_path, capsys):
    out = tmp_path / "ros2.json"
    rc = main(
        ["eval", "--method", "td3", "--robot", "ros2", "--scenario", str(room)]
        + ["--episodes", "1", "--model", str(tiny_model), "--json", str(out)]
        + ["--domain-id", str(DOMAIN), "--namespace", NAMESPACE, "--loopback"]
    )
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"namespace {NAMESPACE}, domain {DOMAIN}, loopback only" in err
    report = json.loads(out.read_text())
    assert report["world"].startswith("ros2") and report["episodes"] == 1
    (mission,) = report["missions"]
    assert mission["scenario"] == "ros2-room" and 1 <= mission["steps"] <= 15
    assert robot_sim["start_pose"][:2] == [1.5, 3.0]  # the arena frame the twin assumed


def test_no_robot_on_the_namespace_is_one_clear_error_after_the_timeout(dds_uri, room):
    config = Ros2Config(namespace="/t_eval_nobody", domain_id=DOMAIN)
    with pytest.raises(UserError) as e:
        with open_robot(
            "ros2", load_scenario(str(room)), ros2_config=config, connect_timeout_s=0.5
        ):
            pass
    message = str(e.value)
    assert "no robot on ROS 2" in message and "/t_eval_nobody" in message
    assert f"domain {DOMAIN}" in message and "0.5 s" in message and "\n" not in message
