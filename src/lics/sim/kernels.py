"""numba kernels of the simulator: LiDAR ray casting, footprint collision, arc integration with sub-steps.

All geometry is exact: ray–circle and ray–segment intersection for the LiDAR, rectangle–circle and
rectangle–segment overlap for the footprint. The kernels are compiled once (``cache=True`` keeps the machine
code in ``__pycache__``) and take plain float64 arrays, so they carry no Python objects.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "add_range_noise",
    "cast_moving",
    "cast_rays",
    "footprint_hit",
    "footprint_hit_moving",
    "integrate",
    "integrate_moving",
    "moving_position",
    "moving_positions",
]

_TWO_PI = 2.0 * math.pi


@njit(cache=True, fastmath=False, nogil=True)
def _cast_circle(px, py, radius, r2, cos_a, sin_a, angle_min, angle_inc, span, range_min, range_max, out):
    """Lowers ``out`` where a beam hits the circle of centre ``(px, py)`` (laser frame) and radius ``radius``
    (``r2`` its square) first; only the beams inside its angular extent ``atan2 ± asin(r / d)`` are visited."""
    h = out.shape[0]
    d2 = px * px + py * py
    if d2 <= r2:
        return  # origin inside the circle: no sensible return (the robot has collided)
    d = math.sqrt(d2)
    if d - radius > range_max:
        return
    half = math.asin(radius / d)
    rel = math.atan2(py, px) - angle_min  # angle of the centre above the first beam
    rel = rel - _TWO_PI * math.floor(rel / _TWO_PI)  # [0, 2pi)
    for wrap in range(-1, 2):
        lo = rel - half + wrap * _TWO_PI
        hi = rel + half + wrap * _TWO_PI
        if hi < 0.0 or lo > span:
            continue
        k0 = int(math.ceil(lo / angle_inc))
        k1 = int(math.floor(hi / angle_inc))
        if k0 < 0:
            k0 = 0
        if k1 > h - 1:
            k1 = h - 1
        for k in range(k0, k1 + 1):
            b = px * cos_a[k] + py * sin_a[k]
            perp2 = d2 - b * b
            if perp2 > r2:
                continue
            t = b - math.sqrt(r2 - perp2)
            if t >= range_min and t <= range_max and t < out[k]:
                out[k] = t


@njit(cache=True, fastmath=False, nogil=True)
def cast_rays(ox, oy, heading, cos_a, sin_a, angle_min, angle_inc, cyl, radius, walls, range_min, range_max, out):
    """Exact ranges of a planar LiDAR against circles and segments.

    Args:
        ox, oy, heading: laser origin and heading in the world frame (m, rad).
        cos_a, sin_a: ``(H,)`` cos / sin of the beam angles in the laser frame.
        angle_min, angle_inc: beam ``k`` has angle ``angle_min + k * angle_inc`` (rad).
        cyl: ``(n, 2)`` circle centres, world frame; ``radius`` their radius (m).
        walls: ``(m, 4)`` segments ``x0, y0, x1, y1``, world frame.
        range_min, range_max: a return closer than ``range_min`` is not seen (the ray starts there) and
            one farther than ``range_max`` is no return.
        out: ``(H,)`` written with the nearest range per beam, ``inf`` for no return.

    Each circle only visits the beams inside its angular extent ``atan2 ± asin(r / d)`` (angular culling), so
    the cost is O(n + beams actually touched) instead of O(n · H).
    """
    h = out.shape[0]
    for k in range(h):
        out[k] = np.inf
    ch = math.cos(heading)
    sh = math.sin(heading)
    r2 = radius * radius
    span = angle_inc * (h - 1)
    for i in range(cyl.shape[0]):
        dx = cyl[i, 0] - ox
        dy = cyl[i, 1] - oy
        # centre in the laser frame
        px = ch * dx + sh * dy
        py = -sh * dx + ch * dy
        _cast_circle(px, py, radius, r2, cos_a, sin_a, angle_min, angle_inc, span, range_min, range_max, out)
    for j in range(walls.shape[0]):
        # segment endpoints in the laser frame
        ax = walls[j, 0] - ox
        ay = walls[j, 1] - oy
        bx = walls[j, 2] - ox
        by = walls[j, 3] - oy
        x0 = ch * ax + sh * ay
        y0 = -sh * ax + ch * ay
        x1 = ch * bx + sh * by
        y1 = -sh * bx + ch * by
        ex = x1 - x0
        ey = y1 - y0
        for k in range(h):
            cx = cos_a[k]
            sx = sin_a[k]
            den = cx * ey - sx * ex
            if den == 0.0:
                continue
            t = (x0 * ey - y0 * ex) / den  # distance along the beam
            u = (x0 * sx - y0 * cx) / den  # parameter along the segment
            if u < 0.0 or u > 1.0:
                continue
            if t >= range_min and t <= range_max and t < out[k]:
                out[k] = t


@njit(cache=True, nogil=True)
def add_range_noise(ranges, noise, sigma, range_min, range_max, no_return, out):
    """``out = clip(ranges + sigma * noise, range_min, range_max)`` for returns; ``no_return`` where ``inf``."""
    for k in range(ranges.shape[0]):
        r = ranges[k]
        if r == np.inf:
            out[k] = no_return
        else:
            r = r + sigma * noise[k]
            out[k] = min(max(r, range_min), range_max)


@njit(cache=True, nogil=True)
def _segment_box_overlap(x0, y0, x1, y1, hl, hw):
    """True when the segment (box frame) intersects the box ``|x| <= hl, |y| <= hw`` (Liang–Barsky)."""
    t0 = 0.0
    t1 = 1.0
    dx = x1 - x0
    dy = y1 - y0
    ps = (-dx, dx, -dy, dy)
    qs = (x0 + hl, hl - x0, y0 + hw, hw - y0)
    for i in range(4):
        p = ps[i]
        q = qs[i]
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return False
                if r > t0:
                    t0 = r
            else:
                if r < t0:
                    return False
                if r < t1:
                    t1 = r
    return True


@njit(cache=True, nogil=True)
def footprint_hit(x, y, yaw, hl, hw, cyl, radius, walls, contact):
    """First obstacle overlapping the rectangle ``2hl × 2hw`` centred at ``(x, y)`` with heading ``yaw``.

    Returns the obstacle index (circles ``0..n-1``, then segments ``n..n+m-1``) or ``-1``; on a hit ``contact``
    ``(2,)`` receives the world-frame point of the footprint nearest the obstacle.
    """
    c = math.cos(yaw)
    s = math.sin(yaw)
    reach = math.sqrt(hl * hl + hw * hw) + radius
    r2 = radius * radius
    for i in range(cyl.shape[0]):
        dx = cyl[i, 0] - x
        dy = cyl[i, 1] - y
        if dx > reach or dx < -reach or dy > reach or dy < -reach:
            continue
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        qx = min(max(lx, -hl), hl)
        qy = min(max(ly, -hw), hw)
        ex = lx - qx
        ey = ly - qy
        if ex * ex + ey * ey <= r2:
            contact[0] = x + c * qx - s * qy
            contact[1] = y + s * qx + c * qy
            return i
    n = cyl.shape[0]
    for j in range(walls.shape[0]):
        ax = walls[j, 0] - x
        ay = walls[j, 1] - y
        bx = walls[j, 2] - x
        by = walls[j, 3] - y
        x0 = c * ax + s * ay
        y0 = -s * ax + c * ay
        x1 = c * bx + s * by
        y1 = -s * bx + c * by
        if _segment_box_overlap(x0, y0, x1, y1, hl, hw):
            # contact: the segment point nearest the robot centre, clamped into the box
            ex = x1 - x0
            ey = y1 - y0
            ll = ex * ex + ey * ey
            u = 0.0 if ll == 0.0 else min(max(-(x0 * ex + y0 * ey) / ll, 0.0), 1.0)
            qx = min(max(x0 + u * ex, -hl), hl)
            qy = min(max(y0 + u * ey, -hw), hw)
            contact[0] = x + c * qx - s * qy
            contact[1] = y + s * qx + c * qy
            return n + j
    return -1


@njit(cache=True, nogil=True)
def _arc(x, y, yaw, v, w, h):
    """Exact unicycle motion for time ``h`` at constant ``(v, w)``."""
    if abs(w) < 1e-9:
        return x + v * h * math.cos(yaw), y + v * h * math.sin(yaw), yaw
    yaw1 = yaw + w * h
    rr = v / w
    return x + rr * (math.sin(yaw1) - math.sin(yaw)), y - rr * (math.cos(yaw1) - math.cos(yaw)), yaw1


@njit(cache=True, nogil=True)
def _substeps(dt, phys_dt, max_move, speed, acc_v, acc_w, tau_v, tau_w):
    """The sub-steps of ``dt``: at most ``phys_dt`` long, and short enough that nothing moving at ``speed``
    (a bound of the footprint's points' speed, relative to the obstacles) moves more than ``max_move`` in one.
    Returns ``(n, h, dv_max, dw_max, kv, kw)``: their count and length, the velocity change the acceleration
    bounds allow in one, and the exact response of the first-order lags over one to a command held through it."""
    n = int(math.ceil(dt / phys_dt))
    n_move = int(math.ceil(speed * dt / max_move))
    if n_move > n:
        n = n_move
    if n < 1:
        n = 1
    h = dt / n
    kv = 1.0 if tau_v <= 0.0 else -math.expm1(-h / tau_v)
    kw = 1.0 if tau_w <= 0.0 else -math.expm1(-h / tau_w)
    return n, h, acc_v * h, acc_w * h, kv, kw


@njit(cache=True, nogil=True)
def _lag_step(fv, fw, v, w, vc, wc, tau_v, tau_w, kv, kw, dv_max, dw_max):
    """One sub-step of the dynamics: the first-order lags ``(fv, fw)`` toward the command ``(vc, wc)`` (``kv``,
    ``kw``: their exact response over the sub-step; a lag of 0 follows at once), then the velocities toward the
    lags under the acceleration bounds ``dv_max``, ``dw_max`` per sub-step."""
    if tau_v <= 0.0:
        fv = vc
    else:
        fv = fv + (vc - fv) * kv
    if tau_w <= 0.0:
        fw = wc
    else:
        fw = fw + (wc - fw) * kw
    v = v + min(max(fv - v, -dv_max), dv_max)
    w = w + min(max(fw - w, -dw_max), dw_max)
    return fv, fw, v, w


@njit(cache=True, nogil=True)
def _write_state(state, x, y, yaw, v, w, fv, fw):
    state[0] = x
    state[1] = y
    state[2] = math.atan2(math.sin(yaw), math.cos(yaw))
    state[3] = v
    state[4] = w
    state[5] = fv
    state[6] = fw


@njit(cache=True, nogil=True)
def integrate(state, vc, wc, dt, lim, hl, hw, cyl, radius, walls, contact):
    """Advances ``state`` = ``[x, y, yaw, v, w, fv, fw]`` by ``dt`` under command ``(vc, wc)`` with collision
    checks.

    Args:
        state: ``(7,)`` updated in place (world frame; v, w are the actual velocities; fv, fw the command after
            the first-order lag, which the velocities follow under the acceleration limits).
        vc, wc: the effective command, already clipped to the speed limits (and scaled by the turn gain).
        dt: duration, s.
        lim: ``(6,)`` ``[max_acc_v, max_acc_w, physics_dt, max_move, tau_v, tau_w]``: accelerations (m/s²,
            rad/s²), the largest physics sub-step (s), the largest motion of any footprint point per sub-step
            (m) and the lag's time constants (s; 0 = no lag: ``fv, fw`` are the command itself, and the
            arithmetic is that of the lag-free robot exactly).
        hl, hw: half length / half width of the footprint, m.
        cyl, radius, walls: obstacles (see :func:`footprint_hit`).
        contact: ``(2,)`` receives the contact point on a collision.

    Returns:
        The index of the obstacle hit (the robot is left touching it, at rest) or ``-1``.

    The number of sub-steps bounds the motion of every footprint point by ``max_move`` between two checks, so
    a 0.15 m cylinder can never be jumped over; the exact time of first contact inside the colliding sub-step
    is found by bisection (to < 0.1 mm).
    """
    x, y, yaw, v, w = state[0], state[1], state[2], state[3], state[4]
    fv, fw = state[5], state[6]
    acc_v, acc_w, phys_dt, max_move, tau_v, tau_w = lim[0], lim[1], lim[2], lim[3], lim[4], lim[5]
    corner = math.sqrt(hl * hl + hw * hw)
    if tau_v <= 0.0:
        fv = vc
    if tau_w <= 0.0:
        fw = wc
    vmax = max(abs(v), abs(vc), abs(fv))
    wmax = max(abs(w), abs(wc), abs(fw))
    n, h, dv_max, dw_max, kv, kw = _substeps(dt, phys_dt, max_move, vmax + wmax * corner, acc_v, acc_w, tau_v, tau_w)
    for _ in range(n):
        fv, fw, v, w = _lag_step(fv, fw, v, w, vc, wc, tau_v, tau_w, kv, kw, dv_max, dw_max)
        nx, ny, nyaw = _arc(x, y, yaw, v, w, h)
        hit = footprint_hit(nx, ny, nyaw, hl, hw, cyl, radius, walls, contact)
        if hit >= 0:
            lo = 0.0
            hi = 1.0
            step_len = (abs(v) + abs(w) * corner) * h
            while (hi - lo) * step_len > 1e-4:
                mid = 0.5 * (lo + hi)
                mx, my, myaw = _arc(x, y, yaw, v, w, h * mid)
                if footprint_hit(mx, my, myaw, hl, hw, cyl, radius, walls, contact) >= 0:
                    hi = mid
                else:
                    lo = mid
            x, y, yaw = _arc(x, y, yaw, v, w, h * hi)
            hit = footprint_hit(x, y, yaw, hl, hw, cyl, radius, walls, contact)
            if hit < 0:  # numerical corner case: keep the sub-step end, which did collide
                x, y, yaw = nx, ny, nyaw
                hit = footprint_hit(x, y, yaw, hl, hw, cyl, radius, walls, contact)
            _write_state(state, x, y, yaw, 0.0, 0.0, 0.0, 0.0)
            return hit
        x, y, yaw = nx, ny, nyaw
    _write_state(state, x, y, yaw, v, w, fv, fw)
    return -1


# ------------------------------------------------------------------------------------------------ moving
# Moving obstacles (DynaBARN): cylinders on key-framed paths, as :mod:`lics.world.moving` packs them
# (:func:`lics.world.moving.pack_moving`). The position arithmetic is :meth:`MovingObstacle.position`'s, operation
# for operation (``fmod`` is exact in both: ``np.fmod`` here, ``math.fmod`` there; no fastmath, no contraction),
# so the kernel agrees with it to the last bit. Obstacle ``j`` of a footprint hit is reported as index
# ``n + m + j`` (after the static cylinders and the walls).

_EQUAL_EPS = 1e-6  # lics.world.moving.EQUAL_EPS (ignition::math::equal)


@njit(cache=True, nogil=True)
def moving_position(t, keyframes, tangents, lo, hi, length):
    """Position ``(x, y)`` at animation time ``t`` of the obstacle owning rows ``lo:hi`` of the packed arrays
    (:meth:`lics.world.moving.MovingObstacle.position`, the same floating-point operations)."""
    n = hi - lo
    tau = np.fmod(t, length)  # C's fmod (exact), as math.fmod; numba has no math.fmod
    if tau < 0:
        tau += length
    i = 0
    while i < n and keyframes[lo + i, 0] < tau:  # std::lower_bound: first key frame with time >= tau
        i += 1
    if i == n:
        t2 = length + keyframes[lo, 0]
        i1 = n - 1
    else:
        t2 = keyframes[lo + i, 0]
        i1 = i - 1 if (i != 0 and tau < keyframes[lo + i, 0]) else i
    t1 = keyframes[lo + i1, 0]
    frac = 0.0 if abs(t1 - t2) <= _EQUAL_EPS else (tau - t1) / (t2 - t1)
    r1 = lo + i1
    if abs(frac) <= _EQUAL_EPS or i1 + 1 == n:
        return keyframes[r1, 1], keyframes[r1, 2]
    if abs(frac - 1.0) <= _EQUAL_EPS:
        return keyframes[r1 + 1, 1], keyframes[r1 + 1, 2]
    # hermite_point: coeffs = B . C (left-to-right sums of four products), then (f^3, f^2, f, 1) . coeffs
    f = frac
    f2 = f * f
    f3 = f2 * f
    a0 = keyframes[r1, 1]
    a1 = keyframes[r1 + 1, 1]
    b0 = tangents[r1, 0]
    b1 = tangents[r1 + 1, 0]
    c3 = 2.0 * a0 + -2.0 * a1 + 1.0 * b0 + 1.0 * b1
    c2 = -3.0 * a0 + 3.0 * a1 + -2.0 * b0 + -1.0 * b1
    c1 = 0.0 * a0 + 0.0 * a1 + 1.0 * b0 + 0.0 * b1
    c0 = 1.0 * a0 + 0.0 * a1 + 0.0 * b0 + 0.0 * b1
    px = f3 * c3 + f2 * c2 + f * c1 + 1.0 * c0
    a0 = keyframes[r1, 2]
    a1 = keyframes[r1 + 1, 2]
    b0 = tangents[r1, 1]
    b1 = tangents[r1 + 1, 1]
    c3 = 2.0 * a0 + -2.0 * a1 + 1.0 * b0 + 1.0 * b1
    c2 = -3.0 * a0 + 3.0 * a1 + -2.0 * b0 + -1.0 * b1
    c1 = 0.0 * a0 + 0.0 * a1 + 1.0 * b0 + 0.0 * b1
    c0 = 1.0 * a0 + 0.0 * a1 + 0.0 * b0 + 0.0 * b1
    py = f3 * c3 + f2 * c2 + f * c1 + 1.0 * c0
    return px, py


@njit(cache=True, nogil=True)
def moving_positions(t, keyframes, tangents, offsets, loop_s, out):
    """Writes the centres ``(m, 2)`` of every packed obstacle at animation time ``t`` into ``out``."""
    for j in range(loop_s.shape[0]):
        x, y = moving_position(t, keyframes, tangents, offsets[j], offsets[j + 1], loop_s[j])
        out[j, 0] = x
        out[j, 1] = y


@njit(cache=True, fastmath=False, nogil=True)
def cast_moving(ox, oy, heading, cos_a, sin_a, angle_min, angle_inc, pos, radii, range_min, range_max, out):
    """Lowers ``out`` (ranges already cast against the static world, :func:`cast_rays`) where a beam hits one
    of the circles ``pos (k, 2)`` with radii ``radii (k,)`` first; the same geometry and culling as
    :func:`cast_rays`."""
    h = out.shape[0]
    ch = math.cos(heading)
    sh = math.sin(heading)
    span = angle_inc * (h - 1)
    for i in range(pos.shape[0]):
        radius = radii[i]
        r2 = radius * radius
        dx = pos[i, 0] - ox
        dy = pos[i, 1] - oy
        px = ch * dx + sh * dy
        py = -sh * dx + ch * dy
        _cast_circle(px, py, radius, r2, cos_a, sin_a, angle_min, angle_inc, span, range_min, range_max, out)


@njit(cache=True, nogil=True)
def _circle_touches(x, y, c, s, hl, hw, corner, px, py, r, contact):
    """Whether the circle ``(px, py, r)`` overlaps the footprint (half sizes ``hl``, ``hw``) at ``(x, y)`` with
    heading cosine / sine ``c``, ``s`` (``corner``: its half diagonal); writes the contact point when it does."""
    reach = corner + r
    dx = px - x
    dy = py - y
    if dx > reach or dx < -reach or dy > reach or dy < -reach:
        return False
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    qx = min(max(lx, -hl), hl)
    qy = min(max(ly, -hw), hw)
    ex = lx - qx
    ey = ly - qy
    if ex * ex + ey * ey <= r * r:
        contact[0] = x + c * qx - s * qy
        contact[1] = y + s * qx + c * qy
        return True
    return False


@njit(cache=True, nogil=True)
def footprint_hit_moving(x, y, yaw, hl, hw, cyl, radius, walls, pos, radii, contact):
    """:func:`footprint_hit` against the static world, then against the circles ``pos (k, 2)`` (radii
    ``radii``): the index of the first obstacle overlapping the footprint (moving ones ``n + m + j``) or -1."""
    hit = footprint_hit(x, y, yaw, hl, hw, cyl, radius, walls, contact)
    if hit >= 0:
        return hit
    c = math.cos(yaw)
    s = math.sin(yaw)
    corner = math.sqrt(hl * hl + hw * hw)
    base = cyl.shape[0] + walls.shape[0]
    for i in range(pos.shape[0]):
        if _circle_touches(x, y, c, s, hl, hw, corner, pos[i, 0], pos[i, 1], radii[i], contact):
            return base + i
    return -1


@njit(cache=True, nogil=True)
def _hit_active(t, x, y, yaw, hl, hw, cyl, radius, walls, keyframes, tangents, offsets, loop_s, radii, active, k,
                pos, contact):
    """:func:`footprint_hit_moving` against the static world and the ``k`` obstacles ``active[:k]`` at animation
    time ``t`` (their centres written into ``pos``)."""
    hit = footprint_hit(x, y, yaw, hl, hw, cyl, radius, walls, contact)
    if hit >= 0:
        return hit
    c = math.cos(yaw)
    s = math.sin(yaw)
    corner = math.sqrt(hl * hl + hw * hw)
    base = cyl.shape[0] + walls.shape[0]
    for a in range(k):
        i = active[a]
        px, py = moving_position(t, keyframes, tangents, offsets[i], offsets[i + 1], loop_s[i])
        pos[i, 0] = px
        pos[i, 1] = py
        if _circle_touches(x, y, c, s, hl, hw, corner, px, py, radii[i], contact):
            return base + i
    return -1


@njit(cache=True, nogil=True)
def integrate_moving(state, vc, wc, dt, lim, hl, hw, cyl, radius, walls, contact, t_anim, keyframes, tangents,
                     offsets, loop_s, radii, speeds, pos, active):
    """:func:`integrate` in a world with moving obstacles: every sub-step's footprint check is made against
    the obstacles at that sub-step's animation time (``t_anim`` = the animation time at the start of ``dt``).

    First the obstacles that can reach the robot during ``dt`` are picked: those whose centre at ``t_anim`` is
    within the footprint's reach plus both speed bounds times ``dt`` (the robot's ``max(|v|, |vc|, |fv|)``, the
    obstacle's ``speeds[j]``), and those whose loop wraps within ``dt`` (they jump). Only they are checked, and the
    sub-step count bounds the *relative* motion of the robot and the fastest of them by ``max_move``, so an
    obstacle moving into a standing robot is caught too. With none of them near (or none at all) this is exactly
    :func:`integrate`'s arithmetic.

    Args:
        state, vc, wc, dt, lim, hl, hw, cyl, radius, walls: as :func:`integrate`.
        contact: ``(5,)``; on a hit it receives the contact point ``[0:2]``, the robot's ``(v, w)`` in the
            colliding sub-step ``[2:4]`` (the state's velocities are then zeroed) and the animation time of the
            contact ``[4]``.
        t_anim: the animation time at the start of ``dt``, s.
        keyframes, tangents, offsets, loop_s, radii: the packed obstacles (:class:`lics.world.moving.MovingPack`).
        speeds: ``(m,)`` each obstacle's speed bound, m/s (:meth:`lics.world.moving.MovingObstacle.max_speed`).
        pos: ``(m, 2)`` scratch; on a hit it holds the centre of the obstacle hit at the contact time.
        active: ``(m,)`` int64 scratch.

    Returns:
        The index of the obstacle hit (moving obstacle ``j`` as ``n + m + j``) or ``-1``.
    """
    x, y, yaw, v, w = state[0], state[1], state[2], state[3], state[4]
    fv, fw = state[5], state[6]
    acc_v, acc_w, phys_dt, max_move, tau_v, tau_w = lim[0], lim[1], lim[2], lim[3], lim[4], lim[5]
    corner = math.sqrt(hl * hl + hw * hw)
    if tau_v <= 0.0:
        fv = vc
    if tau_w <= 0.0:
        fw = wc
    vmax = max(abs(v), abs(vc), abs(fv))
    wmax = max(abs(w), abs(wc), abs(fw))
    # the obstacles that may touch the footprint during dt (the others cannot: both speeds are bounded)
    k = 0
    obs_speed = 0.0
    for j in range(loop_s.shape[0]):
        length = loop_s[j]
        tau = np.fmod(t_anim, length)
        if tau < 0:
            tau += length
        near = tau + dt >= length - _EQUAL_EPS  # wraps within dt: a jump back to the first key frame
        if not near:
            px, py = moving_position(t_anim, keyframes, tangents, offsets[j], offsets[j + 1], length)
            reach = corner + radii[j] + (vmax + speeds[j]) * dt + 0.05
            dx = px - x
            dy = py - y
            near = dx * dx + dy * dy <= reach * reach
        if near:
            active[k] = j
            k += 1
            if speeds[j] > obs_speed:
                obs_speed = speeds[j]
    n, h, dv_max, dw_max, kv, kw = _substeps(dt, phys_dt, max_move, vmax + wmax * corner + obs_speed, acc_v, acc_w,
                                             tau_v, tau_w)
    for step in range(n):
        ts = t_anim + step * h
        fv, fw, v, w = _lag_step(fv, fw, v, w, vc, wc, tau_v, tau_w, kv, kw, dv_max, dw_max)
        nx, ny, nyaw = _arc(x, y, yaw, v, w, h)
        hit = _hit_active(ts + h, nx, ny, nyaw, hl, hw, cyl, radius, walls, keyframes, tangents, offsets, loop_s,
                          radii, active, k, pos, contact)
        if hit >= 0:
            lo = 0.0
            hi = 1.0
            step_len = (abs(v) + abs(w) * corner + obs_speed) * h
            while (hi - lo) * step_len > 1e-4:
                mid = 0.5 * (lo + hi)
                mx, my, myaw = _arc(x, y, yaw, v, w, h * mid)
                if _hit_active(ts + h * mid, mx, my, myaw, hl, hw, cyl, radius, walls, keyframes, tangents, offsets,
                               loop_s, radii, active, k, pos, contact) >= 0:
                    hi = mid
                else:
                    lo = mid
            x, y, yaw = _arc(x, y, yaw, v, w, h * hi)
            t_hit = ts + h * hi
            hit = _hit_active(t_hit, x, y, yaw, hl, hw, cyl, radius, walls, keyframes, tangents, offsets, loop_s,
                              radii, active, k, pos, contact)
            if hit < 0:  # numerical corner case: keep the sub-step end, which did collide
                x, y, yaw = nx, ny, nyaw
                t_hit = ts + h
                hit = _hit_active(t_hit, x, y, yaw, hl, hw, cyl, radius, walls, keyframes, tangents, offsets, loop_s,
                                  radii, active, k, pos, contact)
            contact[2] = v
            contact[3] = w
            contact[4] = t_hit
            _write_state(state, x, y, yaw, 0.0, 0.0, 0.0, 0.0)
            return hit
        x, y, yaw = nx, ny, nyaw
    _write_state(state, x, y, yaw, v, w, fv, fw)
    return -1
