"""The twin's operating modes as an explicit state machine, every transition logged.

AUTONOMOUS -> HALTED -> RETRAINING -> AUTONOMOUS is the paper's loop (TD3DT); HUMAN is the part of
RETRAINING in which a human steers the virtual robot (the physical robot stays halted). WAITING
lies between AUTONOMOUS and HALTED: the robot holds still while a tracked mover passes, and goes
back to AUTONOMOUS without retraining (or on to HALTED when the wait does not resolve itself).
Any mode can go to HALTED (a risk, stale data, an emergency stop) and DONE ends a mission.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from twinnav.types import Mode

__all__ = ["ALLOWED", "IllegalTransition", "Mode", "ModeMachine", "Transition"]


ALLOWED = {
    Mode.AUTONOMOUS: {Mode.WAITING, Mode.HALTED, Mode.DONE},
    Mode.WAITING: {Mode.AUTONOMOUS, Mode.HALTED, Mode.DONE},
    Mode.HALTED: {Mode.RETRAINING, Mode.AUTONOMOUS, Mode.WAITING, Mode.DONE, Mode.HALTED},
    Mode.RETRAINING: {Mode.HUMAN, Mode.AUTONOMOUS, Mode.HALTED, Mode.DONE},
    Mode.HUMAN: {Mode.RETRAINING, Mode.AUTONOMOUS, Mode.HALTED, Mode.DONE},
    Mode.DONE: set(),
}


@dataclass(frozen=True)
class Transition:
    time: float  # [s] mission clock
    source: Mode
    target: Mode
    reason: str


class IllegalTransition(RuntimeError):
    pass


class ModeMachine:
    """Current mode plus the log of transitions; listeners are called on every change."""

    def __init__(self, start: Mode = Mode.AUTONOMOUS):
        self._mode = start
        self._reason = "start"
        self.log: list[Transition] = []
        self._listeners: list[Callable[[Transition], None]] = []
        self._lock = threading.Lock()

    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def reason(self) -> str:
        return self._reason

    def subscribe(self, listener: Callable[[Transition], None]) -> None:
        self._listeners.append(listener)

    def to(self, target: Mode, time: float, reason: str) -> Transition | None:
        """Move to ``target``; a no-op (None) if already there, except HALTED with a new reason."""
        with self._lock:
            if target == self._mode and not (target == Mode.HALTED and reason != self._reason):
                return None
            if target not in ALLOWED[self._mode]:
                raise IllegalTransition(f"{self._mode} -> {target} is not allowed ({reason})")
            t = Transition(float(time), self._mode, target, reason)
            self._mode, self._reason = target, reason
            self.log.append(t)
        for fn in self._listeners:
            fn(t)
        return t
