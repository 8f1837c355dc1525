"""A path as a polyline: arc lengths, the projection of a point onto it, the point at an arc
length. Shared by the scripted operator and the twin's path follower, which both steer at a
point some metres along a planned path past the robot."""

from __future__ import annotations

import numpy as np


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """(k,) [m] the arc length at each of the (k, 2) path's points (0 at the first)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    return np.concatenate(([0.0], np.cumsum(seg)))


def project(path: np.ndarray, cum: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """([m] distance from (x, y) to the path, [m] arc length of its nearest point)."""
    a, b = path[:-1], path[1:]
    d = b - a
    den = np.maximum((d * d).sum(axis=1), 1e-12)
    t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / den, 0.0, 1.0)
    dist = np.hypot(a[:, 0] + t * d[:, 0] - x, a[:, 1] + t * d[:, 1] - y)
    i = int(np.argmin(dist))
    return float(dist[i]), float(cum[i] + t[i] * np.sqrt(den[i]))


def point_at(path: np.ndarray, cum: np.ndarray, s: float) -> tuple[float, float]:
    """The path's point at arc length ``s`` [m] (its end beyond it)."""
    s = min(float(s), float(cum[-1]))
    return float(np.interp(s, cum, path[:, 0])), float(np.interp(s, cum, path[:, 1]))
