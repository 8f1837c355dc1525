"""TD3 hyperparameters: one typed, validated config.

The defaults are the paper's Table I, which are also the defaults of the TD3 navigation baseline
it builds on (Cimurs et al., RA-L 2022). Fields the table does not list (learning rates, network
sizes) take the baseline's values; the behaviour-cloning fields are twinnav's own and are off by
default.

``TD3Config.from_dict`` / ``to_dict`` round-trip through JSON-friendly dicts. Every invalid value
(unknown key, wrong type, out of range) raises :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

import torch

from twinnav.errors import ConfigError

__all__ = [
    "ConfigError",
    "MAX_TORCH_THREADS",
    "MEMORY_FRACTION",
    "TD3Config",
    "buffer_bytes",
    "check_fits_machine",
    "machine_memory_bytes",
    "network_bytes",
]

MAX_TORCH_THREADS = 256
"""Largest ``torch_threads`` accepted (far more than any CPU here; huge values crash torch)."""
MEMORY_FRACTION = 0.5
"""A config whose networks and buffers would take more than this fraction of the machine's
physical memory is refused before anything is allocated."""
DEVICE_TYPES = ("cpu", "cuda", "mps")


@dataclass(frozen=True, slots=True)
class TD3Config:
    """TD3 hyperparameters, defaults from the paper's Table I (immutable: use ``replace``)."""

    max_steps: int = 500
    """Steps per episode before a time-out (a time-out is not terminal for the TD target)."""
    expl_noise_start: float = 1.0
    """Initial std of the Gaussian exploration noise added to actions in [-1, 1]."""
    expl_noise_end: float = 0.1
    """Final (minimum) std of the exploration noise."""
    expl_decay_steps: int = 500_000
    """Environment steps over which the exploration std falls linearly from start to end."""
    batch_size: int = 40
    """Transitions per gradient step."""
    discount: float = 0.99999
    """Discount factor gamma of the TD target."""
    tau: float = 0.005
    """Soft target update rate: target <- (1 - tau) * target + tau * online."""
    policy_noise: float = 0.2
    """Std of the target policy smoothing noise (in action units, actions in [-1, 1])."""
    noise_clip: float = 0.5
    """The smoothing noise is clipped to [-noise_clip, noise_clip] before it is added."""
    policy_delay: int = 2
    """The actor and the targets are updated once every ``policy_delay`` critic updates."""
    replay_size: int = 1_000_000
    """Capacity of the uniform replay buffer, in transitions."""
    priority_size: int = 1_000_000
    """Capacity of the prioritized replay buffer, in transitions."""
    priority_alpha: float = 0.6
    """Prioritized replay exponent alpha (Table I's "Learning Rate (Alpha)"): P(i) ~ p_i^alpha."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of both critics."""
    hidden: tuple[int, int] = (800, 600)
    """Widths of the two hidden layers of the actor and of each critic."""
    critic: str = "split"
    """Critic form: "split" (the paper's state and action paths) or "concat" (input [s, a])."""
    priority_fraction: float = 0.5
    """Fraction of each batch drawn from the prioritized buffer (the rest: uniform replay)."""
    device: str = "cpu"
    """Torch device of the networks ("cpu", "cuda", "cuda:1", ...)."""
    torch_threads: int | None = None
    """If set, ``torch.set_num_threads`` is called with it (process-wide); None leaves it."""
    bc_weight_start: float = 0.0
    """Initial weight of the behaviour-cloning term on demo rows (0 disables it)."""
    bc_decay_updates: int = 10_000
    """Gradient updates over which the behaviour-cloning weight falls linearly to 0."""
    bc_q_filter: bool = True
    """Clone a demo row only where the critic rates the demonstrated action above the policy's
    own, Q1(s, a_demo) > Q1(s, pi(s)) (Nair et al. 2018's Q-filter): the policy follows the human
    where the human is better and is free to do better elsewhere."""
    seed: int = 0
    """Seed of network initialisation and of the agent's own noise generators."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = _check_type(f.name, getattr(self, f.name), _TYPES[f.name])
            object.__setattr__(self, f.name, value)
        for name, check in _RANGES.items():
            problem = check(getattr(self, name))
            if problem:
                raise ConfigError(f"TD3Config.{name}: {problem}, got {getattr(self, name)!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TD3Config:
        """Build a config from a (JSON) dict; missing keys take defaults."""
        if not isinstance(data, dict):
            raise ConfigError(f"TD3Config: expected a dict, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in known:
                names = ", ".join(sorted(known))
                raise ConfigError(f"TD3Config.{key}: unknown key (known: {names})")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict (tuples become lists) that ``from_dict`` reads back."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["hidden"] = list(self.hidden)
        return out

    def exploration_sigma(self, step: int) -> float:
        """Exploration noise std at environment ``step``: linear from start to end, then flat."""
        if self.expl_decay_steps == 0:
            return self.expl_noise_end
        frac = min(max(step, 0) / self.expl_decay_steps, 1.0)
        return self.expl_noise_start + frac * (self.expl_noise_end - self.expl_noise_start)


# --- validation tables -------------------------------------------------------------------------

_TYPES: dict[str, str] = {
    "max_steps": "int",
    "expl_noise_start": "float",
    "expl_noise_end": "float",
    "expl_decay_steps": "int",
    "batch_size": "int",
    "discount": "float",
    "tau": "float",
    "policy_noise": "float",
    "noise_clip": "float",
    "policy_delay": "int",
    "replay_size": "int",
    "priority_size": "int",
    "priority_alpha": "float",
    "actor_lr": "float",
    "critic_lr": "float",
    "hidden": "hidden",
    "critic": "str",
    "priority_fraction": "float",
    "device": "str",
    "torch_threads": "int?",
    "bc_weight_start": "float",
    "bc_decay_updates": "int",
    "bc_q_filter": "bool",
    "seed": "int",
}


def _check_type(name: str, value: Any, kind: str) -> Any:
    """Return ``value`` coerced to its field's type, or raise ConfigError."""

    def fail(expected: str) -> ConfigError:
        return ConfigError(
            f"TD3Config.{name}: expected {expected}, got {type(value).__name__} {value!r}"
        )

    if kind == "int?":
        if value is None:
            return None
        kind = "int"
    if kind == "int":
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"TD3Config.{name}: must be finite, got {value!r}")
        if isinstance(value, float) and value.is_integer():
            raise fail(f"an integer (write {int(value)}, not {value!r})")
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return int(value)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise fail("a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"TD3Config.{name}: must be finite, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise fail("a string")
        return value
    if kind == "hidden":
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int) for v in value)
        ):
            raise fail("a pair of integers")
        return (int(value[0]), int(value[1]))
    raise AssertionError(kind)  # pragma: no cover - table typo


