"""The twin's safety net: modes, the look-ahead stopping a reckless policy, stale data."""

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.modes import IllegalTransition, Mode, ModeMachine
from twinnav.twin.runtime import TwinRuntime, TwinSettings, observation_from_scan


class FixedPolicy:
    """Always the same twist: stands in for a policy that would drive into trouble."""

    def __init__(self, v, omega):
        self.action = NavConfig().twist_to_action(v, omega)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def test_mode_machine_logs_transitions_and_rejects_illegal_ones():
    m = ModeMachine()
    seen = []
    m.subscribe(seen.append)
    m.to(Mode.HALTED, 1.0, "clearance 0.9 m")
    m.to(Mode.RETRAINING, 1.0, "clearance 0.9 m")
    m.to(Mode.HUMAN, 1.5, "operator")
    m.to(Mode.AUTONOMOUS, 9.0, "validated")
    assert [t.target for t in m.log] == [Mode.HALTED, Mode.RETRAINING, Mode.HUMAN, Mode.AUTONOMOUS]
    assert seen == m.log and m.log[0].time == 1.0 and m.log[0].reason == "clearance 0.9 m"
    assert m.to(Mode.AUTONOMOUS, 9.1, "again") is None  # no-op
    with pytest.raises(IllegalTransition):
        m.to(Mode.RETRAINING, 9.2, "skipping the halt")


def runtime(policy, scenario="test-close", method="td3dt", profile="ideal", **kw):
    sc = load_scenario(scenario)
    robot = SimulatedRobot(sc, profile, seed=0)
    st = TwinSettings(method=method, max_steps=kw.pop("max_steps", 200), max_retrainings=0)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, policy, st,
                     buffers=(None, None, None), **kw)  # fmt: skip
    return rt, robot


@pytest.mark.parametrize(
    ("scenario", "profile", "drives_m"),
    [("test-close", "ideal", 0.0), ("test-close", "default", 0.0), ("test-static", "default", 4.0)],
)
def test_safety_check_stops_a_policy_driving_straight_into_an_obstacle(scenario, profile, drives_m):
    rt, robot = runtime(FixedPolicy(1.0, 0.0), scenario=scenario, profile=profile)
    result = rt.run()
    truth = robot.truth()
    assert result.outcome == "operator-needed"  # halted, and retraining was not allowed here
    assert not truth["collided"] and result.physical_collisions == 0
    assert truth["min_clearance_so_far"] >= 0.7
    assert rt.modes.mode == Mode.DONE
    halts = [t for t in result.transitions if t.target == Mode.HALTED]
    assert halts and ("clearance" in halts[-1].reason or "collision" in halts[-1].reason)
    # test-close: the 1.5 s look-ahead sees the obstacle 1.1 m ahead at once; test-static: the
    # robot drives until the circle at (10, 8.5) is within reach of the look-ahead
    assert robot.truth()["pose"][0] >= 2.5 + drives_m


def test_the_same_policy_without_the_twin_collides():
    rt, robot = runtime(FixedPolicy(1.0, 0.0), method="td3")
    result = rt.run()
    assert result.outcome == "collision" and result.physical_collisions == 1


class FrozenSensors:
    """A robot whose scans stop arriving after ``after`` seconds (odometry keeps coming)."""

    def __init__(self, robot, after):
        self.robot, self.after, self.frozen = robot, after, None

    def __getattr__(self, name):
        return getattr(self.robot, name)

    def latest_scan(self):
        scan = self.robot.latest_scan()
        if self.robot.now() >= self.after:
            if self.frozen is None:
                self.frozen = scan
            return self.frozen
        return scan


def test_stale_scans_halt_the_robot():
    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "ideal", seed=0)
    frozen = FrozenSensors(robot, after=1.0)
    st = TwinSettings(method="td3dt", max_steps=40, max_retrainings=0)
    rt = TwinRuntime(frozen, sc.width, sc.height, sc.goal, FixedPolicy(0.5, 0.0), st,
                     buffers=(None, None, None))  # fmt: skip
    result = rt.run()
    stale = [t for t in result.transitions if t.target == Mode.HALTED]
    assert stale and stale[0].reason.startswith("stale scan")
    # halted within 0.3 s of the last scan (plus one cycle)
    assert stale[0].time <= 1.0 + 0.3 + 0.1 + 1e-9
    assert robot.truth()["pose"][0] < 2.5 + 0.5 * (1.0 + 0.4) + 0.05  # it stopped moving
    assert result.outcome == "timeout"


