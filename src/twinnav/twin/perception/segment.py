"""Steps 1-5 of detection: valid returns sorted by bearing, placed in the world, cut into
segments at adaptive breakpoints, known walls and concave seams; small clusters dropped."""

from __future__ import annotations

import math

import numpy as np

from twinnav.robots.base import Scan, scan_arrays
from twinnav.twin.perception.config import TWO_PI, PerceptionConfig, Sweep


class Segmenter:
    """Mixin of :class:`~twinnav.twin.perception.Perception`: needs ``config`` and the arena."""

    config: PerceptionConfig
    arena_width: float
    arena_height: float

    def _points(self, scan: Scan, pose: tuple[float, float, float]) -> Sweep | None:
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
        a = np.mod(angles[valid] + math.pi, TWO_PI) - math.pi  # [-pi, pi)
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
        stray = self._stray_ends(px, py, r, lab)
        if stray.any():  # dropped: the rest of the segment is the object
            px, py, r, lab, beam = (v[~stray] for v in (px, py, r, lab, beam))
        counts = np.bincount(lab)
        big = counts >= c.min_points
        if not big.any():
            return None
        keep = big[lab]
        lab = np.cumsum(big)[lab[keep]] - 1
        return Sweep(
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
        dphi = float(a[0]) + TWO_PI - float(a[-1])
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

    def _stray_ends(
        self, px: np.ndarray, py: np.ndarray, r: np.ndarray, lab: np.ndarray
    ) -> np.ndarray:
        """Returns at either end of a segment that lie far from the rest of it (more than
        ``stray_gap`` and ``stray_ratio`` times the spacing of the next two returns inward) and
        nearer than their neighbour. A spurious return beside an object's edge is often near
        enough to be joined to it, and then drags the fit (a walker's circle became a box half
        a metre wide); the true ends of a convex object, and a face seen at grazing incidence,
        recede instead. Split off, such a return would be a cluster of one, dropped anyway.
        Only segments that keep ``min_points`` returns without it lose one."""
        c = self.config
        out = np.zeros(lab.size, dtype=bool)
        new = np.ones(lab.size, dtype=bool)
        new[1:] = lab[1:] != lab[:-1]
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:] - 1, lab.size - 1)
        ok = ends - starts >= c.min_points  # at least min_points + 1 returns
        s, e = starts[ok], ends[ok]
        if s.size == 0:
            return out
        gap = np.hypot(px[1:] - px[:-1], py[1:] - py[:-1])  # gap[i]: returns i and i + 1
        far_s = (gap[s] > np.maximum(c.stray_gap, c.stray_ratio * gap[s + 1])) & (r[s] < r[s + 1])
        far_e = (gap[e - 1] > np.maximum(c.stray_gap, c.stray_ratio * gap[e - 2])) & (
            r[e] < r[e - 1]
        )
        far_e &= ~far_s | (e - s >= c.min_points + 1)  # both ends only if min_points remain
        out[s[far_s]] = True
        out[e[far_e]] = True
        return out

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
