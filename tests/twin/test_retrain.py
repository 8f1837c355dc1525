"""Retraining in the twin: episodes keep the safety check's floor; the human drives a world of
their own, on top of the agent's."""

import dataclasses

import numpy as np
import pytest

from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3
from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.experiments.missions import rehearsal_buffers
from twinnav.human.operators import ScriptedHuman
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, MovingCircle, Scenario, load_scenario
from twinnav.twin.retrain import Retrainer, RetrainSettings


def _small_agent():
    return TD3(
        24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000, torch_threads=1)
    )


def _wall_ahead(n: int):
    """n worlds: a robot 1.2 m (centre to face) in front of a wall, facing it."""
    robot, goal = (3.8, 4.0, 0.0), (8.0, 4.0)
    sc = Scenario("wall", 10.0, 8.0, robot, goal)
    core = NavCore([sc] * n, n, NavConfig())
    for i in range(n):
        core.reset(i, Layout((), (Box(5.2, 4.0, 0.4, 3.0, 0.0),), (), robot, goal))
    return core


def _test_close():
    """The ``test-close`` scenario and one world of it at its start."""
    sc = load_scenario("test-close")
    core = NavCore(sc, 1)
    core.reset(0)
    return sc, core


def _open_floor(goal, movers=()):
    """One world: a 10 m x 8 m arena, empty but for ``movers``, the robot at (3, 4) facing +x."""
    robot = (3.0, 4.0, 0.0)
    core = NavCore(Scenario("open", 10.0, 8.0, robot, goal), 1, NavConfig())
    core.reset(0, Layout((), (), tuple(movers), robot, goal))
    return core


def _record_steps_and_validations(r):
    """Wrap ``r``'s replay buffer and validation: per step the rows stored (count, demo
    rows), and per validation how many steps had been stored by then."""
    rows, validations = [], []
    real_add, real_validate = r.replay.add, r.validate

    def add(*tr, is_demo=False):
        rows.append((len(tr[0]), int(np.sum(is_demo))))
        return real_add(*tr, is_demo=is_demo)

    def validate(source, snap):
        validations.append(len(rows))
        return real_validate(source, snap)

    r.replay.add, r.validate = add, validate
    return rows, validations


class DriveAhead:
    """A small TD3 whose actions are always 0.5 m/s straight ahead: it learns (updates run) but
    drives the same way, so where its episodes end is known."""

    def __init__(self):
        self.td3 = _small_agent()
        self.config = self.td3.config
        self.action = NavConfig().twist_to_action(0.5, 0.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).astype(np.float32)

    def update(self, batch):
        return self.td3.update(batch)


def _first_episode_end(margin: float):
    """Retrain DriveAhead at the wall 1.2 m ahead: (updates run, clearance and reward of the
    first transition that ended an episode), the clearance read from its stored observation."""
    agent = DriveAhead()
    settings = RetrainSettings(max_episodes=2, worlds=1, episode_steps=40, max_seconds=600)
    r = Retrainer(agent, *rehearsal_buffers(agent.td3, NavConfig(), steps=200),
                  settings=settings, margin=margin)  # fmt: skip
    ends = []
    real_add = r.replay.add

    def add(obs, act, rew, next_obs, done, is_demo=False):
        cfg = NavConfig()
        for k in np.flatnonzero(done):
            ends.append((float(next_obs[k, : cfg.n_sectors].min() * cfg.lidar_range), rew[k]))
        return real_add(obs, act, rew, next_obs, done, is_demo=is_demo)

    r.replay.add = add
    result = r.run(_wall_ahead(1))
    assert ends, "driving at the wall never ended an episode"
    return result.updates, ends[0], result


def test_a_retraining_episode_that_breaks_the_clearance_floor_ends_as_a_collision():
    """With the look-ahead's 0.1 m margin, coming within 0.78 m (the floor less its slack) ends
    the episode with the collision reward -- the kernel alone would carry on until 0.7 m."""
    updates, (clearance, reward), result = _first_episode_end(margin=0.1)
    assert updates > 0
    assert 0.7 < clearance < 0.8  # inside the band: a collision for the floor, not the kernel
    assert reward == NavConfig().collision_reward
    assert result.per_episode[0]["outcome"] == "collision"


def test_without_a_margin_the_kernel_alone_decides():
    updates, (clearance, reward), result = _first_episode_end(margin=0.0)
    assert updates > 0 and result.per_episode  # episodes ran, and learning with them
    assert clearance < 0.7  # the episode went on to the kernel's collision distance
    assert reward == NavConfig().collision_reward
    assert result.per_episode[0]["outcome"] == "collision"


