"""Experience buffers: uniform replay, prioritized replay with protected demonstrations, a mix.

The paper stores every transition in both a uniform replay buffer and a prioritized one and
trains on batches drawn from both (Alg. 2 and 3); during human-assisted retraining (phase 3) the
operator's transitions are demonstrations, kept in a region of the prioritized buffer that agent
data never overwrites (as in DQfD, Hester et al. 2018).

* :class:`ReplayBuffer` -- a preallocated ring; uniform sampling.
* :class:`PrioritizedBuffer` -- proportional prioritized replay (Schaul et al., ICLR 2016) over a
  :class:`~twinnav.agent.sumtree.SumTree`, stratified sampling, importance weights.
* :class:`MixedSampler` -- one batch, a fixed fraction from each.

A transition is ``(obs, action, reward, next_obs, done)``. ``done`` is 1 only for a terminal
state (goal reached, collision), where the TD target does not bootstrap; an episode cut by the
step limit (a time-out) is stored with ``done = 0``.

All storage is numpy; ``state_dict`` returns plain arrays only, so a checkpoint can hold them in an
``np.savez`` file and load it back with ``allow_pickle=False``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from twinnav.agent.sumtree import MinTree, SumTree

__all__ = ["Batch", "MixedSampler", "PrioritizedBuffer", "ReplayBuffer"]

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


class _Transitions:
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
            checked[name] = _expect(d, name, (stop, *mine.shape[1:]), mine.dtype)
        for name in self.FIELDS:
            mine = getattr(self, name)
            mine[:stop] = checked[name]
            mine[stop:] = 0


def _batch(
    data: _Transitions,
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


def _as_rows(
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


def _ring_slots(n: int, ptr: int, size: int) -> tuple[np.ndarray, int, int]:
    """Writing ``n`` items one by one into a ring of ``size`` from ``ptr``.

    Returns (the slot of every item, the first item that survives the write, the new ``ptr``).
    Only the last ``size`` items survive when ``n > size``.
    """
    slots = (ptr + np.arange(n, dtype=np.int64)) % size
    return slots, max(0, n - size), (ptr + n) % size


# --- state dict helpers --------------------------------------------------------------------


def _expect(d: dict[str, np.ndarray], key: str, shape: tuple[int, ...], dtype) -> np.ndarray:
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


def _expect_int(d: dict[str, np.ndarray], key: str, lo: int, hi: int) -> int:
    """A 0-d int64 entry of ``d`` in ``[lo, hi]``."""
    value = int(_expect(d, key, (), np.int64))
    if not lo <= value <= hi:
        raise ValueError(f"buffer state: {key!r} = {value} outside [{lo}, {hi}]")
    return value


def _expect_keys(d: dict[str, np.ndarray], keys: set[str], owner: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{owner} state must be a dict of numpy arrays, got {type(d).__name__}")
    extra = set(d) - keys
    if extra:
        raise ValueError(f"{owner} state: unexpected keys {sorted(extra)}")
    version = _expect_int(d, "version", 0, 2**31)
    if version != STATE_VERSION:
        raise ValueError(f"{owner} state: version {version}, this code reads {STATE_VERSION}")


def _expect_same(name: str, saved: int | float, mine: int | float, owner: str) -> None:
    if saved != mine:
        raise ValueError(f"{owner} state: saved {name} = {saved}, this buffer has {mine}")


def _check_batch_size(batch_size: int) -> None:
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")


def _check_dims(capacity: int, obs_dim: int, act_dim: int) -> None:
    if capacity < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    if obs_dim < 1 or act_dim < 1:
        raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim}, {act_dim}")


# --- uniform replay ------------------------------------------------------------------------


class ReplayBuffer:
    """Uniform experience replay in a preallocated ring: when full, the oldest is overwritten."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        _check_dims(capacity, obs_dim, act_dim)
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self._data = _Transitions(self.capacity, self.obs_dim, self.act_dim)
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
        rows = _as_rows(obs, action, reward, next_obs, done, is_demo, self.obs_dim, self.act_dim)
        n = rows[0].shape[0]
        slots, first, self._ptr = _ring_slots(n, self._ptr, self.capacity)
        self._data.write(slots[first:], tuple(r[first:] for r in rows))
        self._size = min(self._size + n, self.capacity)
        return slots

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        _check_batch_size(batch_size)
        if self._size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        slots = rng.integers(0, self._size, size=batch_size, dtype=np.int64)
        return _batch(self._data, slots, np.ones(batch_size), np.full(batch_size, -1), False)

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
        _expect_keys(d, {*_Transitions.FIELDS, *self._SCALARS}, owner)
        _expect_same("capacity", _expect_int(d, "capacity", 1, 2**62), self.capacity, owner)
        size = _expect_int(d, "size", 0, self.capacity)
        ptr = _expect_int(d, "ptr", 0, self.capacity - 1)
        if size < self.capacity and ptr != size:
            raise ValueError(
                f"{owner} state: ptr {ptr} must equal size {size} before the ring is full"
            )
        self._data.restore(d, size)
        self._size, self._ptr = size, ptr


