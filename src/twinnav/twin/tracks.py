"""One obstacle track: the tracker's settings, a track as the twin sees it (:class:`Track`), and
the per-track state behind it (a constant-velocity Kalman filter, smoothed geometry, and the
free-space evidence that it really moves). :mod:`twinnav.twin.tracking` associates them."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from twinnav.twin.freespace import FREE, FreeSpace
from twinnav.twin.perception import DetectedObstacle

__all__ = ["Track", "TrackState", "TrackerConfig"]


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Thresholds of :class:`Tracker`; physical quantities with the reason for each default."""

    measurement_sigma: float = 0.05
    """[m] Standard deviation of a detected centre. Circle centres scatter by ~1-2 cm; box
    centres also move with the viewpoint as faces come into view, hence 5 cm."""

    accel_sigma: float = 0.5
    """[m/s^2] Standard deviation of obstacle acceleration (piecewise-constant white noise per
    step). Pedestrians and carts change speed by ~0.5-1 m/s^2. At 0.5 a static obstacle's speed
    estimate stays below 0.1 m/s with 2 cm range noise at 10 Hz, and a new track's velocity
    settles within 25 % in 2-4 scans; at 1.0 the static estimate wanders to ~0.15 m/s."""

    initial_speed_sigma: float = 1.0
    """[m/s] Prior spread of a new track's velocity (assumed zero): a brisk walk."""

    gate_min: float = 0.3
    """[m] Smallest association gate: covers centre jitter of a box seen from a new side."""

    gate_max: float = 1.5
    """[m] Largest association gate, however uncertain the track: farther than this is another
    obstacle (the robot's world has obstacles about a metre apart or more)."""

    kind_mismatch_cost: float = 0.2
    """[m] Added to the distance when a detection's kind differs from the track's: same-kind
    pairs win ties, yet a small object that flips between circle and box keeps its track."""

    occluded_sigma_scale: float = 4.0
    """A detection flagged ``occluded`` (partly hidden by a nearer object) has a biased centre:
    the visible part's centre slides as the occluder passes, which would read as velocity. It
    keeps a confirmed track alive (which coasts on the velocity learnt from clear views) without
    moving it, and moves a tentative one as a measurement this many times noisier; it teaches
    neither shape nor kind. Its gate is widened by the track's circumradius."""

    kind_mismatch_sigma_scale: float = 4.0
    """A detection whose kind differs from the track's moves the track as a measurement this many
    times noisier: a round obstacle fitted as a box (a few percent of noisy scans) has its centre
    placed a box depth behind the visible face, not at the circle's centre, and that offset
    would otherwise show up as velocity."""

    confirm_hits: int = 3
    """Hits before a track is confirmed. Tentative tracks are dropped at their first miss, so a
    spurious detection lives one scan."""

    max_misses: int = 5
    """Consecutive scans a confirmed track may go undetected (occlusion, dropouts) before it is
    dropped: 0.5 s at 10 Hz."""

    max_coast_time: float = 1.0
    """[s] Longest time a confirmed track may go undetected, whatever the scan rate."""

    moving_speed: float = 0.15
    """[m/s] Speed above which a confirmed track counts as moving; above the velocity noise of a
    static track (a few cm/s) and below a slow walk (~0.5 m/s). A track must also be faster than
    its own 1-sigma velocity uncertainty, which is large for a young track."""

    moving_max_radius: float = 1.0
    """[m] Largest radius a moving circle track may have. What moves among robots is compact
    (people, robots); an extended obstacle -- a wall stub, a long box -- only *seems* to move,
    its centre sliding as more of it comes into view, and mirrored as a moving circle of its
    half length it would swallow the robot."""

    moving_max_box_radius: float = 0.5
    """[m] The same for a box track (circumradius): a person seen as a few returns may be fitted
    as a small box and must still move; a face longer than about 1 m may not. With free-space
    probes, a box up to ``moving_max_radius`` moves once the probe verifies it (two walkers
    side by side come out as one box of about 0.55 m): a sliding static face never does."""

    moving_min_hits: int = 8
    """Hits before ``is_moving`` may be true: a new track's velocity comes from differencing a
    few noisy centres (0.2 m/s of noise at 2 cm range noise after 5 scans) until the filter
    settles. With 8, no static circle was flagged in 1500 scans at 2 cm noise, and a 1 m/s one
    is flagged after 7 scans."""

    geometry_alpha: float = 0.3
    """Weight of a new detection in the smoothed geometry (radius, extents, yaw); ~3 scans of
    memory at 0.3, enough to damp fit noise and quick enough to follow a better view."""

    kind_memory: int = 5
    """Votes a track remembers for its kind (circle or box); the majority decides, so an
    occasional flip of an ambiguous fit does not change the kind."""

    history_time: float = 2.0
    """[s] How long a track remembers its filtered positions for the free-space test: a walker
    at 0.5 m/s leaves its own footprint plus ``verify_clearance`` (0.5 m for a 0.3 m radius)
    in about 1 s, so 2 s holds a position to probe for anything faster than ~0.3 m/s."""

    verify_clearance: float = 0.2
    """[m] A past position is probed once it lies farther than the track's circumradius plus
    this from its present centre: the probe looks at a disc of 0.1 m around the point with
    ~0.16 m of range slack, which must clear the obstacle's own surface."""

    verify_min_returns: int = 3
    """Returns of a track in the present scan that must lie where an earlier scan saw through
    for it to have moved in. One or two on a static surface can: range noise beyond the slack
    (5 cm noise), a dropout read as no return; a person within ~5 m shows three or more."""

    verify_min_share: float = 0.3
    """... and at least this share of its returns: a mover coming on or passing shows mostly
    (half or more) returns where it was not; noise or a pose error on a large static object
    puts one or two of a dozen beyond the slack."""

    verify_clear_scans: int = 2
    """Probes in a row that see a verified track's old or present place occupied before its
    verification is cleared (a probe that sees it free restarts the count; one that sees
    neither leaves it): one such look can be wrong (a walker coming on half hides the place it
    left), and a walker taken for a static obstacle for one scan is a static risk (the twin
    halts and retrains where it should wait)."""

    verify_time: float = 1.0
    """[s] With a free-space probe, ``is_moving`` needs a probe within this long that saw the
    place the track left empty. Long enough to bridge scans where that place is hidden behind
    the mover itself or another object (10 scans at 10 Hz), short enough that a verification
    does not outlive a track that stopped."""