def _at_least(lo: float):
    return lambda v: None if v >= lo else f"must be >= {lo}"


def _in_closed(lo: float, hi: float):
    return lambda v: None if lo <= v <= hi else f"must be in [{lo}, {hi}]"


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _device(v: str) -> str | None:
    try:
        device = torch.device(v)
    except (RuntimeError, ValueError):
        return "is not a torch device name"
    if device.type not in DEVICE_TYPES:
        return f"must be one of {', '.join(DEVICE_TYPES)} (optionally with an index, 'cuda:1')"
    return None


_RANGES = {
    "max_steps": _at_least(1),
    "expl_noise_start": _at_least(0),
    "expl_noise_end": _at_least(0),
    "expl_decay_steps": _at_least(0),
    "batch_size": _at_least(1),
    "discount": _in_closed(0, 1),
    "tau": lambda v: None if 0 < v <= 1 else "must be in (0, 1]",
    "policy_noise": _at_least(0),
    "noise_clip": _at_least(0),
    "policy_delay": _at_least(1),
    "replay_size": _at_least(1),
    "priority_size": _at_least(1),
    "priority_alpha": _in_closed(0, 1),
    "actor_lr": _positive,
    "critic_lr": _positive,
    "hidden": lambda v: None if min(v) >= 1 else "widths must be >= 1",
    "critic": lambda v: None if v in ("split", "concat") else "must be 'split' or 'concat'",
    "priority_fraction": _in_closed(0, 1),
    "device": _device,
    "torch_threads": lambda v: (
        None
        if v is None or 1 <= v <= MAX_TORCH_THREADS
        else f"must be >= 1 and <= {MAX_TORCH_THREADS}, or null"
    ),
    "bc_weight_start": _at_least(0),
    "bc_decay_updates": _at_least(1),
    "seed": _in_closed(0, 2**63 - 1),
}


