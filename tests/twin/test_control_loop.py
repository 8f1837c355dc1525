"""The control loop never throws at the robot: bad data, a bad action, an error, a lost or
restarted robot each stop it first and say why (through ``TwinRuntime``'s public interface)."""

from dataclasses import replace

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.runtime import TwinRuntime, TwinSettings
from twinnav.twin.watchdog import WatchSettings
from twinnav.types import Link, Mode, Outcome, Risk


class FixedPolicy:
    """Always the same action (a NaN one stands in for a broken policy file)."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=np.float32)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def ahead(v: float = 0.3) -> FixedPolicy:
    return FixedPolicy(NavConfig().twist_to_action(v, 0.0))


class Faulty:
    """A simulated robot whose data turns bad while ``now()`` is in [start, end): ``scan`` and
    ``odom`` map the true message to the one the twin gets. Every call to the robot is logged."""

    def __init__(self, robot, start=1.0, end=float("inf"), scan=None, odom=None, calls=None):
        self.robot, self.start, self.end = robot, start, end
        self.scan_fault, self.odom_fault = scan, odom
        self.calls = [] if calls is None else calls

    def __getattr__(self, name):  # truth(), advance(), goal: the simulation's own
        return getattr(self.robot, name)

    def _bad(self) -> bool:
        return self.start <= self.robot.now() < self.end

    def now(self):
        return self.robot.now()

    def latest_scan(self):
        scan = self.robot.latest_scan()
        return self.scan_fault(scan) if self._bad() and self.scan_fault else scan

    def latest_odometry(self):
        odom = self.robot.latest_odometry()
        return self.odom_fault(odom) if self._bad() and self.odom_fault else odom

    def send_velocity(self, v, omega):
        self.calls.append(("send_velocity", v, omega))
        self.robot.send_velocity(v, omega)

    def stop(self):
        self.calls.append(("stop",))
        self.robot.stop()


def mission(policy, fault=None, method="td3dt", max_steps=40, watch=None, **fault_kw):
    """A run on test-static (ideal reality) through a :class:`Faulty` robot; what it said too."""
    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "ideal", seed=0)
    said = []
    faulty = Faulty(robot, calls=said, **fault_kw) if fault is None else fault(robot, said)
    st = TwinSettings(method=method, max_steps=max_steps, max_retrainings=0,
                      watch=watch or WatchSettings())  # fmt: skip
    rt = TwinRuntime(faulty, sc.width, sc.height, sc.goal, policy, st,
                     buffers=(None, None, None), say=lambda m: said.append(("say", m)))  # fmt: skip
    return rt, robot, rt.run(), said


def halts(result):
    return [t for t in result.transitions if t.target == Mode.HALTED]


@pytest.mark.parametrize("method", ["td3", "td3dt"])
def test_a_non_finite_action_halts_the_robot_for_an_operator(method):
    rt, robot, result, said = mission(FixedPolicy([np.nan, 0.0]), method=method)
    assert result.outcome == Outcome.OPERATOR_NEEDED and result.steps == 0
    assert not any(c[0] == "send_velocity" for c in said)  # nothing but zero velocity sent
    assert robot.truth()["pose"][:2] == pytest.approx((2.5, 7.5))
    assert "non-finite action" in halts(result)[0].reason
    assert [e["kind"] for e in result.events] == [Risk.NON_FINITE]


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ({"odom": lambda o: replace(o, x=float("nan"))}, "non-finite odometry (x)"),
        ({"scan": lambda s: replace(s, stamp=float("inf"))}, "non-finite scan stamp"),
        ({"scan": lambda s: replace(s, angles=np.full_like(s.angles, np.nan))}, "scan angles"),
    ],
)
def test_non_finite_data_halts_at_once_and_is_said_once(fault, expected):
    rt, robot, result, said = mission(ahead(), max_steps=30, **fault)
    first = halts(result)[0]
    assert expected in first.reason and first.time == pytest.approx(1.0, abs=0.11)
    assert rt.link == Link.STALE
    moved_at_halt = [c for c in said if c[0] == "send_velocity"]
    assert moved_at_halt and said[-1] == ("stop",)
    assert robot.truth()["pose"][0] < 2.5 + 0.3 * 1.2  # it stopped within a cycle
    messages = [m for kind, *m in said if kind == "say"]
    assert len(messages) == 1 and expected in messages[0][0]
    assert result.outcome == Outcome.TIMEOUT  # 3 s: short of lost_after_s (10 s)


def test_a_robot_whose_data_stops_is_said_stale_then_lost():
    frozen = {}

    def freeze(key):
        return lambda msg: frozen.setdefault(key, msg)

    watch = WatchSettings(lost_after_s=2.0, stale_report_s=0.5)
    rt, robot, result, said = mission(ahead(), max_steps=200, watch=watch,
                                      scan=freeze("scan"), odom=freeze("odom"))  # fmt: skip
    assert result.outcome == Outcome.ROBOT_LOST and rt.link == Link.LOST
    assert result.steps * 0.1 == pytest.approx(1.0 + 0.3 + 2.0, abs=0.25)
    messages = [m[0] for kind, *m in said if kind == "say"]
    assert len(messages) == 2  # said once when stale, once when lost: no flood
    assert messages[0].startswith("stale") and "robot-lost" in messages[1]
    assert halts(result)[0].reason.startswith("stale")
    assert result.transitions[-1].reason == Outcome.ROBOT_LOST


def test_an_error_inside_a_cycle_stops_the_robot_first_and_ends_the_mission():
    class Breaks(Faulty):
        def latest_scan(self):
            if self.robot.now() >= 1.0:
                raise RuntimeError("driver fault")
            return self.robot.latest_scan()

    rt, robot, result, said = mission(ahead(), fault=lambda r, calls: Breaks(r, calls=calls))
    assert result.outcome == Outcome.ERROR and result.outcome.exit_code == 3
    assert "RuntimeError: driver fault" in result.error  # the traceback is kept
    last_drive = max(k for k, c in enumerate(said) if c[0] == "send_velocity")
    assert said[last_drive + 1] == ("stop",)  # zero velocity came first ...
    assert said[last_drive + 2][0] == "say" and "driver fault" in said[last_drive + 2][1]
    assert result.events[-1]["kind"] == Risk.ERROR  # ... then the report
    assert rt.modes.mode == Mode.DONE


def test_an_odometry_jump_holds_the_twin_until_it_re_localises():
    """Odometry 2.8 m off for half a second (an odometry node restarted): the twin halts, and
    drives on only once a fresh wall match agrees with the pose again."""
    shift = lambda o: replace(o, x=o.x + 2.0, y=o.y + 2.0)  # noqa: E731
    rt, robot, result, said = mission(ahead(), max_steps=50, odom=shift, start=1.5, end=2.0)
    jump = [t for t in halts(result) if "odometry jump" in t.reason]
    assert jump and jump[0].time == pytest.approx(1.5, abs=0.11)
    kinds = [e["kind"] for e in result.events]
    assert kinds.count(Risk.ODOMETRY_JUMP) == 2  # there and back again
    assert any("re-localised" in e["message"] for e in result.events)
    resumed = [t for t in result.transitions if t.target == Mode.AUTONOMOUS and t.time > 2.0]
    assert resumed and resumed[0].time >= 2.0 + 0.2  # 3 matched scans after the jump back
    assert robot.truth()["pose"][0] > 2.5 + 0.3 * 3.0  # and it drove on
    assert result.outcome == Outcome.TIMEOUT


def test_an_odometry_jump_that_never_re_localises_keeps_the_robot_halted():
    shift = lambda o: replace(o, x=o.x + 2.0, y=o.y + 2.0)  # noqa: E731
    rt, robot, result, said = mission(ahead(), max_steps=40, odom=shift, start=1.5)
    x_then = [c for c in said if c[0] == "send_velocity"]
    assert halts(result)[-1].reason.startswith("odometry jump")
    assert rt.modes.log[-2].target == Mode.HALTED  # halted up to the end
    assert robot.truth()["pose"][0] < 2.5 + 0.3 * 1.7  # no metre driven after 1.5 s
    assert len(x_then) <= 16 and result.outcome == Outcome.TIMEOUT


def test_a_robot_that_never_sends_data_is_waited_for_then_lost():
    watch = WatchSettings(lost_after_s=1.0)
    rt, robot, result, said = mission(ahead(), max_steps=100, watch=watch, start=0.0,
                                      scan=lambda s: None, odom=lambda o: None)  # fmt: skip
    assert halts(result)[0].reason == "no scan yet" and 10 <= result.steps <= 11  # 1 s
    assert result.outcome == Outcome.ROBOT_LOST and rt.link == Link.LOST
    assert not any(c[0] == "send_velocity" for c in said)
