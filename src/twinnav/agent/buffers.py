"""Experience buffers: uniform replay, prioritized replay with protected demonstrations, a mix.

The paper stores every transition in both a uniform replay buffer and a prioritized one and
trains on batches drawn from both (Alg. 2 and 3); during human-assisted retraining (phase 3) the
operator's transitions are demonstrations, kept in a region of the prioritized buffer that agent
data never overwrites (as in DQfD, Hester et al. 2018).

* :class:`ReplayBuffer` -- a preallocated ring; uniform sampling (:mod:`~twinnav.agent.replay`).
* :class:`PrioritizedBuffer` -- proportional prioritized replay (Schaul et al., ICLR 2016) over a
  :class:`~twinnav.agent.sumtree.SumTree`, stratified sampling, importance weights
  (:mod:`~twinnav.agent.prioritized`).
* :class:`MixedSampler` -- one batch, a fixed fraction from each (this module, which also
  re-exports the others).

A transition is ``(obs, action, reward, next_obs, done)``. ``done`` is 1 only for a terminal
state (goal reached, collision), where the TD target does not bootstrap; an episode cut by the
step limit (a time-out) is stored with ``done = 0``.

All storage is numpy; ``state_dict`` returns plain arrays only, so a checkpoint can hold them in an
``np.savez`` file and load it back with ``allow_pickle=False``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from twinnav.agent.prioritized import PrioritizedBuffer
from twinnav.agent.replay import ReplayBuffer
from twinnav.agent.transitions import Batch, check_batch_size

__all__ = ["Batch", "MixedSampler", "PrioritizedBuffer", "ReplayBuffer"]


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
        check_batch_size(batch_size)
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
