"""``twinnav/LidarNav-v0``: goal reaching with lidar obstacle avoidance for a Husky A200.

## Action space
``Box(-1, 1, (2,), float32)``: ``a0`` maps linearly to the forward speed v from ``v_min`` (-0.5 m/s,
a0 = -1) to ``v_max`` (1 m/s, a0 = +1), so a0 = -1/3 stands still and reverse is representable;
``a1`` maps to the yaw rate omega = a1 * 1 rad/s (positive turns left, REP 103).

## Observation space (24 float32 values)
| index | value | scaling |
|---|---|---|
| 0-19 | minimum lidar range in each of 20 equal sectors of the front 180 degrees, right to left | / 10 m, in [0, 1] |
| 20 | distance to the goal | / 10 m |
| 21 | heading error to the goal, wrapped to [-pi, pi] (positive: goal to the left) | / pi |
| 22-23 | previous action (a0, a1) | as the action |

## Rewards
+100 on reaching the goal (within 0.5 m), -100 on a collision (clearance under 0.7 m), otherwise the
TD3 baseline's shaping v/2 - |omega|/2 - r3/2 with r3 = max(0, 1 m - minimum lidar range).

## Episode end
Terminated on reaching the goal or a collision; truncated after the scenario's ``max_steps``
(500 in the train and test scenarios; ``config.max_steps`` overrides it). The registered spec
carries ``max_episode_steps=500``, so ``gym.make`` adds ``TimeLimit(500)``: its count and the env's
own restart together at ``reset`` and end the episode at the same step; for a scenario with another
limit pass it as ``gym.make(..., max_episode_steps=N)`` (docs/GYM.md). A goal or collision on the
last step is terminated, not truncated (the wrapper then sets both). The step that enters an
obstacle is reported as a collision (``info["collision"]``).

## Arguments
``scenario`` (a built-in name, a YAML path or a :class:`~twinnav.sim.scenario.Scenario`),
``config`` (:class:`~twinnav.envs.config.NavConfig` or a dict of its fields), ``render_mode``
(``"rgb_array"``). ``reset(options={"fixed_start": True})`` uses the file's own start and goal in
a randomized scenario.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.sim.layout import Layout, sample_layout
from twinnav.sim.render import Frame, draw
from twinnav.sim.scenario import Scenario
from twinnav.sim.worlds import load_scenario


def resolve_scenario(scenario: str | Scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def resolve_config(config) -> NavConfig:
    if config is None:
        return NavConfig()
    return config if isinstance(config, NavConfig) else NavConfig.from_dict(dict(config))


def observation_space(cfg: NavConfig, arena_diagonal: float) -> spaces.Box:
    low = np.zeros(cfg.obs_dim, np.float32)
    high = np.ones(cfg.obs_dim, np.float32)
    high[cfg.n_sectors] = arena_diagonal / cfg.distance_scale
    low[cfg.n_sectors + 1 :] = -1.0
    return spaces.Box(low, high, dtype=np.float32)


class LidarNavEnv(gym.Env):
    """One world of :class:`~twinnav.envs.core.NavCore` behind the Gymnasium API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str | Scenario = "train", config=None, render_mode=None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.scenario = resolve_scenario(scenario)
        self.config = resolve_config(config)
        self.render_mode = render_mode
        self.core = NavCore(self.scenario, 1, self.config)
        diag = float(np.hypot(self.scenario.width, self.scenario.height))
        self.observation_space = observation_space(self.config, diag)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.trail: list[tuple[float, float]] = []

    @property
    def max_episode_steps(self) -> int:
        """The step after which the env itself truncates (scenario's or config's ``max_steps``)."""
        return int(self.core.max_steps[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        layout = options.get("layout")
        if layout is None:
            layout = sample_layout(self.scenario, self.np_random)
            if options.get("fixed_start"):
                layout = Layout(
                    layout.circles, layout.boxes, layout.dynamic, self.scenario.robot,
                    self.scenario.goal,
                )  # fmt: skip
        self.core.layout_rngs[0] = self.np_random
        self.core.reset(0, layout)
        self.trail = [tuple(self.core.poses[0, :2])]
        return self.core.obs[0].copy(), self._info()

    def step(self, action):
        obs, reward, terminated, truncated, collided, reached = self.core.step(action)
        if self.render_mode is not None:
            self.trail.append((float(self.core.poses[0, 0]), float(self.core.poses[0, 1])))
        info = self._info()
        info["collision"] = bool(collided[0])
        info["goal_reached"] = bool(reached[0])
        return obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def _info(self) -> dict:
        c = self.core
        return {
            "clearance": float(c.clearance[0]),
            "distance": float(c.goal_distance[0]),
            "pose": c.poses[0].copy(),
            "collision": False,
            "goal_reached": False,
        }

    def render(self):
        if self.render_mode != "rgb_array":
            return None

        c = self.core
        static, boxes, moving = c.world.obstacles(0)
        frame = Frame(
            self.scenario.width, self.scenario.height, static, boxes, moving,
            tuple(c.poses[0]), tuple(c.goals[0]), c.rel_angles, c.scans[0], self.trail,
            collision_distance=self.config.collision_distance,
        )  # fmt: skip
        return draw(frame)
