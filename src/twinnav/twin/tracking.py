"""Obstacle tracks across scans: identity, smoothed geometry and velocity for the virtual twin.

:class:`Tracker` takes the per-scan :class:`~twinnav.twin.perception.DetectedObstacle` lists and
keeps one track per physical obstacle:

* **association**: global nearest neighbour -- all track/detection pairs inside the gate, taken
  cheapest first; the gate is the innovation's 3-sigma radius (wide for young or coasting tracks,
  tight for settled ones), floored and capped;
* **motion**: a constant-velocity Kalman filter per track (x and y share one 2x2 covariance: they
  get the same measurements at the same times with the same noise), so a static obstacle's
  velocity estimate averages the centre noise away instead of differencing it. Centres that are
  biased by construction count for less: a detection of the other kind (a round obstacle fitted
  as a box) is a noisier measurement, a partly occluded one only keeps a confirmed track alive,
  and a track whose kind flips restarts its filter (a verified mover keeps its velocity) rather
  than read the model change as motion;
* **geometry**: exponentially smoothed; a box's yaw is aligned to the track's modulo the box
  symmetry (pi, and pi/2 with length and width swapped) before smoothing; a box axis the scan did
  not measure (a face seen alone) keeps the track's extent, and the detection's centre is moved
  back accordingly, so a box keeps its size and place when seen face-on;
* **life cycle**: a track is tentative until ``confirm_hits`` hits and dies at its first miss while
  tentative (a one-scan blip never lingers); a confirmed track coasts on its velocity and dies
  after ``max_misses`` scans or ``max_coast_time`` seconds without a detection;
* **free-space evidence**: a static object whose visible part slides as the robot drives (a wall
  end, a box seen from a new side, two clusters merged) has a fitted centre that moves, and the
  filter reads that as velocity. Given a probe of the scan
  (:func:`~twinnav.twin.freespace.free_space_probe`), a track that passes the kinematic tests
  is ``is_moving`` only while the lidar has lately (``verify_time``) seen empty the place it was
  at a moment ago, or seen empty a moment ago the place it is at now (a mover coming straight
  at the sensor hides its old place), or its returns now lie where a moment ago the lidar saw
  through: a real mover leaves and enters free space, a sliding centre stays on its object.
  Positions held only by occluded views or coasting are no evidence. Without a probe (never
  given one) the kinematic tests alone decide, as before.
"""

from __future__ import annotations

import math

import numpy as np

from twinnav.twin.freespace import FreeSpace
from twinnav.twin.perception import DetectedObstacle
from twinnav.twin.tracks import Track, TrackerConfig, TrackState

__all__ = ["Track", "Tracker", "TrackerConfig"]


