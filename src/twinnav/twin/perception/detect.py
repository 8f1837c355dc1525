"""The detector: :class:`Perception` runs the steps over one scan and returns the obstacles."""

from __future__ import annotations

import math

import numpy as np

from twinnav.robots.base import Odometry, Scan
from twinnav.twin.perception.config import TWO_PI, DetectedObstacle, Fits, PerceptionConfig, Sweep
from twinnav.twin.perception.fit import Fitter
from twinnav.twin.perception.merge import Merger
from twinnav.twin.perception.segment import Segmenter


class Perception(Segmenter, Fitter, Merger):
    """Lidar obstacle detector for a walled rectangular arena of known size.

    ``arena_width`` and ``arena_height`` [m] place the walls at x = 0, x = W, y = 0 and y = H
    (origin at the lower-left corner). :meth:`detect` never raises on bad scans and never
    returns NaN.
    """

    def __init__(
        self,
        arena_width: float,
        arena_height: float,
        config: PerceptionConfig | None = None,
    ) -> None:
        if not (math.isfinite(arena_width) and math.isfinite(arena_height)):
            raise ValueError("arena size must be finite")
        if arena_width <= 0.0 or arena_height <= 0.0:
            raise ValueError("arena size must be positive")
        self.arena_width = float(arena_width)
        self.arena_height = float(arena_height)
        self.config = config if config is not None else PerceptionConfig()
        c = self.config
        if c.min_points < 1 or c.circle_iterations < 0:
            raise ValueError("min_points must be >= 1 and circle_iterations >= 0")
        if not 0.0 < c.breakpoint_incidence < 0.5 * math.pi:
            raise ValueError("breakpoint_incidence must lie in (0, pi/2)")

    # ------------------------------------------------------------------ public

    def detect(self, scan: Scan, odom: Odometry) -> list[DetectedObstacle]:
        """Obstacles [world frame] seen in ``scan`` from the pose in ``odom``; walls excluded."""
        pose = (float(odom.x), float(odom.y), float(odom.yaw))
        if not all(math.isfinite(v) for v in pose):
            return []
        sweep = self._points(scan, pose)
        if sweep is None:
            return []
        robot = (pose[0], pose[1])
        counts = np.bincount(sweep.lab, minlength=sweep.k)
        fits = self._fit(sweep.x, sweep.y, sweep.lab, sweep.k, counts, robot)
        fits, circle, first, last, members = self._merge(fits, sweep, robot)
        fits, circle, first, last = self._split_crossed(
            fits, circle, first, last, members, sweep, robot
        )
        occluded = self._occluded(sweep, first) | self._occluded(sweep, last, step=1)
        return self._obstacles(fits, circle, occluded, robot)

    def _occluded(self, sweep: Sweep, end: np.ndarray, step: int = -1) -> np.ndarray:
        """Per cluster, whether the sweep neighbour beyond its ``end`` return (``step`` = -1: the
        one before, +1: after) is an angularly adjacent return nearer by more than 3 range sigma
        plus ``breakpoint_min``, i.e. something in front hides the obstacle's continuation."""
        c = self.config
        m = sweep.ranges.size
        nb = np.mod(end + step, m)
        dphi = np.abs(np.mod(sweep.heading[nb] - sweep.heading[end] + math.pi, TWO_PI) - math.pi)
        adjacent = (nb != end) & (dphi < c.breakpoint_incidence)
        nearer = sweep.ranges[nb] < sweep.ranges[end] - (3.0 * c.range_sigma + c.breakpoint_min)
        return adjacent & nearer

    # ------------------------------------------------------------------ output

    @staticmethod
    def _obstacles(
        fits: Fits, circle: np.ndarray, occluded: np.ndarray, robot: tuple[float, float]
    ) -> list[DetectedObstacle]:
        """One :class:`DetectedObstacle` per cluster with the chosen model (``circle`` per
        cluster); non-finite ones are dropped (the twin must never receive NaN)."""
        x = np.where(circle, fits.cx, fits.bx)
        y = np.where(circle, fits.cy, fits.by)
        length = np.where(circle, 2.0 * fits.radius, fits.length)
        width = np.where(circle, 2.0 * fits.radius, fits.width)
        radius = np.where(circle, fits.radius, 0.5 * np.hypot(fits.length, fits.width))
        yaw = np.where(circle, 0.0, fits.yaw)
        faces = np.where(circle, 0, fits.faces)
        rms = fits.rms(circle)
        finite = np.isfinite(np.stack((x, y, length, width, radius, yaw, rms))).all(axis=0)
        return [
            DetectedObstacle(
                kind="circle" if is_circle else "box",
                x=xi,
                y=yi,
                radius=ri,
                length=li,
                width=wi,
                yaw=yawi,
                points=ni,
                residual=resi,
                faces_seen=fi,
                seen_from=robot,
                occluded=occ,
            )
            for is_circle, xi, yi, ri, li, wi, yawi, ni, resi, fi, occ, ok in zip(
                circle.tolist(),
                x.tolist(),
                y.tolist(),
                radius.tolist(),
                length.tolist(),
                width.tolist(),
                yaw.tolist(),
                fits.counts.tolist(),
                rms.tolist(),
                faces.tolist(),
                occluded.tolist(),
                finite.tolist(),
                strict=True,
            )
            if ok
        ]
