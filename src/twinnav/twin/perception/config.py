"""The detector's settings, its output, and the per-cluster arrays its steps pass along."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

TWO_PI = 2.0 * math.pi
# A 2x2 normal matrix whose determinant is below this fraction of its squared trace is treated as
# singular (collinear points for the circle fit, a zero-length set for the line fit).
SINGULAR = 1e-9
# Distances below this [m] are treated as zero when dividing (points at the fitted centre).
TINY = 1e-9
# Splits tried for an L, relative to the return farthest from the chord: the first face ends
# this many returns after it (the true corner lies between two returns, noise shifts it).
CORNER_OFFSETS = np.array([-2, -1, 0, 1])[:, None]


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

    stray_gap: float = 0.15
    """[m] A return at a segment's end is dropped as stray (a spurious return joined to an
    object's edge) where it is nearer than its neighbour, farther than this from it, and ..."""

    stray_ratio: float = 3.0
    """... farther than this many times the spacing of the next two returns inward."""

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
class Fits:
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
class Sweep:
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
