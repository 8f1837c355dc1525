"""A recovery the twin tries before it halts: follow the planner's path itself.

In a passage a little wider than the robot needs (a 2 m dead end, a room's exit, a gap in a
dense field: the clearance under the paper's 1 m all along), the reactive policy weaves, and
its look-ahead predicts a collision at every weave: the robot halts and retrains again and again
on a way that needs nothing learned, only a steady line (``suite-cul-de-sac-3-003``, the
assisted twin: halted at a weave on the way out of a 2.0 m dead end, 48 s of retraining, then
a crawl there until an operator was needed).
Nav2 answers the trouble with a controller that tracks the global path. :class:`Follower` is
that, for the twin with a planner (``TwinSettings.follow``):

* it is tried only for a predicted collision of the policy's own action that the waiter did not
  take (a static risk) and the spin recovery did not answer, and for no progress (the stall
  rule: a policy dithering on one spot, as it does facing a narrow way it will not take; the
  no-progress rule), with a planned path: it drives while the risk lasts, out of the spot;
* its action is pure pursuit of the point ``lookahead_m`` along the path from the robot's
  projection onto it: ``omega = gain x heading error`` (clipped), ``v = speed x cos(error)^2``,
  turning on the spot where the point lies more than ``turn_angle`` off the heading;
* it is judged as a closed loop (the pursuit re-aims every step of the rollout) by the same
  look-ahead as any action, with the movers advancing, at each of ``speeds`` in turn: the first
  that passes drives this cycle; none: the robot halts and retrains as before;
* the policy's own action is checked first every cycle and drives as soon as it is safe, and at
  most ``max_steps`` following steps a mission.

Its steps count in the mission report (``recovery_steps``, with the spin's): they are the
twin's, not the policy's. The paper's methods (no planner) never follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.planning.polyline import arc_lengths, point_at, project
from twinnav.sim.kernels import wrap_angle
from twinnav.twin.safety import SafetySettings, lookahead
from twinnav.types import Risk

FOLLOWABLE = (Risk.PREDICTED_COLLISION, Risk.NO_PROGRESS)


@dataclass
class FollowSettings:
    lookahead_m: float = 1.0  # [m] along the path: the point it steers at
    speeds: tuple[float, ...] = (1.0, 0.6, 0.3)  # [m/s] tried in turn
    gain: float = 2.0  # [1/s] turn rate per radian of heading error
    turn_angle: float = math.radians(60.0)  # [rad] a point farther off: turn on the spot
    max_steps: int = 300  # following steps a mission at most (30 s at 10 Hz)


class Follower:
    """Decides each cycle whether the twin follows the planned path instead of halting."""

    def __init__(
        self, settings: FollowSettings | None = None, safety: SafetySettings | None = None
    ):
        self.settings = settings or FollowSettings()
        self.safety = safety or SafetySettings()  # the look-ahead its actions pass
        self.steps = 0  # following steps taken this mission

    def action(self, core: NavCore, kind: Risk | None, path) -> np.ndarray | None:
        """The action that follows ``path`` from world 0's robot, or None where following does
        not apply or its look-ahead fails at every speed. ``core`` is restored exactly."""
        s = self.settings
        if kind not in FOLLOWABLE or path is None or len(path) < 2:
            return None
        if self.steps >= s.max_steps:
            return None
        pts = np.asarray(path, dtype=np.float64)
        cum = arc_lengths(pts)
        sf = self.safety
        steps = max(1, int(round(sf.horizon_s / core.config.dt)))
        for speed in s.speeds:
            policy = _pursuit(core, pts, cum, speed, s)
            if lookahead(core, policy, steps, sf.margin, sf.escape_band).risk is None:
                self.steps += 1
                return policy(core.obs[0])
        return None


def _pursuit(core: NavCore, pts: np.ndarray, cum: np.ndarray, speed: float, s: FollowSettings):
    """A closed-loop policy for world 0: pure pursuit of ``pts`` (arc lengths ``cum``) at up to
    ``speed`` [m/s]."""
    cfg = core.config

    def policy(obs):
        x, y, yaw = (float(v) for v in core.poses[0])
        tx, ty = point_at(pts, cum, project(pts, cum, x, y)[1] + s.lookahead_m)
        err = wrap_angle(math.atan2(ty - y, tx - x) - yaw)
        omega = max(-cfg.omega_max, min(cfg.omega_max, s.gain * err))
        v = 0.0 if abs(err) > s.turn_angle else speed * math.cos(err) ** 2
        return np.asarray(cfg.twist_to_action(min(v, cfg.v_max), omega), dtype=np.float64)

    return policy
