"""What a mission leaves behind: an animated GIF of the twin and an MCAP log, cycle by cycle.

The GIF is drawn in ``MissionRecorder.on_cycle``; the log is written by ``MissionLog``
(``twinnav.experiments.mission_log``), which also hooks into the runtime's mode changes,
retraining progress and the human's commands, so a retraining is in the log as it happens.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from twinnav.experiments.mission_log import MissionLog
from twinnav.sim.render import Frame, draw, save_gif
from twinnav.sim.scenario import Scenario
from twinnav.twin.modes import Mode

MODE_COLOURS = {
    Mode.AUTONOMOUS: (30, 110, 40),
    Mode.HALTED: (200, 40, 30),
    Mode.RETRAINING: (200, 120, 0),
    Mode.HUMAN: (120, 40, 180),
    Mode.DONE: (20, 20, 20),
}
LOOKAHEAD = (250, 140, 0)
log = logging.getLogger(__name__)


class MissionRecorder:
    """Pass ``on_cycle`` to the runtime; ``close()`` writes the GIF and closes the log.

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
    ):
        self.sc = scenario
        self.gif = gif
        self.frames = []
        self.every = every
        self.trail: list[tuple[float, float]] = []
        self.n = 0
        self._retrainings = 0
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
        self.n += 1
        odom = rt.last_odom
        if self.mission_log is not None:
            self.mission_log.on_cycle(rt, verdict)
        if not self.gif or odom is None:
            return
        if len(rt.retrainings) > self._retrainings:
            self._retrainings = len(rt.retrainings)
            r = rt.retrainings[-1]
            text = (
                f"RETRAINING in the twin ({r['reason']}): {r['episodes']} episodes, "
                f"{r['seconds']:.0f} s"
                + (f", human steps {r['human_steps']}" if r["human_steps"] else "")
            )
            for _ in range(15):  # 1.5 s of the GIF shows the retraining
                self.frames.append(self._frame(rt, verdict, text, Mode.RETRAINING))
        if self.n % self.every:
            return
        self.trail.append((odom.x, odom.y))
        mode = rt.modes.mode
        text = f"{mode}: {rt.modes.reason}   t = {rt.clock:.1f} s"
        self.frames.append(self._frame(rt, verdict, text, mode))

    def _frame(self, rt, verdict, text, mode):
        odom, scan = rt.last_odom, rt.last_scan
        if rt.s.method == "td3":
            static, boxes, moving = [], [], []
        else:
            static, boxes, moving = rt.twin.obstacles()
        truth = getattr(rt.robot, "truth", None)
        ghost = truth()["pose"] if truth else None
        paths = [(verdict.path, LOOKAHEAD)] if verdict is not None and verdict.path else []
        f = Frame(
            self.sc.width,
            self.sc.height,
            static,
            boxes,
            moving,
            (odom.x, odom.y, odom.yaw),
            self.sc.goal,
            scan.angles if scan is not None else None,
            scan.ranges if scan is not None else None,
            list(self.trail),
            paths,
            ghost,
            caption=text,
            caption_color=MODE_COLOURS.get(mode, (0, 0, 0)),
            labels=[
                f"method {rt.s.method}",
                "grey: physical robot (truth)",
                "blue: virtual robot (odometry"
                + (", localised)" if rt.localizer is not None else ")"),
            ],
        )
        return draw(f, scale=24)

    def close(self) -> None:
        """Write the GIF and close the log this recorder opened (idempotent for the log)."""
        if self.mission_log is not None:
            self.mission_log.finish()
        if self.runlog is not None and self._owns_log:
            self.runlog.close()
        if self.gif and self.frames:
            step = max(1, len(self.frames) // 400)
            save_gif(self.frames[::step], self.gif, fps=10 / step if step > 1 else 10)
