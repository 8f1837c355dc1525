"""Step 7 of detection: clusters cut apart by an occluder or dropouts merged back, and a
fitted shape that covers space the scan saw free cut at its deepest inner return and refitted."""

from __future__ import annotations

import numpy as np

from twinnav.twin.perception.config import Fits, PerceptionConfig, Sweep


class Merger:
    """Mixin of :class:`~twinnav.twin.perception.Perception`: needs ``config`` and ``_fit``."""

    config: PerceptionConfig

    def _merge(
        self, fits: Fits, sweep: Sweep, robot: tuple[float, float]
    ) -> tuple[Fits, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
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
                fits = concat_fits(take_fits(fits, keep), one)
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
        fits: Fits,
        circle: np.ndarray,
        first: np.ndarray,
        last: np.ndarray,
        members: list[np.ndarray],
        sweep: Sweep,
        robot: tuple[float, float],
    ) -> tuple[Fits, np.ndarray, np.ndarray, np.ndarray]:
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
        out_fits, out_circle = take_fits(fits, keep), circle[keep]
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
            out_fits = concat_fits(out_fits, take_fits(part_fits, good))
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
            out_fits = concat_fits(out_fits, kept_fits)
            out_circle = np.concatenate((out_circle, kept_circle & ~as_box))
            done += kept
        first = np.array([sweep.beam[p[0]] for p in done], dtype=np.intp)
        last = np.array([sweep.beam[p[-1]] for p in done], dtype=np.intp)
        return out_fits, out_circle, first, last

    @staticmethod
    def _facing(
        sweep: Sweep, first: np.ndarray, last: np.ndarray, i: int, j: int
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

    def _seen_through(self, sweep: Sweep, end: int, start: int) -> bool:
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
        self, fits: Fits, circle: np.ndarray, sweep: Sweep, robot: tuple[float, float]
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


def take_fits(fits: Fits, idx: np.ndarray) -> Fits:
    return Fits(**{name: getattr(fits, name)[idx] for name in Fits.__slots__})


def concat_fits(a: Fits, b: Fits) -> Fits:
    return Fits(
        **{name: np.concatenate((getattr(a, name), getattr(b, name))) for name in Fits.__slots__}
    )