@dataclass(frozen=True, slots=True)
class Track:
    """One tracked obstacle at the time of the last :meth:`Tracker.update` (world frame).

    For a circle, ``length = width = 2 radius`` and ``yaw = 0``; for a box ``radius`` is its
    circumradius (half the diagonal), as in :class:`~twinnav.twin.perception.DetectedObstacle`.
    """

    id: int
    kind: Literal["circle", "box"]
    x: float  # [m] centre, filtered (a mover's predicted while coasting, else as last measured)
    y: float  # [m]
    vx: float  # [m/s]
    vy: float  # [m/s]
    radius: float  # [m]
    length: float  # [m] along the box's own x axis
    width: float  # [m]
    yaw: float  # [rad] in [-pi/2, pi/2)
    age: int  # updates since the track was created
    hits: int  # scans with a detection
    misses: int  # consecutive scans without one
    confirmed: bool  # hits >= confirm_hits
    is_moving: bool  # confirmed, settled, compact, faster than moving_speed and its own 1-sigma,
    # and (once the tracker has been given free-space probes) motion_verified
    first_seen: float  # [s] stamp of the first detection
    last_seen: float  # [s] stamp of the latest detection
    motion_verified: bool = False
    """A free-space probe saw a place this track left empty within ``verify_time`` (always False
    when the tracker was never given a probe)."""

    @property
    def speed(self) -> float:
        """[m/s]"""
        return math.hypot(self.vx, self.vy)


def _wrap_half_pi(angle: float) -> float:
    """``angle`` [rad] folded into [-pi/2, pi/2) (a box's yaw is defined modulo pi)."""
    return (angle + 0.5 * math.pi) % math.pi - 0.5 * math.pi


