"""Proportional prioritized replay (Schaul et al., ICLR 2016) with protected demonstrations.

The operator's transitions of phase 3 are kept in a region of the buffer that agent data never
overwrites (as in DQfD, Hester et al. 2018); priorities live in a
:class:`~twinnav.agent.sumtree.SumTree`, sampling is stratified with importance weights.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from twinnav.agent.sumtree import MinTree, SumTree
from twinnav.agent.transitions import (
    STATE_VERSION,
    Batch,
    Transitions,
    as_rows,
    check_batch_size,
    check_dims,
    expect,
    expect_int,
    expect_keys,
    expect_same,
    make_batch,
    ring_slots,
)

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
        check_dims(capacity, obs_dim, act_dim)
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

        self._data = Transitions(self.capacity, self.obs_dim, self.act_dim)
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

    def priority_stats(self) -> tuple[float, float]:
        """Mean and largest priority over the stored transitions ((0, 0) when empty); the mean
        is the sum tree's total over the count, the maximum a scan of the used slots."""
        n = len(self)
        if n == 0:
            return 0.0, 0.0
        leaves = self._leaves[: self._stop()]
        return self._sum.total() / n, float(leaves.max())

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
        rows = as_rows(obs, action, reward, next_obs, done, is_demo, self.obs_dim, self.act_dim)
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
            slots, first, self._demo_ptr = ring_slots(n, self._demo_ptr, self.demo_capacity)
            self._num_demos = min(self._num_demos + n, self.demo_capacity)
        else:
            slots, first, self._agent_ptr = ring_slots(n, self._agent_ptr, self._agent_capacity)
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
        check_batch_size(batch_size)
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
        return make_batch(self._data, slots, weights, slots, True)

    def sample_demos(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` demonstration rows drawn uniformly (with replacement), weights 1.

        DDPGfD-style: a fixed share of demonstrations in every batch however few there are.
        """
        check_batch_size(batch_size)
        if self._num_demos == 0:
            raise ValueError("cannot sample demonstrations: none stored")
        slots = rng.integers(0, self._num_demos, size=batch_size, dtype=np.int64)
        return make_batch(self._data, slots, np.ones(batch_size), slots, True)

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
        expect_keys(d, {*Transitions.FIELDS, "priority", *self._SCALARS}, owner)
        expect_same("capacity", expect_int(d, "capacity", 1, 2**62), self.capacity, owner)
        expect_same(
            "demo_capacity", expect_int(d, "demo_capacity", 0, 2**62), self.demo_capacity, owner
        )
        for key in ("alpha", "eps", "demo_bonus"):
            expect_same(key, float(expect(d, key, (), np.float64)), getattr(self, key), owner)
        num_demos = expect_int(d, "num_demos", 0, self.demo_capacity)
        demo_ptr = expect_int(d, "demo_ptr", 0, max(self.demo_capacity - 1, 0))
        num_agent = expect_int(d, "num_agent", 0, self._agent_capacity)
        agent_ptr = expect_int(d, "agent_ptr", 0, self._agent_capacity - 1)
        sample_calls = expect_int(d, "sample_calls", 0, 2**62)
        for name, ptr, num, cap in (
            ("demo", demo_ptr, num_demos, self.demo_capacity),
            ("agent", agent_ptr, num_agent, self._agent_capacity),
        ):
            if num < cap and ptr != num:
                raise ValueError(f"{owner} state: {name}_ptr {ptr} != num_{name} {num} before full")
        max_priority = float(expect(d, "max_priority", (), np.float64))
        if not 0 < max_priority < np.inf:
            raise ValueError(
                f"{owner} state: max_priority must be finite and > 0, got {max_priority}"
            )
        stop = self.demo_capacity + num_agent if num_agent else num_demos
        priority = expect(d, "priority", (stop,), np.float64)
        if not ((priority >= 0) & (priority < np.inf)).all():
            raise ValueError(f"{owner} state: priorities must be finite and >= 0")
        stored = np.zeros(stop, dtype=bool)
        stored[:num_demos] = True
        stored[self.demo_capacity :] = True
        if (priority[~stored] != 0).any():
            raise ValueError(f"{owner} state: unused demonstration slots hold priorities")
        is_demo = expect(d, "is_demo", (stop,), bool)
        if (is_demo != (np.arange(stop) < self.demo_capacity)).any():
            raise ValueError(f"{owner} state: is_demo does not match the demonstration region")
        self._data.restore(d, stop)
        self._data.is_demo[: self.demo_capacity] = True
        self._sum.load_leaves(priority)
        self._min.load_leaves(np.where(stored & (priority > 0), priority, np.inf))
        self._num_demos, self._demo_ptr = num_demos, demo_ptr
        self._num_agent, self._agent_ptr = num_agent, agent_ptr
        self._sample_calls, self._max_priority = sample_calls, max_priority


__all__ = ["PrioritizedBuffer"]
