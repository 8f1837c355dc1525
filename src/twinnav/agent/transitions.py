"""What the experience buffers share: the :class:`Batch` type, preallocated transition storage,
argument checks for ``add`` and the checks that a saved state dict has the expected layout.

A transition is ``(obs, action, reward, next_obs, done)``. ``done`` is 1 only for a terminal
state (goal reached, collision), where the TD target does not bootstrap; an episode cut by the
step limit (a time-out) is stored with ``done = 0``. Every check raises ``ValueError``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

STATE_VERSION = 1  # bump when the layout of a state dict changes


class Batch(NamedTuple):
    """A batch of ``B`` transitions, ready for a TD3 update (all numpy)."""

    obs: np.ndarray
    """(B, O) float32 observation at time t."""
    action: np.ndarray
    """(B, A) float32 action taken at t."""
    reward: np.ndarray
    """(B,) float32 reward r_{t+1}."""
    next_obs: np.ndarray
    """(B, O) float32 observation at t + 1."""
    done: np.ndarray
    """(B,) float32, 1 where t + 1 is terminal (no bootstrap); a time-out is 0."""
    weights: np.ndarray
    """(B,) float32 importance weights, in (0, 1]; 1 for uniform samples."""
    indices: np.ndarray
    """(B,) int64 prioritized-buffer slots (for ``update_priorities``); -1 for uniform samples."""
    is_demo: np.ndarray
    """(B,) bool, True for demonstration (human) transitions."""
    from_priority: np.ndarray
    """(B,) bool, True for rows drawn from the prioritized buffer."""


# --- shared storage ------------------------------------------------------------------------


class Transitions:
    """Preallocated transition arrays (np.zeros: pages are only touched when written)."""

    FIELDS = ("obs", "action", "reward", "next_obs", "done", "is_demo")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.done = np.zeros(capacity, dtype=np.float32)
        self.is_demo = np.zeros(capacity, dtype=bool)

    def write(self, slots: np.ndarray, rows: tuple[np.ndarray, ...]) -> None:
        for name, value in zip(self.FIELDS, rows, strict=True):
            getattr(self, name)[slots] = value

    def gather(self, slots: np.ndarray) -> tuple[np.ndarray, ...]:
        """(obs, action, reward, next_obs, done, is_demo) at ``slots``."""
        return (
            self.obs.take(slots, axis=0),
            self.action.take(slots, axis=0),
            self.reward.take(slots),
            self.next_obs.take(slots, axis=0),
            self.done.take(slots),
            self.is_demo.take(slots),
        )

    def export(self, stop: int) -> dict[str, np.ndarray]:
        """Copies of slots ``[0, stop)``."""
        return {name: getattr(self, name)[:stop].copy() for name in self.FIELDS}

    def restore(self, d: dict[str, np.ndarray], stop: int) -> None:
        """Validate ``d``'s arrays as slots ``[0, stop)`` and copy them in; zero the rest."""
        checked = {}
        for name in self.FIELDS:
            mine = getattr(self, name)
            checked[name] = expect(d, name, (stop, *mine.shape[1:]), mine.dtype)
        for name in self.FIELDS:
            mine = getattr(self, name)
            mine[:stop] = checked[name]
            mine[stop:] = 0


def make_batch(
    data: Transitions,
    slots: np.ndarray,
    weights: np.ndarray,
    indices: np.ndarray,
    from_priority: bool,
) -> Batch:
    """The transitions at ``slots`` as a :class:`Batch` (weights float32, indices int64)."""
    obs, action, reward, next_obs, done, is_demo = data.gather(slots)
    return Batch(
        obs,
        action,
        reward,
        next_obs,
        done,
        weights=np.asarray(weights, dtype=np.float32),
        indices=np.asarray(indices, dtype=np.int64),
        is_demo=is_demo,
        from_priority=np.full(slots.shape[0], from_priority, dtype=bool),
    )


