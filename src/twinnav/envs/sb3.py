"""stable-baselines3 over the batched kernel: :func:`make_sb3_vec_env` returns an SB3 ``VecEnv``.

SB3 rejects Gymnasium's ``VectorEnv``; :class:`SB3VecEnv` puts SB3's own ``VecEnv`` interface on
:class:`~twinnav.envs.vector.LidarNavVectorEnv`, so N worlds step in one kernel call:

* ``step`` returns ``(obs, rewards, dones, infos)``, ``dones = terminated | truncated``; a world
  that ends is reset in the same step (SB3's auto-reset), its last observation is
  ``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` is true when the episode
  was cut by the step limit and did not terminate, and ``infos[i]["episode"]`` holds
  ``{"r": return, "l": length, "t": seconds since creation}`` as SB3's Monitor writes it;
* ``seed(s)`` then ``reset()`` seeds world i with ``s + i``: the same episodes as SB3's
  ``DummyVecEnv`` of single ``twinnav/LidarNav-v0`` envs seeded alike;
* ``get_attr`` / ``set_attr`` reach the attributes of the batched env (``config``, ``scenario`` per
  world, ``max_episode_steps`` per world, ``render_mode``); ``env_method`` calls the batched env's
  methods once for all worlds.

stable-baselines3 is optional (the ``sb3`` or ``bench`` extra); it is imported here only.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from twinnav.envs.vector import LidarNavVectorEnv
from twinnav.errors import UserError
from twinnav.sim.scenario import Scenario

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError:  # pragma: no cover - exercised only without the extra
    VecEnv = None

_MISSING = "stable-baselines3 is not installed: pip install 'twinnav[sb3]'"
_PER_WORLD = ("scenario", "max_episode_steps")


def _require_sb3() -> None:
    if VecEnv is None:
        raise UserError(_MISSING)


def make_sb3_vec_env(
    n: int, scenario: str | Scenario | list = "train", seed: int | None = None, config=None
):
    """An SB3 ``VecEnv`` of ``n`` worlds of ``scenario`` (one per world if a list), seeded
    ``seed + i`` at its first reset when ``seed`` is given."""
    _require_sb3()
    if int(n) < 1:
        raise UserError(f"make_sb3_vec_env: n must be >= 1, got {n}")
    env = SB3VecEnv(LidarNavVectorEnv(int(n), scenario, config))
    if seed is not None:
        env.seed(int(seed))
    return env


if VecEnv is not None:

    class SB3VecEnv(VecEnv):
        """SB3's ``VecEnv`` API over one :class:`LidarNavVectorEnv` (see the module docstring)."""

        def __init__(self, vec: LidarNavVectorEnv):
            self.vec = vec
            self.render_mode = None
            super().__init__(vec.num_envs, vec.single_observation_space, vec.single_action_space)
            self._actions: np.ndarray | None = None
            self._t0 = time.perf_counter()

        # -- episodes ------------------------------------------------------------------------

        def reset(self) -> np.ndarray:
            seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
            obs, _ = self.vec.reset(seed=seeds)
            self.reset_infos = [{} for _ in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)

        def step_wait(self):
            if self._actions is None:
                raise RuntimeError("step_wait() called without step_async()")
            obs, reward, terminated, truncated, info = self.vec.step(self._actions)
            self._actions = None
            dones = terminated | truncated
            infos: list[dict[str, Any]] = []
            for i in range(self.num_envs):
                d = {
                    "collision": bool(info["collision"][i]),
                    "goal_reached": bool(info["goal_reached"][i]),
                    "clearance": float(info["clearance"][i]),
                    "distance": float(info["distance"][i]),
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
                if dones[i]:
                    d["terminal_observation"] = info["final_obs"][i].copy()
                    d["episode"] = {
                        "r": float(info["episode_return"][i]),
                        "l": int(info["episode_length"][i]),
                        "t": round(time.perf_counter() - self._t0, 6),
                    }
                infos.append(d)
            return obs, reward.astype(np.float32), dones, infos

        def close(self) -> None:
            self.vec.close()

        # -- attributes ----------------------------------------------------------------------

        def _indices(self, indices) -> list[int]:
            idx = list(self._get_indices(indices))
            for i in idx:
                if not 0 <= int(i) < self.num_envs:
                    raise IndexError(f"environment index {i} out of range 0..{self.num_envs - 1}")
            return [int(i) for i in idx]

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            idx = self._indices(indices)
            if attr_name == "scenario":
                return [self.vec.scenarios[i] for i in idx]
            if attr_name == "max_episode_steps":
                return [int(self.vec.core.max_steps[i]) for i in idx]
            if attr_name == "render_mode":
                return [self.render_mode for _ in idx]
            value = getattr(self.vec, attr_name)  # AttributeError as SB3 expects
            return [value for _ in idx]

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            idx = self._indices(indices)
            if attr_name == "max_episode_steps":
                if int(value) < 1:
                    raise ValueError(f"max_episode_steps must be >= 1, got {value}")
                self.vec.core.max_steps[idx] = int(value)
                return
            if attr_name == "scenario":
                raise AttributeError("the scenario of a world is fixed at creation")
            if sorted(idx) != list(range(self.num_envs)):
                raise AttributeError(
                    f"{attr_name!r} is shared by all worlds of the batched env: set it for all"
                )
            setattr(self.vec, attr_name, value)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            idx = self._indices(indices)
            if sorted(idx) != list(range(self.num_envs)):
                raise AttributeError(
                    f"{method_name!r} runs on the batched env, i.e. on all worlds at once"
                )
            result = getattr(self.vec, method_name)(*method_args, **method_kwargs)
            return [result for _ in idx]

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False for _ in self._indices(indices)]

        def get_images(self) -> Sequence[np.ndarray | None]:
            return [None for _ in range(self.num_envs)]

        def seed(self, seed: int | None = None) -> Sequence[int | None]:
            """Seeds for the next ``reset``: world i gets ``seed + i`` (None: fresh entropy)."""
            if seed is None:
                seed = int(np.random.SeedSequence().generate_state(1)[0])
            self._seeds = [int(seed) + i for i in range(self.num_envs)]
            return list(self._seeds)

else:  # pragma: no cover

    class SB3VecEnv:  # noqa: D101 - a placeholder that explains itself
        def __init__(self, *args, **kwargs):
            _require_sb3()
