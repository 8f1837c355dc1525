"""N worlds of :class:`~twinnav.envs.core.NavCore` behind Gymnasium's ``VectorEnv`` API.

Autoreset is ``SAME_STEP``: a world that ends an episode is reset within the same ``step``; the
observation returned is the new episode's first, the last one of the old episode is in
``info["final_obs"]`` (an (N, 24) array, valid where ``info["_final_obs"]``). World i seeded with
``seed + i`` plays exactly the episodes of a single env seeded with ``seed + i``.

Each world truncates after its scenario's ``max_steps`` (or ``config.max_steps``);
``max_episode_steps`` (what ``gym.make_vec`` passes from the registered spec) overrides it for
every world, so the vector env and a ``TimeLimit``-wrapped single env end episodes alike.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from twinnav.envs.core import NavCore
from twinnav.envs.lidar_nav import observation_space, resolve_config, resolve_scenario
from twinnav.sim.layout import sample_layout
from twinnav.sim.scenario import Scenario


class LidarNavVectorEnv(VectorEnv):
    """Batched ``twinnav/LidarNav-v0``; ``scenarios`` may give one scenario per world."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        scenario: str | Scenario | list = "train",
        config=None,
        max_episode_steps: int | None = None,
    ):
        if isinstance(scenario, list | tuple):
            scs = [resolve_scenario(s) for s in scenario]
            if len(scs) != num_envs:
                raise ValueError(f"{len(scs)} scenarios given for {num_envs} environments")
        else:
            scs = [resolve_scenario(scenario)] * num_envs
        self.scenarios = scs
        self.config = resolve_config(config)
        self.num_envs = num_envs
        self.core = NavCore(scs, num_envs, self.config)
        if max_episode_steps is not None:
            if int(max_episode_steps) < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
            self.core.max_steps[:] = int(max_episode_steps)
        diag = max(float(np.hypot(s.width, s.height)) for s in scs)
        self.single_observation_space = observation_space(self.config, diag)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._ones = np.ones(num_envs, bool)
        self.episode_return = np.zeros(num_envs)
        self.episode_length = np.zeros(num_envs, np.int64)

    @property
    def max_episode_steps(self) -> np.ndarray:
        """Each world's step limit (a copy)."""
        return self.core.max_steps.copy()

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Start a new episode in every world; ``seed``: an int (world i gets ``seed + i``) or one
        seed per world (None keeps that world's generator running)."""
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds given for {self.num_envs} environments")
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(int(s))[0]
        for i in range(self.num_envs):
            self._reset_world(i)
        self.episode_return[:] = 0
        self.episode_length[:] = 0
        return self.core.obs.copy(), {}

    def _reset_world(self, i: int) -> None:
        self.core.layout_rngs[i] = self._rngs[i]
        self.core.reset(i, sample_layout(self.scenarios[i], self._rngs[i]))

    def step(self, actions):
        c = self.core
        obs, reward, terminated, truncated, collided, reached = c.step(actions)
        self.episode_return += reward
        self.episode_length += 1
        done = terminated | truncated
        info = {
            "collision": collided.copy(),
            "goal_reached": reached.copy(),
            "clearance": c.clearance.copy(),
            "distance": c.goal_distance.copy(),
        }
        for k in list(info):
            info["_" + k] = self._ones
        if done.any():
            info["final_obs"] = obs.copy()
            info["_final_obs"] = done.copy()
            info["episode_return"] = self.episode_return.copy()
            info["episode_length"] = self.episode_length.copy()
            info["_episode_return"] = info["_episode_length"] = done.copy()
            for i in np.flatnonzero(done):
                self._reset_world(int(i))
            self.episode_return[done] = 0
            self.episode_length[done] = 0
        return c.obs.copy(), reward.copy(), terminated.copy(), truncated.copy(), info
