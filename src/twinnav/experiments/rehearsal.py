"""The buffers a retraining mission learns from: the model's own, or a freshly collected rehearsal.

The shipped model carries no buffers (1e6 transitions would be hundreds of MB), so when none are
given a *rehearsal* set is collected first: episodes of the training scenario driven by the
pre-trained policy with exploration noise, into both the replay and the priority buffer.
"""

from __future__ import annotations

import copy

import numpy as np

from twinnav.agent.buffers import MixedSampler, PrioritizedBuffer, ReplayBuffer
from twinnav.envs.config import NavConfig
from twinnav.envs.vector import LidarNavVectorEnv

REHEARSAL_STEPS = 20_000  # transitions of the training scenario collected for retraining
DEMO_CAPACITY = 5_000  # protected demonstration slots in the priority buffer


def rehearsal_buffers(
    agent,
    nav: NavConfig,
    steps: int = REHEARSAL_STEPS,
    seed: int = 0,
    scenario: str = "train",
    envs: int = 32,
):
    """Fresh (sampler, replay, priority) filled with the policy's own noisy training episodes."""
    cfg = agent.config
    cap = max(steps * 4, 50_000)
    replay = ReplayBuffer(cap, nav.obs_dim, 2)
    priority = PrioritizedBuffer(
        cap + DEMO_CAPACITY, nav.obs_dim, 2, alpha=cfg.priority_alpha, demo_capacity=DEMO_CAPACITY
    )
    vec = LidarNavVectorEnv(envs, scenario, nav)
    obs, _ = vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(max(1, steps // envs)):
        a = agent.act(obs, noise_sigma=0.3, rng=rng)
        nxt, r, term, trunc, info = vec.step(a)
        real = nxt.copy()
        done = term | trunc
        if done.any():
            real[done] = info["final_obs"][done]
        tr = (obs, a, r.astype(np.float32), real, term.astype(np.float32))
        replay.add(*tr)
        priority.add(*tr)
        obs = nxt
    return MixedSampler(replay, priority, cfg.priority_fraction), replay, priority


def mission_buffers(pre, agent, method: str, seed: int, buffers=None):
    """The buffers of one mission: ``buffers`` if given, else a copy of the model's, else a
    rehearsal collected with ``agent``; ``None`` for ``td3`` (it never retrains)."""
    if method == "td3" or buffers is not None:
        return buffers
    if pre.buffers:  # a copy: retraining writes to them, and every mission starts the same
        return copy.deepcopy(pre.buffers)
    return rehearsal_buffers(agent, pre.nav, seed=seed)
