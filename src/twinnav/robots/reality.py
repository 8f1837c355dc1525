"""The reality gap: how a physical Husky A200 with a 2D lidar differs from the simulator.

A :class:`RealityProfile` lists every effect the simulated physical robot
(:class:`twinnav.robots.simulated.SimulatedRobot`) adds on top of the exact simulator: actuator lag
and acceleration limits, command latency, traction noise, wheel slip, odometry drift, lidar noise,
dropouts and spurious returns, sensor rates and scan latency. ``docs/REALITY.md`` gives the numbers
of the three named profiles and the reasoning behind each.

Named profiles: ``ideal`` (no gap: the robot is the simulator), ``default`` (a Husky A200 on an
indoor floor with a Hokuyo UST-10LX / SICK LMS1xx class lidar) and ``harsh`` (2-3x the default gap).
They ship as Python constants (:data:`PROFILES`) and as YAML files in ``twinnav/reality/``; a test
keeps the two equal.

A profile file is a flat YAML mapping with the field names below. Every key is optional: a file
starts from the profile named by its ``base`` key (``default`` when absent) and overrides the keys
it gives, so ``{base: ideal, range_noise: 0.05}`` is "the simulator plus lidar noise".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from twinnav.errors import RealityError
from twinnav.yamlfiles import parse_yaml, read_named_yaml


@dataclass(frozen=True)
class RealityProfile:
    """The physical robot's departures from the simulator (SI units; 0 turns an effect off).

    Noise that is drawn "per step" is drawn once per physics step of the simulated robot (its
    ``config.dt``, 0.1 s by default).
    """

    # Drive train -----------------------------------------------------------------------------
    actuator_tau: float = 0.0  # [s] first-order lag of the wheels' velocity: motor + speed PID
    max_linear_accel: float = math.inf  # [m/s^2] controller ramp limit on the forward speed
    max_angular_accel: float = math.inf  # [rad/s^2] controller ramp limit on the yaw rate
    command_latency: float = 0.0  # [s] cmd_vel transport: Wi-Fi, DDS, serial to the MCU
    velocity_noise: float = 0.0  # [1] std of the multiplicative traction noise on v, per step
    yaw_rate_noise: float = 0.0  # [1] std of the multiplicative noise on the yaw rate, per step
    linear_slip: float = 0.0  # [1] fraction of the wheels' speed lost to slip (encoders over-read)
    yaw_slip: float = 0.0  # [1] fraction of the yaw rate lost: a skid-steer turns less than told
    # Odometry (wheel encoders) -----------------------------------------------------------------
    odom_xy_noise: float = 0.0  # [m/sqrt(m)] random walk of the odometry position per wheel travel
    odom_yaw_noise: float = 0.0  # [rad/sqrt(m)] random walk of the odometry heading
    odom_yaw_bias: float = 0.0  # [rad/m] heading drift per metre of wheel travel (signed)
    # Lidar -------------------------------------------------------------------------------------
    range_noise: float = 0.0  # [m] std of the Gaussian range noise of a beam
    dropout_prob: float = 0.0  # [1] a beam that had a return loses it (dark, glossy, glass)
    dropout_nan_fraction: float = 0.0  # [1] of the dropouts, the share flagged invalid (nan)
    spurious_prob: float = 0.0  # [1] a beam reads a random range short of the true one (dust)
    max_range_as_inf: bool = False  # a driver reports "no return" as inf, not as range_max
    # Rates and delays --------------------------------------------------------------------------
    scan_rate: float = math.inf  # [Hz] scans published (inf: every physics step)
    odom_rate: float = math.inf  # [Hz] odometry published (inf: every physics step)
    scan_latency: float = 0.0  # [s] capture to arrival; scans age in whole physics steps (ceil)

    def __post_init__(self):
        _check({f.name: getattr(self, f.name) for f in fields(self)}, "RealityProfile")

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# Validation rules, by field: what a value may be.
_FIELDS = {f.name: f for f in fields(RealityProfile)}
_BOOLS = {"max_range_as_inf"}
_MAY_BE_INF = {"max_linear_accel", "max_angular_accel", "scan_rate", "odom_rate"}
_POSITIVE = {"max_linear_accel", "max_angular_accel", "scan_rate", "odom_rate"}
_SIGNED = {"odom_yaw_bias"}
_PROBABILITIES = {"dropout_prob", "dropout_nan_fraction", "spurious_prob"}
_FRACTIONS_BELOW_ONE = {"linear_slip", "yaw_slip"}  # slip 1 would mean the robot cannot move
# Upper bounds of a physical robot's gap (docs/REALITY.md): past them the simulated robot is no
# robot at all (it never obeys within a mission, or its noise is larger than the signal).
_MAXIMA = {
    "actuator_tau": 5.0, "command_latency": 5.0, "scan_latency": 5.0,  # [s]
    "velocity_noise": 1.0, "yaw_rate_noise": 1.0,  # [1] 100 % of the command
    "odom_xy_noise": 1.0, "odom_yaw_noise": 1.0, "odom_yaw_bias": 1.0,  # per metre of travel
    "range_noise": 1.0,  # [m]
}  # fmt: skip
_MIN_RATE = 0.1  # [Hz] scans and odometry at least every 10 s


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"


def _check_value(key: str, value: Any, source: str) -> Any:
    """The value of field ``key`` as the profile stores it, or :class:`RealityError`."""
    if key in _BOOLS:
        if not isinstance(value, bool):
            raise RealityError(source, key, f"expected true or false, got {_kind(value)}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RealityError(source, key, f"expected a number, got {_kind(value)}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and (key not in _MAY_BE_INF or v < 0)):
        raise RealityError(source, key, f"must be finite, got {v}")
    if key in _MAXIMA and abs(v) > _MAXIMA[key]:
        raise RealityError(source, key, f"must be at most {_MAXIMA[key]:g} in size, got {v:g}")
    if key in {"scan_rate", "odom_rate"} and v < _MIN_RATE:
        raise RealityError(source, key, f"must be at least {_MIN_RATE:g} Hz, got {v:g}")
    if key in _SIGNED:
        return v
    if v < 0:
        raise RealityError(source, key, f"must not be negative, got {v:g}")
    if key in _POSITIVE and v == 0:
        raise RealityError(source, key, "must be positive (use .inf for no limit), got 0")
    if key in _PROBABILITIES and v > 1:
        raise RealityError(source, key, f"must be a probability in [0, 1], got {v:g}")
    if key in _FRACTIONS_BELOW_ONE and v >= 1:
        raise RealityError(source, key, f"must be a fraction in [0, 1), got {v:g}")
    return v


def _check(values: dict[str, Any], source: str) -> dict[str, Any]:
    """Every value checked (raises :class:`RealityError` naming ``source`` and the key)."""
    out = {k: _check_value(k, v, source) for k, v in values.items()}
    if out.get("dropout_prob", 0.0) + out.get("spurious_prob", 0.0) > 1.0:
        raise RealityError(
            source, "spurious_prob", "dropout_prob + spurious_prob must not exceed 1"
        )
    return out


# --------------------------------------------------------------------------------------------
# The named profiles (docs/REALITY.md says why each number)

IDEAL = RealityProfile()

DEFAULT = RealityProfile(
    actuator_tau=0.1,
    max_linear_accel=1.0,  # Clearpath A200 ROS 2 control.yaml: linear.x.max_acceleration
    max_angular_accel=1.0,  # same file: angular.z.max_acceleration
    command_latency=0.05,
    velocity_noise=0.03,
    yaw_rate_noise=0.05,
    linear_slip=0.03,
    yaw_slip=0.02,
    odom_xy_noise=0.01,
    odom_yaw_noise=0.01,
    odom_yaw_bias=0.003,
    range_noise=0.02,
    dropout_prob=0.01,
    dropout_nan_fraction=0.5,
    spurious_prob=0.005,
    max_range_as_inf=True,
    scan_rate=10.0,
    odom_rate=50.0,  # A200 diff-drive controller publish_rate
    scan_latency=0.03,
)

HARSH = RealityProfile(
    actuator_tau=0.25,
    max_linear_accel=0.4,
    max_angular_accel=0.4,
    command_latency=0.15,
    velocity_noise=0.08,
    yaw_rate_noise=0.12,
    linear_slip=0.08,
    yaw_slip=0.05,
    odom_xy_noise=0.03,
    odom_yaw_noise=0.03,
    odom_yaw_bias=0.008,
    range_noise=0.05,
    dropout_prob=0.03,
    dropout_nan_fraction=0.5,
    spurious_prob=0.015,
    max_range_as_inf=True,
    scan_rate=10.0,
    odom_rate=10.0,
    scan_latency=0.15,
)

PROFILES: dict[str, RealityProfile] = {"ideal": IDEAL, "default": DEFAULT, "harsh": HARSH}


# --------------------------------------------------------------------------------------------
# Loading


def builtin_names() -> list[str]:
    """Names of the profiles shipped with twinnav."""
    return sorted(PROFILES)


def load_profile(name_or_path: str | Path) -> RealityProfile:
    """A built-in profile by name (``ideal``, ``default``, ``harsh``) or a YAML file by path.

    The built-ins are read from their YAML files. Raises :class:`RealityError` (a ``ValueError``)
    naming the file, the key and the problem.
    """
    data, source = read_named_yaml(name_or_path, "reality", PROFILES, "profile", RealityError)
    return parse_profile(data, source)


def parse_profile_text(text: str, source: str = "<memory>") -> RealityProfile:
    """The profile a YAML text describes (see the module docstring for the shape)."""
    return parse_profile(parse_yaml(text, source, RealityError), source)


def parse_profile(data: Any, source: str = "<memory>") -> RealityProfile:
    """The profile a parsed mapping describes (unknown keys, types and ranges are checked)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise RealityError(source, "", f"expected a mapping of profile fields, got {_kind(data)}")
    data = dict(data)
    base_name = data.pop("base", "default")
    if not isinstance(base_name, str) or base_name not in PROFILES:
        raise RealityError(
            source, "base", f"expected one of {', '.join(PROFILES)}, got {_kind(base_name)}"
        )
    for k in data:
        if not isinstance(k, str) or k not in _FIELDS:
            allowed = ", ".join(["base", *_FIELDS])
            raise RealityError(source, str(k), f"unknown key (allowed: {allowed})")
    merged = {**PROFILES[base_name].to_dict(), **data}
    return RealityProfile(**_check(merged, source))
