"""The spin recovery: in a dead end, facing its closed end, with the goal behind it, a policy that
only drives straight ahead gets out where the twin would otherwise halt at once; the turn passes
the same look-ahead (no collision, never closer to anything), counts in the report as the twin's,
and the paper's methods (no planner) never turn."""

import dataclasses
import math

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.suite import suite_world
from twinnav.twin.recovery import STOP_FIRST, Recovery
from twinnav.twin.runtime import TwinRuntime, TwinSettings
from twinnav.types import Risk

WORLD = 6  # the dead end 6.8 m deep and 2.6 m wide: straight ahead keeps the 1 m clearance rule


class Straight:
    """Drives straight ahead at 0.5 m/s whatever it sees: no way to turn round by itself."""

    action = NavConfig().twist_to_action(0.5, 0.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def _mission(recovery: str, planner: str = "astar", steps: int = 300, retrainings: int = 0):
    sc = suite_world("cul-de-sac", WORLD, seed=0)  # 2.6 m wide, the robot facing its closed end
    robot = SimulatedRobot(sc, "ideal", seed=0)
    # the spin alone: the path follower (tests/twin/test_follow.py) would turn it round too
    st = TwinSettings(method="td3dt", planner=planner, recovery=recovery, max_steps=steps,
                      max_retrainings=retrainings, follow=False)  # fmt: skip
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Straight(), st,
                     buffers=(None, None, None), say=None)  # fmt: skip
    return sc, robot, rt, rt.run()


def _facing_exit(pose, sc) -> float:
    """[rad] how far the robot's heading is off the dead end's way out (its open end)."""
    *_, closed = sorted(sc.obstacles, key=lambda b: -max(b.length, b.width))  # the short one
    sides = [b for b in sc.obstacles if b is not closed]
    cx, cy = (sum(b.x for b in sides) / 2, sum(b.y for b in sides) / 2)  # the dead end's middle
    out = math.atan2(cy - closed.y, cx - closed.x)
    return abs(math.remainder(pose[2] - out, 2 * math.pi))


def test_turning_on_the_spot_faces_a_straight_driver_out_of_a_dead_end():
    sc, robot, rt, res = _mission("spin")
    truth = robot.truth()
    assert res.physical_collisions == 0 and not truth["collided"]
    assert truth["min_clearance_so_far"] >= 0.7
    assert res.recovery_steps > 0
    assert any("turning on the spot" in e["message"] for e in res.events)
    assert _facing_exit(sc.robot, sc) > math.radians(150)  # it started facing the closed end ...
    assert _facing_exit(truth["pose"], sc) < math.radians(45)  # ... and turned to the way out


def test_without_the_recovery_the_same_robot_halts_facing_the_closed_end():
    sc, robot, _, res = _mission("none")
    assert res.outcome == "operator-needed" and res.recovery_steps == 0
    assert _facing_exit(robot.truth()["pose"], sc) > math.radians(150)


def test_the_paper_methods_without_a_planner_never_turn():
    _, _, rt, res = _mission("spin", planner="none", steps=50)
    assert rt.recovery is None and res.recovery_steps == 0


def test_a_turn_that_would_come_closer_is_refused():
    from twinnav.envs.core import NavCore
    from twinnav.sim.layout import Layout

    sc = suite_world("cul-de-sac", 0, seed=0)  # 2.1 m wide, closed at x = 7.87 m
    cfg = NavConfig(actuator_tau=0.1, max_linear_accel=1.0, max_angular_accel=1.0)
    core = NavCore(sc, 1, cfg)
    x, y, yaw = 9.0, sc.robot[1], math.pi  # 1.1 m before the closed end, facing it
    core.reset(0, Layout(robot=(x, y, yaw), goal=(12.0, y), circles=(), boxes=sc.obstacles,
                         dynamic=()))  # fmt: skip
    rec = Recovery()
    core.set_wheels(0, 0.0, 0.0)  # standing: the turn keeps the clearance
    before = core.poses[0].copy()
    assert rec.turn(core, Risk.PREDICTED_COLLISION, True) is not None
    assert np.array_equal(core.poses[0], before)  # the look-ahead left the world as it was
    rec = Recovery()
    core.set_wheels(0, 1.0, 0.0)  # rolling at 1 m/s into the wall: the ramp cannot stop it in time
    assert rec.turn(core, Risk.PREDICTED_COLLISION, True) == STOP_FIRST  # the e-stop first
    assert rec.turn(core, Risk.PREDICTED_COLLISION, True) is None  # still rolling: halt for good
    core.set_wheels(0, 0.0, 0.0)
    assert isinstance(rec.turn(core, Risk.PREDICTED_COLLISION, True), np.ndarray)  # now it turns
    assert Recovery().turn(core, Risk.NO_PROGRESS, True) is None  # not a risk a turn answers
    assert Recovery().turn(core, Risk.PREDICTED_COLLISION, False) is None  # no path: no turn


@pytest.mark.parametrize("bad", ["wiggle", ""])
def test_an_unknown_recovery_is_refused(bad):
    sc = suite_world("cul-de-sac", 0, seed=0)
    with pytest.raises(ValueError, match="recovery"):
        TwinRuntime(None, sc.width, sc.height, sc.goal, None,
                    TwinSettings(planner="astar", recovery=bad))  # fmt: skip


@pytest.mark.shipped_model
def test_a_robot_rolling_at_a_wall_is_stopped_before_it_turns(shipped_model):
    # suite-doorway-0-008: at 1 m/s towards the wall when the clearance rule fires; a turn
    # command is ramped (1 m/s^2) and rolled on into the wall; the e-stop first does not
    from twinnav.experiments.missions import run_mission
    from twinnav.experiments.pretrained import load_pretrained

    pre = load_pretrained(str(shipped_model))
    # the world's step limit long enough that the retraining's validations are not cut short by
    # the steps the mission has left (the mission ends at its second halt anyway, for an
    # operator)
    world = dataclasses.replace(suite_world("doorway", 8, seed=0), max_steps=600)
    # the twin's robot on the policy's instant wheels: its look-ahead misses the ramp (with the
    # physical robot's drive train, the default, the twin sees it coming and never gets there)
    # (the path follower off: with it the robot never comes to that halt)
    st = TwinSettings(planner="astar", max_retrainings=1, drive_train="model", follow=False)
    rep = run_mission(world, "td3dt", pre, seed=0, reality="default", settings=st)
    assert rep.physical_collisions == 0 and rep.min_clearance_m >= 0.7, rep.summary()
    stops = [t for t in rep.transitions if "stopping to turn on the spot" in str(t.reason)]
    assert stops, rep.summary()