class DitherPolicy:
    """Forwards after backwards after forwards: a reactive policy dithering in front of
    something it will not pass (the previous action is in the observation)."""

    def __init__(self, speed=0.3):
        cfg = NavConfig()
        self.ahead, self.back = cfg.twist_to_action(speed, 0.0), cfg.twist_to_action(-speed, 0.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs, dtype=np.float32)
        forward = obs[..., -2] < 0.5 * (self.ahead[0] + self.back[0])  # went back last
        a = np.where(forward[..., None], self.ahead, self.back).astype(np.float32)
        return a.reshape(obs.shape[:-1] + (2,))


def test_a_robot_dithering_on_one_spot_is_halted_as_stalled_long_before_no_progress():
    rt, robot = runtime(DitherPolicy(), scenario="test-static", max_steps=150)
    result = rt.run()
    halts = [t for t in result.transitions if t.target == Mode.HALTED and t.time > 0.0]
    stall_s = rt.safety.settings.stall_s
    assert halts and halts[0].reason.startswith("stalled")
    assert stall_s < halts[0].time <= stall_s + 1.0  # not the 20 s no-progress rule
    assert result.outcome == "operator-needed" and result.physical_collisions == 0


def test_with_a_planner_a_replan_does_not_restart_the_stall_rule():
    """A dithering robot's path to the goal grows and shrinks by the dither at every replan; a
    replan does not move the robot, so the stall rule still halts it."""
    import dataclasses

    sc = load_scenario("test-static")
    # (the path follower off: it would drive the stalled robot on, tests/twin/test_follow.py)
    st = TwinSettings(method="td3dt", max_steps=150, max_retrainings=0, planner="astar",
                      follow=False)  # fmt: skip
    rt = TwinRuntime(SimulatedRobot(sc, "ideal", seed=0), sc.width, sc.height, sc.goal,
                     DitherPolicy(), st, buffers=(None, None, None))  # fmt: skip
    plan, cycles = rt.navigator.step, []

    def step(pos, now):  # every cycle a replan, the path 0.3 m longer every other one
        cycles.append(now)
        nav = plan(pos, now)
        return dataclasses.replace(nav, replanned="map", progress=16.0 + 0.3 * (len(cycles) % 2))

    rt.navigator.step = step
    result = rt.run()
    halts = [t for t in result.transitions if t.target == Mode.HALTED and t.time > 0.2]
    assert halts and halts[0].reason.startswith("stalled"), halts
    assert halts[0].time <= rt.safety.settings.stall_s + 2.0


def test_a_halt_on_no_progress_retrains_strictly_and_a_collision_risk_does_not():
    """The retraining after a stall halt validates with the stall rule (``strict``); the one
    after the look-ahead's risk validates as before. Either is told the control steps the
    mission has left, which its validations must reach the goal within."""
    from twinnav.twin.retrain import RetrainResult

    def first_retraining(policy, scenario):
        sc = load_scenario(scenario)
        st = TwinSettings(method="td3dt", max_steps=150, max_retrainings=1)
        rt = TwinRuntime(SimulatedRobot(sc, "ideal", seed=0), sc.width, sc.height, sc.goal,
                         policy, st, buffers=(None, None, None))  # fmt: skip
        asked = []

        def run(source, human=None, on_status=None, abort=None, strict=False, steps_left=None):
            asked.append((strict, steps_left))  # no retraining: the mission ends for an operator
            return RetrainResult(False, 0, 0, 0.0, 0, 0, "not retrained in this test")

        rt.retrainer.run = run
        result = rt.run()
        return [(s, 150 - left) for s, left in asked], result.steps, result.retrainings[0]["reason"]

    asked, steps, reason = first_retraining(DitherPolicy(), "test-static")
    assert steps > 0 and asked == [(True, steps)] and reason.startswith("stalled")
    asked, steps, reason = first_retraining(FixedPolicy(1.0, 0.0), "test-close")
    assert asked == [(False, steps)] and "collision" in reason


