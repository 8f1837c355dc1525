"""The human's way: after a retraining validated along it, the robot drives it before the policy.

With a human steering during retraining, the twin checks every few of their steps whether the
policy can take over from where they have brought the virtual robot. Where it can (in a twin
without movers: a way steered against a walker's predicted path is not the way it walks), the
retrainer also validates the whole way from the halt -- the human's actions, then the policy
from their end, under the same floor and stall rule -- and, if that passes, ends there
(``RetrainResult.prefix``): the human showed a way out, and the policy is validated on what
comes after it. The physical robot then drives the same actions, one a control cycle, before
the policy resumes. Each cycle the safety check looks ahead along the actions still to drive
and the policy after them; where it finds a risk (the real world is not the twin's), the rest
of the way is dropped and the cycle goes on as any other, with the policy.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np


class HumanWay:
    """The actions of a validated human way still to drive (none: the policy drives)."""

    def __init__(self):
        self._left: deque[np.ndarray] = deque()
        self.driven = 0  # steps of human ways driven this mission

    @property
    def pending(self) -> int:
        return len(self._left)

    def load(self, prefix) -> int:
        """The actions of a retraining's ``prefix`` (None or empty: nothing); how many."""
        self._left = deque(np.asarray(a, dtype=np.float64).reshape(2) for a in (prefix or ()))
        return len(self._left)

    def drop(self) -> None:
        self._left.clear()

    def policy(self, fallback: Callable[[np.ndarray], np.ndarray]):
        """A policy for one look-ahead: the actions still to drive, in turn, then
        ``fallback`` (the learned policy). Make a new one for every rollout."""
        left = iter(list(self._left))

        def act(obs: np.ndarray) -> np.ndarray:
            a = next(left, None)
            return fallback(obs) if a is None else a

        return act

    def pop(self) -> np.ndarray:
        """The next action to drive."""
        self.driven += 1
        return self._left.popleft()
