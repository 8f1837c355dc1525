"""Top-down pictures of a world: PNG frames, GIFs and MP4s, as in the paper's figures.

Obstacles are drawn green when their surface is farther than ``NEAR_DISTANCE`` from the robot and
red when nearer (the paper's colouring, which makes impending obstacles easy to see); nothing else
uses those two colours (see ``METHOD_COLOURS``). Pictures are drawn ``SUPERSAMPLE`` times larger
and scaled down (anti-aliased edges), with a metre scale bar and a scalable font (DejaVu Sans if
the system has it, else Pillow's own). Lidar rays are drawn from the pose the scan was taken at
(``Frame.scan_pose``) and end at the arena walls: a ray never crosses the wall it hit.
"""

from __future__ import annotations

import functools
import math
import shutil
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from twinnav.io import atomic_write
from twinnav.sim.geometry import surface_distance
from twinnav.sim.shapes import Box, Circle

NEAR_DISTANCE = 1.5  # [m] the paper's red/green threshold
MAX_IMAGE_SIDE = 2000  # [px] a picture's longest side; larger worlds are drawn at a smaller scale
SUPERSAMPLE = 3  # drawn this many times larger, then scaled down (anti-aliasing)
GREEN, RED = (60, 170, 75), (215, 50, 45)
WALL, FLOOR, RAY = (40, 40, 40), (250, 250, 246), (150, 190, 235)
ROBOT, GOAL, TRAIL = (30, 80, 200), (240, 180, 0), (90, 120, 220)
GHOST, RAY_HIT = (150, 150, 150), (40, 110, 210)
METHOD_COLOURS = {"td3": (31, 78, 156), "td3dt": (123, 50, 148), "hitl": (25, 25, 25)}
"""Trajectory colours of the methods: blue, purple, near-black; far from RED, GREEN and GOAL."""
MARKERS = {"collision": "X", "timeout": "clock", "operator-needed": "?"}
"""How a failure is marked where the trajectory ends (success: no mark)."""
FONT_FILES = (
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "DejaVuSans.ttf",
)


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
    scan_pose: tuple[float, float, float] | None = None  # where the scan was taken (None: pose)
    markers: Sequence[tuple[tuple[float, float], str, tuple[int, int, int]]] = ()
    """Failure marks: ((x, y), kind in MARKERS, colour)."""
    legend: Sequence[tuple[str, tuple[int, int, int]]] = ()
    """Legend entries (text, colour), in a band below the arena."""
    draw_robot: bool = True
    ray_step: int = 1
    """Draw every this many beams as a ray (every beam's return as a dot when above 1)."""


def fit_scale(width: float, height: float, scale: float = 30.0, margin: int = 10) -> float:
    """``scale`` [px/m], lowered so that neither side of the picture exceeds MAX_IMAGE_SIDE."""
    room = MAX_IMAGE_SIDE - 2 * margin - 40
    return min(scale, room / max(width, height, 1e-9))


@functools.lru_cache(maxsize=16)
def font(size: int) -> ImageFont.ImageFont:
    """A scalable font of ``size`` pixels: DejaVu Sans if found, else Pillow's default."""
    for name in FONT_FILES:
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            continue
    return ImageFont.load_default(size=size)


def draw(frame: Frame, scale: float = 30.0, margin: int = 10, supersample: int = SUPERSAMPLE):
    """The frame as an RGB image (H, W, 3) uint8; ``scale`` pixels per metre (at most).

    A world too large for ``MAX_IMAGE_SIDE`` pixels at ``scale`` is drawn at a smaller scale.
    A caption adds a band above the arena of about 0.8 m at ``scale`` (at least 22 px), a legend
    one below it of about 0.7 m.
    """
    scale = fit_scale(frame.width, frame.height, scale, margin)
    top = max(22, int(round(0.8 * scale))) if frame.caption else 0
    band = max(18, int(round(0.7 * scale))) if frame.legend else 0
    wpx = int(round(frame.width * scale)) + 2 * margin
    hpx = int(round(frame.height * scale)) + 2 * margin + top + band
    k = max(1, int(supersample))
    img = Image.new("RGB", (wpx * k, hpx * k), (255, 255, 255))
    _Painter(ImageDraw.Draw(img), frame, scale * k, margin * k, top * k, k).paint()
    if k > 1:
        img = img.resize((wpx, hpx), Image.Resampling.LANCZOS)
    return np.asarray(img)


