"""The robot's data judged before the twin uses it: non-finite, stale, lost, or jumped.

:class:`DataWatch` looks at each cycle's newest scan and odometry and says what is wrong with them
(a :class:`Problem`, the robot must be held), or that the robot is lost (no usable data for
``lost_after_s``). An odometry pose that moved further than the robot could drive since the last
one (a restarted robot or odometry node) holds the twin until a fresh
:class:`~twinnav.twin.localization.WallLocalizer` matches ``relocalize_scans`` scans in a row to
the arena's walls at the new pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twinnav.robots.base import Odometry, Scan, scan_arrays
from twinnav.twin.localization import WallLocalizer
from twinnav.types import Link, Risk


@dataclass
class WatchSettings:
    lost_after_s: float = 10.0  # [s] without usable data: the mission ends "robot-lost"
    stale_report_s: float = 0.5  # [s] stale this long before it is said on the terminal
    jump_slack_m: float = 0.5  # [m] beyond the driven distance: braking, coasting, noise
    jump_speed_factor: float = 1.5  # the distance driven at most: factor x speed x time
    relocalize_scans: int = 3  # wall matches in a row that end a halt for an odometry jump


@dataclass(frozen=True)
class Problem:
    kind: Risk
    reason: str


def non_finite(scan: Scan | None, odom: Odometry | None) -> str | None:
    """What is not a finite number in the odometry or the scan (NaN/inf ranges are legal)."""
    if odom is not None:
        fields = ("stamp", "x", "y", "yaw", "v", "omega")
        bad = [f for f in fields if not _finite(getattr(odom, f, None))]
        if bad:
            return f"non-finite odometry ({', '.join(bad)})"
    if scan is not None:
        arrays = scan_arrays(scan)
        if arrays is None:
            return "malformed scan (fields are not numbers)"
        if not _finite(scan.stamp):
            return "non-finite scan stamp"
        if not np.isfinite(arrays[0]).all():
            return "non-finite scan angles"
    return None


class DataWatch:
    """Per cycle: is the robot's data usable, and has it been for too long not?"""

    def __init__(
        self,
        width: float,
        height: float,
        settings: WatchSettings,
        stale: Callable[[float, float | None, float | None], str | None],
        speed_limit: float,
        say: Callable[[Risk | str, str], None],
    ):
        self.width, self.height = width, height
        self.settings = settings
        self._stale = stale  # SafetyCheck.stale: the reason, or None when fresh
        self.speed_limit = float(speed_limit)  # [m/s] fastest the robot drives either way
        self._say = say  # (kind, message): an event for the log and the terminal
        self.link = Link.WAITING
        self.link_reason = "no data yet"
        self._fresh_at: float | None = None  # robot time of the last usable data
        self._stale_since: float | None = None
        self._stale_said = False
        self._last_odom: Odometry | None = None  # raw, as the robot sent it
        self._peak_speed = 0.0  # [m/s] fastest commanded since _last_odom arrived
        self.relocalizer: WallLocalizer | None = None  # while a jump holds the twin
        self._matched_in_a_row = 0
        self._relocalized: WallLocalizer | None = None  # handed to the runtime once

    def commanded(self, v: float) -> None:
        """The velocity sent to the robot (bounds how far its next odometry may have moved)."""
        self._peak_speed = max(self._peak_speed, abs(float(v)))

    def lost(self, now: float) -> bool:
        """True once there has been no usable data for ``lost_after_s`` (robot time)."""
        if self._fresh_at is None:
            self._fresh_at = now  # the clock starts at the first cycle
        if now - self._fresh_at <= self.settings.lost_after_s:
            return False
        if self.link != Link.LOST:
            self.link = Link.LOST
            self._say(
                Risk.STALE_DATA,
                f"no usable data from the robot for {self.settings.lost_after_s:g} s "
                f"({self.link_reason}): the mission ends robot-lost",
            )
        return True

    def check(self, now: float, scan: Scan | None, odom: Odometry | None) -> Problem | None:
        """The problem with this cycle's data, or None when the twin may use it."""
        bad = non_finite(scan, odom)
        if bad is not None:
            return self._unusable(now, Risk.NON_FINITE, bad, Link.STALE)
        stale = self._stale(now, scan and scan.stamp, odom and odom.stamp)
        if stale is not None:
            link = Link.WAITING if scan is None or odom is None else Link.STALE
            return self._unusable(now, Risk.STALE_DATA, stale, link)
        self._fresh_at = now
        if self._stale_said:
            self._say(Link.OK, f"data from the robot again after {now - self._stale_since:.1f} s")
        self._stale_since, self._stale_said = None, False
        self.link, self.link_reason = Link.OK, "fresh"
        jump = self._jump(odom)
        if jump is not None:
            self._say(Risk.ODOMETRY_JUMP, f"{jump}: halted until the twin re-localises")
            self.relocalizer = WallLocalizer(self.width, self.height)
            self._matched_in_a_row = 0
        if self.relocalizer is not None:
            return self._relocalize(scan, odom)
        return None

    def take_localizer(self) -> WallLocalizer | None:
        """The localizer that re-localised after a jump, once (None otherwise)."""
        loc, self._relocalized = self._relocalized, None
        return loc

    # -- steps ---------------------------------------------------------------------------------

    def _unusable(self, now: float, kind: Risk, reason: str, link: Link) -> Problem:
        if self._stale_since is None:
            self._stale_since = now
        self.link, self.link_reason = link, reason
        waited = now - self._stale_since
        if not self._stale_said and (
            kind == Risk.NON_FINITE or waited >= self.settings.stale_report_s
        ):
            self._stale_said = True
            self._say(kind, f"{reason}: robot halted (robot-lost after "
                            f"{self.settings.lost_after_s:g} s without usable data)")  # fmt: skip
        return Problem(kind, reason)

    def _jump(self, odom: Odometry) -> str | None:
        """A pose further from the last than the robot could have driven since, or None."""
        last, self._last_odom = self._last_odom, odom
        if last is None or odom.stamp == last.stamp:
            return None
        speed = max(self._peak_speed, abs(last.v))
        self._peak_speed = 0.0
        dt = max(0.0, odom.stamp - last.stamp)
        dist = math.hypot(odom.x - last.x, odom.y - last.y)
        s = self.settings
        if dist <= s.jump_speed_factor * speed * dt + s.jump_slack_m:
            return None
        return (
            f"odometry jumped {dist:.2f} m in {dt:.2f} s, from ({last.x:.2f}, {last.y:.2f}) "
            f"to ({odom.x:.2f}, {odom.y:.2f}) (a restarted robot?)"
        )

    def _relocalize(self, scan: Scan, odom: Odometry) -> Problem | None:
        loc = self.relocalizer
        before = loc.accepted
        loc.correct(scan, odom)
        self._matched_in_a_row = self._matched_in_a_row + 1 if loc.accepted > before else 0
        need = self.settings.relocalize_scans
        if self._matched_in_a_row < need:
            return Problem(Risk.ODOMETRY_JUMP, "odometry jump: re-localising against the walls")
        self._say(Link.OK, f"re-localised against the walls ({need} scans matched)")
        self.relocalizer, self._relocalized = None, loc
        return None


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False