class TrackState:
    """Mutable per-track filter state (plain floats: a handful of tracks, a few flops each)."""

    __slots__ = (
        "id",
        "x",
        "y",
        "vx",
        "vy",
        "p00",
        "p01",
        "p11",
        "stamp",
        "first_seen",
        "last_seen",
        "age",
        "hits",
        "misses",
        "kind_votes",
        "radius",
        "length",
        "width",
        "yaw",
        "length_measured",
        "width_measured",
        "history",
        "verified_at",
        "contrary",
        "held_x",
        "held_y",
    )

    def __init__(self, track_id: int, det: DetectedObstacle, stamp: float, cfg: TrackerConfig):
        self.id = track_id
        self.restart(det.x, det.y, cfg)
        self.stamp = self.first_seen = self.last_seen = stamp
        self.age = 0
        self.hits = 1
        self.misses = 0
        self.kind_votes = 1 if det.kind == "box" else -1
        self.radius: float | None = None
        self.length: float | None = None
        self.width = self.yaw = 0.0
        self.length_measured = self.width_measured = False
        self.update_geometry(det, cfg.geometry_alpha)
        self.history: deque[tuple[float, float, float]] = deque([(stamp, self.x, self.y)])
        self.verified_at = -math.inf  # [s] stamp of the latest probe that saw motion
        self.contrary = 0  # probes in a row since then that saw it where it was

    @property
    def kind(self) -> Literal["circle", "box"]:
        return "box" if self.kind_votes > 0 else "circle"

    def restart(self, x: float, y: float, cfg: TrackerConfig, keep_velocity: bool = False) -> None:
        """Reset the filter to a position [m] with the prior velocity (0 +- initial_speed_sigma),
        or (``keep_velocity``) with the velocity estimated so far: a change of model moves the
        centre, not the obstacle's motion, which the earlier centres measured consistently."""
        self.x, self.y = x, y
        self.held_x, self.held_y = x, y
        self.p00 = cfg.measurement_sigma**2
        self.p01 = 0.0
        if keep_velocity:
            return
        self.vx = self.vy = 0.0
        self.p11 = cfg.initial_speed_sigma**2

    def predict(self, stamp: float, accel_var: float) -> None:
        """Constant-velocity prediction to ``stamp`` [s] (never backwards)."""
        dt = stamp - self.stamp
        if not dt > 0.0:
            return
        self.x += self.vx * dt
        self.y += self.vy * dt
        p00, p01, p11 = self.p00, self.p01, self.p11
        # F P F^T + Q with F = [[1, dt], [0, 1]], Q = accel_var * g g^T, g = [dt^2 / 2, dt].
        g0, g1 = 0.5 * dt * dt, dt
        self.p00 = p00 + 2.0 * dt * p01 + dt * dt * p11 + accel_var * g0 * g0
        self.p01 = p01 + dt * p11 + accel_var * g0 * g1
        self.p11 = p11 + accel_var * g1 * g1
        self.stamp = stamp

    def correct(self, zx: float, zy: float, meas_var: float) -> None:
        """Kalman update with a measured centre [m]."""
        s = self.p00 + meas_var
        k0, k1 = self.p00 / s, self.p01 / s
        ix, iy = zx - self.x, zy - self.y
        self.x += k0 * ix
        self.y += k0 * iy
        self.vx += k1 * ix
        self.vy += k1 * iy
        self.held_x, self.held_y = self.x, self.y
        p00, p01, p11 = self.p00, self.p01, self.p11
        self.p00 = (1.0 - k0) * p00
        self.p01 = (1.0 - k0) * p01
        self.p11 = p11 - k1 * p01

    def centre_for(self, det: DetectedObstacle) -> tuple[float, float]:
        """[m] The detection's centre, moved back where the track knows more depth than it.

        A box seen on one face only has an assumed thickness along its width axis; if the track
        has a larger extent there, the true centre lies farther from the sensor by half the
        difference. Same for a tiny blob (no axis measured): no correction.
        """
        if det.kind != "box" or det.faces_seen != 1 or self.length is None:
            return det.x, det.y
        swapped = self._swapped(det.yaw)
        known = self.length if swapped else self.width  # track extent along det's width axis
        extra = 0.5 * (known - det.width)
        if extra <= 0.0:
            return det.x, det.y
        nx, ny = -math.sin(det.yaw), math.cos(det.yaw)
        away = (det.x - det.seen_from[0]) * nx + (det.y - det.seen_from[1]) * ny
        sign = 1.0 if away >= 0.0 else -1.0
        return det.x + sign * extra * nx, det.y + sign * extra * ny

    def _swapped(self, det_yaw: float) -> bool:
        """Whether the detection's axes match the track's with length and width swapped."""
        direct = abs(_wrap_half_pi(det_yaw - self.yaw))
        crossed = abs(_wrap_half_pi(det_yaw + 0.5 * math.pi - self.yaw))
        return crossed < direct

    def update_geometry(self, det: DetectedObstacle, alpha: float) -> None:
        """Blend the detection's shape into the track's (same-kind shapes only)."""
        if det.kind == "circle":
            self.radius = (
                det.radius
                if self.radius is None
                else self.radius + alpha * (det.radius - self.radius)
            )
            return
        measured = (det.faces_seen >= 1, det.faces_seen == 2)  # along det length, det width
        if self.length is None:
            self.length, self.width, self.yaw = det.length, det.width, det.yaw
            self.length_measured, self.width_measured = measured
            return
        if self._swapped(det.yaw):
            extents = (det.width, det.length)
            measured = (measured[1], measured[0])
            det_yaw = det.yaw + 0.5 * math.pi
        else:
            extents = (det.length, det.width)
            det_yaw = det.yaw
        if det.faces_seen > 0:  # a blob's orientation means nothing
            self.yaw = _wrap_half_pi(self.yaw + alpha * _wrap_half_pi(det_yaw - self.yaw))
        self.length, self.length_measured = _blend_extent(
            self.length, self.length_measured, extents[0], measured[0], alpha
        )
        self.width, self.width_measured = _blend_extent(
            self.width, self.width_measured, extents[1], measured[1], alpha
        )

    def circumradius(self) -> float:
        """[m] Radius of a circle around the track's current shape."""
        if self.kind == "box" and self.length is not None:
            return 0.5 * math.hypot(self.length, self.width)
        return self.radius if self.radius is not None else 0.0

    def remember(self, stamp: float, history_time: float) -> None:
        """Append the filtered centre at ``stamp`` [s]; forget what is older than
        ``history_time`` [s]."""
        h = self.history
        h.append((stamp, self.x, self.y))
        while h and h[0][0] < stamp - history_time:
            h.popleft()

    def kinematic_moving(self, cfg: TrackerConfig, verifiable: bool = False) -> bool:
        """The motion tests on the track's own state: confirmed, settled (``moving_min_hits``),
        compact, and faster than ``moving_speed`` and its own 1-sigma velocity uncertainty.
        ``verifiable``: free space will be asked as well (so a box may be as large as a moving
        circle: two walkers side by side make a box of about 0.55 m circumradius); on its
        state alone a box must be person-sized (``moving_max_box_radius``)."""
        if self.hits < max(cfg.confirm_hits, cfg.moving_min_hits):
            return False
        box = cfg.moving_max_radius if verifiable else cfg.moving_max_box_radius
        compact = cfg.moving_max_radius if self.kind == "circle" else box
        if self._radius() > compact:
            return False
        speed = math.hypot(self.vx, self.vy)
        return speed > max(cfg.moving_speed, math.sqrt(max(self.p11, 0.0)))

    def verified(self, cfg: TrackerConfig, now: float, probed: bool) -> bool:
        """Free space saw it move within ``verify_time`` of ``now`` [s] (``probed``: the tracker
        has had free-space probes; without them nothing is verified)."""
        return probed and now - self.verified_at <= cfg.verify_time

    def moving(self, cfg: TrackerConfig, now: float, probed: bool) -> bool:
        """A mover: by its own state, and by free space where there are probes."""
        if probed:
            return self.kinematic_moving(cfg, verifiable=True) and self.verified(cfg, now, probed)
        return self.kinematic_moving(cfg)

    def verify(
        self, free: FreeSpace, stamp: float, past: dict[float, FreeSpace], cfg: TrackerConfig
    ) -> None:
        """Free-space test of the track's motion, at ``stamp`` [s] when it was measured then.

        Three looks compare the present scan (``free``) with the scan of an earlier remembered
        position (its probe in ``past``, by stamp):

        * the place the track was at, clear of its present footprint (circumradius plus
          ``verify_clearance``), is seen empty now: it left;
        * the place it is at now was seen empty then (a mover coming straight at the sensor
          hides its old place behind itself);
        * at least ``verify_min_returns`` (and ``verify_min_share``) of the scan's returns on
          the track now lie where the earlier scan saw through (compared with a position
          ``verify_clearance`` back): it moved in. This needs no displacement beyond the
          track's own size, so it also holds for a wide track (two walkers merged into a box).

        Any look seen free: the track moved (verified at ``stamp``). Otherwise the track's old
        or present place seen occupied: what is there now was there then, evidence against
        motion (``verify_clear_scans`` such probes in a row clear the verification). A
        displacement faster than the velocity explains (twice the speed plus ``moving_speed``:
        the fitted centre jumped to a new face or a merge, a change of model, not motion) is no
        evidence.
        """
        if not self.history or self.history[-1][0] != stamp:
            return  # coasting, or held by an occluded view: no new place to compare
        _, x, y = self.history[-1]
        radius = self._radius()
        looks: list[bool | None] = []
        left = self._earlier(x, y, stamp, radius + cfg.verify_clearance, cfg)
        if left is not None:
            hs, hx, hy = left
            then = past.get(hs)
            looks += [free(hx, hy), None if then is None else then(x, y)]
        entered = self._earlier(x, y, stamp, cfg.verify_clearance, cfg)
        if entered is not None:
            looks.append(_moved_in(free, past.get(entered[0]), x, y, radius, cfg) or None)
        if any(looks):
            self.verified_at, self.contrary = stamp, 0
        elif any(seen is not None for seen in looks):
            self.contrary += 1  # one look can be wrong (a place half hidden by the mover)
            if self.contrary >= cfg.verify_clear_scans:
                self.verified_at = -math.inf

    def _earlier(
        self, x: float, y: float, stamp: float, reach: float, cfg: TrackerConfig
    ) -> tuple[float, float, float] | None:
        """The latest remembered (stamp [s], x [m], y [m]) farther than ``reach`` [m] from the
        present centre, or None (none, or got there by a jump the velocity does not explain)."""
        explained = 2.0 * math.hypot(self.vx, self.vy) + cfg.moving_speed  # [m/s]
        for entry in reversed(self.history):
            hs, hx, hy = entry
            moved = math.hypot(x - hx, y - hy)
            if moved > reach:
                return entry if moved <= explained * (stamp - hs) else None
        return None

    def _radius(self) -> float:
        """[m] The snapshot's radius: the circle's, or the box's circumradius."""
        if self.kind == "circle":
            return self.radius if self.radius is not None else 0.5 * max(self.length or 0.0, 0.0)
        if self.length is None:
            return math.sqrt(2.0) * (self.radius or 0.0)  # a square of side 2 radius
        return 0.5 * math.hypot(self.length, self.width)

    def snapshot(self, cfg: TrackerConfig, now: float, probed: bool) -> Track:
        """The public view at ``now`` [s]; ``probed``: the tracker has had free-space probes,
        so motion must also be verified."""
        kind = self.kind
        radius = self._radius()
        if kind == "circle":
            length = width = 2.0 * radius
            yaw = 0.0
        else:
            length = self.length if self.length is not None else 2.0 * (self.radius or 0.0)
            width = self.width if self.length is not None else length
            yaw = self.yaw
        confirmed = self.hits >= cfg.confirm_hits
        verified = self.verified(cfg, now, probed)
        moving = self.moving(cfg, now, probed)
        # A mover coasts on its velocity; anything else stays where it was last measured: an
        # unverified velocity (a wall end whose seen part slid) must not carry a static
        # obstacle on into free space -- into a doorway -- while the lidar does not see it.
        x, y = (self.x, self.y) if moving else (self.held_x, self.held_y)
        return Track(
            id=self.id,
            kind=kind,
            x=x,
            y=y,
            vx=self.vx,
            vy=self.vy,
            radius=radius,
            length=length,
            width=width,
            yaw=yaw,
            age=self.age,
            hits=self.hits,
            misses=self.misses,
            confirmed=confirmed,
            is_moving=moving,
            first_seen=self.first_seen,
            last_seen=self.last_seen,
            motion_verified=verified,
        )