def test_the_human_drives_a_world_of_their_own_and_a_finished_human_episode_is_validated():
    agent = _small_agent()
    sc, core = _test_close()
    # 60 agent episodes of at most 20 steps in 2 worlds take >= 30 steps: the human's one
    # episode (<= 20 steps) ends before; the wall-clock budget is out of the way
    settings = RetrainSettings(max_episodes=60, max_seconds=600, worlds=2, episode_steps=20,
                               human_episodes=1, validate_every=1000, validate_steps=0,
                               hand_back_every=0)  # fmt: skip
    sampler, replay, priority = rehearsal_buffers(agent, NavConfig(), steps=500)
    r = Retrainer(agent, sampler, replay, priority, settings=settings)
    rows, validations = _record_steps_and_validations(r)
    result = r.run(core, human=ScriptedHuman(sc.width, sc.height))
    human_eps = [e for e in result.per_episode if e["human"]]
    # the human's world stands still, storing nothing, until their first key (their reaction
    # time), then the agent's two worlds and the human's one while the human may still help ...
    assert rows[0] == (settings.worlds, 0)
    assert (settings.worlds + 1, 1) in rows and result.human_steps > 0
    # ... then the human's world is retired: only the agent's rows
    assert len(human_eps) == 1 and rows[-1] == (settings.worlds, 0)
    # human episodes are not agent episodes: the budget counts the agent's own
    assert result.episodes == sum(not e["human"] for e in result.per_episode)
    assert result.episodes >= settings.max_episodes
    # one validation before, one as each human episode ends, one at the end of the budget
    assert len(validations) == 1 + len(human_eps) + 1


def test_the_policy_is_validated_every_few_steps_as_well_as_every_few_episodes():
    agent = _small_agent()
    settings = RetrainSettings(max_episodes=6, max_seconds=600, worlds=2, episode_steps=20,
                               validate_every=1000, validate_steps=5)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings)
    steps, validations = _record_steps_and_validations(r)
    result = r.run(_wall_ahead(1))
    assert not result.success and len(steps) >= 10
    # before the first step; after every 5th; once more as the budget runs out
    assert validations == [0, *range(5, len(steps) + 1, 5), len(steps)]


def test_a_long_validation_rollout_buys_a_longer_wait_before_the_next():
    """The next validation waits max(validate_steps, ceil(rollout steps * validate_wait))
    training steps, so validating stays a bounded share of the time."""
    agent = _small_agent()
    settings = RetrainSettings(max_episodes=6, max_seconds=600, worlds=2, episode_steps=20,
                               validate_every=1000, validate_steps=1,
                               validate_wait=0.25)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings,
                  margin=0.1)  # fmt: skip
    steps, validations = _record_steps_and_validations(r)
    lengths = []
    recorded = r.validate

    def validate(source, snap):
        ok, k = recorded(source, snap)
        lengths.append(k)
        return ok, k

    r.validate = validate
    result = r.run(_wall_ahead(1))
    assert not result.success and len(validations) > 3
    gaps = np.diff(validations[:-1]).tolist()  # the last validation is the budget's
    expected = [max(1, int(np.ceil(k * 0.25))) for k in lengths[:-2]]
    assert gaps == expected
    assert max(expected) > 1  # the rollouts here run 10-20 steps before the floor stops them


def test_episodes_that_end_at_once_do_not_use_up_the_budget():
    """The budget is experience: ``max_episodes`` full-length episodes' worth of agent steps.
    A robot 0.75 m from a wall (inside the 0.8 m floor) that an untrained policy drives on into
    it ends nearly every episode at its first step; those must not end the retraining after a
    handful of steps."""
    agent = _small_agent()
    robot, goal = (4.45, 4.0, 0.0), (8.0, 4.0)
    core = NavCore(Scenario("wall", 10.0, 8.0, robot, goal), 1, NavConfig())
    core.reset(0, Layout((), (Box(5.4, 4.0, 0.4, 3.0, 0.0),), (), robot, goal))  # face at 5.2
    assert core.clearance[0] == pytest.approx(0.75, abs=0.01)
    settings = RetrainSettings(max_episodes=10, max_seconds=600, worlds=2, episode_steps=20,
                               noise=0.05)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings,
                  margin=0.1)  # fmt: skip
    steps, _ = _record_steps_and_validations(r)
    result = r.run(core)
    assert not result.success and result.reason == "budget exhausted"
    assert result.episodes > 3 * settings.max_episodes  # many short episodes ...
    # ... and the budget spent in steps: 10 episodes x 20 steps over 2 worlds
    assert len(steps) == settings.max_episodes * settings.episode_steps // settings.worlds


def test_the_operator_is_told_the_mode_and_the_pose_of_the_world_they_drive():
    agent = _small_agent()
    sc, core = _test_close()
    settings = RetrainSettings(max_episodes=4, max_seconds=600, worlds=2, episode_steps=20,
                               human_episodes=1)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), settings=settings)
    human = ScriptedHuman(sc.width, sc.height)
    seen = []
    real_notify = human.notify

    def notify(status):
        seen.append(status)
        real_notify(status)

    human.notify = notify
    r.run(core, human=human)
    assert seen and all(st["mode"] == "HUMAN" and st["driver"] == "human" for st in seen)
    start = core.poses[0]
    assert seen[0]["pose"] == pytest.approx(tuple(start), abs=0.2)  # world 0 began at the halt