def as_rows(
    obs: ArrayLike,
    action: ArrayLike,
    reward: ArrayLike,
    next_obs: ArrayLike,
    done: ArrayLike,
    is_demo: ArrayLike,
    obs_dim: int,
    act_dim: int,
) -> tuple[np.ndarray, ...]:
    """The arguments of ``add`` as arrays with a leading batch axis, shapes checked.

    One transition: ``obs`` of shape (O,), scalar ``reward``/``done``. A batch of ``n``: ``obs``
    of shape (n, O), ``reward``/``done`` of shape (n,). ``is_demo`` is a bool or one per row.
    """
    obs = np.asarray(obs, dtype=np.float32)
    single = obs.ndim == 1
    n = 1 if single else (obs.shape[0] if obs.ndim == 2 else -1)
    lead = () if single else (n,)

    def field(name: str, value, shape: tuple[int, ...], dtype) -> np.ndarray:
        arr = np.asarray(value, dtype=dtype)
        if arr.shape != shape:
            what = "one transition" if single else f"a batch of {n}"
            raise ValueError(f"{name}: expected shape {shape} for {what}, got {arr.shape}")
        return arr.reshape((n, *shape[len(lead) :]))

    if n < 0:
        raise ValueError(f"obs: expected shape ({obs_dim},) or (n, {obs_dim}), got {obs.shape}")
    rows = (
        field("obs", obs, (*lead, obs_dim), np.float32),
        field("action", action, (*lead, act_dim), np.float32),
        field("reward", reward, lead, np.float32),
        field("next_obs", next_obs, (*lead, obs_dim), np.float32),
        field("done", done, lead, np.float32),
    )
    demo = np.asarray(is_demo, dtype=bool)
    if demo.shape not in ((), (n,)):
        raise ValueError(f"is_demo: expected a bool or shape ({n},), got {demo.shape}")
    return (*rows, np.broadcast_to(demo, (n,)))


def ring_slots(n: int, ptr: int, size: int) -> tuple[np.ndarray, int, int]:
    """Writing ``n`` items one by one into a ring of ``size`` from ``ptr``.

    Returns (the slot of every item, the first item that survives the write, the new ``ptr``).
    Only the last ``size`` items survive when ``n > size``.
    """
    slots = (ptr + np.arange(n, dtype=np.int64)) % size
    return slots, max(0, n - size), (ptr + n) % size


# --- state dict helpers --------------------------------------------------------------------


def expect(d: dict[str, np.ndarray], key: str, shape: tuple[int, ...], dtype) -> np.ndarray:
    """``d[key]`` as an ndarray, or ``ValueError`` if missing or of the wrong shape/dtype."""
    if key not in d:
        raise ValueError(f"buffer state: missing key {key!r}")
    arr = d[key]
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"buffer state: {key!r} must be a numpy array, got {type(arr).__name__}")
    if arr.dtype != np.dtype(dtype):
        raise ValueError(f"buffer state: {key!r} has dtype {arr.dtype}, expected {np.dtype(dtype)}")
    if arr.shape != shape:
        raise ValueError(f"buffer state: {key!r} has shape {arr.shape}, expected {shape}")
    return arr


def expect_int(d: dict[str, np.ndarray], key: str, lo: int, hi: int) -> int:
    """A 0-d int64 entry of ``d`` in ``[lo, hi]``."""
    value = int(expect(d, key, (), np.int64))
    if not lo <= value <= hi:
        raise ValueError(f"buffer state: {key!r} = {value} outside [{lo}, {hi}]")
    return value


def expect_keys(d: dict[str, np.ndarray], keys: set[str], owner: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{owner} state must be a dict of numpy arrays, got {type(d).__name__}")
    extra = set(d) - keys
    if extra:
        raise ValueError(f"{owner} state: unexpected keys {sorted(extra)}")
    version = expect_int(d, "version", 0, 2**31)
    if version != STATE_VERSION:
        raise ValueError(f"{owner} state: version {version}, this code reads {STATE_VERSION}")


def expect_same(name: str, saved: int | float, mine: int | float, owner: str) -> None:
    if saved != mine:
        raise ValueError(f"{owner} state: saved {name} = {saved}, this buffer has {mine}")


def check_batch_size(batch_size: int) -> None:
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")


def check_dims(capacity: int, obs_dim: int, act_dim: int) -> None:
    if capacity < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    if obs_dim < 1 or act_dim < 1:
        raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim}, {act_dim}")


__all__ = [
    "Batch",
    "STATE_VERSION",
    "Transitions",
    "as_rows",
    "check_batch_size",
    "check_dims",
    "expect",
    "expect_int",
    "expect_keys",
    "expect_same",
    "make_batch",
    "ring_slots",
]
