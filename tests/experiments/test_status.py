"""The status line of `twin` and `eval`: once a second of mission time, silent with --quiet."""

import io
import re

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.experiments.status import StatusLine, with_status
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.runtime import TwinRuntime, TwinSettings

LINE = re.compile(r"t +([\d.]+) s \| (\w+) +\| clearance ([\d.]+) m \| goal ([\d.]+) m \| v ")


class Forward:
    """Drives straight on at 0.3 m/s: the mission moves without any training."""

    def __init__(self, nav: NavConfig):
        self.action = nav.twist_to_action(0.3, 0.0)

    def act(self, obs, noise_sigma: float = 0.0, rng=None):
        return np.broadcast_to(self.action, np.asarray(obs).shape[:-1] + (2,)).copy()


def _mission(on_cycle, steps=42):
    nav = NavConfig()
    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "ideal", seed=0, config=nav)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Forward(nav),
                     TwinSettings(method="td3", max_steps=steps), nav=nav,
                     on_cycle=on_cycle, say=None)  # fmt: skip
    rt.run()
    return rt


def test_one_line_per_second_of_mission_time_with_mode_clearance_and_goal():
    out = io.StringIO()
    status = StatusLine(stream=out)
    seen = []
    _mission(with_status(lambda rt, v: seen.append(rt.clock), status))
    lines = out.getvalue().splitlines()
    found = [LINE.search(line) for line in lines]
    assert all(found), lines
    times = [float(m.group(1)) for m in found]
    assert len(seen) == 42 and times[0] == 0.0 and len(times) == 5  # 0, 1, 2, 3, 4 s of 4.2 s
    assert np.allclose(np.diff(times), 1.0, atol=0.11), times
    goals = [float(m.group(4)) for m in found]
    assert goals[-1] < goals[1]  # driving towards the goal at 0.3 m/s
    assert {m.group(2) for m in found} <= {"AUTONOMOUS", "HALTED"}


def test_retraining_progress_is_a_line_at_most_once_a_second():
    out = io.StringIO()
    status = StatusLine(stream=out)
    for k in range(5):  # five statuses in far less than a second: one line
        status.on_retrain({"episodes": k, "successes": 1, "last_outcome": "collision",
                           "seconds": 0.1 * k, "budget_used": 0.25})  # fmt: skip
    assert out.getvalue() == (
        "retraining: episode 0 | 1 successes | last collision | 0 s | 25 % of the budget\n"
    )


def test_quiet_is_an_option_of_twin_and_eval():
    from twinnav.cli import build_parser

    parser = build_parser()
    for cmd in ("twin", "eval"):
        assert parser.parse_args([cmd, "--quiet"]).quiet
        assert not parser.parse_args([cmd]).quiet
