"""Teleoperation state shared by every way a human can drive: terminal now, a web page later.

:class:`TeleopState` turns key presses into the human's active command, the way ROS's
teleop_twist_keyboard does: a held key repeats (the terminal sends it again and again, each
press refreshes its time), and when no key has come for ``timeout`` (0.5 s) the command drops to
zero -- the human is still driving, the robot just stops. Pressing ``s`` hands control back to
the agent; from then on :meth:`TeleopState.command` answers ``None`` until the next moving key.

The twin consumes it through the small :class:`Operator` protocol and never imports a keyboard.
(A structural protocol: the twin may declare an identical one of its own, so that the lower
layer need not import ``twinnav.human``.)

Clocks: presses are stamped with ``now`` when given, else with the state's ``clock``
(``time.monotonic`` unless told otherwise). :meth:`TeleopState.command` compares its ``now``
with those stamps, so pass times from the same clock -- build the state with
``TeleopState(clock=robot.now)`` if the twin runs on the robot's clock.

Thread safety: every method may be called from any thread (the terminal's reader thread presses,
the twin's loop asks for commands). Listeners run on the calling thread, outside the lock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from twinnav.human.keys import KEYMAP, KeyCommand, lookup

log = logging.getLogger(__name__)

KEY_TIMEOUT = 0.5  # [s] no key for this long -> zero command (teleop_twist_keyboard's timeout)

# Status keys the twin may push through ``Operator.notify``; others are kept and shown as is.
STATUS_MODE = "mode"  # str: what the twin is doing ("deploy", "retrain", ...)
STATUS_EPISODE = "episode"  # int: the retraining episode, if retraining
STATUS_DRIVER = "driver"  # str: who drives the robot now ("agent", "human", ...)
STATUS_HUMAN_ENABLED = "human_enabled"  # bool: may a human drive now? sets TeleopState.enabled
STATUS_CAN_HAND_BACK = "can_hand_back"  # bool: the twin's policy could take over from here
HAND_BACK_HINT = "the twin can take over: press s to hand back"  # what displays then show


@runtime_checkable
class Operator(Protocol):
    """A human (or scripted) operator, as the twin sees it.

    The twin calls :meth:`command` once per control step; ``None`` means "the agent drives".
    It pushes what it is doing through :meth:`notify` (keys ``mode``, ``episode``, ``driver``
    and ``human_enabled``, see the ``STATUS_*`` names of this module).
    """

    @property
    def engaged(self) -> bool:
        """True while the human is driving (has taken over and not handed back)."""
        ...

    def command(self, now: float) -> tuple[float, float] | None:
        """The human's body twist ``(v [m/s], omega [rad/s])`` at ``now``, or ``None``."""
        ...

    def notify(self, status: Mapping[str, Any]) -> None:
        """The twin's status, for the operator's display (and ``human_enabled``)."""
        ...


@dataclass(frozen=True, slots=True)
class TeleopSnapshot:
    """Everything a display needs, read at one instant under one lock."""

    now: float  # [s] the time the snapshot was taken at
    enabled: bool  # may the human drive now?
    engaged: bool  # is the human driving?
    command: tuple[float, float] | None  # (v [m/s], omega [rad/s]) as command() would answer
    last_key: KeyCommand | None  # the last accepted key
    key_age: float  # [s] since the last accepted press; inf before the first
    human_steps: int  # control steps the human has driven (non-None command() answers)
    presses: int  # accepted key presses
    rejected: int  # presses ignored because human input was disabled
    unknown: int  # presses of keys that are not among the nine
    status: dict[str, Any] = field(default_factory=dict)  # the twin's last notify()

    @property
    def can_hand_back(self) -> bool:
        """The twin says its policy could take over from the human's present state."""
        return bool(self.status.get(STATUS_CAN_HAND_BACK, False))