class Tracker:
    """Multi-obstacle tracker over :class:`DetectedObstacle` lists; see the module docstring.

    Call :meth:`update` once per scan with that scan's detections and stamp [s], and the scan's
    free-space probe where there is one; it returns every live track (tentative ones included:
    check ``confirmed``), ordered by id. Never raises on non-finite detections or stamps (they
    are skipped or ignored).
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        self._tracks: list[TrackState] = []
        self._next_id = 0
        self._stamp = 0.0  # [s] latest valid stamp
        self._probed = False  # a free-space probe was given: motion must be verified
        self._probes: dict[float, FreeSpace] = {}  # [s] -> probe of that scan, history_time long

    def reset(self) -> None:
        """Forget all tracks (ids keep increasing)."""
        self._tracks = []
        self._probes = {}

    @property
    def tracks(self) -> list[Track]:
        """The live tracks as of the last update."""
        return [t.snapshot(self.config, self._stamp, self._probed) for t in self._tracks]

    def update(
        self,
        detections: list[DetectedObstacle],
        stamp: float,
        free_space: FreeSpace | None = None,
    ) -> list[Track]:
        """Advance every track to ``stamp`` [s] and fold in this scan's ``detections``.

        ``free_space`` is the probe of the same scan (:func:`~twinnav.twin.freespace.
        free_space_probe`, from the pose the scan was taken at). Once one has been given, a track
        is ``is_moving`` only if a probe within ``verify_time`` saw the place it left empty.
        """
        cfg = self.config
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            stamp = math.nan
        stamp = stamp if math.isfinite(stamp) else self._stamp
        self._stamp = max(self._stamp, stamp)
        if free_space is not None:
            self._probed = True
            self._remember_probe(free_space, stamp)
        dets = [d for d in detections if _finite(d)]
        accel_var = cfg.accel_sigma**2
        meas_var = cfg.measurement_sigma**2
        mismatch_var = meas_var * cfg.kind_mismatch_sigma_scale**2
        occluded_var = meas_var * cfg.occluded_sigma_scale**2
        for t in self._tracks:
            t.predict(stamp, accel_var)
            t.age += 1

        pairs = self._associate(dets, meas_var)
        matched_tracks = set()
        matched_dets = set()
        for ti, di in pairs:
            t, d = self._tracks[ti], dets[di]
            zx, zy = t.centre_for(d)
            kind = t.kind
            measured = not d.occluded or t.hits < cfg.confirm_hits  # the centre moved the track
            if d.occluded:
                if t.hits < cfg.confirm_hits:
                    t.correct(zx, zy, occluded_var)
            else:
                votes = t.kind_votes + _vote(d)
                t.kind_votes = max(-cfg.kind_memory, min(cfg.kind_memory, votes))
                if t.kind != kind:
                    # The centres so far belong to the other model (a box's centre sits behind
                    # its face, a circle's behind its arc): restart the position on this
                    # detection rather than read the jump between the two as velocity; the
                    # velocity of a verified mover stays (a walker fitted now as a box, now as
                    # a circle, must not stop being a mover at each flip).
                    t.restart(zx, zy, cfg, keep_velocity=t.moving(cfg, stamp, self._probed))
                else:
                    t.correct(zx, zy, meas_var if d.kind == kind else mismatch_var)
                t.update_geometry(d, cfg.geometry_alpha)
            t.hits += 1
            t.misses = 0
            t.last_seen = stamp
            if measured:
                t.remember(stamp, cfg.history_time)
            matched_tracks.add(ti)
            matched_dets.add(di)

        survivors = []
        for ti, t in enumerate(self._tracks):
            if ti not in matched_tracks:
                t.misses += 1
                tentative = t.hits < cfg.confirm_hits
                if (
                    tentative
                    or t.misses > cfg.max_misses
                    or stamp - t.last_seen > cfg.max_coast_time
                ):
                    continue
            if free_space is not None and t.kinematic_moving(cfg, verifiable=True):
                t.verify(free_space, stamp, self._probes, cfg)
            survivors.append(t)
        for di, d in enumerate(dets):
            if di not in matched_dets:
                survivors.append(TrackState(self._next_id, d, stamp, cfg))
                self._next_id += 1
        self._tracks = survivors
        return [t.snapshot(cfg, stamp, self._probed) for t in survivors]

    def _remember_probe(self, free_space: FreeSpace, stamp: float) -> None:
        """Keep the probe of the scan at ``stamp`` [s] for ``history_time``: the tracks' past
        positions are probed against the present scan, their present ones against these."""
        self._probes[stamp] = free_space
        horizon = stamp - self.config.history_time
        for old in [s for s in self._probes if s < horizon or s > stamp]:
            del self._probes[old]

    def _associate(self, dets: list[DetectedObstacle], meas_var: float) -> list[tuple[int, int]]:
        """Track/detection index pairs: gated pairs taken cheapest first, each index once."""
        if not self._tracks or not dets:
            return []
        cfg = self.config
        tracks = self._tracks
        tx = np.array([t.x for t in tracks])
        ty = np.array([t.y for t in tracks])
        # 3-sigma radius of the innovation (predicted position variance + measurement noise).
        gate = np.clip(
            3.0 * np.sqrt(np.array([t.p00 for t in tracks]) + meas_var), cfg.gate_min, cfg.gate_max
        )
        track_box = np.array([t.kind_votes > 0 for t in tracks])
        reach = np.array([t.circumradius() for t in tracks])
        dx = np.array([d.x for d in dets])
        dy = np.array([d.y for d in dets])
        det_box = np.array([d.kind == "box" for d in dets])
        det_occluded = np.array([d.occluded for d in dets])
        dist = np.hypot(tx[:, None] - dx, ty[:, None] - dy)
        cost = dist + cfg.kind_mismatch_cost * (track_box[:, None] != det_box)
        # A partly hidden obstacle's centre can be off by up to the obstacle's own size.
        gates = gate[:, None] + np.where(det_occluded, reach[:, None], 0.0)
        ti, di = np.nonzero(dist <= gates)
        pairs = []
        used_t: set[int] = set()
        used_d: set[int] = set()
        for idx in np.argsort(cost[ti, di], kind="stable").tolist():
            a, b = int(ti[idx]), int(di[idx])
            if a not in used_t and b not in used_d:
                used_t.add(a)
                used_d.add(b)
                pairs.append((a, b))
        return pairs


def _vote(det: DetectedObstacle) -> int:
    return 1 if det.kind == "box" else -1


def _finite(det: DetectedObstacle) -> bool:
    values = (det.x, det.y, det.radius, det.length, det.width, det.yaw)
    try:
        return all(math.isfinite(v) for v in values) and det.kind in ("circle", "box")
    except TypeError:
        return False