def test_the_stall_rule_spares_a_robot_that_drives_and_one_that_holds_for_a_mover():
    from twinnav.envs.core import NavCore
    from twinnav.twin.safety import SafetyCheck

    sc = load_scenario("test-static")
    core = NavCore([sc], 1, NavConfig())
    core.reset(0)
    check = SafetyCheck()
    policy = FixedPolicy(0.0, 0.0).act
    x0, y0 = float(core.poses[0, 0]), float(core.poses[0, 1])
    # driving 0.1 m/s in a slow circle of 0.6 m radius: never 6 s near one spot
    for k in range(150):
        t = 0.1 * k
        core.poses[0, 0] = x0 + 0.6 * np.cos(t / 6.0)
        core.poses[0, 1] = y0 + 0.6 * np.sin(t / 6.0)
        v = check.check(core, policy, t, 0.1, progress=10.0 - 0.05 * k)
        assert v.kind is None, (t, v.risk)
    core.poses[0, :2] = x0, y0
    for k in range(150, 300):  # standing still: a hold for a mover restarts the stall clock
        check.restart_stall()
        assert check.check(core, policy, 0.1 * k, 0.1, progress=2.0 - 0.01 * k).kind is None
    risks = [check.check(core, policy, 0.1 * k, 0.1, progress=0.5).risk for k in range(300, 380)]
    first = next(k for k, r in enumerate(risks) if r is not None)
    assert risks[first].startswith("stalled") and 0.1 * first >= check.settings.stall_s - 1e-9


def test_raw_observation_treats_nan_and_inf_as_no_return():
    from twinnav.robots.base import Odometry, Scan

    cfg = NavConfig()
    angles = cfg.beam_angles()
    ranges = np.full(len(angles), np.inf)
    ranges[90] = np.nan  # straight ahead invalid
    ranges[91] = 2.0
    obs = observation_from_scan(Scan(0.0, angles, ranges), Odometry(0, 1, 1, 0, 0, 0), (4.0, 1.0),
                                np.zeros(2), cfg)  # fmt: skip
    assert np.isfinite(obs).all()
    assert obs[10] == pytest.approx(0.2)  # the one valid return, in its sector
    assert obs[:10].min() == 1.0 and obs[20] == pytest.approx(0.3)


# -- with the shipped model --------------------------------------------------------------------


def test_twin_mission_end_to_end_on_the_ideal_profile_reaches_the_goal(shipped_model):
    from twinnav.experiments.missions import load_pretrained, run_mission

    pre = load_pretrained()
    rep = run_mission("test-dense", "td3dt", pre, reality="ideal", seed=0)
    assert rep.outcome == "success" and rep.physical_collisions == 0
    assert rep.min_clearance_m >= 0.7


def test_retraining_resolves_a_small_crafted_trap_within_budget(shipped_model):
    import copy

    from twinnav.envs.core import NavCore
    from twinnav.experiments.missions import load_pretrained, rehearsal_buffers
    from twinnav.sim.layout import Layout
    from twinnav.sim.scenario import Box, Scenario
    from twinnav.twin.retrain import Retrainer, RetrainSettings

    pre = load_pretrained()
    robot, goal = (3.4, 4.0, 0.0), (7.5, 4.0)
    sc = Scenario("trap", 10.0, 8.0, robot, goal)
    core = NavCore(sc, 1, pre.nav)
    core.reset(0, Layout((), (Box(5.0, 4.0, 0.4, 2.0, 0.0),), (), robot, goal))  # a wall ahead
    agent = copy.deepcopy(pre.agent)
    # the budget is the default one, in updates: the same outcome on any machine's load
    r = Retrainer(agent, *rehearsal_buffers(agent, pre.nav, steps=5000, seed=0),
                  settings=RetrainSettings(), seed=0)  # fmt: skip
    before, _ = r.validate(core, core.snapshot(0))
    assert not before  # the pre-trained policy does not get past this wall
    result = r.run(core)
    assert result.success and result.reason == "validated", result
    assert r.validate(core, core.snapshot(0))[0]


