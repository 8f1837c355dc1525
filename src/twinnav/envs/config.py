"""Robot, sensor, observation and reward settings of the navigation task (SI units, radians)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

# The physical Husky A200's drive train (docs/REALITY.md, the ``default`` profile): Clearpath's
# ROS 2 control.yaml ramps (1 m/s^2, 1 rad/s^2), a 0.1 s wheel lag, 0.05 s of command latency.
HUSKY_DRIVE_TRAIN = {
    "actuator_tau": 0.1,
    "max_linear_accel": 1.0,
    "max_angular_accel": 1.0,
    "command_latency": 0.05,
}
# What the twin's robot model may be: the physical robot's own (as it reports it, else the
# Husky's), the policy's training assumption, the Husky's, or none
DRIVE_TRAINS = ("auto", "robot", "model", "husky", "none")


@dataclass(frozen=True)
class NavConfig:
    """The task as the paper and the TD3 baseline it builds on define it, for a Husky A200."""

    dt: float = 0.1  # [s] control step
    v_max: float = 1.0  # [m/s] Husky A200 top speed
    v_min: float = -0.5  # [m/s] reverse limit: the paper's teleop keys reverse at 0.5 m/s
    omega_max: float = 1.0  # [rad/s] Husky A200 yaw-rate limit
    lidar_fov: float = 2 * math.pi  # [rad] field of view, centred on the heading
    lidar_beams: int = 180
    lidar_range: float = 10.0  # [m] a return beyond this reads the range
    n_sectors: int = 20  # observation sectors (the baseline's 20)
    sector_fov: float = math.pi  # [rad] the sectors cover the front half-plane
    collision_distance: float = 0.7  # [m] the paper's Husky minimum collision distance
    goal_radius: float = 0.5  # [m] "reached": a Husky's half length
    goal_reward: float = 100.0
    collision_reward: float = -100.0
    shaping_distance: float = 1.0  # [m] r3(x) = shaping_distance - x below it (baseline: 1 m)
    distance_scale: float = 10.0  # [m] goal distance is divided by this in the observation
    progress_reward: float = 0.0  # [1/m] optional potential-based term k (d_before - d_after)
    speed_reward: float = 0.5  # [s/m] the baseline's v/2 term
    time_penalty: float = 0.0  # optional cost of every step that neither collides nor arrives
    smoothness_penalty: float = 0.0  # optional cost k * |a_t - a_(t-1)|^2 (action units)
    max_steps: int | None = None  # episode limit; None: the scenario's max_steps (500)
    # The drive train (docs/REALITY.md: what the physical Husky's wheels do with a command). The
    # paper's robot, the default, follows each command at once. With these set, the wheels
    # track the command through a first-order lag (``actuator_tau`` [s]) and acceleration ramps
    # ([m/s^2], [rad/s^2]; None: no ramp), ``command_latency`` [s] (< dt) after it was sent.
    actuator_tau: float = 0.0
    max_linear_accel: float | None = None
    max_angular_accel: float | None = None
    command_latency: float = 0.0

    def __post_init__(self):
        if not (self.v_min < 0 < self.v_max and self.omega_max > 0 and self.dt > 0):
            raise ValueError("NavConfig needs v_min < 0 < v_max, omega_max > 0 and dt > 0")
        if self.lidar_beams < 1 or self.lidar_range <= 0 or not 0 < self.lidar_fov <= 2 * math.pi:
            raise ValueError("NavConfig: lidar needs beams >= 1, range > 0, 0 < fov <= 2 pi")
        ramps = (self.max_linear_accel, self.max_angular_accel)
        if not (math.isfinite(self.actuator_tau) and self.actuator_tau >= 0
                and all(r is None or (math.isfinite(r) and r > 0) for r in ramps)
                and 0 <= self.command_latency < self.dt):  # fmt: skip
            raise ValueError(
                "NavConfig: actuator_tau >= 0, accelerations > 0 (or null: no ramp) and "
                "0 <= command_latency < dt"
            )

    @property
    def has_drive_train(self) -> bool:
        """Whether the wheels lag the command (else the paper's robot: they follow at once)."""
        return bool(self.actuator_tau > 0 or self.max_linear_accel is not None
                    or self.max_angular_accel is not None or self.command_latency > 0)  # fmt: skip

    @property
    def obs_dim(self) -> int:
        return self.n_sectors + 4

    def beam_angles(self) -> np.ndarray:
        """Beam directions [rad] in the robot frame, ROS LaserScan style (angle_min upwards).

        A full circle spaces B beams 2 pi / B apart from -pi; a narrower field of view puts the
        first and last beams on its edges.
        """
        b = self.lidar_beams
        if self.lidar_fov >= 2 * math.pi - 1e-9:
            return -math.pi + np.arange(b) * (2 * math.pi / b)
        if b == 1:
            return np.zeros(1)
        return -self.lidar_fov / 2 + np.arange(b) * (self.lidar_fov / (b - 1))

    def sector_of_beam(self, angles: np.ndarray | None = None) -> np.ndarray:
        """Observation sector of each beam, -1 for beams outside the sectors' field of view."""
        a = self.beam_angles() if angles is None else np.asarray(angles)
        width = self.sector_fov / self.n_sectors
        s = np.floor((a + self.sector_fov / 2) / width).astype(np.int64)
        # A beam exactly on the right edge belongs to the last sector.
        s[np.isclose(a, self.sector_fov / 2)] = self.n_sectors - 1
        s[(s < 0) | (s >= self.n_sectors)] = -1
        return s

    # Action mapping -------------------------------------------------------------------------
    # a in [-1, 1]^2 -> v linear from v_min (a0 = -1) to v_max (a0 = +1); omega = a1 * omega_max.
    # With the defaults a0 = -1/3 is standing still, so a tanh output of 0 drives forward at
    # 0.25 m/s (the baseline's forward bias) and the keys' -0.5 m/s are exactly representable.

    def action_to_twist(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        v = self.v_min + (a[..., 0] + 1.0) * 0.5 * (self.v_max - self.v_min)
        return v, a[..., 1] * self.omega_max

    def twist_to_action(self, v, omega) -> np.ndarray:
        v = np.clip(np.asarray(v, dtype=np.float64), self.v_min, self.v_max)
        om = np.clip(np.asarray(omega, dtype=np.float64), -self.omega_max, self.omega_max)
        a0 = 2.0 * (v - self.v_min) / (self.v_max - self.v_min) - 1.0
        return np.stack([a0, om / self.omega_max], axis=-1).astype(np.float32)

    def with_drive_train(self, which: str, robots: dict | None = None) -> NavConfig:
        """This config with the drive train ``which`` (DRIVE_TRAINS): ``robot`` the physical
        robot's, ``robots`` (its ``actuator_*`` and ``command_latency`` fields; None: the robot
        does not say, the Husky A200's), ``model`` keeps its own, ``husky`` the Husky A200's,
        ``none`` wheels that follow the command at once."""
        if which in ("model", "auto"):  # "auto" is resolved by the twin (TwinSettings)
            return self
        if which == "robot" and robots is not None:
            return replace(self, **robots)
        if which in ("husky", "robot"):
            return replace(self, **HUSKY_DRIVE_TRAIN)
        if which == "none":
            return replace(self, actuator_tau=0.0, max_linear_accel=None,
                           max_angular_accel=None, command_latency=0.0)  # fmt: skip
        raise ValueError(f"drive train must be one of {DRIVE_TRAINS}, got {which!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> NavConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"NavConfig: unknown keys {sorted(unknown)}")
        return cls(**d)
