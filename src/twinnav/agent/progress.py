"""The training progress bar: tqdm on a terminal, plain lines elsewhere (CI, a log file).

The bar fills by whichever limit ends the run first: the episode budget or, with ``--minutes``,
the wall time (a time-limited run shows 50 % at half its minutes, whatever its episode count).
The ETA is tqdm's estimate from the rate the bar fills at; with a time limit that is the time
left. ``--target-success`` ends a run early: the line shows the target and the last evaluation,
and the bar is filled when it is reached. Without a terminal (or without tqdm) a plain line is
printed every ``plain_every`` seconds, with the same figures and an ETA from the same rate.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["TrainProgress"]

UNITS = 1000  # the bar counts thousandths of the run


def _tqdm():
    try:
        from tqdm import tqdm
    except ImportError:  # a core dependency, but a stripped environment still trains
        return None
    return tqdm


def _width(stream) -> dict:
    """tqdm's size options: the terminal's, or 100 x 24 where it reports none (a pty without
    a size, e.g. under ``script``, would otherwise get an empty or hidden bar)."""
    try:
        cols = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        cols = 0
    return {"dynamic_ncols": True} if cols > 0 else {"ncols": 100, "nrows": 24}


def _minutes(s: float) -> str:
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class TrainProgress:
    """Progress of a run of ``episodes`` episodes and at most ``max_minutes`` (None: no limit)."""

    def __init__(
        self,
        episodes: int,
        max_minutes: float | None = None,
        target_success: float | None = None,
        stream=None,
        plain_every: float = 30.0,
        elapsed: float = 0.0,
        done_episodes: int = 0,
    ) -> None:
        self.episodes = max(1, episodes)
        self.limit_s = None if max_minutes is None else 60.0 * max_minutes
        self.target = target_success
        self.stream = stream if stream is not None else sys.stderr
        self.plain_every = plain_every
        self.last_eval: float | None = None
        self._t0 = time.monotonic()
        self._last_plain = self._t0
        self._frac0 = self.fraction(done_episodes, elapsed)
        tqdm = _tqdm()
        tty = getattr(self.stream, "isatty", lambda: False)()
        self.bar = None
        if tqdm is not None and tty:
            self.bar = tqdm(
                total=UNITS,
                initial=int(UNITS * self._frac0),
                file=self.stream,
                desc="train",
                bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}<{remaining}{postfix}",
                leave=True,
                **_width(self.stream),
            )

    def fraction(self, episodes: int, elapsed: float) -> float:
        """How far the run is, 0..1: the larger of the episode and the time fraction."""
        f = episodes / self.episodes
        if self.limit_s is not None and self.limit_s > 0:
            f = max(f, elapsed / self.limit_s)
        return min(1.0, f)

    def text(self, episodes: int, figures: str) -> str:
        goal = ""
        if self.target is not None:
            last = "-" if self.last_eval is None else f"{self.last_eval:.0%}"
            goal = f" | target {self.target:.0%} (last eval {last})"
        return f"ep {episodes}/{self.episodes}{goal} | {figures}"

    def update(self, episodes: int, elapsed: float, figures: str) -> None:
        """Show ``episodes`` done after ``elapsed`` s of training, with ``figures`` appended."""
        frac = self.fraction(episodes, elapsed)
        if self.bar is not None:
            self.bar.n = int(UNITS * frac)
            self.bar.set_postfix_str(self.text(episodes, figures), refresh=False)
            self.bar.refresh()
            return
        now = time.monotonic()
        if now - self._last_plain < self.plain_every:
            return
        self._last_plain = now
        self.stream.write(f"train {100 * frac:3.0f}% {self._eta(frac, now)} | "
                          f"{self.text(episodes, figures)}\n")  # fmt: skip
        self.stream.flush()

    def _eta(self, frac: float, now: float) -> str:
        spent = now - self._t0
        gained = frac - self._frac0
        if gained <= 0 or spent <= 0:
            return "ETA -"
        return f"ETA {_minutes(spent * (1.0 - frac) / gained)}"

    def write(self, msg: str) -> None:
        """A message line that does not break the bar."""
        if self.bar is not None:
            self.bar.write(msg, file=self.stream)
        else:
            self.stream.write(msg + "\n")
            self.stream.flush()

    def close(self, finished: bool) -> None:
        """End the bar; ``finished``: the run reached a limit (the bar shows it full)."""
        if self.bar is not None:
            if finished:
                self.bar.n = UNITS
                self.bar.refresh()
            self.bar.close()
            self.bar = None
