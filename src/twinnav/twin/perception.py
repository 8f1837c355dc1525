"""Obstacle detection from one lidar sweep, the paper's ``o_t = f(z_t)``.

The physical twin turns each scan ``z_t`` into a short list of world-frame obstacles ``o_t``
(circles and oriented boxes) that the virtual twin places in its copy of the arena. The arena's
walls are known to the twin, so they are removed here and never reported as obstacles.

Pipeline of :meth:`Perception.detect`, one numpy pass per step over all beams or all clusters:

1. keep finite returns inside ``[range_min, range_max]``; sort beams by angle (any spacing);
2. project to world points with the odometry pose;
3. segment consecutive returns with an adaptive breakpoint (Borges & Aldon 2004), mark the
   returns that lie on a known wall, and cut segments at them;
4. split a segment at a significant range maximum: the range profile of one convex object seen
   from outside has a single minimum, so an interior maximum is the seam between two objects;
5. drop clusters with fewer than ``min_points`` returns (spurious returns, mixed pixels);
6. fit every cluster with a circle (Kasa algebraic fit refined by Gauss-Newton on the geometric
   error) and with an oriented box (one line, or an L of two perpendicular lines split at the
   corner, by orthogonal least squares; a face seen alone becomes a box of ``min_thickness``
   extended away from the robot), and keep the model with the lower residual per degree of
   freedom;
7. merge clusters whose footprints overlap or whose facing ends are close, when no beam saw free
   space between them, the union fits one model about as well (an obstacle cut by dropouts
   or by a thinner obstacle in front of it comes out as one) and its footprint covers no space
   the scan saw free;
7b. cut a cluster whose fitted footprint covers space the scan saw free (a beam ran on deep
   inside it, or the sensor is inside it: a concave shape seen from inside, ends of obstacles at
   different depths) at its farthest inner return, and refit the parts; nothing is dropped;
8. flag obstacles whose visible part ends next to a nearer return (``occluded``): their centre
   is biased, which the tracker takes into account.

Frames follow REP 103: world x along the arena's width, y along its height, yaw CCW from +x.

Known limits (by design, from what one scan can show):

* a box seen on one face only has unknown depth: it is reported ``min_thickness`` deep behind
  the face (``faces_seen == 1``); the tracker keeps the depth learnt from earlier views;
* a face's far end is known to about half the beam spacing along the face, which grows at
  grazing incidence (~0.15 m for a face seen at 10 deg from 2.5 m with 1 deg beams);
* objects narrower than about two beam spacings at their range give fewer than ``min_points``
  returns and are not reported; small round objects with few returns and noise above ~15 % of
  their radius may come out as boxes (either is a fair footprint at that size);
* two objects with no beam between them stay apart only if the seam between them is deeper
  than ``split_depth``; non-convex obstacles come out as several convex pieces;
* returns within ``wall_tolerance`` of a wall are dropped with the wall; heading drift beyond
  ``heading_uncertainty`` leaves wall remnants that come out as long thin boxes along the wall;
* the sweep is treated as instantaneous (no de-skewing for the robot's motion during it), and
  an obstacle cut by the edge of a limited field of view is not flagged ``occluded``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from twinnav.robots.base import Odometry, Scan, scan_arrays

__all__ = ["DetectedObstacle", "Perception", "PerceptionConfig"]

_TWO_PI = 2.0 * math.pi
# A 2x2 normal matrix whose determinant is below this fraction of its squared trace is treated as
# singular (collinear points for the circle fit, a zero-length set for the line fit).
_SINGULAR = 1e-9
# Distances below this [m] are treated as zero when dividing (points at the fitted centre).
_TINY = 1e-9
# Splits tried for an L, relative to the return farthest from the chord: the first face ends
# this many returns after it (the true corner lies between two returns, noise shifts it).
_CORNER_OFFSETS = np.array([-2, -1, 0, 1])[:, None]


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    """Thresholds of :class:`Perception`. Defaults suit a 2D lidar with ~1 deg beams and 1-3 cm
    range noise indoors; every one is a physical quantity, not a tuning constant of one world."""

    wall_tolerance: float = 0.15
    """[m] A return closer than this to a known wall line (or beyond it) is a wall return. Covers
    odometry position drift (a few cm), range noise (3 sigma) and walls that are not perfectly
    straight. Obstacles closer than this to a wall lose their wall-side returns."""

    heading_uncertainty: float = 0.01
    """[rad] Odometry heading error allowed. It displaces a return sideways by ``range`` times
    this, so the wall tolerance grows by that much with range (5 cm at 5 m for 0.6 deg)."""

    range_sigma: float = 0.02
    """[m] Standard deviation of the lidar range noise. Sets the 3-sigma slack of the breakpoint
    and the noise floor of the merge test."""

    breakpoint_incidence: float = math.radians(10.0)
    """[rad] Shallowest incidence angle (between beam and surface) at which consecutive returns on
    one surface are still joined: the adaptive breakpoint is
    ``r sin(dphi) / sin(incidence - dphi) + 3 range_sigma``. Smaller joins more at grazing
    incidence (and more of what is behind)."""

    breakpoint_min: float = 0.10
    """[m] Floor of the breakpoint: close to the robot the beams are dense and noise dominates, and
    two objects closer than this are one obstacle for a robot that cannot pass between them."""

    breakpoint_max: float = 0.50
    """[m] Cap of the breakpoint: two returns farther apart than this are never joined by
    segmentation alone (the merge step may still join them when one model fits both)."""

    split_depth: float = 0.10
    """[m] A segment is split at an interior range maximum that lies this far behind the nearest
    return on both sides (on a 3-beam moving average). Must exceed the noise excursions of a flat
    face (about 7 sigma of the averaged range over a long segment); it sets how deep the seam
    between two touching objects must be to keep them apart."""

    min_points: int = 3
    """Clusters with fewer returns are dropped: a circle or an L-shape needs three points, and one-
    or two-return clusters are mostly dust, mixed pixels at depth jumps, or multipath. Objects
    smaller than about two beam spacings at their range are therefore not reported."""

    min_radius: float = 0.03
    """[m] Smallest circle accepted; thinner poles come out as boxes of ``min_thickness``."""

    max_radius: float = 1.0
    """[m] Largest circle accepted. A straight face fits a circle of huge radius; this cap is what
    sends flat clusters to the box model. Round obstacles larger than this come out as boxes."""

    min_thickness: float = 0.10
    """[m] Extent given to a box axis that the scan does not measure (a face seen alone, or a
    cluster thinner than this): the box is grown to this size away from the robot, since a solid
    obstacle has some depth behind its visible face."""

    circle_iterations: int = 1
    """Gauss-Newton steps on the geometric circle error after the Kasa fit. Kasa is biased toward
    small radii on short noisy arcs (-2 cm at 2 cm noise); one step removes most of the bias
    (mean centre error 1.8 cm vs 2.9 cm over random circles of 0.1-0.6 m at 1-4 m)."""

    merge_gap: float = 1.0
    """[m] Largest distance between the facing ends of two clusters considered for merging (one
    surface cut by an occluder in front of it or by a run of dropouts). Whether they merge is
    decided by the free-space and residual tests, so this only bounds the search."""

    merge_residual_ratio: float = 1.5
    """Two overlapping clusters are merged when the RMS residual of the union's fit is at most this
    times the worse of the two parts' RMS residuals (or of ``range_sigma``, whichever is larger)."""


