"""Retraining's budget counts updates and experience, not seconds: the same seeded retraining
ends the same on an idle and on a loaded machine; wall time is only a reported outer cap."""

import sys
import threading

import numpy as np
import torch

from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3
from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.experiments.missions import rehearsal_buffers
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Scenario
from twinnav.twin.retrain import Retrainer, RetrainSettings
from twinnav.types import RetrainEnd


def _wall_ahead():
    robot, goal = (3.8, 4.0, 0.0), (8.0, 4.0)
    core = NavCore(Scenario("wall", 10.0, 8.0, robot, goal), 1, NavConfig())
    core.reset(0, Layout((), (Box(5.2, 4.0, 0.4, 3.0, 0.0),), (), robot, goal))
    return core


def _retrain(settings: RetrainSettings, busy: bool):
    torch.manual_seed(0)
    agent = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000,
                                 torch_threads=1))  # fmt: skip
    buffers = rehearsal_buffers(agent, NavConfig(), steps=300, seed=0)
    stop = threading.Event()

    def spin():  # another job on the same cores
        x = 0
        while not stop.is_set():
            x += 1

    worker = threading.Thread(target=spin, daemon=True)
    switch = sys.getswitchinterval()
    if busy:
        # the spinning thread takes the GIL for a whole switch interval (5 ms) each time the
        # retraining lets go of it: a shorter one keeps the load and cuts the test's 2 min
        sys.setswitchinterval(0.0002)
        worker.start()
    try:
        res = Retrainer(agent, *buffers, settings, seed=3, margin=0.1).run(_wall_ahead())
    finally:
        stop.set()
        sys.setswitchinterval(switch)
    weights = np.concatenate([p.detach().numpy().ravel() for p in agent.actor.parameters()])
    return res, weights


def test_the_same_seeded_retraining_ends_the_same_with_and_without_load():
    st = RetrainSettings(worlds=2, episode_steps=30, max_updates=60, max_episodes=1000)
    idle, w_idle = _retrain(st, busy=False)
    loaded, w_loaded = _retrain(st, busy=True)
    assert idle.end == loaded.end and idle.success == loaded.success
    assert idle.updates == loaded.updates and idle.episodes == loaded.episodes
    assert [e["outcome"] for e in idle.per_episode] == [e["outcome"] for e in loaded.per_episode]
    np.testing.assert_array_equal(w_idle, w_loaded)
    # an untrained policy facing a wall: the budget, in updates, ended it -- never the clock
    assert idle.end == RetrainEnd.BUDGET and not idle.wall_capped
    assert idle.updates >= st.max_updates


def test_the_wall_clock_cap_is_only_a_safety_net_and_says_when_it_bit():
    st = RetrainSettings(worlds=2, episode_steps=30, max_updates=10_000, max_seconds=0.0)
    res, _ = _retrain(st, busy=False)
    assert res.end == RetrainEnd.WALL_CAP and res.wall_capped
    assert "wall-clock cap" in res.reason and res.updates < st.max_updates