def _blend_extent(
    old: float, old_measured: bool, new: float, new_measured: bool, alpha: float
) -> tuple[float, bool]:
    """Smooth one box extent [m]. A measured extent replaces an assumed one outright and blends
    with a measured one; an assumed extent never overrides what the track knows."""
    if not new_measured:
        return (old, old_measured) if old_measured or old >= new else (new, False)
    if not old_measured:
        return new, True
    return old + alpha * (new - old), True


def _moved_in(
    now: FreeSpace, then: FreeSpace | None, x: float, y: float, radius: float, cfg: TrackerConfig
) -> bool:
    """Whether ``verify_min_returns`` of the present scan's returns within ``radius`` + 0.1 m of
    ``(x, y)`` [m] lie where the earlier scan (probe ``then``) saw free space. Needs probes
    that give returns and answer for many points (:class:`~twinnav.twin.freespace.
    FreeSpaceProbe`); other probes give no such evidence."""
    returns_near = getattr(now, "returns_near", None)
    seen = getattr(then, "seen", None)
    if returns_near is None or seen is None:
        return False
    qx, qy = returns_near(x, y, radius + 0.1)
    if len(qx) < cfg.verify_min_returns:
        return False
    moved = int(np.count_nonzero(seen(qx, qy) == FREE))
    return moved >= cfg.verify_min_returns and moved >= cfg.verify_min_share * len(qx)