@dataclass(frozen=True, slots=True)
class DetectedObstacle:
    """One obstacle in the world frame.

    For a circle, ``length = width = 2 radius`` and ``yaw = 0``. For a box, ``length`` runs along
    the box's own x axis (direction ``yaw``) and ``radius`` is its circumscribed radius (half the
    diagonal), a cheap bound for clearance checks. No field is ever NaN.
    """

    kind: Literal["circle", "box"]
    x: float  # [m] centre, world frame
    y: float  # [m]
    radius: float  # [m] circle radius; box circumradius
    length: float  # [m] extent along the obstacle's x axis
    width: float  # [m] extent along the obstacle's y axis
    yaw: float  # [rad] box orientation in [-pi/2, pi/2); 0 for a circle
    points: int  # returns in the cluster
    residual: float  # [m] RMS distance of the returns to the fitted outline
    faces_seen: int = 0
    """Box axes whose extent the scan measured: 2 (an L-shape), 1 (one face: the face runs along
    ``length`` and ``width`` is the assumed ``min_thickness``), 0 (a tiny blob, both assumed).
    Always 0 for a circle."""
    seen_from: tuple[float, float] = (0.0, 0.0)
    """[m] World position of the sensor when detected; tells which side of a box was visible."""
    occluded: bool = False
    """A nearer object hides the obstacle at one end of its visible part (the neighbouring beam
    returned from in front of it): its extent on that side, hence its centre, is uncertain."""


