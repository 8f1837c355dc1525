"""Compiled geometry kernels: exact ray casts, clearance, arc integration, moving obstacles.

Every kernel works on a batch of N worlds laid out as padded arrays (see :mod:`twinnav.sim.world`):

* ``arena``   (N, 2)     width, height [m]; walls on x = 0, x = W, y = 0, y = H
* ``circles`` (N, C, 3)  centre x, y, radius [m]; the first ``n_circles[i]`` rows are used
* ``boxes``   (N, K, 7)  centre x, y, half length, half width [m], yaw [rad], cos yaw, sin yaw
* ``poses``   (N, 3)     robot x, y [m], yaw [rad]

The casts are exact (no marching): a ray against the inside of the arena rectangle, against a
circle (quadratic), and against an oriented box (slab test in the box frame). numba compiles them
once per machine (``cache=True``); worlds run in parallel with ``prange``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# A direction component under this is treated as parallel to a slab or wall: dividing by it would
# overflow, and such a beam cannot reach that face within any finite range.
_PARALLEL_EPS = 1e-12
# Waypoint arrival tolerance [m]: a moving obstacle closer than this to its target switches target.
_ARRIVE_EPS = 1e-9

_JIT = dict(cache=True)


BEAMS_ANY, BEAMS_UNIFORM, BEAMS_FULL_CIRCLE = 0, 1, 2


def beam_layout(rel_angles: np.ndarray) -> tuple[float, float, int]:
    """(angle_min, increment, layout) of a scan's beams.

    Uniformly spaced beams let the cast test each obstacle only against the beams in its angular
    window (``BEAMS_UNIFORM``, or ``BEAMS_FULL_CIRCLE`` where the window wraps at +-pi); any other
    layout (``BEAMS_ANY``) tests every beam against every obstacle, with the same results.
    """
    a = np.asarray(rel_angles, dtype=np.float64)
    if a.ndim != 1 or len(a) == 0:
        raise ValueError("beam angles must be a non-empty 1-D array")
    if len(a) == 1:
        return float(a[0]), 1.0, BEAMS_ANY
    inc = float(a[1] - a[0])
    if inc <= 0 or not np.allclose(np.diff(a), inc, rtol=0, atol=1e-9):
        return float(a[0]), 1.0, BEAMS_ANY
    if a[0] < -math.pi - 1e-9 or a[-1] >= math.pi + 1e-9:
        return float(a[0]), 1.0, BEAMS_ANY
    full = inc * len(a) >= 2 * math.pi - 1e-9
    return float(a[0]), inc, BEAMS_FULL_CIRCLE if full else BEAMS_UNIFORM


@nb.njit(**_JIT)
def _beam_window(x, y, th, cx, cy, reach, amin, inc, nbeam, layout, rmax):
    """Beam index window [lo, hi] that can hit a disc of radius reach at (cx, cy).

    Returns (lo, hi, all_beams). For uniform beams from amin by inc only the window is tested;
    for a full circle the window wraps (indices are taken modulo nbeam by the caller).
    """
    ox = cx - x
    oy = cy - y
    dist = math.hypot(ox, oy)
    if dist - reach > rmax:
        return 0, -1, False
    if dist <= reach or layout == 0:
        return 0, nbeam - 1, True
    full = layout == 2
    half = math.asin(reach / dist) + 1e-9
    bearing = wrap_angle(math.atan2(oy, ox) - th)
    lo = int(math.ceil((bearing - half - amin) / inc - 1e-9))
    hi = int(math.floor((bearing + half - amin) / inc + 1e-9))
    if not full:
        lo = max(lo, 0)
        hi = min(hi, nbeam - 1)
    elif hi - lo + 1 >= nbeam:
        return 0, nbeam - 1, True
    return lo, hi, False


@nb.njit(inline="always", **_JIT)
def _slab(p, u, half, tmin, tmax):
    """Narrow the ray interval [tmin, tmax] to the slab |p + t u| <= half (empty: tmax < tmin)."""
    if abs(u) < _PARALLEL_EPS:
        if p < -half or p > half:
            return 1.0, -1.0  # parallel to the slab and outside it: no hit
        return tmin, tmax
    t1 = (-half - p) / u
    t2 = (half - p) / u
    if t1 > t2:
        t1, t2 = t2, t1
    return max(tmin, t1), min(tmax, t2)


@nb.njit(**_JIT)
def _cast_world(x, y, th, cos_a, sin_a, amin, inc, layout, rmax, w, h, circles, nc, boxes, nb_,
                out):  # fmt: skip
    """Ranges [m] of every beam of one scan into out (B,).

    Beam j points at th + amin + j * inc; cos_a/sin_a hold cos/sin of its angle relative to the
    heading. Each obstacle is only tested against the beams within its angular window.
    """
    nbeam = out.shape[0]
    ct = math.cos(th)
    st = math.sin(th)
    inside = _clearance_one(x, y, w, h, circles, nc, boxes, nb_) <= 0.0
    for j in range(nbeam):
        dx = ct * cos_a[j] - st * sin_a[j]
        dy = st * cos_a[j] + ct * sin_a[j]
        t = rmax
        # Walls: the robot is inside the rectangle, so the ray leaves it through one face.
        if dx > _PARALLEL_EPS:
            t = min(t, (w - x) / dx)
        elif dx < -_PARALLEL_EPS:
            t = min(t, -x / dx)
        if dy > _PARALLEL_EPS:
            t = min(t, (h - y) / dy)
        elif dy < -_PARALLEL_EPS:
            t = min(t, -y / dy)
        out[j] = 0.0 if (t < 0.0 or inside) else t
    if inside:
        return  # the sensor is inside an obstacle: every beam reads 0
    for k in range(nc):
        cx = circles[k, 0]
        cy = circles[k, 1]
        r = circles[k, 2]
        lo, hi, _ = _beam_window(x, y, th, cx, cy, r, amin, inc, nbeam, layout, rmax)
        ox = cx - x
        oy = cy - y
        c = ox * ox + oy * oy - r * r
        for jj in range(lo, hi + 1):
            j = jj % nbeam
            dx = ct * cos_a[j] - st * sin_a[j]
            dy = st * cos_a[j] + ct * sin_a[j]
            b = ox * dx + oy * dy
            if b <= 0.0:
                continue
            disc = b * b - c
            if disc < 0.0:
                continue
            t0 = b - math.sqrt(disc)
            if t0 < out[j]:
                out[j] = t0
    for k in range(nb_):
        cx = boxes[k, 0]
        cy = boxes[k, 1]
        hl = boxes[k, 2]
        hw = boxes[k, 3]
        co = boxes[k, 5]
        si = boxes[k, 6]
        reach = math.sqrt(hl * hl + hw * hw)
        lo, hi, _ = _beam_window(x, y, th, cx, cy, reach, amin, inc, nbeam, layout, rmax)
        rx = x - cx
        ry = y - cy
        px = rx * co + ry * si
        py = -rx * si + ry * co
        for jj in range(lo, hi + 1):
            j = jj % nbeam
            dx = ct * cos_a[j] - st * sin_a[j]
            dy = st * cos_a[j] + ct * sin_a[j]
            ux = dx * co + dy * si
            uy = -dx * si + dy * co
            tmin, tmax = _slab(px, ux, hl, -1e300, 1e300)  # the box's own x faces
            tmin, tmax = _slab(py, uy, hw, tmin, tmax)  # its y faces
            if tmax < tmin or tmin < 0.0:
                continue
            if tmin < out[j]:
                out[j] = tmin


@nb.njit(**_JIT)
def _clearance_one(x, y, w, h, circles, nc, boxes, nb_):
    """Distance [m] from (x, y) to the nearest surface (negative inside an obstacle or wall)."""
    d = min(min(x, w - x), min(y, h - y))
    for k in range(nc):
        dd = math.hypot(circles[k, 0] - x, circles[k, 1] - y) - circles[k, 2]
        if dd < d:
            d = dd
    for k in range(nb_):
        rx = x - boxes[k, 0]
        ry = y - boxes[k, 1]
        co = boxes[k, 5]
        si = boxes[k, 6]
        qx = abs(rx * co + ry * si) - boxes[k, 2]
        qy = abs(-rx * si + ry * co) - boxes[k, 3]
        if qx > 0.0 or qy > 0.0:
            dd = math.hypot(max(qx, 0.0), max(qy, 0.0))
        else:
            dd = max(qx, qy)
        if dd < d:
            d = dd
    return d


@nb.njit(**_JIT)
def _arc(x, y, th, v, om, dt):
    """Exact unicycle integration over dt [s] at constant (v [m/s], omega [rad/s])."""
    if abs(om) > 1e-9:
        th2 = th + om * dt
        x2 = x + v / om * (math.sin(th2) - math.sin(th))
        y2 = y - v / om * (math.cos(th2) - math.cos(th))
    else:
        th2 = th
        x2 = x + v * dt * math.cos(th)
        y2 = y + v * dt * math.sin(th)
    return x2, y2, th2


@nb.njit(**_JIT)
def wrap_angle(a):
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# Scalar parameters of the fused step, packed in one float64 array (indices below).
P_DT, P_VMIN, P_VMAX, P_WMAX, P_COLL, P_GOAL_R, P_R_GOAL, P_R_COLL, P_SHAPE, P_RMAX = range(10)
P_DSCALE, P_AMIN, P_INC, P_LAYOUT, P_WANDER, P_PROGRESS, P_SPEED, P_TIME, P_SMOOTH = range(10, 19)
# the drive train (NavConfig.actuator_*): lag [s], ramps [m/s^2, rad/s^2] (0: none), latency [s]
P_TAU, P_ALIN, P_AANG, P_LAT = range(19, 23)
N_PARAMS = 23
ACTUATOR_STEPS = 10  # inner steps of the drive train per control step (0.01 s at dt = 0.1 s)


@nb.njit(**_JIT)
def _next_uniform(state, i):
    """xorshift64* draw in [0, 1) from the per-world generator state[i]."""
    s = state[i]
    s ^= s >> np.uint64(12)
    s ^= s << np.uint64(25)
    s ^= s >> np.uint64(27)
    state[i] = s
    r = s * np.uint64(2685821657736338717)
    return float(r >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@nb.njit(**_JIT)
def _next_normal(state, i):
    """Standard normal draw (Box-Muller) from the per-world generator."""
    u1 = _next_uniform(state, i)
    u2 = _next_uniform(state, i)
    if u1 < 1e-300:
        u1 = 1e-300
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@nb.njit(**_JIT)
def _move_world(i, dt, circles, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
                direction, bounds, vel, wander_accel, rng_state):  # fmt: skip
    """Advance world i's moving circles by dt [s].

    mode 0: follow waypoints, wrap to the first at the end (loop); mode 1: ping-pong along them;
    mode 2: wander, a random walk of the velocity (acceleration noise wander_accel [m/s^2]) with the
    speed capped at ``speed`` and reflection at the ``bounds`` box (xmin, xmax, ymin, ymax).
    """
    for k in range(n_dyn[i]):
        ci = dyn_first[i] + k
        x = circles[i, ci, 0]
        y = circles[i, ci, 1]
        if mode[i, k] == 2:
            vx = vel[i, k, 0] + wander_accel * dt * _next_normal(rng_state, i)
            vy = vel[i, k, 1] + wander_accel * dt * _next_normal(rng_state, i)
            sp = math.hypot(vx, vy)
            if sp > speed[i, k]:
                vx *= speed[i, k] / sp
                vy *= speed[i, k] / sp
            x += vx * dt
            y += vy * dt
            if x < bounds[i, k, 0]:
                x = 2.0 * bounds[i, k, 0] - x
                vx = abs(vx)
            elif x > bounds[i, k, 1]:
                x = 2.0 * bounds[i, k, 1] - x
                vx = -abs(vx)
            if y < bounds[i, k, 2]:
                y = 2.0 * bounds[i, k, 2] - y
                vy = abs(vy)
            elif y > bounds[i, k, 3]:
                y = 2.0 * bounds[i, k, 3] - y
                vy = -abs(vy)
            vel[i, k, 0] = vx
            vel[i, k, 1] = vy
        else:
            remaining = speed[i, k] * dt
            # Several waypoints may be passed in one step when they are close together; the bound
            # on iterations keeps a degenerate path (all points equal) finite.
            for _ in range(n_wp[i, k] + 1):
                tx = waypoints[i, k, target[i, k], 0]
                ty = waypoints[i, k, target[i, k], 1]
                dist = math.hypot(tx - x, ty - y)
                if dist > remaining + _ARRIVE_EPS:
                    ux = (tx - x) / dist
                    uy = (ty - y) / dist
                    x += ux * remaining
                    y += uy * remaining
                    vel[i, k, 0] = ux * speed[i, k]
                    vel[i, k, 1] = uy * speed[i, k]
                    break
                x = tx
                y = ty
                remaining -= dist
                nwp = n_wp[i, k]
                if mode[i, k] == 0:
                    target[i, k] = (target[i, k] + 1) % nwp
                else:
                    nxt = target[i, k] + direction[i, k]
                    if nxt < 0 or nxt >= nwp:
                        direction[i, k] = -direction[i, k]
                        nxt = target[i, k] + direction[i, k]
                    target[i, k] = max(0, min(nwp - 1, nxt))
        circles[i, ci, 0] = x
        circles[i, ci, 1] = y


@nb.njit(**_JIT)
def _observe_world(i, poses, goals, scans, sector_of_beam, n_sectors, rmax, prev_action,
                   distance_scale, obs, goal_distance, heading_error):  # fmt: skip
    """obs[i] = sector minima / rmax, goal distance / scale, heading error / pi, last action.

    A sector no beam falls in reads rmax (the baseline's convention for an empty sector).
    """
    for s in range(n_sectors):
        obs[i, s] = rmax
    for j in range(scans.shape[1]):
        s = sector_of_beam[j]
        if s >= 0 and scans[i, j] < obs[i, s]:
            obs[i, s] = scans[i, j]
    for s in range(n_sectors):
        obs[i, s] /= rmax
    gx = goals[i, 0] - poses[i, 0]
    gy = goals[i, 1] - poses[i, 1]
    d = math.hypot(gx, gy)
    phi = wrap_angle(math.atan2(gy, gx) - poses[i, 2])
    goal_distance[i] = d
    heading_error[i] = phi
    obs[i, n_sectors] = d / distance_scale
    obs[i, n_sectors + 1] = phi / math.pi
    obs[i, n_sectors + 2] = prev_action[i, 0]
    obs[i, n_sectors + 3] = prev_action[i, 1]


@nb.njit(**_JIT)
def _refresh_world(i, prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action,
                   arena, circles, n_circles, boxes, n_boxes, scans, obs, goal_distance,
                   heading_error, clearance):  # fmt: skip
    x = poses[i, 0]
    y = poses[i, 1]
    w = arena[i, 0]
    h = arena[i, 1]
    _cast_world(x, y, poses[i, 2], cos_a, sin_a, prm[P_AMIN], prm[P_INC], int(prm[P_LAYOUT]),
                prm[P_RMAX], w, h, circles[i], n_circles[i], boxes[i], n_boxes[i],
                scans[i])  # fmt: skip
    clearance[i] = _clearance_one(x, y, w, h, circles[i], n_circles[i], boxes[i], n_boxes[i])
    _observe_world(i, poses, goals, scans, sector_of_beam, n_sectors, prm[P_RMAX], prev_action,
                   prm[P_DSCALE], obs, goal_distance, heading_error)  # fmt: skip


@nb.njit(**_JIT)
def _step_world(i, prm, actions, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors,
                prev_action, arena, circles, n_circles, boxes, n_boxes, n_dyn, dyn_first, mode,
                speed, waypoints, n_wp, target, direction, bounds, vel, rng_state, steps,
                max_steps, scans, obs, goal_distance, heading_error, clearance, reward,
                terminated, truncated, collided, reached, twist, wheels):  # fmt: skip
    """One step of world i: moving obstacles, the robot's arc, collision, scan, reward."""
    a0 = min(max(actions[i, 0], -1.0), 1.0)
    a1 = min(max(actions[i, 1], -1.0), 1.0)
    v_cmd = prm[P_VMIN] + (a0 + 1.0) * 0.5 * (prm[P_VMAX] - prm[P_VMIN])
    om_cmd = a1 * prm[P_WMAX]
    twist[i, 0] = v_cmd
    twist[i, 1] = om_cmd
    dt = prm[P_DT]
    if prm[P_TAU] == 0.0 and prm[P_ALIN] == 0.0 and prm[P_AANG] == 0.0 and prm[P_LAT] == 0.0:
        v = v_cmd  # the paper's robot: the wheels follow the command at once
        om = om_cmd
        wheels[i, 0] = v
        wheels[i, 1] = om
    else:
        p0 = min(max(prev_action[i, 0], -1.0), 1.0)
        v_old = prm[P_VMIN] + (p0 + 1.0) * 0.5 * (prm[P_VMAX] - prm[P_VMIN])
        om_old = min(max(prev_action[i, 1], -1.0), 1.0) * prm[P_WMAX]
        v, om = _drive_train(prm, wheels, i, v_old, om_old, v_cmd, om_cmd)
    _move_world(i, dt, circles, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
                direction, bounds, vel, prm[P_WANDER], rng_state)  # fmt: skip
    # The clearance is checked at the middle and at the end of the arc: at v_max * dt = 0.1 m a
    # step the sampled points lie within 0.05 m of every point of the arc, so a step that enters
    # an obstacle is reported as a collision.
    x = poses[i, 0]
    y = poses[i, 1]
    th = poses[i, 2]
    w = arena[i, 0]
    h = arena[i, 1]
    xm, ym, _ = _arc(x, y, th, v, om, 0.5 * dt)
    x2, y2, th2 = _arc(x, y, th, v, om, dt)
    cm = _clearance_one(xm, ym, w, h, circles[i], n_circles[i], boxes[i], n_boxes[i])
    poses[i, 0] = x2
    poses[i, 1] = y2
    poses[i, 2] = wrap_angle(th2)
    change = (a0 - prev_action[i, 0]) ** 2 + (a1 - prev_action[i, 1]) ** 2
    prev_action[i, 0] = a0
    prev_action[i, 1] = a1
    d_before = goal_distance[i]
    _refresh_world(i, prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action,
                   arena, circles, n_circles, boxes, n_boxes, scans, obs, goal_distance,
                   heading_error, clearance)  # fmt: skip
    hit = min(cm, clearance[i]) < prm[P_COLL]
    got = goal_distance[i] < prm[P_GOAL_R] and not hit
    collided[i] = hit
    reached[i] = got
    if hit:
        reward[i] = prm[P_R_COLL]
    elif got:
        reward[i] = prm[P_R_GOAL]
    else:
        mn = prm[P_RMAX]
        for j in range(scans.shape[1]):
            if scans[i, j] < mn:
                mn = scans[i, j]
        r3 = max(prm[P_SHAPE] - mn, 0.0)
        # optional potential-based progress term (Ng et al. 1999: leaves the optimal policy as is)
        reward[i] = (
            prm[P_SPEED] * v
            - prm[P_TIME]
            - prm[P_SMOOTH] * change
            - abs(om) / 2.0
            - r3 / 2.0
            + prm[P_PROGRESS] * (d_before - goal_distance[i])
        )
    terminated[i] = hit or got
    steps[i] += 1
    truncated[i] = steps[i] >= max_steps[i] and not (hit or got)


@nb.njit(**_JIT)
def _ramp(current, target, alpha, max_step):
    """One inner step of a wheel speed: first-order lag (alpha = 1 - exp(-h/tau)), then the
    ramp (max_step <= 0: none); as ``twinnav.robots.gap.DriveTrain`` does on the physical side."""
    nxt = target if alpha >= 1.0 else current + alpha * (target - current)
    if max_step > 0.0:
        if nxt - current > max_step:
            return current + max_step
        if current - nxt > max_step:
            return current - max_step
    return nxt


@nb.njit(**_JIT)
def _drive_train(prm, wheels, i, v_old, om_old, v_cmd, om_cmd):
    """The wheels' mean (v, omega) over one control step: for the first ``P_LAT`` seconds they
    track the previous command, then the new one, through the lag and the ramps, on
    ACTUATOR_STEPS inner steps; ``wheels[i]`` holds their speeds at the step's end."""
    n = ACTUATOR_STEPS
    h = prm[P_DT] / n
    tau = prm[P_TAU]
    alpha = 1.0 if tau <= 0.0 else -math.expm1(-h / tau)
    dv = prm[P_ALIN] * h
    dw = prm[P_AANG] * h
    vw = wheels[i, 0]
    ww = wheels[i, 1]
    sv = 0.0
    sw = 0.0
    for j in range(n):
        late = j * h < prm[P_LAT] - 1e-12
        vw = _ramp(vw, v_old if late else v_cmd, alpha, dv)
        ww = _ramp(ww, om_old if late else om_cmd, alpha, dw)
        sv += vw
        sw += ww
    wheels[i, 0] = vw
    wheels[i, 1] = ww
    return sv / n, sw / n


# Drivers: each loops one world's kernel over the batch, serially or with threads (prange).


@nb.njit(**_JIT)
def step_serial(
    prm, actions, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena,
    circles, n_circles, boxes, n_boxes, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
    direction, bounds, vel, rng_state, steps, max_steps, scans, obs, goal_distance, heading_error,
    clearance, reward, terminated, truncated, collided, reached, twist, wheels,
):  # fmt: skip
    """One step of every world (see _step_world)."""
    for i in range(poses.shape[0]):
        _step_world(
            i, prm, actions, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena,
            circles, n_circles, boxes, n_boxes, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
            direction, bounds, vel, rng_state, steps, max_steps, scans, obs, goal_distance, heading_error,
            clearance, reward, terminated, truncated, collided, reached, twist, wheels,
        )  # fmt: skip


@nb.njit(**_JIT)
def refresh_serial(
    prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena, circles,
    n_circles, boxes, n_boxes, scans, obs, goal_distance, heading_error, clearance,
):  # fmt: skip
    """Scan, clearance and observation of every world, without moving anything."""
    for i in range(poses.shape[0]):
        _refresh_world(
            i, prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena, circles,
            n_circles, boxes, n_boxes, scans, obs, goal_distance, heading_error, clearance,
        )  # fmt: skip


@nb.njit(**_JIT)
def cast_serial(
    poses, cos_a, sin_a, amin, inc, layout, rmax, arena, circles, n_circles, boxes, n_boxes, out
):
    """Ranges out (N, B) [m] of the beams from every pose."""
    for i in range(poses.shape[0]):
        _cast_world(
            poses[i, 0], poses[i, 1], poses[i, 2], cos_a, sin_a, amin, inc, layout, rmax,
            arena[i, 0], arena[i, 1], circles[i], n_circles[i], boxes[i], n_boxes[i], out[i],
        )  # fmt: skip


@nb.njit(**_JIT)
def clearance_serial(points, arena, circles, n_circles, boxes, n_boxes, out):
    """Clearance out (N,) [m] of one point per world."""
    for i in range(points.shape[0]):
        out[i] = _clearance_one(
            points[i, 0], points[i, 1], arena[i, 0], arena[i, 1], circles[i], n_circles[i],
            boxes[i], n_boxes[i],
        )  # fmt: skip


@nb.njit(parallel=True, **_JIT)
def step_parallel(
    prm, actions, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena,
    circles, n_circles, boxes, n_boxes, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
    direction, bounds, vel, rng_state, steps, max_steps, scans, obs, goal_distance, heading_error,
    clearance, reward, terminated, truncated, collided, reached, twist, wheels,
):  # fmt: skip
    """One step of every world (see _step_world)."""
    for i in nb.prange(poses.shape[0]):
        _step_world(
            i, prm, actions, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena,
            circles, n_circles, boxes, n_boxes, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
            direction, bounds, vel, rng_state, steps, max_steps, scans, obs, goal_distance, heading_error,
            clearance, reward, terminated, truncated, collided, reached, twist, wheels,
        )  # fmt: skip


@nb.njit(parallel=True, **_JIT)
def refresh_parallel(
    prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena, circles,
    n_circles, boxes, n_boxes, scans, obs, goal_distance, heading_error, clearance,
):  # fmt: skip
    """Scan, clearance and observation of every world, without moving anything."""
    for i in nb.prange(poses.shape[0]):
        _refresh_world(
            i, prm, poses, goals, cos_a, sin_a, sector_of_beam, n_sectors, prev_action, arena, circles,
            n_circles, boxes, n_boxes, scans, obs, goal_distance, heading_error, clearance,
        )  # fmt: skip


@nb.njit(parallel=True, **_JIT)
def cast_parallel(
    poses, cos_a, sin_a, amin, inc, layout, rmax, arena, circles, n_circles, boxes, n_boxes, out
):
    """Ranges out (N, B) [m] of the beams from every pose."""
    for i in nb.prange(poses.shape[0]):
        _cast_world(
            poses[i, 0], poses[i, 1], poses[i, 2], cos_a, sin_a, amin, inc, layout, rmax,
            arena[i, 0], arena[i, 1], circles[i], n_circles[i], boxes[i], n_boxes[i], out[i],
        )  # fmt: skip


@nb.njit(parallel=True, **_JIT)
def clearance_parallel(points, arena, circles, n_circles, boxes, n_boxes, out):
    """Clearance out (N,) [m] of one point per world."""
    for i in nb.prange(points.shape[0]):
        out[i] = _clearance_one(
            points[i, 0], points[i, 1], arena[i, 0], arena[i, 1], circles[i], n_circles[i],
            boxes[i], n_boxes[i],
        )  # fmt: skip


@nb.njit(**_JIT)
def move_all(dt, circles, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target, direction,
             bounds, vel, wander_accel, rng_state):  # fmt: skip
    """Advance every world's moving circles by dt [s] (the twin's look-ahead uses this alone)."""
    for i in range(circles.shape[0]):
        _move_world(i, dt, circles, n_dyn, dyn_first, mode, speed, waypoints, n_wp, target,
                    direction, bounds, vel, wander_accel, rng_state)  # fmt: skip