class Crawl(DriveAhead):
    """Straight ahead at 0.07 m/s: it reaches a goal 3 m off in about 40 s, but it stays within
    0.5 m of one spot for longer than the safety check's 6 s stall rule allows."""

    def __init__(self):
        super().__init__()
        self.action = NavConfig().twist_to_action(0.07, 0.0)


def test_after_a_halt_on_no_progress_validation_fails_a_policy_that_crawls():
    core = _open_floor(goal=(6.0, 4.0))
    agent = Crawl()
    buffers = rehearsal_buffers(agent.td3, NavConfig(), steps=200)
    lax = Retrainer(agent, *buffers)
    reached, steps = lax.validate(core, core.snapshot(0))
    assert reached and steps * NavConfig().dt > 30.0  # reaches it, but only after 30 s
    strict = Retrainer(agent, *buffers, stall=(6.0, 0.5))
    assert strict.validate(core, core.snapshot(0))[0]  # a halt for a risk: as before
    reached, steps = strict.validate(core, core.snapshot(0), strict=True)  # no progress
    assert not reached and steps * NavConfig().dt == pytest.approx(6.1, abs=0.15)
    # a policy at walking pace keeps clear of the stall rule and is validated
    agent.action = NavConfig().twist_to_action(0.5, 0.0)
    assert strict.validate(core, core.snapshot(0), strict=True)[0]
    # a strict run of the crawl does not find that it "already reaches the goal"
    agent.action = NavConfig().twist_to_action(0.07, 0.0)
    strict.settings = RetrainSettings(max_updates=8, worlds=1, episode_steps=20)
    result = strict.run(core, strict=True)
    assert result.updates > 0 and "already reaches" not in result.reason
    assert lax.run(core).reason == "the policy already reaches the goal from here"


def test_a_validation_must_reach_the_goal_within_the_steps_the_mission_has_left():
    core = _open_floor(goal=(6.0, 4.0))
    agent = Crawl()
    agent.action = NavConfig().twist_to_action(0.5, 0.0)
    # the noise-free rollout alone (with noise the way takes a few steps more or less)
    settings = RetrainSettings(max_updates=8, worlds=1, episode_steps=100, robust_rollouts=0)
    r = Retrainer(agent, *rehearsal_buffers(agent.td3, NavConfig(), steps=200), settings=settings)
    reached, steps = r.validate(core, core.snapshot(0))
    assert reached and 20 < steps < 100  # a few seconds at 0.5 m/s
    assert r.run(core, steps_left=steps).reason == "the policy already reaches the goal from here"
    # with fewer steps left than the way takes, the same policy is retrained, not resumed
    result = r.run(core, steps_left=steps - 1)
    assert not result.success and result.updates > 0 and result.validation_steps == steps - 1
    # the limit is the run's own: a later run without it validates as before
    assert r.run(core).success


class Steer(DriveAhead):
    """0.5 m/s, turning in proportion to the goal's bearing: towards it (``gain`` > 0), or away
    from it (< 0: straight at a goal dead ahead, but a robot knocked off that line turns
    further off, never to come back)."""

    def __init__(self, gain: float):
        super().__init__()
        self.gain = gain

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs, dtype=np.float32)
        out = np.array(np.broadcast_to(self.action, obs.shape[:-1] + (2,)), dtype=np.float32)
        out[..., 1] = np.clip(self.gain * obs[..., NavConfig().n_sectors + 1], -1.0, 1.0)
        return out


def test_a_way_only_the_exact_actions_find_is_not_validated():
    """Validation also rolls out with seeded noise on the actions: a policy that reaches the
    goal only while nothing nudges it is retrained, not resumed."""
    core = _open_floor(goal=(8.0, 4.0))
    exact = RetrainSettings(max_updates=8, worlds=1, episode_steps=100, robust_rollouts=0)
    agent = Steer(-20.0)
    buffers = rehearsal_buffers(agent.td3, NavConfig(), steps=200)
    assert Retrainer(agent, *buffers, settings=exact).validate(core, core.snapshot(0))[0]
    robust = Retrainer(agent, *buffers, settings=dataclasses.replace(exact, robust_rollouts=2))
    reached, steps = robust.validate(core, core.snapshot(0))
    assert not reached and steps < 100  # the noise-free rollout's steps
    assert robust.validate(core, core.snapshot(0)) == (reached, steps)  # seeded: the same
    assert not robust.run(core).success  # nor does the policy "already reach the goal"
    # not with a mover in the twin (here one pacing far off the way): against a walker's
    # constant-velocity guess, noise alone would decide which nudged robot its line meets
    walker = MovingCircle(0.3, 0.1, 9.0, 7.0, ((9.0, 7.0), (9.5, 7.0)), False)
    core = _open_floor(goal=(8.0, 4.0), movers=(walker,))
    assert robust.validate(core, core.snapshot(0))[0]
    # a policy that steers back onto its line passes with the noise as well
    core = _open_floor(goal=(8.0, 4.0))
    agent.gain = 5.0
    assert robust.validate(core, core.snapshot(0))[0]
