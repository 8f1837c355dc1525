"""Odometry drift corrected against the arena's known walls (the twin's own localisation).

Wheel odometry drifts: encoders over-read when the wheels slip and a skid-steer's heading creeps
(the ``default`` reality profile drifts a few per cent of the distance travelled). Left alone,
after some metres the known walls no longer line up with the scan: perception mistakes them for
thin obstacles and the twin places the robot, and so the goal, wrongly.

The twin knows the arena -- four walls at x = 0, x = W, y = 0, y = H -- so each scan can pull the
pose back, the way AMCL keeps a ``map -> odom`` transform on a ROS robot. Per scan:

1. the returns (finite ranges short of ``range_max``) are placed in the arena frame with the
   present correction;
2. a return within ``gate`` of exactly one wall (corners are ambiguous and skipped) is matched to
   that wall's line;
3. a few Gauss-Newton steps on the point-to-line distances, Huber-weighted against the odd
   obstacle face next to a wall, solve for a small change of the pose (x, y, yaw); a weak prior
   keeps a direction no wall constrains (only walls of one orientation in view) where it was;
4. the step is accepted only if enough returns matched and the fit is good (``max_rms``), is
   clamped to ``max_step`` and applied with ``gain`` (a low-pass against noise); the correction
   transform is updated so that correction * odometry = the corrected pose.

Nothing here reads the simulator: scans, odometry and the arena size only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from twinnav.robots.base import Odometry, Scan, scan_arrays


@dataclass(frozen=True)
class LocalizerConfig:
    gate: float = 0.3  # [m] a return this close to a wall line is that wall's
    min_points: int = 12  # matched returns needed to accept a correction
    max_rms: float = 0.08  # [m] the fit's residual RMS must come out below this
    gain: float = 0.5  # share of the solved step applied per scan
    max_step_xy: float = 0.05  # [m] per scan
    max_step_yaw: float = 0.02  # [rad] per scan
    huber: float = 0.05  # [m] residuals beyond this count linearly
    prior: float = 1.0  # weight of "no change" per direction, against ~1 per matched return
    iterations: int = 3


class WallLocalizer:
    """Keeps a ``map <- odom`` correction (x, y, yaw) from scans matched to the arena walls."""

    def __init__(self, width: float, height: float, config: LocalizerConfig | None = None):
        self.width, self.height = float(width), float(height)
        self.config = config or LocalizerConfig()
        self.correction = (0.0, 0.0, 0.0)  # (cx, cy, c_yaw): map = R(c_yaw) odom + (cx, cy)
        self.matched = 0  # returns matched on the last scan
        self.accepted = 0  # scans whose correction was applied

    def pose(self, odom: Odometry) -> tuple[float, float, float]:
        """The odometry pose through the present correction."""
        cx, cy, cth = self.correction
        c, s = math.cos(cth), math.sin(cth)
        return (
            cx + c * odom.x - s * odom.y,
            cy + s * odom.x + c * odom.y,
            _wrap(odom.yaw + cth),
        )

    def correct(self, scan: Scan | None, odom: Odometry) -> Odometry:
        """Update the correction from ``scan`` (if usable) and return the corrected odometry.

        The scan is matched at the pose the robot had when it was taken (the odometry rolled
        back by the scan's age at its present velocity): scans arrive some tens of ms late.
        """
        if scan is not None:
            then = odom_at(odom, float(scan.stamp))
            new = self._match(scan, self.pose(then))
            if new is not None:
                x, y, th = new
                cth = _wrap(th - then.yaw)
                c, s = math.cos(cth), math.sin(cth)
                self.correction = (
                    x - (c * then.x - s * then.y),
                    y - (s * then.x + c * then.y),
                    cth,
                )
                self.accepted += 1
        x, y, th = self.pose(odom)
        return replace(odom, x=x, y=y, yaw=th)

    # -- matching ----------------------------------------------------------------------------

    def _match(self, scan: Scan, pose) -> tuple[float, float, float] | None:
        cfg = self.config
        arrays = scan_arrays(scan)
        if arrays is None:
            return None
        a, r, _, r_max = arrays
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(a) & np.isfinite(r) & (r > 0.0) & (r < 0.98 * r_max)
        if np.count_nonzero(ok) < cfg.min_points:
            self.matched = 0
            return None
        bx, by = r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])  # robot frame
        x, y, th = pose
        for _ in range(cfg.iterations):
            c, s = math.cos(th), math.sin(th)
            px, py = x + c * bx - s * by, y + s * bx + c * by
            # distance to each wall line: x = 0, x = W, y = 0, y = H
            d = np.stack(
                [np.abs(px), np.abs(px - self.width), np.abs(py), np.abs(py - self.height)]
            )
            order = np.argsort(d, axis=0)
            k = order[0]
            near = np.take_along_axis(d, order[:1], axis=0)[0]
            second = np.take_along_axis(d, order[1:2], axis=0)[0]
            use = (near < cfg.gate) & (second >= cfg.gate)
            m = int(np.count_nonzero(use))
            self.matched = m
            if m < cfg.min_points:
                return None
            k, qx, qy = k[use], px[use], py[use]
            vertical = k < 2  # x = const walls
            e = np.where(vertical, qx - np.where(k == 0, 0.0, self.width),
                         qy - np.where(k == 2, 0.0, self.height))  # fmt: skip
            jac = np.zeros((m, 3))
            jac[vertical, 0] = 1.0
            jac[~vertical, 1] = 1.0
            jac[:, 2] = np.where(vertical, -(qy - y), qx - x)
            w = np.minimum(1.0, cfg.huber / np.maximum(np.abs(e), 1e-12))
            h = jac.T @ (jac * w[:, None]) + cfg.prior * np.eye(3)
            g = jac.T @ (w * e)
            step = -np.linalg.solve(h, g)
            x, y, th = x + step[0], y + step[1], th + step[2]
        rms = float(np.sqrt(np.mean(np.square(e + jac @ step))))
        if rms > cfg.max_rms:
            return None
        dx = float(np.clip((x - pose[0]) * cfg.gain, -cfg.max_step_xy, cfg.max_step_xy))
        dy = float(np.clip((y - pose[1]) * cfg.gain, -cfg.max_step_xy, cfg.max_step_xy))
        dth = float(np.clip(_wrap(th - pose[2]) * cfg.gain, -cfg.max_step_yaw, cfg.max_step_yaw))
        return (pose[0] + dx, pose[1] + dy, _wrap(pose[2] + dth))


def odom_at(odom: Odometry, stamp: float, max_age: float = 0.5) -> Odometry:
    """The odometry moved to ``stamp`` along its present (v, omega) arc, at most ``max_age``."""
    dt = float(np.clip(stamp - odom.stamp, -max_age, max_age)) if math.isfinite(stamp) else 0.0
    if dt == 0.0:
        return odom
    v, om, th = odom.v, odom.omega, odom.yaw
    if abs(om) < 1e-6:
        x, y = odom.x + v * dt * math.cos(th), odom.y + v * dt * math.sin(th)
    else:
        x = odom.x + v / om * (math.sin(th + om * dt) - math.sin(th))
        y = odom.y - v / om * (math.cos(th + om * dt) - math.cos(th))
    return replace(odom, stamp=odom.stamp + dt, x=x, y=y, yaw=_wrap(th + om * dt))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
