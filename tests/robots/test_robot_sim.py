"""``twinnav robot-sim`` as a separate process, driven over real Cyclone DDS on loopback: no mocks.

Every robot-sim is a subprocess (``main([...])``); the test process talks to it through a
``Ros2Robot``, exactly as the twin does. The module uses one DDS domain derived from the pid (an
offset apart from the link tests'), a loopback-only Cyclone configuration in ``CYCLONEDDS_URI``
set before the first participant exists and passed to every subprocess, and one ROS namespace per
robot process.

Bounds on stopping: the watchdog is 0.5 s; the zero then shows in the odometry of the physics step
it falls in (one 0.1 s cycle); ``SLACK`` covers the loop turn (20 ms), transport and a loaded
2-core CI machine.
"""

import json
import math
import os
import queue
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

pytest.importorskip("cyclonedds")  # the ros2 extra

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl import types as t  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from twinnav.envs.config import NavConfig  # noqa: E402
from twinnav.robots.frames import ArenaFrame
from twinnav.robots.ros2 import messages as m  # noqa: E402
from twinnav.robots.ros2.config import (  # noqa: E402
    Ros2Config,
    dds_topic,
    domain_id_for_process,
)
from twinnav.robots.ros2.link import Ros2Robot  # noqa: E402
from twinnav.twin.runtime import TwinRuntime, TwinSettings  # noqa: E402
from twinnav.twin.safety import SafetyCheck  # noqa: E402

DOMAIN = domain_id_for_process(offset=37)  # link tests use offset 0, the benchmark 53
TIMEOUT = 10.0  # [s] generous bound for start-up and discovery
WATCHDOG = 0.5  # [s] robot-sim's on-board cmd_vel timeout (the A200's)
CYCLE = 0.1  # [s] physics step: odometry is sampled at its end
SLACK = 0.15  # [s] loop turn (20 ms), transport, scheduling on a loaded 2-core machine
STALE = SafetyCheck().settings.stale_after_s  # [s] the twin's threshold, 0.3 s
NS_SHARED = "/t_robot_sim_shared"


# -- fixtures and helpers --------------------------------------------------------------------