def test_retraining_with_a_human_restarts_the_behaviour_cloning_decay():
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.envs.core import NavCore
    from twinnav.experiments.missions import rehearsal_buffers
    from twinnav.human.operators import ScriptedHuman
    from twinnav.twin.retrain import Retrainer, RetrainSettings

    agent = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000))
    agent.updates = 50_000  # as a pre-trained agent: a schedule from update 0 has long decayed
    assert agent.bc_weight() == 0.0
    sc = load_scenario("test-close")
    core = NavCore(sc, 1)
    core.reset(0)
    settings = RetrainSettings(max_episodes=2, max_seconds=5, demo_bc_weight=0.5, worlds=2)
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=500), settings=settings)
    r.run(core, human=ScriptedHuman(sc.width, sc.height))
    assert agent.bc_start >= 50_000 and agent.bc_weight_start == 0.5


def test_human_assisted_retraining_uses_the_demonstrations_three_ways():
    """Demo rows in every batch, Q-filtered cloning on, episodes restarted on the human's way."""
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.envs.core import NavCore
    from twinnav.experiments.missions import rehearsal_buffers
    from twinnav.human.operators import ScriptedHuman
    from twinnav.twin.retrain import Retrainer, RetrainSettings

    agent = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000))
    sc = load_scenario("test-close")
    core = NavCore(sc, 1)
    core.reset(0)
    settings = RetrainSettings(max_episodes=24, max_seconds=30, worlds=4, episode_steps=40,
                               demo_resets=1.0, validate_every=1000)  # fmt: skip
    sampler, replay, priority = rehearsal_buffers(agent, NavConfig(), steps=500)
    r = Retrainer(agent, sampler, replay, priority, settings=settings)
    seen, depth = [], [0]  # demo rows per update batch; the sampler calls itself inside
    real_sample = sampler.sample

    def spy(*args, **kwargs):
        depth[0] += 1
        try:
            batch = real_sample(*args, **kwargs)
        finally:
            depth[0] -= 1
        if depth[0] == 0:
            seen.append(int(batch.is_demo.sum()))
        return batch

    sampler.sample = spy
    result = r.run(core, human=ScriptedHuman(sc.width, sc.height))
    assert result.human_steps > 0 and priority.num_demos == result.human_steps
    first_demo = next(k for k, d in enumerate(seen) if d > 0)
    share = round(agent.config.batch_size * settings.demo_fraction)  # 10 of Table I's 40
    assert share == 10 and all(d >= share for d in seen[first_demo:])  # every batch from then
    starts = [e["start"] for e in result.per_episode]
    assert "human path" in starts  # agent episodes began on the human's way ...
    assert all(e["start"] == "halt" for e in result.per_episode if e["human"])  # ... not world 0
    assert agent.bc_decay_updates == settings.demo_bc_updates


def test_the_twin_localises_against_the_walls_and_the_baseline_drifts(shipped_model):
    """Same mission, default reality: the pose driven on, against the simulator's truth."""
    from twinnav.experiments.missions import load_pretrained, run_mission

    pre = load_pretrained()
    errors = {}
    for method, localize in (("td3", True), ("td3dt", False), ("td3dt", True)):
        st = TwinSettings(localize=localize, max_retrainings=0)  # stop at the first learning halt
        rep = run_mission("test-gap", method, pre, reality="default", seed=0, settings=st)
        assert rep.steps > 50  # it drove some metres before it ended
        errors[method, localize] = rep.max_pose_error_m
    assert errors["td3dt", True] < 0.05  # localised: a few cm
    assert errors["td3dt", False] > 2 * errors["td3dt", True]  # raw odometry drifts
    assert errors["td3", True] > 0.1  # the baseline drives on raw odometry


def _robot_near_a_circle(clearance: float, yaw: float = 0.0):
    """A robot with a circle (radius 0.3 m) this close ahead (yaw 0: facing it), its goal
    beyond."""
    from twinnav.envs.core import NavCore
    from twinnav.sim.layout import Layout
    from twinnav.sim.scenario import Circle, Scenario

    robot, goal = (3.0, 4.0, yaw), (8.0, 6.5)
    core = NavCore(Scenario("inside", 10.0, 8.0, robot, goal), 1)
    core.reset(0, Layout((Circle(3.0 + clearance + 0.3, 4.0, 0.3),), (), (), robot, goal))
    assert core.clearance[0] == pytest.approx(clearance)
    return core


