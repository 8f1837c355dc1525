"""Gymnasium environments over :mod:`twinnav.sim`: ``twinnav/LidarNav-v0`` and its batched form.

Importing this package (or just ``twinnav``) registers the id; it imports gymnasium only, so it
stays cheap. The spec carries ``max_episode_steps`` = :data:`MAX_EPISODE_STEPS`, the built-in
training and test scenarios' limit, so ``gym.make`` adds Gymnasium's ``TimeLimit`` (docs/GYM.md).
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "twinnav/LidarNav-v0"
MAX_EPISODE_STEPS = 500
"""Steps of 0.1 s before truncation: ``max_steps`` of the train and test scenarios."""


def register_envs() -> None:
    """Register ``twinnav/LidarNav-v0`` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="twinnav.envs.lidar_nav:LidarNavEnv",
            vector_entry_point="twinnav.envs.vector:LidarNavVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )


register_envs()
