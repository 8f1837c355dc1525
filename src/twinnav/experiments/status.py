"""A status line on the terminal while ``twin`` or ``eval`` runs a mission (unless ``--quiet``).

Once per ``every`` seconds of mission time (the twin's clock: travel plus halted time) a line
gives the mode, the clearance (the twin's; the lowest raw scan range for the ``td3`` baseline),
the distance to the goal and the speed commanded; during a retraining, once per ``every``
seconds of wall time, its progress (episodes, successes, seconds of the budget, share of the
experience budget). Lines are plain (no carriage returns), so a log file or CI reads them too.
"""

from __future__ import annotations

import math
import sys
import time

__all__ = ["StatusLine", "with_status"]


def _m(x: float) -> str:
    return f"{x:.2f} m" if math.isfinite(x) else "-"


class StatusLine:
    """Feed :meth:`on_cycle` (``MissionHooks.on_cycle``) and :meth:`on_retrain`."""

    def __init__(self, stream=None, every: float = 1.0, label: str = "") -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.every = float(every)
        self.label = f"{label} " if label else ""
        self._next_clock = 0.0
        self._next_wall = 0.0
        self.lines = 0

    def _write(self, text: str) -> None:
        self.stream.write(self.label + text + "\n")
        self.stream.flush()
        self.lines += 1

    def on_cycle(self, rt, verdict=None) -> None:
        if rt.clock + 1e-9 < self._next_clock:
            return
        self._next_clock = (math.floor(rt.clock / self.every + 1e-6) + 1) * self.every
        self._write(self.text(rt))

    def text(self, rt) -> str:
        """One line for the runtime's state now."""
        odom = rt.last_odom
        if odom is not None:
            goal = math.hypot(rt.goal[0] - odom.x, rt.goal[1] - odom.y)
        else:
            goal = math.nan
        return (
            f"t {rt.clock:6.1f} s | {str(rt.modes.mode):10s} | clearance {_m(rt.clearance)} "
            f"| goal {_m(goal)} | v {rt.command[0]:+.2f} m/s"
        )

    def on_retrain(self, st: dict) -> None:
        now = time.monotonic()
        if now < self._next_wall:
            return
        self._next_wall = now + self.every
        parts = [f"retraining: episode {st.get('episodes', 0)}",
                 f"{st.get('successes', 0)} successes"]  # fmt: skip
        if st.get("last_outcome"):
            parts.append(f"last {st['last_outcome']}")
        if st.get("seconds") is not None:
            parts.append(f"{st['seconds']:.0f} s")
        if st.get("budget_used") is not None:
            parts.append(f"{100 * st['budget_used']:.0f} % of the budget")
        self._write(" | ".join(parts))


def with_status(on_cycle, status: StatusLine | None):
    """``on_cycle`` followed by the status line's (either may be None)."""
    if status is None:
        return on_cycle
    if on_cycle is None:
        return status.on_cycle

    def both(rt, verdict) -> None:
        on_cycle(rt, verdict)
        status.on_cycle(rt, verdict)

    return both