def test_retraining_from_deep_inside_a_mirrored_obstacle_stops_at_once():
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.experiments.missions import rehearsal_buffers
    from twinnav.twin.retrain import Retrainer

    agent = TD3(24, 2, TD3Config(hidden=(16, 16), replay_size=2000, priority_size=2000))
    buffers = rehearsal_buffers(agent, NavConfig(), steps=200)
    # 0.5 m: under the collision distance (0.7 m) by more than the escape band (0.15 m)
    for band in (0.0, 0.15):
        r = Retrainer(agent, *buffers, margin=0.1, escape_band=band)
        result = r.run(_robot_near_a_circle(0.5))
        assert not result.success and result.episodes == 0 and result.updates == 0
        assert "inside the collision distance" in result.reason


def test_a_robot_slightly_inside_the_collision_distance_retrains_to_leave():
    """0.62 m: 8 cm inside the collision distance (a mirrored obstacle a little too close),
    the circle behind the robot. With the escape band the episodes run -- ending as a collision
    only by coming closer -- and the policy learns; without it every episode would collide at
    its first step."""
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.experiments.missions import rehearsal_buffers
    from twinnav.twin.retrain import Retrainer, RetrainSettings

    agent = TD3(24, 2, TD3Config(hidden=(16, 16), replay_size=2000, priority_size=2000))
    settings = RetrainSettings(max_episodes=16, max_seconds=60, worlds=4, episode_steps=30)
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings,
                  margin=0.1, escape_band=0.15)  # fmt: skip
    result = r.run(_robot_near_a_circle(0.62, yaw=np.pi))
    assert result.updates > 0 and result.per_episode
    assert any(e["outcome"] != "collision" for e in result.per_episode)
    # without the band: nothing to learn from there
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings,
                  margin=0.1)  # fmt: skip
    assert r.run(_robot_near_a_circle(0.62, yaw=np.pi)).updates == 0


def test_the_look_ahead_lets_a_robot_inside_the_collision_distance_back_away_not_closer():
    from twinnav.twin.safety import collision_threshold, lookahead

    assert collision_threshold(1.0, 0.7, 0.15) == 0.7
    assert collision_threshold(0.62, 0.7, 0.15) == pytest.approx(0.60)
    assert collision_threshold(0.5, 0.7, 0.15) is None
    core = _robot_near_a_circle(0.62)
    back, ahead = FixedPolicy(-0.5, 0.0), FixedPolicy(0.3, 0.0)
    assert lookahead(core, back.act, 15, margin=0.1).risk is not None  # no band: collides now
    away = lookahead(core, back.act, 15, margin=0.1, escape_band=0.15)
    assert away.risk is None and away.predicted_min_clearance >= 0.6
    closer = lookahead(core, ahead.act, 15, margin=0.1, escape_band=0.15)
    assert closer.risk is not None and closer.risk.startswith("predicted collision")
    # the look-ahead leaves the twin as it found it, its collision distance included
    from twinnav.sim.kernels import P_COLL

    assert core.params[P_COLL] == core.config.collision_distance
    assert core.clearance[0] == pytest.approx(0.62)


def test_clearance_floor_keeps_the_margin_but_lets_a_close_robot_drive_away():
    from twinnav.twin.safety import ClearanceFloor

    far = ClearanceFloor(2.0, 0.8)
    assert all(far.ok(c) for c in (1.5, 1.0, 0.81, 0.79)) and not far.ok(0.75)
    near = ClearanceFloor(0.74, 0.8)  # starts inside the margin band
    assert near.ok(0.74) and near.ok(0.73) and near.ok(0.78)  # wobble, then away
    assert not near.ok(0.74)  # having got to 0.78, it may not come back under it
    assert near.ok(0.9) and near.ok(0.79) and not near.ok(0.77)  # beyond: the limit again


def test_the_look_ahead_margin_flags_a_pass_closer_than_the_collision_distance_plus_margin():
    from twinnav.envs.core import NavCore
    from twinnav.sim.layout import Layout
    from twinnav.sim.scenario import Circle, Scenario
    from twinnav.twin.safety import lookahead

    robot, goal = (2.0, 4.0, 0.0), (9.0, 4.0)
    core = NavCore(Scenario("pass", 12.0, 8.0, robot, goal), 1)
    # straight ahead the robot's centre passes 1.05 m from the circle's centre: 0.75 m clearance
    core.reset(0, Layout((Circle(3.0, 5.05, 0.3),), (), (), robot, goal))
    straight = FixedPolicy(1.0, 0.0)
    plain = lookahead(core, straight.act, 15)
    assert plain.risk is None and 0.7 < plain.predicted_min_clearance < 0.8
    with_margin = lookahead(core, straight.act, 15, margin=0.1)
    assert with_margin.risk is not None and "predicted collision" in with_margin.risk
    np.testing.assert_allclose(core.poses[0], robot)  # restored


