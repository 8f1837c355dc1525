"""The reality gap between a true world and the twin: one implementation for the simulated robots.

Both simulated physical robots, :class:`~twinnav.robots.simulated.SimulatedRobot` (twinnav's own
simulator as the true world) and :class:`~twinnav.robots.irsim_robot.IrsimRobot` (IR-SIM's), are a
:class:`GapRobot`: it implements the :class:`~twinnav.robots.base.Robot` protocol over a true world
the backend supplies, with a :class:`~twinnav.robots.reality.RealityProfile` in between. The twin
gets only stamped scans and odometry and sends velocity commands, exactly as with the ROS 2 robot.

One control cycle, ``advance(dt)``, moves the simulated clock and runs the physics steps that fall
due (each ``config.dt``, 0.1 s by default, the task's control period). A physics step:

1. the drive train (:class:`DriveTrain`), on an inner 100 Hz grid (``ACTUATOR_DT``): delivers the
   commands whose ``command_latency`` has passed (a FIFO of stamped commands), applies the 0.5 s
   watchdog, and moves the wheels' velocity towards the command with the first-order lag, then the
   acceleration limit;
2. the body: the wheels' mean velocity over the step loses the slip (``linear_slip``,
   ``yaw_slip``) and gets multiplicative traction noise; the backend moves its true world with it
   (the true world clips to the Husky's limits);
3. odometry integrates the WHEELS' velocity (what the encoders see) with the true world's own
   integrator, plus a random walk and a heading bias per metre of wheel travel, so odometry drifts
   from the true pose; with the ``ideal`` profile it equals the true pose;
4. odometry at ``odom_rate`` and, at ``scan_rate``, a scan of the true world's ranges (taken at the
   true pose) corrupted by :func:`corrupt_ranges` (range noise, dropouts ``nan`` invalid and
   ``inf`` lost, spurious short returns, ``inf`` for "no return" as a real driver reports it); a
   scan reaches ``latest_scan()`` after ``scan_latency``.

Sensors are sampled at physics-step ends, so a rate above the physics rate publishes once a step.
Every noise draw comes from ``rng``, in the same order on every backend: per step five normals
(traction v, omega; odometry x, y, yaw), then, when a scan is due, the lidar's three per beam.

``stop()`` is an e-stop: it bypasses latency, lag and ramp and the wheels stand still from the next
physics step (optimistic: a real Husky rolls a few centimetres). After a collision the robot stops
for good and ignores commands (a real one would have hit something).

A backend subclasses :class:`GapRobot` and supplies its true world: ``_build_world()`` (build it
from ``scenario``, ``layout``, ``world_seed`` and ``config``; return the true start pose),
``_step_world(v, omega)`` (one physics step at the body's twist; update its ground truth; return
whether the robot collided), ``_true_ranges()`` (the lidar's true ranges now), the odometry
integrator ``_kinematics`` with its angle wrap ``_wrap_yaw``, and ``truth()`` and ``goal``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.reality import RealityProfile, load_profile
from twinnav.sim.layout import Layout, sample_layout
from twinnav.sim.scenario import Scenario
from twinnav.sim.worlds import load_scenario

HUSKY_V_MAX = 1.0  # [m/s] Clearpath A200 controller linear.x.max_velocity
HUSKY_V_REVERSE = -1.0  # [m/s] linear.x.min_velocity: the controller reverses at full speed
HUSKY_OMEGA_MAX = 1.0  # [rad/s] angular.z.max_velocity
CMD_TIMEOUT = 0.5  # [s] Clearpath A200 cmd_vel_timeout: no command for this long -> zero
# [m] wheel separation 0.555 m x the skid-steer multiplier 1.875 Clearpath's controller uses: the
# track the encoders see; half of it is each side's wheel travel per radian turned.
HUSKY_EFFECTIVE_TRACK = 0.555 * 1.875
ACTUATOR_DT = 0.01  # [s] inner grid of latency, watchdog and motor dynamics (an MCU's 100 Hz)
RANGE_MIN = 0.05  # [m] shortest range reported (Scan's default; the UST-10LX's is 0.06 m)
TIME_EPS = 1e-9  # [s] slack on clock comparisons: sums of 0.1 s steps are not exact

Pose = tuple[float, float, float]  # x [m], y [m], yaw [rad]


class GapRobot:
    """A Husky in a true world, seen and driven through the reality gap of ``profile``.

    Parameters
    ----------
    scenario
        The true world (a :class:`Scenario` or a scenario name/path).
    profile
        A :class:`RealityProfile`, or a profile name/path for :func:`load_profile`.
    seed
        Seeds the layout (when none is given), the true world's generator (``world_seed``: the
        wanderers) and every noise draw (``rng``); numpy's global generator is never touched.
    config
        The task's settings: ``dt`` (physics step), the lidar, ``collision_distance`` and
        ``goal_radius``. The true world uses them with the Husky's own velocity limits
        (``world_config``), never its drive train: the profile's is the one that applies.
    layout
        The episode's world; drawn from the scenario with ``seed`` when omitted.
    cmd_timeout
        Watchdog [s]: with no command delivered for this long the robot commands zero itself.
    """

    # The true world's odometry integrator, (x, y, yaw, v, omega, dt) -> pose, and its angle wrap.
    _kinematics: Callable[[float, float, float, float, float, float], Pose]
    _wrap_yaw: Callable[[float], float]

    def __init__(
        self,
        scenario: Scenario | str | Path,
        profile: RealityProfile | str | Path = "default",
        seed: int = 0,
        config: NavConfig | None = None,
        layout: Layout | None = None,
        cmd_timeout: float = CMD_TIMEOUT,
    ):
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        if not isinstance(profile, RealityProfile):
            profile = load_profile(profile)
        if not cmd_timeout > 0:
            raise ValueError(f"cmd_timeout must be positive, got {cmd_timeout}")
        self.scenario = scenario
        self.profile = profile
        self.config = config or NavConfig()
        # the profile's drive train moves the wheels; the true world's body follows them at once
        # (a model trained on a drive train must not have its wheels lag twice)
        self.world_config = replace(
            self.config.with_drive_train("none"),
            v_min=HUSKY_V_REVERSE, v_max=HUSKY_V_MAX, omega_max=HUSKY_OMEGA_MAX,
        )  # fmt: skip
        self.cmd_timeout = float(cmd_timeout)

        # Seeding: one SeedSequence, one stream per use, so that e.g. giving a layout does not
        # shift the noise; both backends draw the same layout for a seed.
        s_layout, s_world, s_noise = np.random.SeedSequence(seed).spawn(3)
        self.layout = layout or sample_layout(scenario, np.random.default_rng(s_layout))
        self.world_seed = int(s_world.generate_state(1, np.uint64)[0])  # the true world's rng
        self.rng = np.random.default_rng(s_noise)

        # Time: the clock, and the physics steps run so far (physics time = steps * h).
        self.h = self.world_config.dt  # [s] physics step
        self._t = 0.0  # [s]
        self._steps = 0
        self._collided = False  # sticky: stops the robot for good

        self._drive = DriveTrain(profile, self.h, self.cmd_timeout)

        # Sensors.
        self._angles = self.config.beam_angles()
        self._angles.flags.writeable = False
        self._scan_period = 0.0 if math.isinf(profile.scan_rate) else 1.0 / profile.scan_rate
        self._odom_period = 0.0 if math.isinf(profile.odom_rate) else 1.0 / profile.odom_rate
        self._next_scan = 0.0  # [s] next capture due
        self._next_odom = 0.0  # [s]
        self._scans_in_flight: deque[tuple[float, Scan]] = deque()  # (arrival [s], scan)
        self._scan: Scan | None = None
        self._odom: Odometry | None = None

        # Odometry: the encoders' integrated pose, in the odom frame (= world frame at start).
        self._odom_pose = [float(a) for a in self._build_world()]

        self._publish(0.0)
        self._deliver_scans()

    # -- what a backend supplies -----------------------------------------------------------------

    def _build_world(self) -> Pose:
        """Build the true world and its ground truth; the robot's true start pose."""
        raise NotImplementedError

    def _step_world(self, v: float, omega: float) -> bool:
        """One physics step of the true world at body twist (v [m/s], omega [rad/s]); collided?"""
        raise NotImplementedError

    def _true_ranges(self) -> np.ndarray:
        """The true world's lidar ranges [m] now, at the true pose (``lidar_range`` for a miss)."""
        raise NotImplementedError

    # -- the Robot protocol ----------------------------------------------------------------------

    def now(self) -> float:
        """The simulated clock [s]; every stamp uses it."""
        return self._t

    def latest_scan(self) -> Scan | None:
        """The newest scan that has arrived (``None`` until the first one has)."""
        return self._scan

    def latest_odometry(self) -> Odometry | None:
        """The newest odometry (the encoders' pose: it drifts from the true one)."""
        return self._odom

    def send_velocity(self, v: float, omega: float) -> None:
        """Command (v [m/s], omega [rad/s]), clamped to the Husky's limits; arrives after latency.

        Ignored once the robot has collided.
        """
        v, omega = float(v), float(omega)
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"send_velocity needs finite numbers, got ({v}, {omega})")
        if self._collided:
            return
        v = min(max(v, HUSKY_V_REVERSE), HUSKY_V_MAX)
        omega = min(max(omega, -HUSKY_OMEGA_MAX), HUSKY_OMEGA_MAX)
        self._drive.send(self._t + self.profile.command_latency, v, omega)

    def stop(self) -> None:
        """E-stop: zero at once, bypassing latency, lag and ramp; commands in flight are dropped."""
        self._drive.halt(self._t)

    def drive_train(self) -> dict:
        """The profile's drive train in :class:`~twinnav.envs.config.NavConfig`'s fields (for a
        twin that mirrors this robot's wheels): lag, ramps (None: none) and command latency,
        the latter at most 0.9 of a step (NavCore models a latency under one step)."""
        p = self.profile

        def ramp(a: float) -> float | None:
            return None if math.isinf(a) else float(a)

        return {
            "actuator_tau": float(p.actuator_tau),
            "max_linear_accel": ramp(p.max_linear_accel),
            "max_angular_accel": ramp(p.max_angular_accel),
            "command_latency": min(float(p.command_latency), 0.9 * self.config.dt),
        }

    @property
    def watchdog_trips(self) -> int:
        """How often the watchdog zeroed a stale command."""
        return self._drive.watchdog_trips

    # -- simulation ------------------------------------------------------------------------------

    def advance(self, dt: float | None = None) -> None:
        """Move the clock by ``dt`` [s] (default ``config.dt``) and run the physics that falls due.

        Physics runs in whole steps of ``config.dt``; a shorter ``dt`` accumulates until a step is
        due (the clock may lead the physics by less than one step).
        """
        dt = self.h if dt is None else float(dt)
        if not dt > 0:
            raise ValueError(f"advance needs dt > 0, got {dt}")
        t = self._t + dt
        k = round(t / self.h)
        if abs(t - k * self.h) < TIME_EPS:
            t = k * self.h  # keep stamps on the step grid despite float sums
        self._t = t
        while (self._steps + 1) * self.h <= self._t + TIME_EPS:
            self._physics_step()
        self._deliver_scans()

    def _physics_step(self) -> None:
        p = self.profile
        h = self.h
        v_wheel, w_wheel = self._drive.run_step(self._steps * h, stopped=self._collided)

        # The body: slip and traction noise on the wheels' velocity, moved by the true world.
        n = self.rng.standard_normal(5)
        v_body = v_wheel * (1.0 - p.linear_slip) * (1.0 + p.velocity_noise * n[0])
        w_body = w_wheel * (1.0 - p.yaw_slip) * (1.0 + p.yaw_rate_noise * n[1])
        hit = self._step_world(v_body, w_body)
        self._steps += 1
        if hit and not self._collided:
            self._collided = True
            self._drive.halt(self._t)

        # Odometry: the encoders' velocity integrated, plus drift per metre of wheel travel.
        x, y, yaw = self._kinematics(*self._odom_pose, v_wheel, w_wheel, h)
        travel = (abs(v_wheel) + 0.5 * HUSKY_EFFECTIVE_TRACK * abs(w_wheel)) * h  # [m]
        root = math.sqrt(travel)
        x += p.odom_xy_noise * root * n[2]
        y += p.odom_xy_noise * root * n[3]
        yaw = self._wrap_yaw(yaw + p.odom_yaw_noise * root * n[4] + p.odom_yaw_bias * travel)
        self._odom_pose = [float(x), float(y), float(yaw)]

        self._publish(self._steps * h)

    # -- sensors ---------------------------------------------------------------------------------

    def _publish(self, t: float) -> None:
        """Odometry and a scan captured at time t, where due."""
        if t >= self._next_odom - TIME_EPS:
            x, y, yaw = self._odom_pose
            v, w = self._drive.wheels
            self._odom = Odometry(t, x, y, yaw, v, w)
            self._next_odom = _next_tick(self._next_odom, self._odom_period, t)
        if t >= self._next_scan - TIME_EPS:
            rmax = self.config.lidar_range
            ranges = corrupt_ranges(self._true_ranges(), self.profile, rmax, self.rng)
            scan = Scan(t, self._angles, ranges, RANGE_MIN, rmax)
            self._scans_in_flight.append((t + self.profile.scan_latency, scan))
            self._next_scan = _next_tick(self._next_scan, self._scan_period, t)

    def _deliver_scans(self) -> None:
        while self._scans_in_flight and self._scans_in_flight[0][0] <= self._t + TIME_EPS:
            self._scan = self._scans_in_flight.popleft()[1]