class TeleopState:
    """The human's side of the controls: key presses in, the active command out.

    Implements :class:`Operator`.
    """

    def __init__(
        self,
        keys: Mapping[str, KeyCommand] | None = None,
        *,
        timeout: float = KEY_TIMEOUT,
        enabled: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``keys``: letter -> command (default: the paper's :data:`~twinnav.human.keys.KEYMAP`);
        ``timeout`` [s]: no key for this long -> zero; ``enabled``: may a human drive (the twin
        turns it off outside retraining); ``clock``: stamps presses made without ``now``."""
        if not timeout > 0.0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        self._keys: Mapping[str, KeyCommand] = dict(KEYMAP if keys is None else keys)
        self._timeout = float(timeout)
        self._clock = clock
        self._lock = threading.Lock()
        self._enabled = bool(enabled)
        self._engaged = False
        self._last: KeyCommand | None = None  # last accepted moving key
        self._last_key: KeyCommand | None = None  # last accepted key, ``s`` included
        self._last_time = -math.inf  # [s] stamp of the last accepted moving key
        self._human_steps = 0
        self._presses = 0
        self._rejected = 0
        self._unknown = 0
        self._status: dict[str, Any] = {}
        self._listeners: list[Callable[[], None]] = []

    # -- configuration -------------------------------------------------------------------------

    @property
    def keys(self) -> Mapping[str, KeyCommand]:
        """The key table in use, letter -> command."""
        return self._keys

    @property
    def timeout(self) -> float:
        """[s] no key for this long while engaged -> zero command."""
        return self._timeout

    def clock(self) -> float:
        """The state's own clock [s], the one presses without ``now`` are stamped with."""
        return self._clock()

    # -- input ---------------------------------------------------------------------------------

    def press(self, key: str, now: float | None = None) -> KeyCommand | None:
        """Record one key press at ``now`` [s] (default: :meth:`clock`).

        A moving key engages the human (taking over from the agent if need be) and becomes the
        active command; pressing it again refreshes it. ``s`` hands control back. Returns the
        accepted command, or ``None`` for an unknown key or while human input is disabled.
        """
        t = self._clock() if now is None else float(now)
        with self._lock:
            cmd = lookup(key, self._keys)
            if cmd is None:
                self._unknown += 1
                return None
            if not self._enabled:
                self._rejected += 1
                return None
            self._presses += 1
            self._last_key = cmd
            if cmd.hand_back:
                self._release()
            else:
                self._engaged = True
                self._last = cmd
                self._last_time = t
        self._changed()
        return cmd

    def take_over(self, now: float | None = None) -> bool:
        """Engage the human without a key yet (the command is zero until one comes).

        Returns False, and counts a rejection, while human input is disabled.
        """
        with self._lock:
            if not self._enabled:
                self._rejected += 1
                return False
            self._engaged = True
            self._last = None
            self._last_time = -math.inf
        self._changed()
        return True

    def hand_back(self) -> None:
        """Give control back to the agent, as the ``s`` key does."""
        with self._lock:
            self._release()
        self._changed()

    def _release(self) -> None:  # caller holds the lock
        self._engaged = False
        self._last = None
        self._last_time = -math.inf

    @property
    def enabled(self) -> bool:
        """May a human drive now? The twin allows it only while retraining."""
        with self._lock:
            return self._enabled

    @enabled.setter
    def enabled(self, value: bool) -> None:
        with self._lock:
            self._enabled = bool(value)
            if not self._enabled:
                self._release()
        self._changed()

    # -- output (Operator) ---------------------------------------------------------------------

    @property
    def engaged(self) -> bool:
        """True while the human is driving."""
        with self._lock:
            return self._engaged

    def command(self, now: float | None = None) -> tuple[float, float] | None:
        """The human's command for one control step at ``now`` [s] (default: :meth:`clock`).

        ``None`` when the human is not driving; ``(0.0, 0.0)`` when driving but no key came for
        :attr:`timeout`; else the last key's ``(v, omega)``. Each non-``None`` answer counts as
        one human step, so call it once per control step (displays use :meth:`peek`).
        """
        t = self._clock() if now is None else float(now)
        with self._lock:
            cmd = self._active(t)
            if cmd is not None:
                self._human_steps += 1
            return cmd

    def peek(self, now: float | None = None) -> tuple[float, float] | None:
        """What :meth:`command` would answer at ``now``, without counting a step."""
        t = self._clock() if now is None else float(now)
        with self._lock:
            return self._active(t)

    def _active(self, t: float) -> tuple[float, float] | None:  # caller holds the lock
        if not self._engaged:
            return None
        if self._last is None or t - self._last_time >= self._timeout:
            return (0.0, 0.0)
        return (self._last.v, self._last.omega)

    def notify(self, status: Mapping[str, Any]) -> None:
        """Take the twin's status; ``human_enabled`` (if present) sets :attr:`enabled`."""
        with self._lock:
            self._status = dict(status)
            if STATUS_HUMAN_ENABLED in status:
                self._enabled = bool(status[STATUS_HUMAN_ENABLED])
                if not self._enabled:
                    self._release()
        self._changed()

    # -- bookkeeping ---------------------------------------------------------------------------

    @property
    def human_steps(self) -> int:
        """Control steps the human drove: non-``None`` answers of :meth:`command`."""
        with self._lock:
            return self._human_steps

    @property
    def presses(self) -> int:
        """Accepted key presses (``s`` included)."""
        with self._lock:
            return self._presses

    @property
    def rejected(self) -> int:
        """Presses (and take-overs) ignored because human input was disabled."""
        with self._lock:
            return self._rejected

    @property
    def can_hand_back(self) -> bool:
        """The twin says its policy could take over from the human's present state."""
        with self._lock:
            return bool(self._status.get(STATUS_CAN_HAND_BACK, False))

    @property
    def status(self) -> dict[str, Any]:
        """A copy of the twin's last status."""
        with self._lock:
            return dict(self._status)

    def snapshot(self, now: float | None = None) -> TeleopSnapshot:
        """A consistent view of everything, for a display."""
        t = self._clock() if now is None else float(now)
        with self._lock:
            return TeleopSnapshot(
                now=t,
                enabled=self._enabled,
                engaged=self._engaged,
                command=self._active(t),
                last_key=self._last_key,
                key_age=t - self._last_time,
                human_steps=self._human_steps,
                presses=self._presses,
                rejected=self._rejected,
                unknown=self._unknown,
                status=dict(self._status),
            )

    def subscribe(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Call ``listener()`` after every change (press, hand-back, notify, ...).

        Returns a function that unsubscribes it. A listener that raises is logged, not fatal.
        """
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def _changed(self) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:
            try:
                listener()
            except Exception:  # a broken display must not stop the twin
                log.exception("teleop listener %r failed", listener)