def test_a_static_scene_is_mirrored_without_moving_obstacles():
    """Driving through test-dense, the tracker alone flags partly hidden static obstacles as
    moving at walking speed (12 of 35 cycles before the free-space test); the runtime gives it
    each scan's free-space probe, so the twin mirrors no phantom mover."""
    movers = []

    def count(rt, verdict):
        movers.append(len(rt.twin.moving))

    rt, robot = runtime(FixedPolicy(0.8, 0.1), "test-dense", profile="default", on_cycle=count)
    result = rt.run()
    assert result.steps >= 20 and not robot.truth()["collided"]
    assert len(movers) >= 20 and not any(movers)


def test_walkers_are_still_mirrored_as_moving():
    """A standing robot in test-dynamic: the walkers crossing in front of it are moving
    obstacles in the twin from their first second on, as without the free-space test."""
    movers = []

    def count(rt, verdict):
        movers.append(len(rt.twin.moving))

    stand = FixedPolicy(0.0, 0.0)
    rt, _ = runtime(stand, "test-dynamic", profile="default", max_steps=100, on_cycle=count)
    rt.safety.settings.stall_s = 0.0  # standing is the point here, not a stall to halt
    rt.run()
    assert len(movers) == 100
    assert any(movers[:20]) and sum(m > 0 for m in movers) >= 80


@pytest.mark.parametrize("which", ["robot", "model", "husky", "none"])
def test_the_twins_robot_drives_on_the_drive_train_it_is_told(which):
    from twinnav.envs.config import HUSKY_DRIVE_TRAIN

    sc = load_scenario("test-close")
    robot = SimulatedRobot(sc, "default", seed=0)
    trained = NavConfig(**HUSKY_DRIVE_TRAIN)  # a model trained on the Husky's wheels
    st = TwinSettings(method="td3dt", drive_train=which, max_retrainings=0)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, FixedPolicy(1.0, 1.0), st,
                     nav=trained, buffers=(None, None, None))  # fmt: skip
    core = rt.twin.core
    assert core.config.has_drive_train == (which != "none")
    # the look-ahead of a hard left turn: instant wheels turn 1 rad/s at once, the Husky's ramp up
    core.set_wheels(0, 0.0, 0.0)
    yaw = float(core.poses[0, 2])
    for _ in range(5):
        core.step(np.array([[1.0, 1.0]]))
    turned = float(core.poses[0, 2]) - yaw
    assert turned == pytest.approx(0.5) if which == "none" else 0.05 < turned < 0.25
    assert rt.nav is trained  # the policy's own observation and action mapping are unchanged


@pytest.mark.parametrize("profile", ["ideal", "default", "harsh"])
def test_by_default_the_planner_twins_robot_has_the_physical_robots_drive_train(profile):
    from twinnav.robots.reality import load_profile

    sc = load_scenario("test-close")
    robot = SimulatedRobot(sc, profile, seed=0)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, FixedPolicy(1.0, 1.0),
                     TwinSettings(planner="astar"), buffers=(None, None, None))  # fmt: skip
    cfg, p = rt.twin.core.config, load_profile(profile)
    assert cfg.actuator_tau == p.actuator_tau
    assert cfg.has_drive_train == (profile != "ideal")
    if profile != "ideal":
        assert cfg.max_linear_accel == p.max_linear_accel
        assert cfg.max_angular_accel == p.max_angular_accel
    # NavCore models a latency under one step: the harsh profile's 0.15 s is held at 0.09 s
    assert cfg.command_latency == pytest.approx(min(p.command_latency, 0.9 * cfg.dt))


def test_by_default_the_paper_twin_without_a_planner_keeps_the_models_drive_train():
    sc = load_scenario("test-close")
    robot = SimulatedRobot(sc, "default", seed=0)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, FixedPolicy(1.0, 1.0), TwinSettings(),
                     buffers=(None, None, None))  # fmt: skip
    assert rt.twin.core.config == rt.nav  # the shipped model's: instant wheels
    assert not rt.twin.core.config.has_drive_train


