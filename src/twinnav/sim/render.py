"""Top-down pictures of a world: PNG frames and GIFs, as in the paper's figures.

Obstacles are drawn green when their surface is farther than ``NEAR_DISTANCE`` from the robot and
red when nearer (the paper's colouring, which makes impending obstacles easy to see).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from twinnav.io import atomic_write
from twinnav.sim.geometry import surface_distance
from twinnav.sim.shapes import Box, Circle

NEAR_DISTANCE = 1.5  # [m] the paper's red/green threshold
MAX_IMAGE_SIDE = 2000  # [px] a picture's longest side; larger worlds are drawn at a smaller scale
GREEN, RED = (60, 170, 75), (215, 50, 45)
WALL, FLOOR, RAY = (40, 40, 40), (250, 250, 246), (150, 190, 235)
ROBOT, GOAL, TRAIL = (30, 80, 200), (240, 180, 0), (90, 120, 220)


@dataclass
class Frame:
    """Everything one picture shows. Poses in the world frame [m, rad]."""

    width: float
    height: float
    circles: Sequence[Circle] = ()
    boxes: Sequence[Box] = ()
    moving: Sequence[Circle] = ()
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal: tuple[float, float] | None = None
    scan_angles: np.ndarray | None = None  # [rad] robot frame
    scan_ranges: np.ndarray | None = None  # [m]
    trail: Sequence[tuple[float, float]] = ()
    extra_paths: Sequence[tuple[Sequence[tuple[float, float]], tuple[int, int, int]]] = ()
    ghost_pose: tuple[float, float, float] | None = None  # e.g. the physical robot beside a twin
    robot_radius: float = 0.35  # [m] drawn body (Husky: 0.99 m x 0.67 m)
    collision_distance: float = 0.7  # [m] drawn as a thin ring
    caption: str = ""
    caption_color: tuple[int, int, int] = (20, 20, 20)
    labels: list[str] = field(default_factory=list)


def fit_scale(width: float, height: float, scale: float = 30.0, margin: int = 10) -> float:
    """``scale`` [px/m], lowered so that neither side of the picture exceeds MAX_IMAGE_SIDE."""
    room = MAX_IMAGE_SIDE - 2 * margin - 22
    return min(scale, room / max(width, height, 1e-9))


def draw(frame: Frame, scale: float = 30.0, margin: int = 10) -> np.ndarray:
    """The frame as an RGB image (H, W, 3) uint8; ``scale`` pixels per metre (at most).

    A world too large for ``MAX_IMAGE_SIDE`` pixels at ``scale`` is drawn at a smaller scale.
    """
    scale = fit_scale(frame.width, frame.height, scale, margin)
    top = 22 if frame.caption else 0
    wpx = int(round(frame.width * scale)) + 2 * margin
    hpx = int(round(frame.height * scale)) + 2 * margin + top
    img = Image.new("RGB", (wpx, hpx), (255, 255, 255))
    d = ImageDraw.Draw(img)

    def px(x, y):  # world (y up) -> image (y down)
        return (margin + x * scale, top + margin + (frame.height - y) * scale)

    d.rectangle([px(0, frame.height), px(frame.width, 0)], fill=FLOOR, outline=WALL, width=3)
    x, y, yaw = frame.pose
    if frame.scan_ranges is not None and frame.scan_angles is not None:
        for a, r in zip(frame.scan_angles, frame.scan_ranges, strict=False):
            if not math.isfinite(r):
                continue
            d.line([px(x, y), px(x + r * math.cos(yaw + a), y + r * math.sin(yaw + a))], fill=RAY)
    for c in list(frame.circles) + list(frame.moving):
        near = surface_distance(c, x, y) <= NEAR_DISTANCE
        col = RED if near else GREEN
        x0, y0 = px(c.x - c.radius, c.y + c.radius)
        x1, y1 = px(c.x + c.radius, c.y - c.radius)
        d.ellipse([x0, y0, x1, y1], fill=col, outline=(0, 0, 0) if c in frame.moving else None)
    for b in frame.boxes:
        near = surface_distance(b, x, y) <= NEAR_DISTANCE
        d.polygon([px(*p) for p in b.corners()], fill=RED if near else GREEN)
    for path, col in frame.extra_paths:
        if len(path) > 1:
            d.line([px(*p) for p in path], fill=col, width=2)
    if len(frame.trail) > 1:
        d.line([px(*p[:2]) for p in frame.trail], fill=TRAIL, width=2)
    if frame.goal is not None:
        _star(d, px(*frame.goal), 0.45 * scale, GOAL)
    if frame.ghost_pose is not None:
        _robot(d, px, frame.ghost_pose, frame.robot_radius, scale, (150, 150, 150), None)
    _robot(d, px, frame.pose, frame.robot_radius, scale, ROBOT, frame.collision_distance)
    if frame.caption:
        d.text((margin, 4), frame.caption, fill=frame.caption_color)
    for k, text in enumerate(frame.labels):
        d.text((margin + 6, top + margin + 6 + 12 * k), text, fill=(20, 20, 20))
    return np.asarray(img)


def _robot(d, px, pose, radius, scale, col, ring):
    x, y, yaw = pose
    cx, cy = px(x, y)
    r = radius * scale
    if ring:
        rr = ring * scale
        d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], outline=(120, 120, 200))
    d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=col)
    d.line([(cx, cy), px(x + 1.2 * radius * math.cos(yaw), y + 1.2 * radius * math.sin(yaw))],
           fill=(255, 255, 255), width=3)  # fmt: skip


def _star(d, centre, size, col):
    cx, cy = centre
    pts = []
    for k in range(10):
        rad = size if k % 2 == 0 else size * 0.45
        a = -math.pi / 2 + k * math.pi / 5
        pts.append((cx + rad * math.cos(a), cy + rad * math.sin(a)))
    d.polygon(pts, fill=col, outline=(120, 90, 0))


def save_png(image: np.ndarray, path: str | Path) -> None:
    """Write an RGB array as PNG, atomically."""
    _atomic_save(Image.fromarray(image), Path(path), "PNG")


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> None:
    """Write RGB arrays as an animated GIF (looping), atomically."""
    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE) for f in frames]
    _atomic_save(
        images[0], Path(path), "GIF", save_all=True, append_images=images[1:],
        duration=int(round(1000 / fps)), loop=0, optimize=False,
    )  # fmt: skip


def _atomic_save(img: Image.Image, path: Path, fmt: str, **kw) -> None:
    with atomic_write(path) as f:
        img.save(f, format=fmt, **kw)