class DriveTrain:
    """Latency FIFO, watchdog, first-order lag and acceleration ramp on a 100 Hz inner grid.

    ``h`` [s] is the physics step the inner grid divides; ``cmd_timeout`` [s] the watchdog's.
    """

    def __init__(self, profile: RealityProfile, h: float, cmd_timeout: float):
        self.n_inner = max(1, round(h / ACTUATOR_DT))
        self.inner_dt = h / self.n_inner  # [s]
        tau = profile.actuator_tau
        self.lag_alpha = 1.0 if tau == 0 else -math.expm1(-self.inner_dt / tau)
        self.dv_max = profile.max_linear_accel * self.inner_dt  # [m/s] per inner step
        self.dw_max = profile.max_angular_accel * self.inner_dt  # [rad/s] per inner step
        self.cmd_timeout = cmd_timeout  # [s]
        self.in_flight: deque[tuple[float, float, float]] = deque()  # (delivery [s], v, omega)
        self.cmd = (0.0, 0.0)  # [m/s, rad/s] the command the controller tracks
        self.cmd_at = 0.0  # [s] when it was delivered (the watchdog's reference)
        self.wheels = (0.0, 0.0)  # [m/s, rad/s] the wheels' (encoders') velocity
        self.watchdog_trips = 0

    def send(self, delivery: float, v: float, omega: float) -> None:
        """Queue the command (v [m/s], omega [rad/s]) to take effect at ``delivery`` [s]."""
        self.in_flight.append((delivery, v, omega))

    def halt(self, t: float) -> None:
        """Zero at once (at t [s]): commands in flight dropped, the wheels standing still."""
        self.in_flight.clear()
        self.cmd, self.cmd_at = (0.0, 0.0), t
        self.wheels = (0.0, 0.0)

    def run_step(self, t0: float, stopped: bool) -> tuple[float, float]:
        """Run the inner grid of the step starting at t0 [s]; the wheels' mean (v, omega).

        ``stopped`` (after a collision) drives the wheels towards zero whatever the command.
        """
        v_wheel, w_wheel = self.wheels
        sum_v = sum_w = 0.0
        first = None
        constant = True
        for j in range(self.n_inner):
            tj = t0 + j * self.inner_dt
            while self.in_flight and self.in_flight[0][0] <= tj + TIME_EPS:
                delivered, v, w = self.in_flight.popleft()
                self.cmd, self.cmd_at = (v, w), delivered
            if self.cmd != (0.0, 0.0) and tj - self.cmd_at >= self.cmd_timeout - TIME_EPS:
                self.cmd = (0.0, 0.0)
                self.watchdog_trips += 1
            v_cmd, w_cmd = (0.0, 0.0) if stopped else self.cmd
            v_wheel = _toward(v_wheel, v_cmd, self.lag_alpha, self.dv_max)
            w_wheel = _toward(w_wheel, w_cmd, self.lag_alpha, self.dw_max)
            now = (v_wheel, w_wheel)
            if first is None:
                first = now
            elif now != first:
                constant = False
            sum_v += v_wheel
            sum_w += w_wheel
        self.wheels = (v_wheel, w_wheel)
        if constant:
            return first  # exact: the mean of equal floats, without the sum's rounding
        return sum_v / self.n_inner, sum_w / self.n_inner