def test_on_a_drive_train_retraining_starts_from_where_the_e_stop_left_the_robot():
    """The halt e-stops the robot: the retraining's snapshot has it standing, not rolling on
    at the speed it had (on ramped wheels no move from there could keep the floor)."""
    from twinnav.twin.retrain import RetrainResult

    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "default", seed=0)
    st = TwinSettings(method="td3dt", drive_train="robot", max_steps=200, max_retrainings=1)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, FixedPolicy(1.0, 0.0), st,
                     buffers=(None, None, None))  # fmt: skip
    seen = []

    def retrain(core, **kw):  # records what the retraining would start from
        seen.append((core.wheels[0].copy(), rt.last_odom.v, core.snapshot(0)["wheels"]))
        return RetrainResult(False, 0, 0, 0.0, 0, 0, "recorded")

    rt.retrainer.run = retrain
    result = rt.run()
    assert result.outcome == "operator-needed" and len(seen) == 1
    wheels, odom_speed, snapped = seen[0]
    assert odom_speed > 0.5  # the robot was driving at the halt ...
    assert np.all(wheels == 0.0) and np.all(snapped == 0.0)  # ... and retrains from standing


def test_an_unknown_drive_train_is_refused():
    sc = load_scenario("test-close")
    with pytest.raises(ValueError, match="drive_train"):
        TwinRuntime(None, sc.width, sc.height, sc.goal, None, TwinSettings(drive_train="tank"))


def test_a_mover_closing_in_lowers_the_floor_but_never_under_its_bottom():
    from twinnav.twin.safety import ClearanceFloor

    floor = ClearanceFloor(1.2, 0.8, bottom=0.7)
    assert floor.ok(0.75, pushed=0.06)  # the walker alone came 6 cm closer: the floor gives way
    assert not floor.ok(0.71)  # the robot itself closing in breaks it (0.74 less the slack)
    assert not ClearanceFloor(1.2, 0.8, bottom=0.7).ok(0.6, pushed=0.6)  # not under the bottom
    plain = ClearanceFloor(1.2, 0.8)  # no bottom: nothing gives way
    assert not plain.ok(0.75, pushed=0.06)


def _walker_coming_to(clearance: float):
    """A robot at (4, 4) facing +x and a walker walking at it at 1 m/s, which turns back where
    its clearance to the robot is ``clearance`` (1.5 m after it started)."""
    from twinnav.envs.core import NavCore
    from twinnav.sim.layout import Layout
    from twinnav.sim.scenario import MovingCircle, Scenario

    robot, goal = (4.0, 4.0, 0.0), (4.0, 7.5)
    core = NavCore(Scenario("walker", 12.0, 8.0, robot, goal), 1)
    end = 4.0 + 0.3 + clearance
    walker = MovingCircle(0.3, 1.0, end + 1.5, 4.0, ((end + 1.5, 4.0), (end, 4.0)), False)
    core.reset(0, Layout((), (), (walker,), robot, goal))
    return core


def test_the_look_ahead_does_not_blame_a_standing_robot_for_a_walker_closing_into_the_margin():
    """The robot answers for its own motion: a walker that comes into the outer half of the
    margin of a robot standing still is no risk of the robot's; a robot that drives at it is,
    and a walker coming deeper (the inner half is kept against the mirror's error) is, too."""
    from twinnav.twin.safety import lookahead

    stand, ahead = FixedPolicy(0.0, 0.0), FixedPolicy(0.5, 0.0)
    core = _walker_coming_to(0.75)
    standing = lookahead(core, stand.act, 25, margin=0.1, escape_band=0.15)
    assert standing.risk is None and 0.7 < standing.predicted_min_clearance < 0.78
    driving = lookahead(core, ahead.act, 25, margin=0.1, escape_band=0.15)
    assert driving.risk is not None and driving.risk.startswith("predicted collision")
    deeper = lookahead(_walker_coming_to(0.71), stand.act, 25, margin=0.1, escape_band=0.15)
    assert deeper.risk is not None  # past half the margin: a risk, whoever moved
    deep = lookahead(_walker_coming_to(0.6), stand.act, 25, margin=0.1, escape_band=0.15)
    assert deep.risk is not None  # into the collision distance: a collision, whoever moved
    assert core.clearance[0] == pytest.approx(2.25, abs=1e-6)  # restored