# --- prioritized replay --------------------------------------------------------------------


class PrioritizedBuffer:
    """Proportional prioritized replay with a protected region for demonstrations.

    Layout: slots ``[0, demo_capacity)`` are a ring of demonstrations, slots
    ``[demo_capacity, capacity)`` a ring of agent transitions; neither overwrites the other.

    Priorities: ``p_i = (|td_i| + eps) ** alpha`` for agent slots and
    ``p_i = (|td_i| + demo_bonus + eps) ** alpha`` for demonstration slots (the bonus keeps the
    few human transitions in play once the critic fits them, as DQfD's demo epsilon does). A new
    transition enters at the largest priority set so far (1.0 before any), so it is replayed
    at least once soon (Schaul et al.). ``eps > 0`` keeps every stored priority positive.

    Sampling: ``P(i) = p_i / sum_j p_j``; the total is cut into ``batch_size`` equal segments and
    one uniform point is drawn in each (stratified). Importance weights
    ``w_i = (N * P(i)) ** -beta / max_j (N * P(j)) ** -beta = (min_j p_j / p_i) ** beta`` with
    ``j`` over the stored transitions (those of priority 0, never drawn, left out), so
    ``w`` lies in (0, 1]. ``beta`` rises linearly from ``beta0`` to 1 over ``beta_steps`` calls of
    :meth:`sample`; ``sample(..., beta=...)`` overrides it for one call.
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        alpha: float = 0.6,
        beta0: float = 0.4,
        beta_steps: int = 500_000,
        eps: float = 1e-6,
        demo_capacity: int = 0,
        demo_bonus: float = 1.0,
    ) -> None:
        _check_dims(capacity, obs_dim, act_dim)
        if not 0 <= demo_capacity < capacity:
            raise ValueError(
                f"demo_capacity must be in [0, capacity) = [0, {capacity}), got {demo_capacity}"
            )
        if not alpha >= 0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        if not 0 <= beta0 <= 1:
            raise ValueError(f"beta0 must be in [0, 1], got {beta0}")
        if beta_steps < 1:
            raise ValueError(f"beta_steps must be >= 1, got {beta_steps}")
        if not 0 <= eps < np.inf:
            raise ValueError(f"eps must be finite and >= 0, got {eps}")
        if not 0 <= demo_bonus < np.inf:
            raise ValueError(f"demo_bonus must be finite and >= 0, got {demo_bonus}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.alpha = float(alpha)
        self.beta0 = float(beta0)
        self.beta_steps = int(beta_steps)
        self.eps = float(eps)
        self.demo_capacity = int(demo_capacity)
        self.demo_bonus = float(demo_bonus)
        self._agent_capacity = self.capacity - self.demo_capacity
        # (|td| + eps) ** alpha >= eps ** alpha: every priority is positive if that is.
        self._all_positive = self.eps**self.alpha > 0.0

        self._data = _Transitions(self.capacity, self.obs_dim, self.act_dim)
        self._data.is_demo[: self.demo_capacity] = True
        self._sum = SumTree(self.capacity)
        self._min = MinTree(self.capacity)  # holds inf for empty slots and priority-0 slots
        self._max_priority = 1.0
        self._sample_calls = 0
        self._strata: dict[int, np.ndarray] = {}  # arange(batch_size), the segment numbers
        self._demo_ptr = 0
        self._num_demos = 0
        self._agent_ptr = 0
        self._num_agent = 0

    @property
    def _leaves(self) -> np.ndarray:
        # A fresh view each time: one kept as an attribute would, in a deep copy of the buffer,
        # become a frozen copy of the leaves instead of a view of the copied tree.
        return self._sum.leaves

    # --- size and schedule ------------------------------------------------------------------

    def __len__(self) -> int:
        return self._num_demos + self._num_agent

    @property
    def num_demos(self) -> int:
        """Demonstration transitions stored."""
        return self._num_demos

    @property
    def beta(self) -> float:
        """Importance exponent the next :meth:`sample` uses: beta0 -> 1, linear in sample calls."""
        frac = min(self._sample_calls / self.beta_steps, 1.0)
        return self.beta0 + frac * (1.0 - self.beta0)

    @property
    def max_priority(self) -> float:
        """Largest priority set so far (1.0 before any); new transitions get it."""
        return self._max_priority

    def priorities(self, indices: ArrayLike) -> np.ndarray:
        """Stored priorities ``p_i`` (after the alpha power) at slots ``indices``; 0 if empty."""
        idx = np.asarray(indices)
        if idx.size and (idx.min() < 0 or idx.max() >= self.capacity):
            raise IndexError(f"slots must lie in [0, {self.capacity})")
        return self._sum[idx]

    # --- adding -----------------------------------------------------------------------------

    def add(
        self,
        obs: ArrayLike,
        action: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        done: ArrayLike,
        is_demo: ArrayLike = False,
    ) -> np.ndarray:
        """Store one transition or a batch (see :meth:`ReplayBuffer.add`); returns the slots.

        Rows with ``is_demo`` go to the demonstration ring (``ValueError`` if
        ``demo_capacity == 0``), the others to the agent ring. All enter at :attr:`max_priority`.
        """
        rows = _as_rows(obs, action, reward, next_obs, done, is_demo, self.obs_dim, self.act_dim)
        demo = rows[-1]
        if demo.size == 0:
            return np.zeros(0, dtype=np.int64)
        if demo.all():
            return self._add_region(rows, demo=True)
        if not demo.any():
            return self._add_region(rows, demo=False)
        demo_slots = self._add_region(tuple(r[demo] for r in rows), demo=True)
        agent_slots = self._add_region(tuple(r[~demo] for r in rows), demo=False)
        slots = np.empty(demo.size, dtype=np.int64)
        slots[demo], slots[~demo] = demo_slots, agent_slots
        return slots

    def _add_region(self, rows: tuple[np.ndarray, ...], demo: bool) -> np.ndarray:
        n = rows[0].shape[0]
        if demo:
            if self.demo_capacity == 0:
                raise ValueError("demonstration added, but this buffer has demo_capacity=0")
            slots, first, self._demo_ptr = _ring_slots(n, self._demo_ptr, self.demo_capacity)
            self._num_demos = min(self._num_demos + n, self.demo_capacity)
        else:
            slots, first, self._agent_ptr = _ring_slots(n, self._agent_ptr, self._agent_capacity)
            slots += self.demo_capacity
            self._num_agent = min(self._num_agent + n, self._agent_capacity)
        written = slots[first:]
        self._data.write(written, tuple(r[first:] for r in rows))
        self._sum.update(written, self._max_priority, check=False)
        self._min.update(written, self._max_priority, check=False)
        return slots

    # --- sampling ---------------------------------------------------------------------------

    def sample(self, batch_size: int, rng: np.random.Generator, beta: float | None = None) -> Batch:
        """``batch_size`` transitions drawn with probability ``P(i)``, stratified (see class).

        If every stored priority is 0 (possible only with ``eps = 0``) the draw is uniform over
        the stored transitions with weights 1.
        """
        _check_batch_size(batch_size)
        if len(self) == 0:
            raise ValueError("cannot sample from an empty PrioritizedBuffer")
        if beta is None:
            beta = self.beta
        self._sample_calls += 1
        total = self._sum.total()
        if total > 0.0:
            strata = self._strata.get(batch_size)
            if strata is None:
                strata = self._strata[batch_size] = np.arange(batch_size, dtype=np.float64)
            points = (strata + rng.random(batch_size)) * (total / batch_size)
            slots = self._sum.find_prefixsum(points, check=False)
            weights = (self._min.min() / self._leaves[slots]) ** beta
        else:
            k = rng.integers(0, len(self), size=batch_size, dtype=np.int64)
            # Stored slots are [0, num_demos) and [demo_capacity, demo_capacity + num_agent).
            slots = np.where(k < self._num_demos, k, k - self._num_demos + self.demo_capacity)
            weights = np.ones(batch_size)
        return _batch(self._data, slots, weights, slots, True)

    def sample_demos(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` demonstration rows drawn uniformly (with replacement), weights 1.

        DDPGfD-style: a fixed share of demonstrations in every batch however few there are.
        """
        _check_batch_size(batch_size)
        if self._num_demos == 0:
            raise ValueError("cannot sample demonstrations: none stored")
        slots = rng.integers(0, self._num_demos, size=batch_size, dtype=np.int64)
        return _batch(self._data, slots, np.ones(batch_size), slots, True)

    def update_priorities(self, indices: ArrayLike, td_errors: ArrayLike) -> None:
        """Set ``p_i`` from the TD errors of slots ``indices`` (e.g. ``Batch.indices``).

        Call it before the sampled slots are overwritten by new :meth:`add` calls, else the
        priority lands on the newer transition. A slot repeated in ``indices`` keeps one of its
        TD errors (NumPy writes in order, so in practice the last).
        """
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iu":
            raise TypeError(f"indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64, copy=False).reshape(-1)
        td = np.asarray(td_errors, dtype=np.float64).reshape(-1)
        if td.shape != idx.shape:
            raise ValueError(f"{idx.size} indices but {td.size} td_errors")
        if idx.size == 0:
            return
        self._check_stored(idx)
        x = np.abs(td)
        if self.demo_capacity:
            x += np.where(idx < self.demo_capacity, self.demo_bonus + self.eps, self.eps)
        else:
            x += self.eps
        p = x**self.alpha
        p_max = p.max()
        if not p_max < np.inf:  # also False for NaN
            raise ValueError("td_errors must be finite")
        self._sum.update(idx, p, check=False)
        # Read back: with a slot repeated in ``idx`` both trees must keep the same value.
        p = self._leaves[idx]
        if not self._all_positive:
            p = np.where(p > 0.0, p, np.inf)  # priority 0 is never drawn: not in the minimum
        self._min.update(idx, p, check=False)
        self._max_priority = max(self._max_priority, float(p_max))

    def _check_stored(self, idx: np.ndarray) -> None:
        if self._num_demos == self.demo_capacity and self._num_agent == self._agent_capacity:
            # Full: every slot is stored. As unsigned, negatives are huge: one test for both ends.
            bad = idx.view(np.uint64) >= self.capacity
        else:
            agent = idx - self.demo_capacity
            bad = ~(
                ((idx >= 0) & (idx < self._num_demos)) | ((agent >= 0) & (agent < self._num_agent))
            )
        if bad.any():
            raise ValueError(f"slots {idx[bad][:5].tolist()} hold no transition")

    # --- checkpoints ------------------------------------------------------------------------

    _SCALARS = (
        "version",
        "capacity",
        "demo_capacity",
        "demo_ptr",
        "num_demos",
        "agent_ptr",
        "num_agent",
        "sample_calls",
        "max_priority",
        "alpha",
        "eps",
        "demo_bonus",
    )

    def _stop(self) -> int:
        """End of the used slot prefix: the agent ring's end if it holds any, else the demos'."""
        return self.demo_capacity + self._num_agent if self._num_agent else self._num_demos

    def state_dict(self) -> dict[str, np.ndarray]:
        """Plain numpy arrays: slots ``[0, stop)`` (copies), their priorities, the counters.

        ``stop`` ends the agent ring's filled part (or the demos' if there are no agent data);
        the unused demonstration slots in between are saved as zeros.
        """
        stop = self._stop()
        d = self._data.export(stop)
        d["priority"] = self._leaves[:stop].copy()
        ints = {
            "version": STATE_VERSION,
            "capacity": self.capacity,
            "demo_capacity": self.demo_capacity,
            "demo_ptr": self._demo_ptr,
            "num_demos": self._num_demos,
            "agent_ptr": self._agent_ptr,
            "num_agent": self._num_agent,
            "sample_calls": self._sample_calls,
        }
        for key, value in ints.items():
            d[key] = np.array(value, dtype=np.int64)
        for key, value in (
            ("max_priority", self._max_priority),
            ("alpha", self.alpha),
            ("eps", self.eps),
            ("demo_bonus", self.demo_bonus),
        ):
            d[key] = np.array(value, dtype=np.float64)
        return d

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        """Restore from :meth:`state_dict`; ``ValueError`` on any mismatch (nothing changed).

        Capacity, demo capacity and the priority formula (alpha, eps, demo_bonus) must match;
        the beta schedule (beta0, beta_steps) is this buffer's, continued from the saved count.
        """
        owner = "PrioritizedBuffer"
        _expect_keys(d, {*_Transitions.FIELDS, "priority", *self._SCALARS}, owner)
        _expect_same("capacity", _expect_int(d, "capacity", 1, 2**62), self.capacity, owner)
        _expect_same(
            "demo_capacity", _expect_int(d, "demo_capacity", 0, 2**62), self.demo_capacity, owner
        )
        for key in ("alpha", "eps", "demo_bonus"):
            _expect_same(key, float(_expect(d, key, (), np.float64)), getattr(self, key), owner)
        num_demos = _expect_int(d, "num_demos", 0, self.demo_capacity)
        demo_ptr = _expect_int(d, "demo_ptr", 0, max(self.demo_capacity - 1, 0))
        num_agent = _expect_int(d, "num_agent", 0, self._agent_capacity)
        agent_ptr = _expect_int(d, "agent_ptr", 0, self._agent_capacity - 1)
        sample_calls = _expect_int(d, "sample_calls", 0, 2**62)
        for name, ptr, num, cap in (
            ("demo", demo_ptr, num_demos, self.demo_capacity),
            ("agent", agent_ptr, num_agent, self._agent_capacity),
        ):
            if num < cap and ptr != num:
                raise ValueError(f"{owner} state: {name}_ptr {ptr} != num_{name} {num} before full")
        max_priority = float(_expect(d, "max_priority", (), np.float64))
        if not 0 < max_priority < np.inf:
            raise ValueError(
                f"{owner} state: max_priority must be finite and > 0, got {max_priority}"
            )
        stop = self.demo_capacity + num_agent if num_agent else num_demos
        priority = _expect(d, "priority", (stop,), np.float64)
        if not ((priority >= 0) & (priority < np.inf)).all():
            raise ValueError(f"{owner} state: priorities must be finite and >= 0")
        stored = np.zeros(stop, dtype=bool)
        stored[:num_demos] = True
        stored[self.demo_capacity :] = True
        if (priority[~stored] != 0).any():
            raise ValueError(f"{owner} state: unused demonstration slots hold priorities")
        is_demo = _expect(d, "is_demo", (stop,), bool)
        if (is_demo != (np.arange(stop) < self.demo_capacity)).any():
            raise ValueError(f"{owner} state: is_demo does not match the demonstration region")
        self._data.restore(d, stop)
        self._data.is_demo[: self.demo_capacity] = True
        self._sum.load_leaves(priority)
        self._min.load_leaves(np.where(stored & (priority > 0), priority, np.inf))
        self._num_demos, self._demo_ptr = num_demos, demo_ptr
        self._num_agent, self._agent_ptr = num_agent, agent_ptr
        self._sample_calls, self._max_priority = sample_calls, max_priority


# --- both at once --------------------------------------------------------------------------


class MixedSampler:
    """Batches drawn partly from a uniform buffer and partly from a prioritized one.

    ``round(batch_size * priority_fraction)`` rows (Python rounding, ties to even) come from
    ``priority``, the rest from ``replay``, concatenated in that order (replay rows first); if one
    buffer is empty, all rows come from the other. With ``demo_fraction > 0`` and demonstrations
    stored, ``round(batch_size * demo_fraction)`` rows are demonstrations drawn uniformly from
    the priority buffer's protected region, appended last, and the two buffers share the rest.
    """

    def __init__(
        self, replay: ReplayBuffer, priority: PrioritizedBuffer, priority_fraction: float = 0.5
    ) -> None:
        if not 0.0 <= priority_fraction <= 1.0:
            raise ValueError(f"priority_fraction must be in [0, 1], got {priority_fraction}")
        self.replay = replay
        self.priority = priority
        self.priority_fraction = float(priority_fraction)

    def sample(
        self, batch_size: int, rng: np.random.Generator, demo_fraction: float = 0.0
    ) -> Batch:
        """One batch of ``batch_size`` rows; ``Batch.from_priority`` tells the sources apart."""
        _check_batch_size(batch_size)
        if not 0.0 <= demo_fraction < 1.0:
            raise ValueError(f"demo_fraction must be in [0, 1), got {demo_fraction}")
        n_demo = round(batch_size * demo_fraction) if self.priority.num_demos else 0
        if n_demo > 0 and n_demo < batch_size:
            rest = self.sample(batch_size - n_demo, rng)
            demos = self.priority.sample_demos(n_demo, rng)
            return Batch(*(np.concatenate(pair) for pair in zip(rest, demos, strict=True)))
        if len(self.replay) == 0 and len(self.priority) == 0:
            raise ValueError("cannot sample: both buffers are empty")
        n_priority = round(batch_size * self.priority_fraction)
        if len(self.priority) == 0:
            n_priority = 0
        elif len(self.replay) == 0:
            n_priority = batch_size
        n_replay = batch_size - n_priority
        if n_priority == 0:
            return self.replay.sample(n_replay, rng)
        if n_replay == 0:
            return self.priority.sample(n_priority, rng)
        uniform = self.replay.sample(n_replay, rng)
        prioritized = self.priority.sample(n_priority, rng)
        return Batch(*(np.concatenate(pair) for pair in zip(uniform, prioritized, strict=True)))

    def update_priorities(self, batch: Batch, td_errors: ArrayLike) -> None:
        """Forward the TD errors of the ``from_priority`` rows to the prioritized buffer.

        ``td_errors``: one per row of ``batch``, array-like (a CPU tensor without grad works).
        """
        td = np.asarray(td_errors, dtype=np.float64).reshape(-1)
        if td.shape != batch.indices.shape:
            raise ValueError(f"batch of {batch.indices.size} rows but {td.size} td_errors")
        rows = batch.from_priority
        if rows.any():
            self.priority.update_priorities(batch.indices[rows], td[rows])
