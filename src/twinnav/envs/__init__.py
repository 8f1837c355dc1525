"""Gymnasium environments over :mod:`twinnav.sim`: ``twinnav/LidarNav-v0`` and its batched form,
and ``twinnav/LidarNav-<Family>-v0`` for each family of the suite of unseen worlds.

Importing this package (or just ``twinnav``) registers the ids; it imports gymnasium only, so it
stays cheap (entry points are strings: the simulator loads when an env is made).
The spec carries ``max_episode_steps`` = :data:`MAX_EPISODE_STEPS`, the built-in
training and test scenarios' limit, so ``gym.make`` adds Gymnasium's ``TimeLimit`` (docs/GYM.md).
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "twinnav/LidarNav-v0"
MAX_EPISODE_STEPS = 500
"""Steps of 0.1 s before truncation: ``max_steps`` of the train and test scenarios."""
SUITE_FAMILIES = ("u-trap", "cul-de-sac", "long-wall", "doorway", "corridor", "dense",
                  "facing-wall", "room-exit", "crossing", "head-on")  # fmt: skip
"""``twinnav.sim.suite.family_names()``, copied: registering imports no simulator."""
SUITE_MAX_EPISODE_STEPS = 1000
"""The family ids' limit: above every suite world's own ``max_steps`` (500 to ~730 measured)."""


def suite_env_id(family: str) -> str:
    """``u-trap`` -> ``twinnav/LidarNav-UTrap-v0``: the family's words capitalised, joined."""
    return "twinnav/LidarNav-" + "".join(w.capitalize() for w in family.split("-")) + "-v0"


SUITE_ENV_IDS = {f: suite_env_id(f) for f in SUITE_FAMILIES}


def register_envs() -> None:
    """Register ``twinnav/LidarNav-v0`` and the suite's family ids with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="twinnav.envs.lidar_nav:LidarNavEnv",
            vector_entry_point="twinnav.envs.vector:LidarNavVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
    for family, env_id in SUITE_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="twinnav.envs.suite_nav:SuiteNavEnv",
                max_episode_steps=SUITE_MAX_EPISODE_STEPS,
                kwargs={"family": family},
            )


register_envs()