@dataclass(slots=True)
class _Fits:
    """Both models fitted to every cluster, as parallel arrays of shape (K,)."""

    circle_ok: np.ndarray  # bool: the circle passed its sanity checks
    cx: np.ndarray  # [m] circle centre
    cy: np.ndarray
    radius: np.ndarray  # [m]
    circle_sse: np.ndarray  # [m^2] sum of squared geometric residuals
    bx: np.ndarray  # [m] box centre
    by: np.ndarray
    length: np.ndarray  # [m] extent along yaw
    width: np.ndarray  # [m] extent along yaw + pi/2
    yaw: np.ndarray  # [rad]
    faces: np.ndarray  # int: measured axes (see DetectedObstacle.faces_seen)
    box_sse: np.ndarray  # [m^2]
    box_dof: np.ndarray  # parameters of the box model: 2 (one line) or 3 (an L)
    counts: np.ndarray  # int: points per cluster

    def choose_circle(self) -> np.ndarray:
        """Per cluster, whether the circle explains the returns better per degree of freedom.

        The circle has 3 parameters (centre, radius); the L-shape box 3 (yaw and two edge offsets)
        and a single face 2, so a straight cluster is not claimed by a circle that only fits its
        noise a little better.
        """
        n = self.counts.astype(float)
        circle_cost = self.circle_sse / np.maximum(n - 3.0, 1.0)
        box_cost = self.box_sse / np.maximum(n - self.box_dof, 1.0)
        return self.circle_ok & (circle_cost < box_cost)

    def rms(self, circle: np.ndarray) -> np.ndarray:
        """[m] RMS residual of the chosen model per cluster."""
        sse = np.where(circle, self.circle_sse, self.box_sse)
        return np.sqrt(sse / np.maximum(self.counts, 1))

    def footprint(self, circle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre and bounding radius [m] of the chosen model per cluster."""
        x = np.where(circle, self.cx, self.bx)
        y = np.where(circle, self.cy, self.by)
        r = np.where(circle, self.radius, 0.5 * np.hypot(self.length, self.width))
        return x, y, r


@dataclass(slots=True)
class _Sweep:
    """One scan after steps 1-5: every valid return sorted by bearing (the sweep, wall returns
    included, rotated to start at a segment break) and the kept clusters' returns."""

    heading: np.ndarray  # [rad] world bearing of each valid return, shape (M,)
    ranges: np.ndarray  # [m] (M,)
    px: np.ndarray  # [m] world position of each valid return, (M,)
    py: np.ndarray
    x: np.ndarray  # [m] kept returns, contiguous per cluster, (N,)
    y: np.ndarray
    beam: np.ndarray  # int: index of each kept return in the sweep, increasing, (N,)
    lab: np.ndarray  # int: cluster of each kept return, (N,)
    k: int  # number of clusters


class Perception:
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

    # ------------------------------------------------------------------ steps 1-5

    def _points(self, scan: Scan, pose: tuple[float, float, float]) -> _Sweep | None:
        """The sorted valid returns and the kept clusters' points (steps 1-5)."""
        c = self.config
        arrays = scan_arrays(scan)
        if arrays is None or arrays[0].size < c.min_points:
            return None
        angles, ranges, r_min, r_max = arrays
        with np.errstate(invalid="ignore"):
            valid = (
                np.isfinite(angles)
                & np.isfinite(ranges)
                & (ranges > 0.0)
                & (ranges >= r_min)
                & (ranges <= r_max)
            )
        if np.count_nonzero(valid) < c.min_points:
            return None
        a = np.mod(angles[valid] + math.pi, _TWO_PI) - math.pi  # [-pi, pi)
        r = ranges[valid]
        order = np.argsort(a, kind="stable")
        a, r = a[order], r[order]

        heading = pose[2] + a
        px = pose[0] + r * np.cos(heading)
        py = pose[1] + r * np.sin(heading)
        wall_gap = np.minimum(
            np.minimum(px, self.arena_width - px), np.minimum(py, self.arena_height - py)
        )
        wall = wall_gap < c.wall_tolerance + c.heading_uncertainty * r

        starts = np.empty(a.size, dtype=bool)  # starts[i]: a new segment begins at return i
        starts[1:] = self._breaks(a[1:] - a[:-1], r[1:], r[:-1], px, py, wall)
        wrap_break = self._wrap_break(a, r, px, py, wall)
        starts[0] = True
        if not wrap_break and starts[1:].any():
            # The segment crossing the +-pi seam continues from the end of the sweep into its
            # beginning: rotate so that the sweep starts at a true break.
            shift = int(np.argmax(starts[1:])) + 1
            px, py, r, heading, wall, starts = (
                np.roll(v, -shift) for v in (px, py, r, heading, wall, starts)
            )
        seg = np.cumsum(starts) - 1
        keep = ~wall
        if np.count_nonzero(keep) < c.min_points:
            return None
        beam = np.flatnonzero(keep)
        all_x, all_y, all_r = px, py, r
        px, py, r, seg = px[keep], py[keep], r[keep], seg[keep]
        new = np.empty(seg.size, dtype=bool)
        new[0] = True
        new[1:] = seg[1:] != seg[:-1]
        lab = np.cumsum(new) - 1
        lab = self._split_concave(px, py, r, lab)
        counts = np.bincount(lab)
        big = counts >= c.min_points
        if not big.any():
            return None
        keep = big[lab]
        lab = np.cumsum(big)[lab[keep]] - 1
        return _Sweep(
            heading=heading,
            ranges=all_r,
            px=all_x,
            py=all_y,
            x=px[keep],
            y=py[keep],
            beam=beam[keep],
            lab=lab,
            k=int(np.count_nonzero(big)),
        )

    def _wrap_break(
        self, a: np.ndarray, r: np.ndarray, px: np.ndarray, py: np.ndarray, wall: np.ndarray
    ) -> bool:
        """Whether the last and first returns of the sorted sweep (across +-pi) are apart; the
        same test as :meth:`_breaks`, on one pair."""
        c = self.config
        lam = c.breakpoint_incidence
        dphi = float(a[0]) + _TWO_PI - float(a[-1])
        if dphi >= lam or bool(wall[0]) or bool(wall[-1]):
            return True
        phi = min(dphi, 0.5 * lam)
        threshold = min(float(r[0]), float(r[-1])) * math.sin(phi) / math.sin(lam - phi)
        threshold = min(max(threshold + 3.0 * c.range_sigma, c.breakpoint_min), c.breakpoint_max)
        return math.hypot(float(px[0] - px[-1]), float(py[0] - py[-1])) > threshold

    def _breaks(
        self,
        dphi: np.ndarray,
        r_next: np.ndarray,
        r_prev: np.ndarray,
        px: np.ndarray,
        py: np.ndarray,
        wall: np.ndarray,
    ) -> np.ndarray:
        """Whether each consecutive pair of returns starts a new segment.

        The breakpoint is the spacing of returns on a surface seen at the shallowest accepted
        incidence, ``r sin(dphi) / sin(incidence - dphi)``, plus 3 range sigma, clipped to
        ``[breakpoint_min, breakpoint_max]``. ``dphi`` is the real angle between the two returns,
        so beams lost in between (nan, inf) widen the threshold; gaps of ``incidence`` or more
        always break. A wall return on either side also breaks: the beam reached the wall, so the
        space between the neighbours is free.
        """
        c = self.config
        lam = c.breakpoint_incidence
        phi = np.minimum(dphi, 0.5 * lam)
        threshold = np.minimum(r_next, r_prev) * np.sin(phi) / np.sin(lam - phi)
        threshold = np.clip(threshold + 3.0 * c.range_sigma, c.breakpoint_min, c.breakpoint_max)
        gap = np.hypot(px[1:] - px[:-1], py[1:] - py[:-1])
        return (gap > threshold) | (dphi >= lam) | wall[1:] | wall[:-1]

    def _split_concave(
        self, px: np.ndarray, py: np.ndarray, r: np.ndarray, lab: np.ndarray
    ) -> np.ndarray:
        """Split segments at interior range maxima deeper than ``split_depth`` on both sides.

        Seen from outside, the ranges along one convex object have a single minimum (the nearest
        point); a maximum well behind returns on both sides is the seam between two objects that
        segmentation joined (touching, or a gap narrower than the beam spacing). Runs until no
        segment has such a maximum; most scans return after one vectorized check.
        """
        depth = self.config.split_depth
        for _ in range(r.size):
            same = lab[1:] == lab[:-1]  # return i+1 continues the segment of return i
            # 3-return moving average; a segment's end return stands in for its missing neighbour.
            smooth = 3.0 * r
            smooth[1:] += np.where(same, r[:-1], r[1:]) - r[1:]
            smooth[:-1] += np.where(same, r[1:], r[:-1]) - r[:-1]
            smooth /= 3.0
            # Running minima that restart at every segment: offsetting later segments far below
            # (prefix) or far above (suffix) keeps them from leaking into their neighbours.
            offset = lab * (float(smooth.max() - smooth.min()) + 1.0)
            prefix = np.minimum.accumulate(smooth - offset) + offset
            suffix = np.minimum.accumulate((smooth + offset)[::-1])[::-1] - offset
            significance = smooth - np.maximum(prefix, suffix)
            candidates = np.flatnonzero(significance > depth)
            if candidates.size == 0:
                return lab
            seams = []
            for seg in np.unique(lab[candidates]):
                in_seg = candidates[lab[candidates] == seg]
                i = int(in_seg[np.argmax(significance[in_seg])])
                # The seam return goes with the neighbour it is closer to.
                to_prev = math.hypot(px[i] - px[i - 1], py[i] - py[i - 1])
                to_next = math.hypot(px[i + 1] - px[i], py[i + 1] - py[i])
                seams.append(i if to_prev > to_next else i + 1)
            new = np.zeros(r.size, dtype=bool)
            new[0] = True
            new[1:] = lab[1:] != lab[:-1]
            new[seams] = True
            lab = np.cumsum(new) - 1
        return lab

    # ------------------------------------------------------------------ step 6

    def _fit(
        self,
        x: np.ndarray,
        y: np.ndarray,
        lab: np.ndarray,
        k: int,
        counts: np.ndarray,
        robot: tuple[float, float],
    ) -> _Fits:
        """Fit a circle and a box to each of the ``k`` clusters (contiguous runs of ``lab``)."""
        starts = np.zeros(k, dtype=np.intp)
        np.cumsum(counts[:-1], out=starts[1:])
        n = counts.astype(float)
        # Work relative to each cluster's centroid: keeps the moments well conditioned.
        mx = np.add.reduceat(x, starts) / n
        my = np.add.reduceat(y, starts) / n
        u = x - mx[lab]
        v = y - my[lab]
        ru = robot[0] - mx
        rv = robot[1] - my
        cu, cv, radius, circle_sse, circle_ok = self._fit_circles(u, v, lab, starts, n, ru, rv)
        bu, bv, length, width, yaw, faces, box_sse, box_dof = self._fit_boxes(
            u, v, lab, starts, n, ru, rv
        )
        return _Fits(
            circle_ok=circle_ok,
            cx=cu + mx,
            cy=cv + my,
            radius=radius,
            circle_sse=circle_sse,
            bx=bu + mx,
            by=bv + my,
            length=length,
            width=width,
            yaw=yaw,
            faces=faces,
            box_sse=box_sse,
            box_dof=box_dof,
            counts=counts,
        )

    def _fit_circles(
        self,
        u: np.ndarray,
        v: np.ndarray,
        lab: np.ndarray,
        starts: np.ndarray,
        n: np.ndarray,
        ru: np.ndarray,
        rv: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Kasa fit on centred points, then Gauss-Newton on the geometric error.

        Kasa minimises the algebraic error ``sum (|p - c|^2 - r^2)^2``: a 2x2 linear solve per
        cluster in centred coordinates, but biased toward small circles on short noisy arcs. The
        refinement minimises ``sum (|p - c| - r)^2`` with the radius eliminated
        (``r = mean |p - c|`` for a given centre): a 2x2 Gauss-Newton step per cluster built from
        per-cluster sums only. A circle is accepted when finite, ``min_radius <= r <=
        max_radius``, and its centre lies beyond the visible arc (farther from the robot than
        the returns' centroid): a lidar sees the near side of a round obstacle, so a centre in
        front of the arc means a concave shape.
        """
        c = self.config
        buf = np.empty((9, u.size))
        d, dd, eu, ev, euu, euv, evv, eud, evd = buf  # row views, reused below

        np.multiply(u, u, out=euu)
        np.multiply(u, v, out=euv)
        np.multiply(v, v, out=evv)
        np.add(euu, evv, out=d)
        np.multiply(u, d, out=eud)
        np.multiply(v, d, out=evd)
        suu, suv, svv, su3, sv3 = np.add.reduceat(buf[4:], starts, axis=1)
        det = suu * svv - suv * suv
        solvable = det > _SINGULAR * (suu + svv) ** 2
        det = np.where(solvable, det, 1.0)
        cu = 0.5 * (su3 * svv - sv3 * suv) / det
        cv = 0.5 * (sv3 * suu - su3 * suv) / det

        for it in range(c.circle_iterations + 1):
            np.subtract(u, cu[lab], out=eu)
            np.subtract(v, cv[lab], out=ev)
            np.hypot(eu, ev, out=d)
            np.maximum(d, _TINY, out=d)
            np.multiply(d, d, out=dd)
            if it == c.circle_iterations:
                sd, sdd = np.add.reduceat(buf[:2], starts, axis=1)
                break
            np.divide(eu, d, out=eu)  # unit vectors from the centre to the returns
            np.divide(ev, d, out=ev)
            np.multiply(eu, eu, out=euu)
            np.multiply(eu, ev, out=euv)
            np.multiply(ev, ev, out=evv)
            np.multiply(eu, d, out=eud)
            np.multiply(ev, d, out=evd)
            sums = np.add.reduceat(buf, starts, axis=1)
            sd, _, seu, sev, seuu, seuv, sevv, seud, sevd = sums
            r = sd / n
            # Residual d_i - mean(d); its gradient w.r.t. the centre is mean(e) - e_i, so the
            # normal matrix is the scatter of e and the gradient is -(sum e d - r sum e).
            a = seuu - seu * seu / n
            b = seuv - seu * sev / n
            cc = sevv - sev * sev / n
            gu = r * seu - seud
            gv = r * sev - sevd
            jdet = a * cc - b * b
            step_ok = jdet > _SINGULAR * (a + cc) ** 2
            jdet = np.where(step_ok, jdet, np.inf)  # no step where the normal matrix is singular
            cu = cu + np.clip((b * gv - cc * gu) / jdet, -c.max_radius, c.max_radius)
            cv = cv + np.clip((b * gu - a * gv) / jdet, -c.max_radius, c.max_radius)

        radius = sd / n
        sse = np.maximum(sdd - n * radius * radius, 0.0)
        far_side = (cu - ru) ** 2 + (cv - rv) ** 2 > ru * ru + rv * rv
        ok = (
            solvable
            & np.isfinite(sse)
            & (radius >= c.min_radius)
            & (radius <= c.max_radius)
            & far_side
        )
        return cu, cv, radius, np.where(ok, sse, np.inf), ok

    def _fit_boxes(
        self,
        u: np.ndarray,
        v: np.ndarray,
        lab: np.ndarray,
        starts: np.ndarray,
        n: np.ndarray,
        ru: np.ndarray,
        rv: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """Oriented box per cluster from its visible faces (one face, or an L of two).

        Seen from one point, a box shows one face or two perpendicular faces meeting at the
        corner nearest the sensor. The returns are in scan order, so the corner is next to the
        return farthest from the chord between the cluster's first and last returns. Two models
        are fitted in closed form from scatter matrices: the total-least-squares line through all
        returns (one face; 2 parameters) and two perpendicular lines fitted jointly to the
        returns before and after the corner (an L; 3 parameters, see
        :func:`_perpendicular_lines`; the best of a few splits near that return); the lower
        squared error per degree of freedom wins. The
        box is the returns' bounding rectangle in that orientation, its face ends extended by
        half a beam spacing (:func:`_extend_face_ends`) and any axis thinner than
        ``min_thickness`` grown to it away from the robot.
        """
        size = u.size
        k = starts.size
        ends = np.empty_like(starts)
        ends[:-1] = starts[1:] - 1
        ends[-1] = size - 1

        # Corner: the return farthest from the first-to-last chord (the first one on ties).
        fu, fv = u[starts], v[starts]
        chord_u, chord_v = u[ends] - fu, v[ends] - fv
        off_chord = np.abs(chord_u[lab] * (v - fv[lab]) - chord_v[lab] * (u - fu[lab]))
        peak = np.maximum.reduceat(off_chord, starts)
        index = np.arange(size)
        corner = np.minimum.reduceat(np.where(off_chord >= peak[lab], index, size), starts)

        # Scatter matrices of index ranges from cumulative sums: the whole cluster (the line),
        # and the two faces of an L for a few splits around that return (the corner lies
        # between two returns, and noise can move the farthest one by a return or two).
        sums = np.zeros((6, size + 1))
        sums[0, 1:] = 1.0
        sums[1, 1:] = u
        sums[2, 1:] = v
        np.multiply(u, u, out=sums[3, 1:])
        np.multiply(u, v, out=sums[4, 1:])
        np.multiply(v, v, out=sums[5, 1:])
        np.cumsum(sums, axis=1, out=sums)
        # (S, K): last return of the first face, kept inside the cluster.
        split = np.minimum(
            np.maximum(corner + _CORNER_OFFSETS, starts), np.maximum(ends - 1, starts)
        )
        n_split = _CORNER_OFFSETS.shape[0]
        first = np.concatenate((starts, *([starts] * n_split), (split + 1).ravel()))
        last = np.concatenate((ends, split.ravel(), *([ends] * n_split))) + 1
        m, su, sv, suu, suv, svv = sums[:, last] - sums[:, first]
        m = np.maximum(m, 1.0)  # an empty second face (one-return cluster) has zero sums
        rows = (1 + 2 * n_split, k)
        cuu = (suu - su * su / m).reshape(rows)
        cuv = (suv - su * sv / m).reshape(rows)
        cvv = (svv - sv * sv / m).reshape(rows)
        mu = (su / m).reshape(rows)  # face centroids
        mv = (sv / m).reshape(rows)
        face_a, face_b = slice(1, 1 + n_split), slice(1 + n_split, None)

        line_theta, line_sse = _line(cuu[0], cuv[0], cvv[0])
        l_theta, l_sse = _perpendicular_lines(
            (cuu[face_a], cuv[face_a], cvv[face_a]), (cuu[face_b], cuv[face_b], cvv[face_b])
        )
        best = (np.argmin(l_sse, axis=0), np.arange(k))

        def pick(a: np.ndarray) -> np.ndarray:
            return a[best]

        l_theta, l_sse = pick(l_theta), pick(l_sse)
        mu_a, mv_a, mu_b, mv_b = (
            pick(mu[face_a]),
            pick(mv[face_a]),
            pick(mu[face_b]),
            pick(mv[face_b]),
        )
        use_l = l_sse / np.maximum(n - 3.0, 1.0) < line_sse / np.maximum(n - 2.0, 1.0)
        theta = np.where(use_l, l_theta, line_theta)
        sse = np.where(use_l, l_sse, line_sse)
        dof = np.where(use_l, 3.0, 2.0)

        cos_t, sin_t = np.cos(theta), np.sin(theta)
        ct, st = cos_t[lab], sin_t[lab]
        q = np.empty((2, size))  # returns' coordinates along the box axes
        q[0] = ct * u + st * v
        q[1] = ct * v - st * u
        lo1, lo2 = np.minimum.reduceat(q, starts, axis=1)
        hi1, hi2 = np.maximum.reduceat(q, starts, axis=1)
        lo1, hi1, lo2, hi2 = _extend_face_ends(q[0], q[1], lo1, hi1, lo2, hi2, starts, ends)
        t = self.config.min_thickness
        # A visible face lies on its fitted line (through its centroid), not at its noisiest
        # return: put the near edges there. An L's first face runs along axis 1 and sets the
        # axis-2 edge, its second face sets the axis-1 edge; a lone face (a line thinner than
        # min_thickness) is a zero-width interval on its line, grown below.
        lone = ~use_l & (hi2 - lo2 < t)
        face2 = np.where(use_l, cos_t * mv_a - sin_t * mu_a, 0.0)
        face1 = cos_t * mu_b + sin_t * mv_b
        lo1, hi1 = _snap_near_edge(lo1, hi1, face1, use_l)
        lo2, hi2 = _snap_near_edge(lo2, hi2, face2, use_l)
        lo2, hi2 = np.where(lone, 0.0, lo2), np.where(lone, 0.0, hi2)
        measured1 = hi1 - lo1 >= t
        measured2 = hi2 - lo2 >= t
        # Robot in box-axis coordinates: grow unmeasured axes away from it.
        lo1, hi1 = _grow(lo1, hi1, cos_t * ru + sin_t * rv, t)
        lo2, hi2 = _grow(lo2, hi2, cos_t * rv - sin_t * ru, t)

        m1, m2 = 0.5 * (lo1 + hi1), 0.5 * (lo2 + hi2)
        bu = cos_t * m1 - sin_t * m2
        bv = sin_t * m1 + cos_t * m2
        length, width = hi1 - lo1, hi2 - lo2
        faces = measured1.astype(np.intp) + measured2
        # Canonical form: a lone face runs along length; otherwise length >= width.
        swap = np.where(faces == 1, measured2, width > length)
        length, width = np.where(swap, width, length), np.where(swap, length, width)
        yaw = theta + np.where(swap, 0.5 * math.pi, 0.0)
        yaw = np.mod(yaw + 0.5 * math.pi, math.pi) - 0.5 * math.pi
        return bu, bv, length, width, yaw, faces, sse, dof

    # ------------------------------------------------------------------ step 7

    def _merge(
        self, fits: _Fits, sweep: _Sweep, robot: tuple[float, float]
    ) -> tuple[_Fits, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """Merge pairs of clusters that are one obstacle cut apart by an occluder or dropouts.

        Candidates are pairs whose bounding circles intersect, or whose facing ends are at most
        ``merge_gap`` apart. A pair is merged when no beam between them saw through the gap
        (:meth:`_seen_through`) and the union's refit has an RMS residual at most
        ``merge_residual_ratio`` times the worse part's (floored at ``range_sigma``): a split
        obstacle is rejoined, two obstacles that touch or have free space between stay apart.
        A union whose footprint the scan saw through (:meth:`_crossed`) is refused too: two
        obstacle ends at different depths with no beam between them, or the faces of a concave
        shape seen from inside, fit perpendicular lines well but are not one object.
        Returns the fits, the per-cluster model choice (circle or box), the sweep indices of
        each cluster's first and last return, and each cluster's point indices (scan order).
        """
        c = self.config
        circle = fits.choose_circle()
        k = circle.size
        x, y = sweep.x, sweep.y
        starts = np.zeros(k, dtype=np.intp)
        np.cumsum(fits.counts[:-1], out=starts[1:])
        # Sweep index of each cluster's first and last return (scan order).
        first = sweep.beam[starts]
        last = sweep.beam[starts + fits.counts - 1]
        members: list[np.ndarray] | None = None  # point indices per cluster, built on demand
        rejected: set[tuple[int, int]] = set()  # pairs (by first beam) already refused
        for _ in range(k):
            fx, fy, fr = fits.footprint(circle)
            overlap = (fr[:, None] + fr) - np.hypot(fx[:, None] - fx, fy[:, None] - fy)
            # Facing ends: the last return of i and the first of j, either way round.
            ends_apart = np.hypot(
                sweep.px[last][:, None] - sweep.px[first], sweep.py[last][:, None] - sweep.py[first]
            )
            near = (overlap > 0.0) | (np.minimum(ends_apart, ends_apart.T) <= c.merge_gap)
            ii, jj = np.nonzero(np.triu(near, 1))
            if ii.size == 0:
                break
            if members is None:
                members = np.split(np.arange(x.size), np.cumsum(fits.counts)[:-1])
            rms = fits.rms(circle)
            merged = False
            for idx in np.argsort(-overlap[ii, jj], kind="stable"):
                i, j = int(ii[idx]), int(jj[idx])
                key = (int(first[i]), int(first[j]))
                if key in rejected:
                    continue
                # The facing gap runs forward from one cluster's end to the other's start.
                span = self._facing(sweep, first, last, i, j)
                if span is None or self._seen_through(sweep, *span):
                    rejected.add(key)
                    continue
                i_then_j = span[0] == last[i]  # the gap runs from i's end to j's start
                union_first = first[i] if i_then_j else first[j]
                union_last = last[j] if i_then_j else last[i]
                union = np.concatenate((members[i], members[j]))
                order = np.mod(sweep.beam[union] - union_first, sweep.ranges.size)
                union = union[np.argsort(order, kind="stable")]  # scan order for the box fit
                lab = np.zeros(union.size, dtype=np.intp)
                one = self._fit(x[union], y[union], lab, 1, np.array([union.size]), robot)
                one_circle = one.choose_circle()
                one_rms = float(one.rms(one_circle)[0])
                limit = c.merge_residual_ratio * max(float(rms[i]), float(rms[j]), c.range_sigma)
                if one_rms > limit or self._crossed(one, one_circle, sweep, robot)[0]:
                    rejected.add(key)
                    continue
                keep = np.array([m for m in range(len(members)) if m not in (i, j)], np.intp)
                fits = _concat_fits(_take_fits(fits, keep), one)
                circle = np.concatenate((circle[keep], one_circle))
                first = np.concatenate((first[keep], [union_first]))
                last = np.concatenate((last[keep], [union_last]))
                members = [members[m] for m in keep] + [union]
                merged = True
                break
            if not merged:
                break
        if members is None:
            members = np.split(np.arange(x.size), np.cumsum(fits.counts)[:-1])
        return fits, circle, first, last, members

    def _split_crossed(
        self,
        fits: _Fits,
        circle: np.ndarray,
        first: np.ndarray,
        last: np.ndarray,
        members: list[np.ndarray],
        sweep: _Sweep,
        robot: tuple[float, float],
    ) -> tuple[_Fits, np.ndarray, np.ndarray, np.ndarray]:
        """Split clusters whose fitted footprint covers space the scan saw free (step 7b).

        One convex obstacle seen from outside stops every beam at its outline; a footprint that a
        beam ran through (:meth:`_crossed`) fits a cluster that is not one convex object: a
        concave shape seen from inside whose seam is shallower than ``split_depth``, returns
        wrapped around the sensor, pieces at different depths. Such a cluster is cut at its
        farthest interior return (the concave seam, or the jump to the farther piece), keeping
        at least ``min_points`` returns on each side, and the parts are refitted, until no
        footprint is crossed or a part is too small to cut. Nothing is dropped: a real obstacle
        keeps its returns, only its outline shrinks to the parts that are occupied.
        """
        c = self.config
        crossed = self._crossed(fits, circle, sweep, robot)
        if not crossed.any():
            return fits, circle, first, last
        done = [members[i] for i in np.flatnonzero(~crossed)]
        keep = np.flatnonzero(~crossed)
        out_fits, out_circle = _take_fits(fits, keep), circle[keep]
        todo = [members[i] for i in np.flatnonzero(crossed)]
        kept: list[np.ndarray] = []
        while todo:
            parts = []
            for pts in todo:
                if pts.size < 2 * c.min_points:
                    kept.append(pts)  # too small to cut: keep it as it is
                    continue
                inner = pts[c.min_points : pts.size - c.min_points + 1]
                cut = c.min_points + int(np.argmax(sweep.ranges[sweep.beam[inner]]))
                parts += [pts[:cut], pts[cut:]]
            if not parts:
                break
            counts = np.array([p.size for p in parts])
            union = np.concatenate(parts)
            lab = np.repeat(np.arange(len(parts)), counts)
            part_fits = self._fit(sweep.x[union], sweep.y[union], lab, len(parts), counts, robot)
            part_circle = part_fits.choose_circle()
            bad = self._crossed(part_fits, part_circle, sweep, robot)
            good = np.flatnonzero(~bad)
            out_fits = _concat_fits(out_fits, _take_fits(part_fits, good))
            out_circle = np.concatenate((out_circle, part_circle[good]))
            done += [parts[i] for i in good]
            todo = [parts[i] for i in np.flatnonzero(bad)]
        if kept:
            counts = np.array([p.size for p in kept])
            lab = np.repeat(np.arange(len(kept)), counts)
            union = np.concatenate(kept)
            kept_fits = self._fit(sweep.x[union], sweep.y[union], lab, len(kept), counts, robot)
            kept_circle = kept_fits.choose_circle()
            # A few returns fitted with an oversized circle: the box of the same returns may fit.
            as_box = kept_circle & ~self._crossed(
                kept_fits, np.zeros_like(kept_circle), sweep, robot
            )
            out_fits = _concat_fits(out_fits, kept_fits)
            out_circle = np.concatenate((out_circle, kept_circle & ~as_box))
            done += kept
        first = np.array([sweep.beam[p[0]] for p in done], dtype=np.intp)
        last = np.array([sweep.beam[p[-1]] for p in done], dtype=np.intp)
        return out_fits, out_circle, first, last

    def _occluded(self, sweep: _Sweep, end: np.ndarray, step: int = -1) -> np.ndarray:
        """Per cluster, whether the sweep neighbour beyond its ``end`` return (``step`` = -1: the
        one before, +1: after) is an angularly adjacent return nearer by more than 3 range sigma
        plus ``breakpoint_min``, i.e. something in front hides the obstacle's continuation."""
        c = self.config
        m = sweep.ranges.size
        nb = np.mod(end + step, m)
        dphi = np.abs(np.mod(sweep.heading[nb] - sweep.heading[end] + math.pi, _TWO_PI) - math.pi)
        adjacent = (nb != end) & (dphi < c.breakpoint_incidence)
        nearer = sweep.ranges[nb] < sweep.ranges[end] - (3.0 * c.range_sigma + c.breakpoint_min)
        return adjacent & nearer

    @staticmethod
    def _facing(
        sweep: _Sweep, first: np.ndarray, last: np.ndarray, i: int, j: int
    ) -> tuple[int, int] | None:
        """Sweep indices ``(end, start)`` bounding the gap between clusters ``i`` and ``j`` on
        the side where they face each other (the shorter way round the sweep), or ``None`` if
        their spans interleave."""
        m = sweep.ranges.size
        forward = (int(first[j]) - int(last[i])) % m  # beams from i's end to j's start
        backward = (int(first[i]) - int(last[j])) % m
        own = (int(last[i]) - int(first[i])) % m + (int(last[j]) - int(first[j])) % m
        if min(forward, backward) + own >= m:
            return None
        return (
            (int(last[i]), int(first[j])) if forward <= backward else (int(last[j]), int(first[i]))
        )

    def _seen_through(self, sweep: _Sweep, end: int, start: int) -> bool:
        """Whether a beam between sweep returns ``end`` and ``start`` passed the gap between them.

        The hidden part of the obstacle would lie on the segment joining the two returns. A beam
        in between that returned from beyond that segment (by more than 3 range sigma plus
        ``breakpoint_min``) saw free space there; beams that hit something nearer (an occluder)
        or returned nothing (dropouts are not in the sweep) are no evidence of a gap.
        """
        m = sweep.ranges.size
        count = (start - end) % m - 1
        if count <= 0:
            return False
        idx = (end + 1 + np.arange(count)) % m
        ex, ey = sweep.px[end], sweep.py[end]
        sx, sy = sweep.px[start] - ex, sweep.py[start] - ey
        # Range along each beam to the line through the two returns (the robot is at the origin
        # of the beams: position = return - range * direction).
        dx, dy = np.cos(sweep.heading[idx]), np.sin(sweep.heading[idx])
        ox = sweep.px[idx] - sweep.ranges[idx] * dx
        oy = sweep.py[idx] - sweep.ranges[idx] * dy
        denom = dx * sy - dy * sx
        with np.errstate(divide="ignore", invalid="ignore"):
            along = ((ex - ox) * sy - (ey - oy) * sx) / denom
        expected = np.where(np.isfinite(along) & (along > 0.0), along, np.inf)
        margin = 3.0 * self.config.range_sigma + self.config.breakpoint_min
        return bool(np.any(sweep.ranges[idx] > expected + margin))

    def _crossed(
        self, fits: _Fits, circle: np.ndarray, sweep: _Sweep, robot: tuple[float, float]
    ) -> np.ndarray:
        """Per cluster, whether the chosen model's footprint covers space the scan saw free.

        A solid obstacle stops every beam at its outline, so the free part of a beam (from the
        sensor to 3 range sigma plus ``breakpoint_min`` short of its return; wall returns
        included) may not reach deeper than that same margin inside the footprint; nor may the
        sensor lie inside it. Depth, not length along the beam: a beam passing just beside an
        object cuts a long chord through the rim of a slightly oversized fit but stays near its
        outline. A crossed footprint joins pieces that are not one object (the ends of two
        obstacles at different depths that no beam between them separates) or closes a concave
        shape seen from inside. Beams without a return (dropouts, nothing in range) are no
        evidence either way.
        """
        c = self.config
        k = circle.size
        if k == 0:
            return np.zeros(0, dtype=bool)
        margin = 3.0 * c.range_sigma + c.breakpoint_min
        x0, y0 = robot
        cx = np.where(circle, fits.cx, fits.bx) - x0  # (K,) centre from the sensor
        cy = np.where(circle, fits.cy, fits.by) - y0
        reach = np.where(circle, fits.radius, 0.5 * np.hypot(fits.length, fits.width))
        # Only beams whose free part reaches the bounding circle deeper than the margin matter.
        dx, dy = np.cos(sweep.heading), np.sin(sweep.heading)  # (M,)
        along = cx[:, None] * dx + cy[:, None] * dy  # (K, M) closest approach along each beam
        free_end = sweep.ranges - margin
        t_close = np.clip(along, 0.0, np.maximum(free_end, 0.0))
        gap = np.hypot(t_close * dx - cx[:, None], t_close * dy - cy[:, None])
        ki, mi = np.nonzero((gap < (reach - margin)[:, None]) & (free_end > 0.0))
        ct, st = np.cos(fits.yaw), np.sin(fits.yaw)
        half_l, half_w = 0.5 * fits.length, 0.5 * fits.width

        def depth(px: np.ndarray, py: np.ndarray, kk: np.ndarray) -> np.ndarray:
            """[m] How far points (from the sensor) lie inside cluster ``kk``'s footprint."""
            ux, uy = px - cx[kk], py - cy[kk]
            in_circle = fits.radius[kk] - np.hypot(ux, uy)
            lu = np.abs(ct[kk] * ux + st[kk] * uy)
            lv = np.abs(ct[kk] * uy - st[kk] * ux)
            in_box = np.minimum(half_l[kk] - lu, half_w[kk] - lv)
            return np.where(circle[kk], in_circle, in_box)

        contains = depth(np.zeros(k), np.zeros(k), np.arange(k)) > 0.0
        if ki.size == 0:
            return contains
        # Depth along the free part, sampled: it is concave along a line (convex footprints), so
        # the samples miss its maximum by at most 1/16 of the free part's length through it.
        lo = np.maximum(along[ki, mi] - reach[ki], 0.0)
        hi = np.minimum(along[ki, mi] + reach[ki], free_end[mi])
        t = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, 9)
        deep = depth(t * dx[mi, None], t * dy[mi, None], ki[:, None]).max(axis=1) > margin
        crossed = np.zeros(k, dtype=bool)
        crossed[ki[deep]] = True
        return crossed | contains

    # ------------------------------------------------------------------ output

    @staticmethod
    def _obstacles(
        fits: _Fits, circle: np.ndarray, occluded: np.ndarray, robot: tuple[float, float]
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


def _line(cuu: np.ndarray, cuv: np.ndarray, cvv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line of points with scatter ``[[cuu, cuv], [cuv, cvv]]`` [m^2].

    Returns its direction [rad] (the major eigenvector; 0 where the scatter is isotropic) and its
    sum of squared orthogonal distances [m^2] (the minor eigenvalue).
    """
    half_gap = np.hypot(0.5 * (cuu - cvv), cuv)
    minor = np.maximum(0.5 * (cuu + cvv) - half_gap, 0.0)
    return 0.5 * np.arctan2(2.0 * cuv, cuu - cvv), minor


def _perpendicular_lines(
    first: tuple[np.ndarray, ...], second: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Two perpendicular lines fitted jointly by orthogonal least squares to two point sets with
    scatters ``first`` and ``second`` (each ``(cuu, cuv, cvv)`` [m^2]).

    With ``e1`` the first line's direction and ``e2 = R e1`` (``R`` the 90 deg rotation), the
    squared error is ``e2^T C1 e2 + e1^T C2 e1 = e1^T (R^T C1 R + C2) e1``, minimised by the minor
    eigenvector of ``R^T C1 R + C2`` (``R^T C R`` swaps the diagonal of ``C`` and negates its
    off-diagonal). Returns the first line's direction [rad] and the error [m^2].
    """
    uu1, uv1, vv1 = first
    uu2, uv2, vv2 = second
    major, minor = _line(vv1 + uu2, uv2 - uv1, uu1 + vv2)
    return major + 0.5 * math.pi, minor


def _extend_face_ends(
    q1: np.ndarray,
    q2: np.ndarray,
    lo1: np.ndarray,
    hi1: np.ndarray,
    lo2: np.ndarray,
    hi2: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Move the box edges at a cluster's first and last returns out by half a beam spacing.

    ``q1``, ``q2`` [m] are the returns' box-axis coordinates and ``lo``/``hi`` the bounding
    interval per cluster and axis. The first and last returns are the last beams that hit their
    face; the face ends between them and where the next beam would have hit it, about one local
    spacing (end return to its neighbour, large at grazing incidence) farther out, so half of it
    is the unbiased estimate. The step runs along the face, i.e. the axis where it is larger; the
    corner of an L is bounded by the other face and needs no correction.
    """
    k = starts.size
    end = np.concatenate((starts, ends))  # both ends of every cluster
    inner = np.concatenate((np.minimum(starts + 1, ends), np.maximum(ends - 1, starts)))
    e1, e2 = q1[end], q2[end]
    step1, step2 = e1 - q1[inner], e2 - q2[inner]  # outward step of the end return
    along1 = np.abs(step1) >= np.abs(step2)
    # A target inside [lo, hi] changes nothing, so the min/max below only ever extend.
    t1 = (e1 + np.where(along1, 0.5 * step1, 0.0)).reshape(2, k)
    t2 = (e2 + np.where(along1, 0.0, 0.5 * step2)).reshape(2, k)
    return (
        np.minimum(lo1, np.minimum(t1[0], t1[1])),
        np.maximum(hi1, np.maximum(t1[0], t1[1])),
        np.minimum(lo2, np.minimum(t2[0], t2[1])),
        np.maximum(hi2, np.maximum(t2[0], t2[1])),
    )


def _snap_near_edge(
    lo: np.ndarray, hi: np.ndarray, face: np.ndarray, apply: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where ``apply``, move the interval end nearer to ``face`` [m] onto it."""
    low = face - lo <= hi - face
    return np.where(apply & low, face, lo), np.where(apply & ~low, face, hi)


def _grow(
    lo: np.ndarray, hi: np.ndarray, robot: np.ndarray, thickness: float
) -> tuple[np.ndarray, np.ndarray]:
    """Widen intervals [m] thinner than ``thickness`` on the side away from ``robot`` (the
    sensor's coordinate on the same axis): the unseen depth lies behind the visible face."""
    thin = hi - lo < thickness
    robot_below = robot < 0.5 * (lo + hi)
    return (
        np.where(thin & ~robot_below, hi - thickness, lo),
        np.where(thin & robot_below, lo + thickness, hi),
    )


def _take_fits(fits: _Fits, idx: np.ndarray) -> _Fits:
    return _Fits(**{name: getattr(fits, name)[idx] for name in _Fits.__slots__})


def _concat_fits(a: _Fits, b: _Fits) -> _Fits:
    return _Fits(
        **{name: np.concatenate((getattr(a, name), getattr(b, name))) for name in _Fits.__slots__}
    )
