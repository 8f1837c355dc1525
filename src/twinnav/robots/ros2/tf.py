"""Static frames from ``/tf_static`` and scans brought from the lidar's frame into ``base_link``.

``StaticFrames`` keeps every static transform it is given (the latest per child frame, as tf2
does) and chains them to express one frame in another: ``pose_in("lidar2d_0_laser",
"base_link")`` through ``top_plate_link`` and the like. ``transform_scan`` moves each beam's end
point by the lidar's full 3D mounting rotation and offset and re-expresses it in polar form about
the base frame's origin, sorted by angle: a forward offset makes obstacles ahead as far as they
really are from the robot's centre, and a lidar mounted upside down (roll = pi) has its beams
mirrored back. Beams with no return (``nan``, ``inf``, at or beyond ``range_max``) keep no range
(``inf``) and only turn with the mount. The result is planar: heights are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.robots.base import Scan

MAX_CHAIN = 16  # frames between a sensor and the base; more means a loop in the tree


@dataclass(frozen=True, slots=True)
class Frame3D:
    """A child frame's pose in its parent: translation [m] and unit quaternion (x, y, z, w)."""

    parent: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform parent <- child."""
        x, y, z, w = self.rotation
        n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
        x, y, z, w = x / n, y / n, z / n, w / n
        m = np.eye(4)
        m[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
        m[:3, 3] = self.translation
        return m


class StaticFrames:
    """The static part of a robot's TF tree, child -> (parent, pose); lookups chain them."""

    def __init__(self) -> None:
        self._frames: dict[str, Frame3D] = {}

    def set(self, child: str, frame: Frame3D) -> None:
        """Record ``child``'s pose in ``frame.parent`` (replacing an earlier one)."""
        self._frames[child.lstrip("/")] = frame

    def __len__(self) -> int:
        return len(self._frames)

    def matrix(self, frame: str, base: str) -> np.ndarray | None:
        """4x4 transform ``base`` <- ``frame``, or ``None`` when ``frame`` does not chain to it."""
        frame, base = frame.lstrip("/"), base.lstrip("/")
        m = np.eye(4)
        for _ in range(MAX_CHAIN):
            if frame == base:
                return m
            link = self._frames.get(frame)
            if link is None:
                return None
            m = link.matrix() @ m
            frame = link.parent.lstrip("/")
        return None


def transform_scan(scan: Scan, matrix: np.ndarray) -> Scan:
    """``scan`` taken in a sensor frame -> the same returns about the base frame's origin.

    ``matrix`` is base <- sensor (4x4). Angles come out sorted in (-pi, pi]; ``range_max`` grows
    by the mount's horizontal offset so that no real return reads as "beyond range".
    """
    angles = np.asarray(scan.angles, dtype=np.float64)
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    hit = np.isfinite(ranges) & (ranges < scan.range_max)
    r = np.where(hit, ranges, 1.0)  # a unit ray for beams without a return: direction only
    pts = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros_like(r)])
    rot, shift = matrix[:3, :3], matrix[:3, 3]
    ends = rot @ pts + np.where(hit, 1.0, 0.0) * shift[:, None]
    new_angles = np.arctan2(ends[1], ends[0])
    new_ranges = np.where(hit, np.hypot(ends[0], ends[1]), np.inf)
    order = np.argsort(new_angles, kind="stable")
    offset = float(math.hypot(shift[0], shift[1]))
    return Scan(
        stamp=scan.stamp,
        angles=new_angles[order],
        ranges=new_ranges[order],
        range_min=scan.range_min,
        range_max=scan.range_max + offset,
    )
