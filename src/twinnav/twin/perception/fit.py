"""Step 6 of detection: every cluster fitted with a circle (Kasa, then Gauss-Newton) and an
oriented box (one face, or an L of two perpendicular faces), all clusters in one numpy pass."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from twinnav.twin.perception.config import CORNER_OFFSETS, SINGULAR, TINY, Fits, PerceptionConfig


class Centred(NamedTuple):
    """Clusters relative to their centroids: the returns ``u, v`` [m] (of cluster ``lab``, each
    cluster a contiguous run from ``starts``, ``n`` returns) and the robot ``ru, rv`` [m]."""

    u: np.ndarray
    v: np.ndarray
    lab: np.ndarray
    starts: np.ndarray
    n: np.ndarray
    ru: np.ndarray
    rv: np.ndarray


class Fitter:
    """Mixin of :class:`~twinnav.twin.perception.Perception`: needs ``config``."""

    config: PerceptionConfig

    def _fit(
        self,
        x: np.ndarray,
        y: np.ndarray,
        lab: np.ndarray,
        k: int,
        counts: np.ndarray,
        robot: tuple[float, float],
    ) -> Fits:
        """Fit a circle and a box to each of the ``k`` clusters (contiguous runs of ``lab``)."""
        starts = np.zeros(k, dtype=np.intp)
        np.cumsum(counts[:-1], out=starts[1:])
        n = counts.astype(float)
        # Work relative to each cluster's centroid: keeps the moments well conditioned.
        mx = np.add.reduceat(x, starts) / n
        my = np.add.reduceat(y, starts) / n
        u = x - mx[lab]
        v = y - my[lab]
        cl = Centred(u, v, lab, starts, n, robot[0] - mx, robot[1] - my)
        cu, cv, radius, circle_sse, circle_ok = self._fit_circles(cl)
        bu, bv, length, width, yaw, faces, box_sse, box_dof = self._fit_boxes(cl)
        return Fits(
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
        self, cl: Centred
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
        u, v, lab, starts, n, ru, rv = cl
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
        solvable = det > SINGULAR * (suu + svv) ** 2
        det = np.where(solvable, det, 1.0)
        cu = 0.5 * (su3 * svv - sv3 * suv) / det
        cv = 0.5 * (sv3 * suu - su3 * suv) / det

        for it in range(c.circle_iterations + 1):
            np.subtract(u, cu[lab], out=eu)
            np.subtract(v, cv[lab], out=ev)
            np.hypot(eu, ev, out=d)
            np.maximum(d, TINY, out=d)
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
            step_ok = jdet > SINGULAR * (a + cc) ** 2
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

    def _fit_boxes(self, cl: Centred) -> tuple[np.ndarray, ...]:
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
        u, v, lab, starts, n, ru, rv = cl
        size = u.size
        ends = np.empty_like(starts)
        ends[:-1] = starts[1:] - 1
        ends[-1] = size - 1

        theta, sse, dof, use_l, (mu_a, mv_a, mu_b, mv_b) = _orientation(u, v, lab, starts, ends, n)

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


def _orientation(u, v, lab, starts, ends, n):
    """Per cluster: the box's axis angle [rad], squared error and parameters (2: one face, 3:
    an L), whether it is an L, and the L's two face centroids (mu_a, mv_a, mu_b, mv_b)."""
    size, k = u.size, starts.size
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
    split = np.minimum(np.maximum(corner + CORNER_OFFSETS, starts), np.maximum(ends - 1, starts))
    n_split = CORNER_OFFSETS.shape[0]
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
    return theta, sse, dof, use_l, (mu_a, mv_a, mu_b, mv_b)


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
