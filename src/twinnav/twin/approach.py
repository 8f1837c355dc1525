"""The final approach: the twin steers the last metre onto the goal where the policy orbits it.

A policy trained at the Husky's full speed turns at most 1 rad/s at up to 1 m/s: a circle of
about a metre. Near the goal it can keep circling it, 0.6-1.1 m off, never inside the 0.5 m
that counts as reached (seen after a retraining in the assisted twin, ``suite-cul-de-sac``):
no risk fires, so no halt, recovery or retraining helps, and the mission times out beside its
goal. Nav2's controllers answer the same trouble with a slow-down and a rotation to the goal
near it. :class:`Approach` is that, for the twin with a planner (``TwinSettings.approach``):

* it engages when the goal is within ``radius_m`` and the robot has come no nearer than
  ``progress_m`` under its best for ``stuck_s`` (an orbit, or a stand-off);
* it then steers straight at the goal: ``omega = gain x heading error`` (clipped), and
  ``v = speed x cos(error)^2`` when the goal lies ahead, no faster than the goal is near
  (the robot slows as it arrives); with the goal behind it turns on the spot;
* every one of its actions passes the same look-ahead as the policy's, with the movers
  advancing (where it does not, the policy's own action, already checked, drives);
* it lets go when the robot leaves ``radius_m`` plus ``release_m``, and on any halt.

Its steps count in the mission report (``approach_steps``): they are the twin's, not the
policy's. The paper's methods (no planner) never use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.sim.kernels import wrap_angle
from twinnav.twin.safety import SafetySettings, lookahead


@dataclass
class ApproachSettings:
    radius_m: float = 2.0  # [m] within this of the goal the approach may engage ...
    stuck_s: float = 3.0  # [s] ... once the robot has not come nearer for this long ...
    progress_m: float = 0.1  # [m] ... by this much than its best
    release_m: float = 0.5  # [m] beyond radius_m: the approach lets go
    speed: float = 0.5  # [m/s] at most, on the approach
    gain: float = 2.0  # [1/s] turn rate per radian of heading error


class Approach:
    """Decides each cycle whether the twin steers onto the goal itself."""

    def __init__(
        self,
        goal: tuple[float, float],
        settings: ApproachSettings | None = None,
        safety: SafetySettings | None = None,
    ):
        self.goal = (float(goal[0]), float(goal[1]))
        self.settings = settings or ApproachSettings()
        self.safety = safety or SafetySettings()  # the look-ahead each of its actions passes
        self.engaged = False
        self.said = False  # its start was said since it engaged
        self.steps = 0  # control steps it steered this mission
        self._best = math.inf  # [m] least goal distance since the robot came within the radius
        self._since = 0.0  # [s] mission time of the last improvement on it

    def reset(self) -> None:
        """Let go (a halt, or the robot left): the policy gets the next approach."""
        self.engaged = self.said = False
        self._best = math.inf

    def update(self, now: float, x: float, y: float) -> bool:
        """Should the approach steer now, the robot at (``x``, ``y``) at mission time ``now``?"""
        s = self.settings
        d = math.hypot(self.goal[0] - x, self.goal[1] - y)
        if d > s.radius_m + (s.release_m if self.engaged else 0.0):
            self.reset()
            return False
        if d < self._best - s.progress_m or not math.isfinite(self._best):
            self._best, self._since = d, now
        if not self.engaged and now - self._since >= s.stuck_s:
            self.engaged = True
        return self.engaged

    def action(self, core: NavCore) -> np.ndarray | None:
        """Its action for world 0 of ``core`` now, if it passes the safety check's look-ahead;
        else None (the policy's own action, already checked, drives). ``core`` is restored
        exactly. Counts the steps it steers."""
        policy = self.policy(core)
        sf = self.safety
        steps = max(1, int(round(sf.horizon_s / core.config.dt)))
        if lookahead(core, policy, steps, sf.margin, sf.escape_band).risk is not None:
            return None
        self.steps += 1
        return policy(core.obs[0])

    def policy(self, core: NavCore):
        """The approach as a policy on world 0 of ``core`` (for its action and its look-ahead)."""
        s, cfg, (gx, gy) = self.settings, core.config, self.goal

        def act(obs):
            x, y, yaw = (float(v) for v in core.poses[0])
            d = math.hypot(gx - x, gy - y)
            err = wrap_angle(math.atan2(gy - y, gx - x) - yaw)
            omega = max(-cfg.omega_max, min(cfg.omega_max, s.gain * err))
            v = min(s.speed, d) * max(0.0, math.cos(err)) ** 2
            return np.asarray(cfg.twist_to_action(v, omega), dtype=np.float64)

        return act