# --- what this machine can hold ----------------------------------------------------------------

_FLOAT = 4  # bytes of a float32


def network_bytes(config: TD3Config, obs_dim: int, act_dim: int) -> int:
    """Bytes the actor, both critics, their targets, gradients and Adam moments take (float32)."""
    h1, h2 = config.hidden
    actor = obs_dim * h1 + h1 + h1 * h2 + h2 + h2 * act_dim + act_dim
    if config.critic == "concat":
        one = (obs_dim + act_dim) * h1 + h1 + h1 * h2 + h2 + h2 + 1
    else:
        one = obs_dim * h1 + h1 + h1 * h2 + h2 + act_dim * h2 + h2 + 1
    # online + target + gradient + two Adam moments per parameter
    return 5 * _FLOAT * (actor + 2 * one)


def buffer_bytes(config: TD3Config, obs_dim: int, act_dim: int) -> int:
    """Bytes of the full replay and prioritized buffers (transitions, flags, sum and min trees)."""
    row = _FLOAT * (2 * obs_dim + act_dim + 2) + 1
    tree = 2 * 2 * 8  # sum and min tree, float64, about 2 nodes per leaf
    return config.replay_size * row + config.priority_size * (row + tree)


def machine_memory_bytes() -> int:
    """Physical memory of this machine (0 where the platform does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 0


def _gib(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n < 2**40 else f"{n / 2**40:,.1f} TiB"


def check_fits_machine(
    config: TD3Config, obs_dim: int, act_dim: int, buffers: bool = False
) -> None:
    """Raise :class:`ConfigError` naming the key if ``config`` cannot run here: a device this
    machine lacks, or networks (and, with ``buffers``, replay buffers) that would need more than
    :data:`MEMORY_FRACTION` of its physical memory. Nothing is allocated."""
    device = torch.device(config.device)
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = device.index or 0
        if index >= count:
            have = f"{count} CUDA device(s)" if count else "no CUDA device"
            raise ConfigError(
                f"TD3Config.device: {config.device!r} is not here (this machine has {have})"
            )
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"TD3Config.device: {config.device!r} is not available on this machine")
    total = machine_memory_bytes()
    if not total:
        return
    limit = MEMORY_FRACTION * total
    nets = network_bytes(config, obs_dim, act_dim)
    if nets > limit:
        raise ConfigError(
            f"TD3Config.hidden: {list(config.hidden)} needs {_gib(nets)} for the networks and "
            f"their optimizer, over the limit of {_gib(limit)} ({MEMORY_FRACTION:.0%} of this "
            f"machine's {_gib(total)})"
        )
    if buffers:
        bufs = buffer_bytes(config, obs_dim, act_dim)
        if nets + bufs > limit:
            key = "replay_size" if config.replay_size >= config.priority_size else "priority_size"
            raise ConfigError(
                f"TD3Config.{key}: replay_size={config.replay_size:,} and priority_size="
                f"{config.priority_size:,} need {_gib(bufs)} when full, over the limit of "
                f"{_gib(limit)} ({MEMORY_FRACTION:.0%} of this machine's {_gib(total)})"
            )