class RobotSim:
    """A ``twinnav robot-sim`` subprocess printing JSON lines; its events are collected."""

    def __init__(self, dds_uri, namespace, *, scenario="test-static", seed=0, stamped=False,
                 loopback_flag=False, tmpdir=None):  # fmt: skip
        argv = [
            "--scenario", scenario, "--reality", "ideal", "--seed", str(seed),
            "--domain-id", str(DOMAIN), "--namespace", namespace, "--json",
            "--status-every", "0.1",
        ]  # fmt: skip
        if stamped:
            argv.append("--twist-stamped")
        env = dict(os.environ, CYCLONEDDS_URI=dds_uri)
        if tmpdir is not None:  # where its Cyclone XML goes (tempfile.gettempdir)
            env["TMPDIR"] = str(tmpdir)
        if loopback_flag:  # robot-sim writes its own loopback config: none in the environment
            argv.append("--loopback")
            env.pop("CYCLONEDDS_URI")
        code = f"import sys; from twinnav.robots.robot_sim import main; sys.exit(main({argv!r}))"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.events: queue.Queue = queue.Queue()
        self.latest: dict | None = None  # newest status
        self.final: dict | None = None  # the "stop" event
        self.stderr: list[str] = []
        self._started = threading.Event()
        self.start: dict | None = None
        threading.Thread(target=self._pump, daemon=True).start()
        threading.Thread(target=lambda: self.stderr.extend(self.proc.stderr), daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            event = json.loads(line)
            if event["event"] == "start":
                self.start = event
                self._started.set()
            elif event["event"] == "stop":
                self.final = event
            else:
                self.latest = event

    def wait_start(self) -> dict:
        if not self._started.wait(TIMEOUT):
            raise AssertionError(f"robot-sim did not start: {''.join(self.stderr)}")
        return self.start

    def status_after(self, t_mono: float) -> dict:
        """A status line printed after monotonic time ``t_mono`` [s] (waits for it)."""
        seen = self.latest
        wait_for(lambda: self.latest is not seen and time.monotonic() > t_mono)
        wait_for(lambda: self.latest is not seen)
        return self.latest

    def alive(self) -> bool:
        return self.proc.poll() is None

    def terminate(self) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(TIMEOUT)

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
        self.proc.wait(TIMEOUT)


def wait_for(predicate, timeout=TIMEOUT, poll=0.002):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for a condition")
        time.sleep(poll)


def connect(config: Ros2Config) -> Ros2Robot:
    robot = Ros2Robot(config)
    assert robot.wait_connected(TIMEOUT)
    wait_for(lambda: robot.latest_scan() is not None and robot.latest_odometry() is not None)
    return robot


def drive(robot: Ros2Robot, v: float, omega: float, seconds: float, rate_hz=20.0) -> float:
    """Send (v, omega) at ``rate_hz`` for ``seconds``; the monotonic time of the last send."""
    end = time.monotonic() + seconds
    while True:
        robot.send_velocity(v, omega)
        last = time.monotonic()
        if last >= end:
            return last
        time.sleep(1.0 / rate_hz)


def still(robot: Ros2Robot) -> bool:
    odom = robot.latest_odometry()
    return odom.v == 0.0 and odom.omega == 0.0


def first_zero_velocity_after(robot: Ros2Robot, t0: float, timeout: float = 3.0) -> float:
    """Seconds from monotonic ``t0`` until odometry first reports zero velocity."""
    wait_for(lambda: robot.latest_odometry().v == 0.0, timeout=timeout, poll=0.001)
    return time.monotonic() - t0


@pytest.fixture(scope="module")
def shared_sim(dds_uri):
    sim = RobotSim(dds_uri, NS_SHARED, stamped=True)
    sim.wait_start()
    yield sim
    sim.kill()


@pytest.fixture(scope="module")
def shared_robot(shared_sim):
    robot = connect(Ros2Config(namespace=NS_SHARED, domain_id=DOMAIN, twist_stamped=True))
    yield robot
    robot.close()


class GoToGoal:
    """A stand-in policy for an empty room: turn towards the goal, then drive at it."""

    def __init__(self, nav: NavConfig) -> None:
        self.nav = nav

    def act(self, obs: np.ndarray) -> np.ndarray:
        phi = float(obs[self.nav.n_sectors + 1]) * math.pi  # [rad] goal bearing
        v = 0.6 if abs(phi) < 0.3 else 0.0  # [m/s]
        return self.nav.twist_to_action(v, max(-1.0, min(1.0, 2.0 * phi)))


# -- one robot-sim process, one twin-side Ros2Robot ------------------------------------------


def test_start_line_names_the_ros2_interface(shared_sim):
    start = shared_sim.start
    assert start["domain_id"] == DOMAIN and start["namespace"] == NS_SHARED
    assert start["topics"] == {
        "scan": f"{NS_SHARED}/sensors/lidar2d_0/scan",
        "odom": f"{NS_SHARED}/platform/odom",
        "cmd_vel": f"{NS_SHARED}/cmd_vel",
    }
    assert start["cmd_vel_type"] == "TwistStamped"
    assert start["scan_hz"] == start["odom_hz"] == 10.0 and start["loop_hz"] == 50.0
    assert start["goal"] == [17.5, 8.0] and start["start_pose"] == [2.5, 7.5, 0.0]


def test_scans_and_odometry_arrive_at_their_rates_stamped_in_wall_time(shared_robot):
    robot = shared_robot
    scans, odoms = {}, {}  # stamp -> age on arrival (robot.now() - stamp) [s]
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        scan, odom = robot.latest_scan(), robot.latest_odometry()
        scans.setdefault(scan.stamp, robot.now() - scan.stamp)
        odoms.setdefault(odom.stamp, robot.now() - odom.stamp)
        time.sleep(0.001)
    for name, seen in (("scan", scans), ("odom", odoms)):
        stamps = np.array(sorted(seen))[1:]  # the first was there before we looked
        steps = np.diff(stamps) / CYCLE
        assert len(stamps) >= 12, name  # 10 Hz for 1.5 s
        assert np.allclose(steps, np.round(steps), atol=1e-4), name  # on the 0.1 s grid
        assert np.mean(np.round(steps) == 1) >= 0.9, name  # none or hardly any lost
        ages = np.array([seen[s] for s in stamps])
        # Stamps are wall time, as Ros2Robot.now(): fresh on arrival, never from the future.
        assert ages.min() > -0.005 and np.median(ages) < 0.03 and ages.max() < 0.1, name
    scan = robot.latest_scan()
    assert scan.ranges.shape == scan.angles.shape == (180,)
    assert scan.range_max == 10.0 and np.all(scan.ranges <= 10.0)
    odom = robot.latest_odometry()
    assert (odom.x, odom.y, odom.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)  # REP 105
    assert SafetyCheck().stale(robot.now(), scan.stamp, odom.stamp) is None
    assert robot.link_age() < 0.15


def test_velocity_command_moves_the_robot_in_rep103_directions(shared_robot):
    # Open-loop timing: each command holds for 1 s give or take a loop turn and the scheduling of
    # two processes, so the distances and angles are checked to +-30 %; the signs are the point.
    robot = shared_robot
    wait_for(lambda: still(robot))
    o0 = robot.latest_odometry()
    drive(robot, 0.5, 0.0, 1.0)  # forward: +x in the odom frame while the heading is 0
    assert robot.latest_odometry().v == pytest.approx(0.5)
    robot.stop()
    wait_for(lambda: still(robot))
    o1 = robot.latest_odometry()
    assert 0.35 < o1.x - o0.x < 0.65 and abs(o1.y - o0.y) < 0.01 and abs(o1.yaw - o0.yaw) < 0.01
    drive(robot, 0.0, 0.5, 1.0)  # positive omega: counter-clockwise, a left turn
    assert robot.latest_odometry().omega == pytest.approx(0.5)
    robot.stop()
    wait_for(lambda: still(robot))
    o2 = robot.latest_odometry()
    assert 0.35 < o2.yaw - o1.yaw < 0.65 and math.hypot(o2.x - o1.x, o2.y - o1.y) < 0.01
    drive(robot, 0.0, -0.5, 1.0)  # negative omega: clockwise, back to the right
    assert robot.latest_odometry().omega == pytest.approx(-0.5)
    robot.stop()
    wait_for(lambda: still(robot))
    o3 = robot.latest_odometry()
    assert 0.35 < o2.yaw - o3.yaw < 0.65 and abs(o3.yaw - o1.yaw) < 0.2


def test_watchdog_stops_the_robot_when_commands_stop(shared_robot, shared_sim):
    robot = shared_robot
    wait_for(lambda: still(robot))
    trips = shared_sim.status_after(time.monotonic())["watchdog_trips"]
    t_last = drive(robot, 0.4, 0.0, 0.6)
    assert robot.latest_odometry().v == pytest.approx(0.4)
    took = first_zero_velocity_after(robot, t_last)
    assert WATCHDOG - 0.05 < took < WATCHDOG + CYCLE + SLACK
    assert shared_sim.status_after(time.monotonic())["watchdog_trips"] == trips + 1


COMMANDER = """
import sys, time
from twinnav.robots.ros2 import Ros2Config, Ros2Robot
robot = Ros2Robot(Ros2Config(namespace={ns!r}, domain_id={domain}, twist_stamped=True))
assert robot.wait_connected(10.0)
print("ready", flush=True)
while True:
    robot.send_velocity(0.3, 0.0)
    time.sleep(0.05)
"""


def test_robot_stops_when_the_commanding_process_is_killed(shared_robot, dds_uri):
    robot = shared_robot
    wait_for(lambda: still(robot))
    code = COMMANDER.format(ns=NS_SHARED, domain=DOMAIN)
    env = dict(os.environ, CYCLONEDDS_URI=dds_uri)
    commander = subprocess.Popen([sys.executable, "-c", code], env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        ready, _, _ = select.select([commander.stdout], [], [], TIMEOUT)
        assert ready and commander.stdout.readline().strip() == "ready", commander.stderr.read()
        wait_for(lambda: robot.latest_odometry().v == pytest.approx(0.3))
        time.sleep(0.3)  # driving steadily
        t_kill = time.monotonic()
        commander.send_signal(signal.SIGKILL)  # no goodbye: no final zero command
        took = first_zero_velocity_after(robot, t_kill)
    finally:
        commander.kill()
        commander.wait(TIMEOUT)
    assert took < WATCHDOG + CYCLE + SLACK


@dataclass
class OddTwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    """Squats on TwistStamped's type name with another layout and a 0.8 MB payload."""

    blob: t.sequence[t.float64] = field(default_factory=list)


def test_malformed_commands_are_dropped_without_crashing_the_robot(shared_robot, shared_sim):
    robot = shared_robot
    wait_for(lambda: still(robot))
    topic = dds_topic(f"{NS_SHARED}/cmd_vel")
    qos = Ros2Config().cmd_vel_qos.to_dds(writer=True)
    raw = DomainParticipant(DOMAIN)
    writer = DataWriter(raw, Topic(raw, topic, m.TwistStamped), qos=qos)
    odd_participant = DomainParticipant(DOMAIN)  # one type per topic name and participant
    odd = DataWriter(odd_participant, Topic(odd_participant, topic, OddTwistStamped), qos=qos)
    wait_for(lambda: writer.get_publication_matched_status().current_count > 0)

    def stamped(v=0.3, omega=0.0, stamp=None, frame_id="base_link"):
        msg = m.velocity_to_twist_stamped(0.0, 0.0, time.time() if stamp is None else stamp)
        msg.header.frame_id = frame_id
        msg.twist.linear.x, msg.twist.angular.z = v, omega
        return msg

    nan, inf = math.nan, math.inf
    bad_stamp = stamped()
    bad_stamp.header.stamp = m.Time(sec=int(time.time()), nanosec=2_000_000_000)
    negative = stamped()
    negative.header.stamp = m.Time(sec=-5, nanosec=0)
    garbage = [
        stamped(v=nan), stamped(omega=-inf), stamped(v=nan, frame_id="x" * 1_000_000),
        bad_stamp, negative, stamped(stamp=time.time() - 5.0),  # 5 s old: stale on arrival
    ]  # fmt: skip
    t_sent = time.monotonic()
    for msg in garbage:
        writer.write(msg)
    odd.write(OddTwistStamped(blob=[nan] * 100_000))  # no match: the types disagree
    expected = {
        "cmd_vel/non_finite_command": 3, "cmd_vel/bad_stamp": 2, "cmd_vel/stale_command": 1,
    }  # fmt: skip
    wait_for(lambda: shared_sim.latest["drops"] == expected)
    shared_sim.status_after(t_sent + 0.3)  # and nothing else came of it
    assert shared_sim.latest["drops"] == expected
    assert odd.get_publication_matched_status().current_count == 0
    assert shared_sim.alive() and still(robot)
    assert robot.link_age() < 0.15  # still publishing
    # An absurd but finite command is a command: clamped to the A200's 1 m/s.
    writer.write(stamped(v=1e308))
    wait_for(lambda: robot.latest_odometry().v != 0.0)
    assert robot.latest_odometry().v == 1.0
    robot.stop()
    wait_for(lambda: still(robot))
    writer = odd = None
    for participant in (raw, odd_participant):
        participant.__del__()  # dds_delete now, with its writers


def test_sigterm_stops_robot_sim_cleanly(shared_sim, shared_robot):
    assert shared_sim.terminate() == 0
    final = shared_sim.final
    assert final["reason"] == "signal SIGTERM" and not final["collided"]
    assert final["published"]["scan"] > 50 and final["published"]["odom"] > 50
    assert "Traceback" not in "".join(shared_sim.stderr)


# -- the twin across processes -----------------------------------------------------------------


def test_twin_halts_when_the_robot_process_dies_and_resumes_with_a_new_one(dds_uri):
    ns = "/t_robot_sim_restart"
    sim = RobotSim(dds_uri, ns)
    start = sim.wait_start()
    robot = connect(Ros2Config(namespace=ns, domain_id=DOMAIN))
    nav = NavConfig()
    width, height = start["arena"]
    settings = TwinSettings(method="td3", realtime=True, max_steps=10_000)
    log = []  # (monotonic time, mode, reason, command) per cycle

    def on_cycle(rt, _verdict):
        log.append((time.monotonic(), rt.modes.mode, rt.modes.reason, rt.command))

    robot = ArenaFrame(robot, start["start_pose"])  # odometry starts at 0 (REP 105)
    rt = TwinRuntime(robot, width, height, start["goal"], GoToGoal(nav), settings, nav=nav,
                     on_cycle=on_cycle)  # fmt: skip
    mission = threading.Thread(target=rt.run, daemon=True)
    mission.start()
    second = None
    try:
        wait_for(lambda: robot.latest_odometry().x > 2.7)  # mid-mission, driving to the goal
        t_kill = time.monotonic()
        sim.kill()
        safety = SafetyCheck()

        def lost():
            scan, odom = robot.latest_scan(), robot.latest_odometry()
            return safety.stale(robot.now(), scan.stamp, odom.stamp) is not None

        wait_for(lost, timeout=2.0, poll=0.001)
        detected = time.monotonic() - t_kill
        assert detected <= STALE + 0.02 and robot.link_age() > STALE - 0.02
        # The runtime's own check halts the mission within one more control cycle.
        wait_for(lambda: log and log[-1][0] > t_kill + STALE + settings.control_dt)
        halted = [e for e in log if e[0] > t_kill and e[2].startswith("stale")]
        assert halted and halted[0][0] - t_kill <= STALE + settings.control_dt + 0.05
        assert all(e[3] == (0.0, 0.0) for e in list(log) if e[0] >= halted[0][0])
        # A new robot process: the data flows again, and its first odometry, from a new
        # publisher, arrives as it is: the pose jumps back to the new robot's start (x = 2.5).
        # (Whether the twin then halts on the jump is the twin's business, not the link's.)
        before = robot.latest_odometry().x
        assert before > 2.7
        second = RobotSim(dds_uri, ns, loopback_flag=True)
        second.wait_start()
        wait_for(lambda: robot.publisher_changes["odom"] >= 1, poll=0.001)
        assert robot.latest_odometry().x < 2.65 < before
        wait_for(lambda: not lost())
    finally:
        rt.settings.max_steps = 0  # ends run() after the current cycle
        mission.join(TIMEOUT)
        robot.close()
        sim.kill()
        if second is not None:
            assert second.terminate() == 0
    assert not mission.is_alive()


def run_twin_mission(dds_uri, ns, agent, nav, seed=7):
    """A td3 mission of the twin over Ros2Robot against robot-sim (easy room, ideal reality)."""
    sim = RobotSim(dds_uri, ns, scenario="easy", seed=seed)
    try:
        start = sim.wait_start()
        with connect(Ros2Config(namespace=ns, domain_id=DOMAIN)) as robot:
            width, height = start["arena"]
            settings = TwinSettings(method="td3", realtime=True, max_steps=200)
            robot = ArenaFrame(robot, start["start_pose"])  # odometry starts at 0 (REP 105)
            rt = TwinRuntime(robot, width, height, start["goal"], agent, settings, nav=nav)
            result = rt.run()
        assert sim.terminate() == 0
    finally:
        sim.kill()
    return start, result, sim.final


def test_twin_mission_across_processes_reaches_the_goal(dds_uri):
    nav = NavConfig()
    start, result, final = run_twin_mission(dds_uri, "/t_robot_sim_mission", GoToGoal(nav), nav)
    assert result.outcome == "success"
    assert final["reached_goal"] and not final["collided"]
    gx, gy = start["goal"]
    x, y, _ = result.trajectory[-1]
    assert math.hypot(gx - x, gy - y) < nav.goal_radius + 0.1
    assert 30 < result.steps < 150  # 3.4 m and a turn, paced by the wall clock


def test_pretrained_td3_mission_across_processes(dds_uri, shipped_model):
    from twinnav.experiments.missions import load_pretrained

    pre = load_pretrained(shipped_model)
    start, result, final = run_twin_mission(dds_uri, "/t_robot_sim_td3", pre.agent, pre.nav)
    gx, gy = start["goal"]
    x0, y0, _ = start["start_pose"]
    x, y, _ = result.trajectory[-1]
    assert not final["collided"] and result.outcome != "collision"
    assert result.outcome == "success" or (
        math.hypot(gx - x, gy - y) < math.hypot(gx - x0, gy - y0) - 0.5
    )


def test_robot_sim_user_errors_exit_2(dds_uri):
    from twinnav.robots.robot_sim import main

    assert main(["--scenario", "no-such-scenario", "--loopback"]) == 2
    assert main(["--reality", "no-such-profile"]) == 2
    assert main(["--namespace", "9lives", "--duration", "0.1"]) == 2
    assert main(["--peer", "10.0.0.2"]) == 2


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--interface", "nosuch0"], "--interface 'nosuch0': no such network interface"),
        (["--domain-id", "300"], "--domain-id must be in 0..232"),
        (["--domain-id", "-1", "--loopback"], "--domain-id must be in 0..232"),
    ],
)
def test_a_bad_interface_or_domain_id_is_one_line_before_any_dds(argv, words, tmp_path):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    code = f"import sys; from twinnav.robots.robot_sim import main; sys.exit(main({argv!r}))"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in done.stderr
    assert done.stdout == "" and list(tmp_path.iterdir()) == []  # no XML, no start line


def test_no_cyclone_xml_is_left_after_sigterm_and_a_killed_ones_is_swept(dds_uri, tmp_path):
    def xml_files():
        return sorted(tmp_path.glob("twinnav-cyclonedds-*.xml"))

    first = RobotSim(dds_uri, "/t_robot_sim_xml", loopback_flag=True, tmpdir=tmp_path)
    second = None
    try:
        first.wait_start()
        (left,) = xml_files()
        assert left.name.startswith(f"twinnav-cyclonedds-{first.proc.pid}-")
        first.kill()  # SIGKILL: nothing of ours runs, the file stays ...
        assert xml_files() == [left]
        second = RobotSim(dds_uri, "/t_robot_sim_xml", loopback_flag=True, tmpdir=tmp_path)
        second.wait_start()  # ... and the next robot-sim removes it (its pid is dead)
        (own,) = xml_files()
        assert own.name.startswith(f"twinnav-cyclonedds-{second.proc.pid}-")
        assert second.terminate() == 0
        assert xml_files() == []
    finally:
        first.kill()
        if second is not None:
            second.kill()