def draw_pair(physical: Frame, twin: Frame, scale: float = 30.0, gap: int = 12) -> np.ndarray:
    """Two frames side by side (e.g. the physical world left, the twin right), one image."""
    a, b = draw(physical, scale), draw(twin, scale)
    h = max(a.shape[0], b.shape[0])
    out = np.full((h, a.shape[1] + gap + b.shape[1], 3), 255, np.uint8)
    out[: a.shape[0], : a.shape[1]] = a
    out[: b.shape[0], a.shape[1] + gap :] = b
    return out


class _Painter:
    """Draws one frame onto a (supersampled) canvas; ``s`` pixels per metre."""

    def __init__(self, d: ImageDraw.ImageDraw, f: Frame, s: float, margin: int, top: int, k: int):
        self.d, self.f, self.s, self.m, self.top, self.k = d, f, s, margin, top, k
        self.small = font(max(11 * k, int(round(0.42 * s))))  # ~0.42 m, at least 11 px
        self.big = font(max(13 * k, int(round(0.5 * s))))

    def px(self, x: float, y: float) -> tuple[float, float]:  # world (y up) -> image (y down)
        return (self.m + x * self.s, self.top + self.m + (self.f.height - y) * self.s)

    def paint(self) -> None:
        f, d, px = self.f, self.d, self.px
        d.rectangle([px(0, f.height), px(f.width, 0)], fill=FLOOR)
        x, y, _ = f.pose
        self._rays()
        d.rectangle([px(0, f.height), px(f.width, 0)], outline=WALL, width=3 * self.k)

        def colour(ob):  # near and far only mean something where the robot is drawn
            near = f.draw_robot and surface_distance(ob, x, y) <= NEAR_DISTANCE
            return RED if near else GREEN

        for c in list(f.circles) + list(f.moving):
            col = colour(c)
            x0, y0 = px(c.x - c.radius, c.y + c.radius)
            x1, y1 = px(c.x + c.radius, c.y - c.radius)
            outline = (0, 0, 0) if c in f.moving else None
            d.ellipse([x0, y0, x1, y1], fill=col, outline=outline, width=self.k)
        for b in f.boxes:
            d.polygon([px(*p) for p in b.corners()], fill=colour(b))
        for path, col in f.extra_paths:
            if len(path) > 1:
                d.line([px(*p[:2]) for p in path], fill=col, width=2 * self.k, joint="curve")
        if len(f.trail) > 1:
            d.line([px(*p[:2]) for p in f.trail], fill=TRAIL, width=2 * self.k, joint="curve")
        if f.goal is not None:
            _star(d, px(*f.goal), 0.45 * self.s, GOAL, self.k)
        for xy, kind, col in f.markers:
            self._marker(xy, kind, col)
        if f.ghost_pose is not None:
            self._robot(f.ghost_pose, GHOST, None)
        if f.draw_robot:
            self._robot(f.pose, ROBOT, f.collision_distance)
        self._scale_bar()
        self._texts()

    def _rays(self) -> None:
        f = self.f
        if f.scan_ranges is None or f.scan_angles is None:
            return
        x, y, yaw = f.scan_pose if f.scan_pose is not None else f.pose
        a = np.asarray(f.scan_angles, dtype=np.float64) + yaw
        r = np.asarray(f.scan_ranges, dtype=np.float64)
        n = min(len(a), len(r))
        a, r = a[:n], r[:n]
        ok = np.isfinite(r) & (r > 0)
        r = np.minimum(r, wall_distances(x, y, a, f.width, f.height))
        start = self.px(x, y)
        step = max(1, int(f.ray_step))
        for i in np.flatnonzero(ok):
            end = self.px(x + r[i] * math.cos(a[i]), y + r[i] * math.sin(a[i]))
            if i % step == 0:
                self.d.line([start, end], fill=RAY, width=self.k)
            if step > 1:
                e = 1.5 * self.k
                self.d.ellipse([end[0] - e, end[1] - e, end[0] + e, end[1] + e], fill=RAY_HIT)

    def _robot(self, pose, col, ring) -> None:
        d, k = self.d, self.k
        x, y, yaw = pose
        cx, cy = self.px(x, y)
        r = self.f.robot_radius * self.s
        if ring:
            rr = ring * self.s
            d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], outline=(120, 120, 200), width=k)
        d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=col)
        tip = self.px(x + 1.2 * self.f.robot_radius * math.cos(yaw),
                      y + 1.2 * self.f.robot_radius * math.sin(yaw))  # fmt: skip
        d.line([(cx, cy), tip], fill=(255, 255, 255), width=3 * k)

    def _marker(self, xy, kind: str, col) -> None:
        d, k = self.d, self.k
        cx, cy = self.px(*xy)
        r = 0.4 * self.s
        shape = MARKERS.get(kind)
        if shape == "X":
            for sx in (-1, 1):
                d.line([(cx - r, cy - sx * r), (cx + r, cy + sx * r)], fill=(255, 255, 255),
                       width=6 * k)  # fmt: skip
                d.line([(cx - r, cy - sx * r), (cx + r, cy + sx * r)], fill=col, width=3 * k)
        elif shape == "clock":
            d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=(255, 255, 255), outline=col,
                      width=3 * k)  # fmt: skip
            d.line([(cx, cy), (cx, cy - 0.7 * r), (cx, cy), (cx + 0.5 * r, cy)], fill=col,
                   width=2 * k)  # fmt: skip
        elif shape == "?":
            d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=col, outline=(255, 255, 255),
                      width=2 * k)  # fmt: skip
            d.text((cx, cy), "?", fill=(255, 255, 255), font=self.big, anchor="mm")

    def _scale_bar(self) -> None:
        """A bar of a round number of metres, about a fifth of the arena wide, bottom left."""
        f, d, k = self.f, self.d, self.k
        metres = nice_length(f.width / 5.0)
        x0, y0 = self.px(0.4, 0.45)
        x1 = x0 + metres * self.s
        tick = 0.15 * self.s
        d.line([(x0, y0), (x1, y0)], fill=(20, 20, 20), width=3 * k)
        for xx in (x0, x1):
            d.line([(xx, y0 - tick), (xx, y0 + tick)], fill=(20, 20, 20), width=2 * k)
        label = f"{metres:g} m"
        d.text(((x0 + x1) / 2, y0 - tick), label, fill=(20, 20, 20), font=self.small, anchor="md")

    def _texts(self) -> None:
        f, d, k = self.f, self.d, self.k
        if f.caption:
            d.text((self.m, self.top / 2), f.caption, fill=f.caption_color, font=self.big,
                   anchor="lm")  # fmt: skip
        line = self.small.size * 1.25
        x0, y0 = self.m + 6 * k, self.top + self.m + 6 * k
        for i, text in enumerate(f.labels):
            d.text((x0, y0 + i * line), text, fill=(20, 20, 20), font=self.small)
        if f.legend:
            self._legend(line)

    def _legend(self, line: float) -> None:
        """One row below the arena: a stroke of each colour and its text."""
        f, d, k = self.f, self.d, self.k
        xx = self.m
        yy = self.top + 2 * self.m + f.height * self.s + 0.35 * self.s
        for text, col in f.legend:
            d.line([(xx, yy), (xx + 1.2 * line, yy)], fill=col, width=4 * k)
            xx += 1.5 * line
            d.text((xx, yy), text, fill=(20, 20, 20), font=self.small, anchor="lm")
            xx += d.textlength(text, font=self.small) + 1.5 * line


