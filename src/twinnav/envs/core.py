"""The navigation task over N worlds at once: actions in, observations and rewards out.

:class:`NavCore` is the one implementation of the task's dynamics. The Gymnasium single env wraps it
with N = 1, the vector env with N > 1, and the twin drives it directly; so they cannot drift apart.
"""

from __future__ import annotations

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.sim import kernels
from twinnav.sim.layout import Layout, sample_layout
from twinnav.sim.scenario import Scenario
from twinnav.sim.world import WANDER_ACCEL, WorldBatch, capacity_for


class NavCore:
    """N episodes of goal-reaching with lidar obstacle avoidance, stepped together.

    ``threads=True`` runs the worlds on numba's thread pool (worth it only on idle cores).
    """

    def __init__(
        self, scenarios: Scenario | list[Scenario], n: int = 1, config=None, threads: bool = False
    ):
        cfg = config or NavConfig()
        self.config = cfg
        scs = [scenarios] * n if isinstance(scenarios, Scenario) else list(scenarios)
        if len(scs) != n:
            raise ValueError(f"got {len(scs)} scenarios for {n} worlds")
        self.n = n
        self.scenarios = scs
        self.world = WorldBatch(n, capacity_for(scs))
        self.rel_angles = cfg.beam_angles()
        self.sector_of_beam = cfg.sector_of_beam(self.rel_angles)
        self.poses = np.zeros((n, 3))
        self.goals = np.zeros((n, 2))
        self.prev_action = np.zeros((n, 2))
        self.steps = np.zeros(n, np.int64)
        self.max_steps = np.array([cfg.max_steps or sc.max_steps for sc in scs], np.int64)
        self.scans = np.full((n, len(self.rel_angles)), cfg.lidar_range)
        self.obs = np.zeros((n, cfg.obs_dim), np.float32)
        self.goal_distance = np.zeros(n)
        self.heading_error = np.zeros(n)
        self.clearance = np.zeros(n)
        self.layout_rngs = [np.random.default_rng(i) for i in range(n)]
        self.stand_still = cfg.twist_to_action(0.0, 0.0).astype(np.float64)
        amin, inc, layout = kernels.beam_layout(self.rel_angles)
        self.cos_a, self.sin_a = np.cos(self.rel_angles), np.sin(self.rel_angles)
        prm = np.zeros(kernels.N_PARAMS)
        prm[kernels.P_DT], prm[kernels.P_VMIN], prm[kernels.P_VMAX] = cfg.dt, cfg.v_min, cfg.v_max
        prm[kernels.P_WMAX], prm[kernels.P_COLL] = cfg.omega_max, cfg.collision_distance
        prm[kernels.P_GOAL_R], prm[kernels.P_R_GOAL] = cfg.goal_radius, cfg.goal_reward
        prm[kernels.P_R_COLL], prm[kernels.P_SHAPE] = cfg.collision_reward, cfg.shaping_distance
        prm[kernels.P_RMAX], prm[kernels.P_DSCALE] = cfg.lidar_range, cfg.distance_scale
        prm[kernels.P_AMIN], prm[kernels.P_INC], prm[kernels.P_LAYOUT] = amin, inc, layout
        prm[kernels.P_WANDER] = WANDER_ACCEL
        prm[kernels.P_PROGRESS] = cfg.progress_reward
        prm[kernels.P_SPEED] = cfg.speed_reward
        prm[kernels.P_TIME] = cfg.time_penalty
        prm[kernels.P_SMOOTH] = cfg.smoothness_penalty
        prm[kernels.P_TAU], prm[kernels.P_LAT] = cfg.actuator_tau, cfg.command_latency
        prm[kernels.P_ALIN] = cfg.max_linear_accel or 0.0  # 0: no ramp
        prm[kernels.P_AANG] = cfg.max_angular_accel or 0.0
        self.params = prm
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, bool)
        self.truncated = np.zeros(n, bool)
        self.collided = np.zeros(n, bool)
        self.reached = np.zeros(n, bool)
        self.twist = np.zeros((n, 2))  # [m/s, rad/s] the command applied in the last step
        # [m/s, rad/s] the wheels' speeds at the end of the last step: the command itself for the
        # paper's robot, lagging it with a drive train (NavConfig.actuator_*)
        self.wheels = np.zeros((n, 2))
        self._actions = np.zeros((n, 2))
        # numba threads over the worlds: off by default, because on a shared 2-core machine the
        # fork-join lost to the serial loop at every N measured (docs/PERFORMANCE.md).
        self._step = kernels.step_parallel if threads else kernels.step_serial

    # -- episodes ----------------------------------------------------------------------------

    def seed(self, i: int, seed: int | None) -> None:
        """Re-seed world i's layout generator (None: fresh entropy)."""
        self.layout_rngs[i] = np.random.default_rng(seed)

    def reset(self, i: int, layout: Layout | None = None) -> None:
        """Start a new episode in world i (a layout drawn from its scenario unless given)."""
        sc = self.scenarios[i]
        rng = self.layout_rngs[i]
        if layout is None:
            layout = sample_layout(sc, rng)
        self.world.load(i, sc.width, sc.height, layout, int(rng.integers(2**63)))
        self.poses[i] = layout.robot
        self.goals[i] = layout.goal
        self.prev_action[i] = self.stand_still
        self.wheels[i] = 0.0
        self.steps[i] = 0
        self.refresh(i)

    def refresh(self, i: int | None = None) -> None:
        """Recompute scan, clearance and observation (of world i, or all) without moving."""
        sl = slice(None) if i is None else slice(i, i + 1)
        w = self.world
        kernels.refresh_serial(
            self.params, self.poses[sl], self.goals[sl], self.cos_a, self.sin_a,
            self.sector_of_beam, self.config.n_sectors, self.prev_action[sl], w.arena[sl],
            w.circles[sl], w.n_circles[sl], w.boxes[sl], w.n_boxes[sl], self.scans[sl],
            self.obs[sl], self.goal_distance[sl], self.heading_error[sl], self.clearance[sl],
        )  # fmt: skip

    # -- stepping ----------------------------------------------------------------------------

    def step(self, actions: np.ndarray):
        """Apply actions (N, 2) in [-1, 1] for one step of every world.

        Returns (obs (N, O) float32, reward (N,), terminated (N,), truncated (N,), collided (N,),
        reached (N,)). Arrays are the core's own buffers: copy what you keep.
        """
        self._actions[:] = np.reshape(actions, (self.n, 2))
        w = self.world
        self._step(
            self.params, self._actions, self.poses, self.goals, self.cos_a, self.sin_a,
            self.sector_of_beam, self.config.n_sectors, self.prev_action, w.arena, w.circles,
            w.n_circles, w.boxes, w.n_boxes, w.n_dyn, w.dyn_first, w.mode, w.speed, w.waypoints,
            w.n_wp, w.target, w.direction, w.bounds, w.vel, w.rng_state, self.steps,
            self.max_steps, self.scans, self.obs, self.goal_distance, self.heading_error,
            self.clearance, self.reward, self.terminated, self.truncated, self.collided,
            self.reached, self.twist, self.wheels,
        )  # fmt: skip
        return self.obs, self.reward, self.terminated, self.truncated, self.collided, self.reached

    # -- direct control (the twin) --------------------------------------------------------------

    def set_collision_distance(self, distance: float) -> None:
        """The clearance [m] under which a step collides, in every world (``config``'s by
        default; the twin lowers it for a robot that must first leave a too-close spot)."""
        self.params[kernels.P_COLL] = float(distance)

    def set_pose(self, i: int, x: float, y: float, yaw: float) -> None:
        self.poses[i] = (x, y, kernels.wrap_angle(yaw))

    def set_wheels(self, i: int, v: float, omega: float) -> None:
        """The wheels' present speeds [m/s, rad/s] (the twin: the physical robot's odometry)."""
        self.wheels[i] = (v, omega)

    def set_goal(self, i: int, x: float, y: float) -> None:
        self.goals[i] = (x, y)

    # -- snapshots (the twin's look-ahead and retraining start from one) -------------------------

    _WORLD_FIELDS = (
        "arena", "circles", "n_circles", "boxes", "n_boxes", "n_dyn", "dyn_first", "mode",
        "speed", "waypoints", "n_wp", "target", "direction", "bounds", "vel", "rng_state",
    )  # fmt: skip
    _CORE_FIELDS = ("poses", "goals", "prev_action", "wheels", "steps", "max_steps")

    def snapshot(self, i: int = 0) -> dict:
        """A copy of world i's full state (geometry, moving obstacles, robot, goal, step count)."""
        w = self.world
        snap = {f: getattr(w, f)[i].copy() for f in self._WORLD_FIELDS}
        snap.update({f: getattr(self, f)[i].copy() for f in self._CORE_FIELDS})
        return snap

    def restore(self, i: int, snap: dict) -> None:
        """Put a :meth:`snapshot` (of this core or another with room for it) into world i."""
        w = self.world
        need_c, need_b = snap["circles"].shape[0], snap["boxes"].shape[0]
        need_d, need_wp = snap["mode"].shape[0], snap["waypoints"].shape[1]
        if (need_c > w.circles.shape[1] or need_b > w.boxes.shape[1] or need_d > w.mode.shape[1]
                or need_wp > w.waypoints.shape[2]):  # fmt: skip
            w._grow(need_c, need_b, need_d, need_wp)
        for f in self._WORLD_FIELDS:
            dst = getattr(w, f)[i]
            src = snap[f]
            if dst.ndim == 0:
                getattr(w, f)[i] = src
            else:
                dst[...] = 0
                dst[tuple(slice(0, s) for s in src.shape)] = src
        for f in self._CORE_FIELDS:
            # a snapshot from before the drive train existed has no wheels: standing still
            getattr(self, f)[i] = snap[f] if f in snap else 0.0
        self.refresh(i)
