"""Log lines that repeat are rate-limited: the first of a kind, then one summary per interval.

An emergency-stop flood or a client retrying a wrong token must not fill the terminal:
``ThrottledLog.warning(kind, msg, *args)`` logs the first line of ``kind`` at once, then stays
quiet for ``interval_s`` [s, monotonic]; the next line of that kind after the interval says how
many were left out in between.
"""

from __future__ import annotations

import logging
import threading
import time

DEFAULT_INTERVAL_S = 10.0  # [s] between two lines of one kind


class ThrottledLog:
    """Per-kind rate limit in front of a ``logging.Logger`` (thread-safe)."""

    def __init__(self, log: logging.Logger, interval_s: float = DEFAULT_INTERVAL_S) -> None:
        self.log = log
        self.interval_s = float(interval_s)
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}  # kind -> monotonic time of its last line
        self._held: dict[str, int] = {}  # kind -> lines left out since then
        self.counts: dict[str, int] = {}  # kind -> calls in total

    def warning(self, kind: str, msg: str, *args) -> bool:
        """Log ``msg % args`` as a warning unless ``kind`` was logged within the interval.

        Returns whether a line was written.
        """
        now = time.monotonic()
        with self._lock:
            self.counts[kind] = self.counts.get(kind, 0) + 1
            last = self._last.get(kind)
            if last is not None and now - last < self.interval_s:
                self._held[kind] = self._held.get(kind, 0) + 1
                return False
            held = self._held.pop(kind, 0)
            self._last[kind] = now
        if held:
            msg += " (and %d more like it in the last %.0f s)"
            args = (*args, held, now - last)
        self.log.warning(msg, *args)
        return True
