"""What a mission leaves behind: an animation of the twin and an MCAP log, cycle by cycle.

The animation (GIF/MP4: the physical world beside the twin) is drawn by ``MissionAnimation``
(``twinnav.experiments.animation``), fed from ``MissionRecorder.on_cycle``; the log is
written by ``MissionLog`` (``twinnav.experiments.mission_log``), which also hooks into the
runtime's mode changes, retraining progress and the human's commands, so a retraining is in the
log as it happens.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from twinnav.experiments.animation import LOOKAHEAD, MODE_COLOURS, MissionAnimation
from twinnav.experiments.mission_log import MissionLog
from twinnav.sim.scenario import Scenario

__all__ = ["LOOKAHEAD", "MODE_COLOURS", "MissionRecorder"]
log = logging.getLogger(__name__)


class MissionRecorder:
    """Pass ``on_cycle`` to the runtime; ``close()`` writes the GIF/MP4 and closes the log.

    ``log`` (a path) opens a ``RunLog`` this recorder owns and closes; ``runlog`` shares one
    (several missions in one file, closed by its owner): either way a new mission starts on the
    log's timeline now. ``grid`` and ``plan`` (callables of the runtime) give a remembered map
    and a plan to log when they return one (see ``MissionLog``).
    """

    def __init__(
        self,
        scenario: Scenario,
        gif: str | None = None,
        log: str | None = None,
        every: int = 1,
        runlog=None,
        grid: Callable[[Any], Any] | None = None,
        plan: Callable[[Any], Any] | None = None,
        mp4: str | None = None,
    ):
        self.sc = scenario
        self.gif = gif
        self.animation = MissionAnimation(scenario, gif=gif, mp4=mp4, every=every)
        self.runlog = runlog  # shared: closed by its owner
        self._owns_log = False
        if log:
            self._owns_log = True
            from twinnav.runlog import RunLog

            self.runlog = RunLog(log)
        self.mission_log = None
        if self.runlog is not None:
            self.mission_log = MissionLog(self.runlog, scenario.name, grid=grid, plan=plan)

    def attach(self, rt) -> None:
        """Let the log follow ``rt`` before its first cycle (call it from ``on_runtime``), so a
        retraining in the very first cycle is logged as it happens too."""
        if self.mission_log is not None:
            self.mission_log.attach(rt)

    def on_runtime(self, then: Callable[[Any], Any] | None = None) -> Callable[[Any], Any]:
        """An ``on_runtime`` hook that attaches the log, then runs ``then(rt)`` (if given) and
        returns what it returns (its stop function)."""

        def hook(rt):
            self.attach(rt)
            return then(rt) if then is not None else None

        return hook

    def on_cycle(self, rt, verdict) -> None:
        if self.mission_log is not None:
            self.mission_log.on_cycle(rt, verdict)
        self.animation.on_cycle(rt, verdict)

    def close(self) -> None:
        """Close the log this recorder opened (idempotent for the log), write the animation."""
        if self.mission_log is not None:
            self.mission_log.finish()
        if self.runlog is not None and self._owns_log:
            self.runlog.close()
        self.animation.close()
