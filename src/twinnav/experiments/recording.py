"""What a mission leaves behind: an animation (GIF/MP4, :mod:`twinnav.experiments.animation`)
and an MCAP log, cycle by cycle."""

from __future__ import annotations

import logging

from twinnav.experiments.animation import LOOKAHEAD, MODE_COLOURS, MissionAnimation
from twinnav.sim.scenario import Scenario

__all__ = ["LOOKAHEAD", "MODE_COLOURS", "MissionRecorder"]
log = logging.getLogger(__name__)


class MissionRecorder:
    """Pass ``on_cycle`` to the runtime; ``close()`` writes the GIF and closes the log."""

    def __init__(
        self,
        scenario: Scenario,
        gif: str | None = None,
        log: str | None = None,
        every: int = 1,
        runlog=None,
        mp4: str | None = None,
    ):
        self.sc = scenario
        self.gif = gif
        self.animation = MissionAnimation(scenario, gif=gif, mp4=mp4, every=every)
        self._transitions = 0
        self.runlog = runlog  # shared: closed by its owner
        self._owns_log = False
        if log:
            self._owns_log = True
            from twinnav.runlog import RunLog

            self.runlog = RunLog(log)

    def on_cycle(self, rt, verdict) -> None:
        if self.runlog is not None:
            self._log(rt, verdict)
        self.animation.on_cycle(rt, verdict)

    def _log(self, rt, verdict) -> None:
        rl = self.runlog
        t = rt.robot.now()
        if rt.last_scan is not None:
            rl.scan(rt.last_scan)
        if rt.last_odom is not None:
            rl.odometry(rt.last_odom)
        rl.command(rt.command[0], rt.command[1], t)
        if rt.s.method != "td3":
            static, boxes, moving = rt.twin.obstacles()
            xy = (rt.last_odom.x, rt.last_odom.y) if rt.last_odom else None
            rl.obstacles(static + boxes + moving, t, robot_xy=xy)
        rl.mode(str(rt.modes.mode), t)
        for tr in rt.modes.log[self._transitions :]:
            rl.event(
                {
                    "time_s": tr.time,
                    "from": str(tr.source),
                    "to": str(tr.target),
                    "reason": tr.reason,
                },
                t,
            )
        self._transitions = len(rt.modes.log)
        if verdict is not None and verdict.path:
            rl.path(verdict.path, t)

    def close(self) -> None:
        if self.runlog is not None and self._owns_log:
            self.runlog.close()
        self.animation.close()
