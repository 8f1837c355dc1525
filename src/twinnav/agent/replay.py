"""Uniform experience replay: a preallocated ring, sampled uniformly with replacement."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from twinnav.agent.transitions import (
    STATE_VERSION,
    Batch,
    Transitions,
    as_rows,
    check_batch_size,
    check_dims,
    expect_int,
    expect_keys,
    expect_same,
    make_batch,
    ring_slots,
)

# --- uniform replay ------------------------------------------------------------------------


class ReplayBuffer:
    """Uniform experience replay in a preallocated ring: when full, the oldest is overwritten."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        check_dims(capacity, obs_dim, act_dim)
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self._data = Transitions(self.capacity, self.obs_dim, self.act_dim)
        self._ptr = 0  # next slot to write
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(
        self,
        obs: ArrayLike,
        action: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        done: ArrayLike,
        is_demo: ArrayLike = False,
    ) -> np.ndarray:
        """Store one transition (``obs`` of shape (O,)) or a batch (shape (n, O)).

        Returns the slot of each row, int64 (rows overwritten within the same call share a slot
        with the row that overwrote them). ``is_demo`` flags human transitions (a bool, or one
        per row); here it is only carried into the batches, nothing protects them.
        """
        rows = as_rows(obs, action, reward, next_obs, done, is_demo, self.obs_dim, self.act_dim)
        n = rows[0].shape[0]
        slots, first, self._ptr = ring_slots(n, self._ptr, self.capacity)
        self._data.write(slots[first:], tuple(r[first:] for r in rows))
        self._size = min(self._size + n, self.capacity)
        return slots

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        check_batch_size(batch_size)
        if self._size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        slots = rng.integers(0, self._size, size=batch_size, dtype=np.int64)
        return make_batch(self._data, slots, np.ones(batch_size), np.full(batch_size, -1), False)

    _SCALARS = ("version", "capacity", "ptr", "size")

    def state_dict(self) -> dict[str, np.ndarray]:
        """Plain numpy arrays: the stored slots ``[0, len)`` (copies) and the ring counters."""
        d = self._data.export(self._size)
        d["version"] = np.array(STATE_VERSION, dtype=np.int64)
        d["capacity"] = np.array(self.capacity, dtype=np.int64)
        d["ptr"] = np.array(self._ptr, dtype=np.int64)
        d["size"] = np.array(self._size, dtype=np.int64)
        return d

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        """Restore from :meth:`state_dict`; ``ValueError`` on any mismatch (nothing changed)."""
        owner = "ReplayBuffer"
        expect_keys(d, {*Transitions.FIELDS, *self._SCALARS}, owner)
        expect_same("capacity", expect_int(d, "capacity", 1, 2**62), self.capacity, owner)
        size = expect_int(d, "size", 0, self.capacity)
        ptr = expect_int(d, "ptr", 0, self.capacity - 1)
        if size < self.capacity and ptr != size:
            raise ValueError(
                f"{owner} state: ptr {ptr} must equal size {size} before the ring is full"
            )
        self._data.restore(d, size)
        self._size, self._ptr = size, ptr


__all__ = ["ReplayBuffer"]
