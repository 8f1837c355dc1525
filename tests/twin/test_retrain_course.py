"""Retraining changes course when its validations stop getting closer to the goal: a wider
exploration noise, then a curriculum from easier starts; counted in updates, never seconds."""

import numpy as np

from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3
from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.experiments.missions import rehearsal_buffers
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Scenario
from twinnav.twin.course import STAGES, Course, CourseSettings
from twinnav.twin.retrain import Retrainer, RetrainSettings


def test_no_progress_for_long_enough_changes_what_is_tried_and_progress_holds_it():
    c = Course(CourseSettings(stall_updates=100, progress_m=0.25), noise=0.3)
    c.validated(5.0, [{"s": 1}], updates=0)
    c.validated(4.9, [], updates=99)  # not closer by 0.25 m, but not stalled long enough
    assert c.stage == 0 and c.exploration == 0.3
    c.validated(4.9, [], updates=100)
    assert c.stage == 1 and c.exploration == 0.6
    assert c.start(np.random.default_rng(0)) is None  # no curriculum yet
    c.validated(4.0, [{"s": 2}], updates=150)  # progress: the clock of the stall restarts
    c.validated(4.0, [], updates=249)
    assert c.stage == 1
    c.validated(4.0, [], updates=250)
    assert c.stage == 2 and [ch["stage"] for ch in c.changes] == list(STAGES[1:])
    rng = np.random.default_rng(0)
    starts = [c.start(rng) for _ in range(200)]
    picked = [s for s in starts if s is not None]
    assert picked and all(s == {"s": 2} for s in picked)  # the best rollout's states
    assert 0.3 < len(picked) / len(starts) < 0.7  # its share of the episodes
    c.validated(4.0, [], updates=10_000)
    assert c.stage == 2  # the last stage stays


def test_a_stalled_retraining_records_its_changes_and_starts_episodes_from_easier_states():
    robot, goal = (3.8, 4.0, 0.0), (8.0, 4.0)
    core = NavCore(Scenario("wall", 10.0, 8.0, robot, goal), 1, NavConfig())
    core.reset(0, Layout((), (Box(5.2, 4.0, 0.4, 3.0, 0.0),), (), robot, goal))
    agent = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000,
                                 torch_threads=1))  # fmt: skip
    course = CourseSettings(stall_updates=20, curriculum_share=1.0)
    st = RetrainSettings(worlds=2, episode_steps=15, max_updates=120, course=course)
    r = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200), st, seed=0,
                  margin=0.1)  # fmt: skip
    res = r.run(core)
    assert not res.success
    assert [c["stage"] for c in res.course_changes] == list(STAGES[1:])
    assert all(c["updates"] <= st.max_updates for c in res.course_changes)
    after = res.course_changes[-1]["updates"]
    later = [e["start"] for e in res.per_episode[-3:]]
    assert after < res.updates and "curriculum" in later