def corrupt_ranges(
    true_ranges: np.ndarray, p: RealityProfile, rmax: float, rng: np.random.Generator
) -> np.ndarray:
    """What the lidar reports for the true ranges [m]: noise, dropouts, spurious returns.

    One uniform draw u per beam picks its fate: u < dropout_prob * nan_fraction -> nan,
    u < dropout_prob -> inf (for beams that had a return), u < dropout_prob + spurious_prob
    -> a uniform range between RANGE_MIN and the true range. "No return" (a range of ``rmax``)
    reads ``inf`` when the profile's driver says so, else ``rmax``. Read-only result.
    """
    b = true_ranges.shape[0]
    noise = rng.standard_normal(b)
    u = rng.random(b)
    spur_at = rng.random(b)
    r = np.array(true_ranges, dtype=np.float64)
    no_return = r >= rmax
    out = np.maximum(r + p.range_noise * noise, RANGE_MIN) if p.range_noise > 0 else r.copy()
    spurious = (u >= p.dropout_prob) & (u < p.dropout_prob + p.spurious_prob)
    blank = math.inf if p.max_range_as_inf else rmax
    out[(no_return | (out >= rmax)) & ~spurious] = blank
    near = np.minimum(r, rmax)
    out[spurious] = (RANGE_MIN + spur_at * np.maximum(near - RANGE_MIN, 0.0))[spurious]
    dropped = (u < p.dropout_prob) & ~no_return
    out[dropped] = np.where(u[dropped] < p.dropout_prob * p.dropout_nan_fraction, np.nan, np.inf)
    out.flags.writeable = False
    return out


def _toward(current: float, target: float, alpha: float, max_step: float) -> float:
    """One inner step of the wheels: first-order lag (alpha = 1 - exp(-dt/tau)), then the ramp."""
    nxt = target if alpha == 1.0 else current + alpha * (target - current)
    if nxt - current > max_step:
        return current + max_step
    if current - nxt > max_step:
        return current - max_step
    return nxt


def _next_tick(due: float, period: float, t: float) -> float:
    """The next publication time after a publication at t (period 0: every physics step)."""
    if period == 0.0:
        return t
    due += period
    while due <= t + TIME_EPS:
        due += period
    return due