def nice_length(target: float) -> float:
    """The largest of 1, 2, 5 x 10^n metres not above ``target`` (at least 0.1 m)."""
    if not target > 0.1:
        return 0.1
    p = 10 ** math.floor(math.log10(target))
    return max(m * p for m in (1, 2, 5) if m * p <= target + 1e-12)


def wall_distances(x: float, y: float, angles: np.ndarray, width: float, height: float):
    """[m] along each world-frame direction, the distance from (x, y) to the arena's walls
    (0 for a point outside the arena)."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 1e-12, (width - x) / c, np.where(c < -1e-12, -x / c, np.inf))
        ty = np.where(s > 1e-12, (height - y) / s, np.where(s < -1e-12, -y / s, np.inf))
    return np.maximum(np.minimum(tx, ty), 0.0)


class PoseHistory:
    """Recent (stamp, pose) pairs, to draw a scan from the pose it was taken at (a scan arrives
    a latency after its stamp, when the robot has moved on)."""

    def __init__(self, keep: int = 200):
        self.items: deque[tuple[float, tuple[float, float, float]]] = deque(maxlen=keep)

    def add(self, stamp: float, pose: tuple[float, float, float]) -> None:
        if not self.items or stamp > self.items[-1][0]:
            self.items.append((float(stamp), tuple(float(v) for v in pose)))

    def at(self, stamp: float) -> tuple[float, float, float] | None:
        """The pose at ``stamp``: the nearest one recorded (None if none)."""
        if not self.items:
            return None
        return min(self.items, key=lambda it: abs(it[0] - stamp))[1]


def drawing_palette(extra: Sequence[tuple[int, int, int]] = ()) -> Image.Image:
    """A palette image of the colours pictures are drawn in, each also blended 1/4, 1/2 and
    3/4 into the floor and into white (anti-aliased edges), and a grey ramp: frames quantized
    to it keep their colours exactly and compress well."""
    base = [FLOOR, WALL, RAY, RAY_HIT, RED, GREEN, ROBOT, GOAL, TRAIL, GHOST, (120, 90, 0),
            (120, 120, 200), (20, 20, 20), *METHOD_COLOURS.values(), *extra]  # fmt: skip
    cols = {(255, 255, 255), (0, 0, 0)}
    for c in base:
        for bg in (FLOOR, (255, 255, 255)):
            for t in (0.0, 0.25, 0.5, 0.75):
                cols.add(
                    tuple(int(round(ci + t * (bi - ci))) for ci, bi in zip(c, bg, strict=True))
                )
    cols.update((g, g, g) for g in range(0, 256, 16))
    flat = [v for c in sorted(cols)[:256] for v in c]
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat + [0] * (768 - len(flat)))
    return pal


def _star(d, centre, size, col, k):
    cx, cy = centre
    pts = []
    for i in range(10):
        rad = size if i % 2 == 0 else size * 0.45
        a = -math.pi / 2 + i * math.pi / 5
        pts.append((cx + rad * math.cos(a), cy + rad * math.sin(a)))
    d.polygon(pts, fill=col, outline=(120, 90, 0), width=k)


def save_png(image: np.ndarray, path: str | Path) -> None:
    """Write an RGB array as PNG, atomically."""
    _atomic_save(Image.fromarray(image), Path(path), "PNG", optimize=True)


def save_gif(
    frames: Sequence[np.ndarray | Image.Image], path: str | Path, fps: float = 10.0
) -> None:
    """Write RGB arrays as an animated GIF (looping), atomically.

    All frames share one adaptive palette of 128 colours taken from a sample of them (flat
    colours compress far better than per-frame palettes with dithering); frames that are
    palette images already (mode ``P``) are written as they are.
    """
    if not frames:
        raise ValueError("no frames to write")
    if all(isinstance(f, Image.Image) and f.mode == "P" for f in frames):
        images = list(frames)  # already palette images (as an animation keeps them)
    else:
        sample = [np.asarray(f) for f in frames[:: max(1, len(frames) // 8)][:8]]
        strip = Image.fromarray(np.concatenate([f[::2, ::2] for f in sample], axis=0))
        palette = strip.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
        images = [Image.fromarray(np.asarray(f)).quantize(palette=palette,
                                                          dither=Image.Dither.NONE)
                  for f in frames]  # fmt: skip
    _atomic_save(
        images[0], Path(path), "GIF", save_all=True, append_images=images[1:],
        duration=int(round(1000 / fps)), loop=0, optimize=False, disposal=1,
    )  # fmt: skip


def save_mp4(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> bool:
    """Write RGB arrays as an H.264 MP4 with the ``video`` extra (imageio-ffmpeg, whose wheel
    ships ffmpeg); False, writing nothing, when it is not installed."""
    try:
        import imageio_ffmpeg  # optional extra: video
    except ImportError:
        return False
    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    path = Path(path)
    tmp = path.with_name(f".{path.name}.encoding.mp4")
    try:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (w + w % 2, h + h % 2), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=1, quality=5, output_params=["-f", "mp4"],
        )  # fmt: skip
        writer.send(None)
        for fr in frames:
            if fr.shape[0] % 2 or fr.shape[1] % 2:
                fr = np.pad(fr, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            writer.send(np.ascontiguousarray(fr))
        writer.close()
        with atomic_write(path) as f, open(tmp, "rb") as src:
            shutil.copyfileobj(src, f)
    finally:
        tmp.unlink(missing_ok=True)
    return True


def _atomic_save(img: Image.Image, path: Path, fmt: str, **kw) -> None:
    with atomic_write(path) as f:
        img.save(f, format=fmt, **kw)
