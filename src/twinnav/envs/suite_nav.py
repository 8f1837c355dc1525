"""``twinnav/LidarNav-<Family>-v0``: the LidarNav task on one family of the suite of unseen worlds.

The task, spaces and rewards are those of :class:`~twinnav.envs.lidar_nav.LidarNavEnv`; the world
changes at every reset. ``reset(seed=s)`` plays world ``s`` of the family,
``suite_world(family, s, suite_seed)`` (so seeds 0..N-1 are the N worlds ``twinnav eval --suite
FAMILY --worlds N --seed suite_seed`` evaluates); a reset without a seed plays the next world
(``s + 1``, ...), or a world drawn from the env's generator before any seeded reset. Every world
runs :data:`~twinnav.envs.SUITE_MAX_EPISODE_STEPS` steps at most (the spec's limit, above every
world's own ``max_steps``), unless ``config["max_steps"]`` says otherwise. The observation bound
on the goal distance is the suite's largest arena diagonal (24 m x 18 m: 30 m), the same for all
worlds, so the space never changes between resets.
"""

from __future__ import annotations

import dataclasses
import math

from twinnav.envs import SUITE_MAX_EPISODE_STEPS
from twinnav.envs.core import NavCore
from twinnav.envs.lidar_nav import LidarNavEnv, observation_space, resolve_config
from twinnav.sim.scenario import Scenario
from twinnav.sim.suite import suite_world

MAX_ARENA_DIAGONAL = math.hypot(24.0, 18.0)  # [m] the suite's largest arena (sim/suite.py)
CACHE = 32  # worlds kept per env (generating one takes up to ~0.25 s)


class SuiteNavEnv(LidarNavEnv):
    """LidarNav on the worlds of one suite family, world ``seed`` at ``reset(seed=seed)``."""

    def __init__(self, family: str, suite_seed: int = 0, config=None, render_mode=None):
        cfg = resolve_config(config)
        if cfg.max_steps is None:
            cfg = dataclasses.replace(cfg, max_steps=SUITE_MAX_EPISODE_STEPS)
        self.family = family
        self.suite_seed = int(suite_seed)
        self._worlds: dict[int, Scenario] = {}
        self._next: int | None = None
        super().__init__(self._world(0), cfg, render_mode)
        self.observation_space = observation_space(self.config, MAX_ARENA_DIAGONAL)

    def _world(self, index: int) -> Scenario:
        if index not in self._worlds:
            if len(self._worlds) >= CACHE:
                self._worlds.pop(next(iter(self._worlds)))
            self._worlds[index] = suite_world(self.family, index, self.suite_seed)
        return self._worlds[index]

    @property
    def world_index(self) -> int | None:
        """The index of the world being played (None before the first reset)."""
        return None if self._next is None else self._next - 1

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            index = int(seed)
        elif self._next is not None:
            index = self._next
        else:
            index = int(self.np_random.integers(0, 2**31))
        world = self._world(index)
        if world is not self.scenario:
            self.scenario = world
            self.core = NavCore(world, 1, self.config)
        self._next = index + 1
        obs, info = super().reset(seed=seed, options=options)
        info["world"] = world.name
        return obs, info
