"""The simulator's drive train (NavConfig.actuator_*): off, the paper's robot is unchanged; on,
the wheels do what the simulated physical Husky's (``robots.gap.DriveTrain``) do with the same
commands, and snapshots carry the wheels' speeds."""

import dataclasses
import math

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.robots.gap import DriveTrain
from twinnav.robots.reality import DEFAULT, HARSH
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import load_scenario

OPEN = Layout(robot=(3.0, 7.5, 0.0), goal=(17.0, 7.5), circles=(), boxes=(), dynamic=())


def _core(cfg: NavConfig) -> NavCore:
    core = NavCore(load_scenario("test-close"), 1, cfg)
    core.reset(0, OPEN)
    return core


def _commands(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(n, 2))


def drive_config(profile) -> NavConfig:
    return NavConfig(
        actuator_tau=profile.actuator_tau,
        max_linear_accel=profile.max_linear_accel,
        max_angular_accel=profile.max_angular_accel,
        command_latency=profile.command_latency,
    )


def test_without_a_drive_train_the_wheels_follow_the_command_at_once():
    core = _core(NavConfig())
    for a in _commands(20, 0):
        core.step(a.reshape(1, 2))
        v, om = core.config.action_to_twist(a)
        assert tuple(core.wheels[0]) == (float(v), float(om))
        assert tuple(core.twist[0]) == (float(v), float(om))


# the drive train models a latency under one control step (harsh's 0.15 s is not)
SLOW = dataclasses.replace(HARSH, command_latency=0.08)


@pytest.mark.parametrize("profile", [DEFAULT, SLOW], ids=["default", "harsh-ramps"])
def test_the_wheels_match_the_physical_robots_drive_train(profile):
    cfg = drive_config(profile)
    core = _core(cfg)
    train = DriveTrain(profile, h=cfg.dt, cmd_timeout=10.0)
    t = 0.0
    for a in _commands(60, 1):
        v, om = (float(x) for x in cfg.action_to_twist(a))
        train.send(t + profile.command_latency, v, om)
        mean_v, mean_w = train.run_step(t, stopped=False)
        x0, y0, th0 = core.poses[0]
        core.step(a.reshape(1, 2))
        assert core.wheels[0, 0] == pytest.approx(train.wheels[0], abs=1e-6)
        assert core.wheels[0, 1] == pytest.approx(train.wheels[1], abs=1e-6)
        # the arc is driven at the step's mean wheel speeds
        step = math.hypot(core.poses[0, 0] - x0, core.poses[0, 1] - y0)
        assert step == pytest.approx(abs(mean_v) * cfg.dt, abs=2e-3)
        dth = math.remainder(core.poses[0, 2] - th0, 2 * math.pi)
        assert dth == pytest.approx(mean_w * cfg.dt, abs=1e-6)
        t += cfg.dt


def test_a_lagging_robot_turns_later_than_the_paper_one():
    turn = np.array([[1.0, 1.0]])
    instant, lagging = _core(NavConfig()), _core(drive_config(DEFAULT))
    for _ in range(5):
        instant.step(turn)
        lagging.step(turn)
    assert instant.poses[0, 2] == pytest.approx(0.5)
    assert 0.05 < lagging.poses[0, 2] < 0.25  # 1 rad/s^2: about 0.125 rad after 0.5 s
    assert lagging.wheels[0, 1] < 0.6


def test_snapshots_carry_the_wheels():
    core = _core(drive_config(DEFAULT))
    for _ in range(4):
        core.step(np.array([[1.0, 0.5]]))
    snap = core.snapshot(0)
    core.step(np.array([[1.0, -1.0]]))
    after = core.poses[0].copy()
    core.restore(0, snap)
    core.step(np.array([[1.0, -1.0]]))
    assert np.array_equal(core.poses[0], after)
    old = {k: v for k, v in snap.items() if k != "wheels"}  # a snapshot from before the field
    core.restore(0, old)
    assert tuple(core.wheels[0]) == (0.0, 0.0)


@pytest.mark.parametrize(
    "bad",
    [{"actuator_tau": -0.1}, {"max_linear_accel": 0.0}, {"max_angular_accel": math.inf},
     {"command_latency": 0.1}, {"actuator_tau": math.nan}],
)  # fmt: skip
def test_impossible_drive_trains_are_refused(bad):
    with pytest.raises(ValueError, match="actuator_tau"):
        NavConfig(**bad)


def test_the_drive_train_round_trips_through_a_dict():
    cfg = drive_config(DEFAULT)
    assert NavConfig.from_dict(cfg.to_dict()) == cfg and cfg.has_drive_train
    assert not NavConfig().has_drive_train


def test_the_simulated_physical_robot_lags_once_whatever_the_model_was_trained_on():
    from twinnav.robots.simulated import SimulatedRobot

    robots = [SimulatedRobot("test-close", DEFAULT, seed=0, config=cfg)
              for cfg in (NavConfig(), drive_config(DEFAULT))]  # fmt: skip
    assert not any(r.world_config.has_drive_train for r in robots)
    for r in robots:
        for _ in range(10):
            r.send_velocity(1.0, 1.0)
            r.advance(0.1)
    a, b = (r.truth()["pose"] for r in robots)
    assert a == pytest.approx(b)
