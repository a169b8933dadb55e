"""The single-ball float path of `ballistics`: RK4 flight, table bounces located inside a step, plane crossings.

These are the numerical kernels behind `ballistics.propagate`, `propagate_state` and `plane_crossing` (the ball
filter's predict step, the plane prediction and most of the planner's work, at the camera rate and above). They
are written once, on plain floats and tuples, and run as Python or compiled by numba (`wam_tt.compiled`), with
the same floats either way (tests/test_ballistics.py runs both).

A ball's state is s = (x, y, z, vx, vy, vz) and its spin w = (wx, wy, wz); the flight coefficients
c = (k, C_M wx, C_M wy, C_M wz, g_eff) and the model's constants m = `model_constants` (see there) travel with
them. Table bounces are written as rows (time, position, velocity before, velocity after) into an array sized
for the most a flight can hold: a step holds at most one bounce (ballistics' module docstring).
"""

from __future__ import annotations

import math

import numpy as np

from wam_tt.compiled import hypot, jit

# Event location: Newton on the RK4 sub-step, to this residual in metres.
LOCATE_TOL = 1e-10
LOCATE_MAX_ITER = 40
#: columns of a bounce row: time, position (3), velocity before (3), velocity after (3)
BOUNCE_COLUMNS = 10


def model_constants(model) -> tuple[float, ...]:
    """The kernels' view of a `ballistics.BallModel`: (k, C_M, g_eff, contact height, table half width, table half
    length, radius, table COR, table friction) as plain floats."""
    return tuple(float(v) for v in (model.drag_k, model.magnus, model.effective_gravity, model.contact_height,
                                    0.5 * model.table_width, 0.5 * model.table_length, model.radius,
                                    model.table_cor, model.table_friction))


@jit
def coefficients(w, m):
    """The flight coefficients (k, C_M ω, g_eff) of spin w under model constants m."""
    return (m[0], m[1] * w[0], m[1] * w[1], m[1] * w[2], m[2])


@jit
def rk4(s, h, c):
    """One RK4 step of length h on floats. Position does not enter the right-hand side, so the position stages
    collapse to p⁺ = p + h v + h²/6 (a₁ + a₂ + a₃) (the same RK4 as `ballistics.rk4_step`)."""
    x, y, z, vx, vy, vz = s
    kd, mx, my, mz, g = c
    sq = math.sqrt
    kd = -kd

    k = kd * sq(vx * vx + vy * vy + vz * vz)
    a1x = k * vx + my * vz - mz * vy
    a1y = k * vy + mz * vx - mx * vz
    a1z = k * vz + mx * vy - my * vx - g

    hh = 0.5 * h
    ux, uy, uz = vx + hh * a1x, vy + hh * a1y, vz + hh * a1z
    k = kd * sq(ux * ux + uy * uy + uz * uz)
    a2x = k * ux + my * uz - mz * uy
    a2y = k * uy + mz * ux - mx * uz
    a2z = k * uz + mx * uy - my * ux - g

    ux, uy, uz = vx + hh * a2x, vy + hh * a2y, vz + hh * a2z
    k = kd * sq(ux * ux + uy * uy + uz * uz)
    a3x = k * ux + my * uz - mz * uy
    a3y = k * uy + mz * ux - mx * uz
    a3z = k * uz + mx * uy - my * ux - g

    ux, uy, uz = vx + h * a3x, vy + h * a3y, vz + h * a3z
    k = kd * sq(ux * ux + uy * uy + uz * uz)
    a4x = k * ux + my * uz - mz * uy
    a4y = k * uy + mz * ux - mx * uz
    a4z = k * uz + mx * uy - my * ux - g

    p = h * h / 6.0
    q = h / 6.0
    return (
        x + h * vx + p * (a1x + a2x + a3x),
        y + h * vy + p * (a1y + a2y + a3y),
        z + h * vz + p * (a1z + a2z + a3z),
        vx + q * (a1x + 2.0 * (a2x + a3x) + a4x),
        vy + q * (a1y + 2.0 * (a2y + a3y) + a4y),
        vz + q * (a1z + 2.0 * (a2z + a3z) + a4z),
    )


@jit
def locate(s0, g0, g1, h, axis, level, c):
    """Time τ in [0, h] where coordinate ``axis`` (1: y, 2: z) reaches ``level``, and the state there.

    g0 and g1, the values of s[axis] - level at 0 and h, bracket the root. Safeguarded Newton whose function is the
    RK4 sub-step of length τ from s0 itself, so the event state is as accurate as the integration — not an
    interpolation. Starts from the secant guess; converges in ~2 sub-steps for smooth crossings.
    """
    lo, hi = 0.0, h
    rising = g1 > g0
    tau = h * g0 / (g0 - g1) if g0 != g1 else 0.5 * h
    s = s0
    for _ in range(LOCATE_MAX_ITER):
        s = rk4(s0, tau, c)
        g = s[axis] - level
        if abs(g) < LOCATE_TOL:
            break
        if (g < 0) == rising:
            lo = tau
        else:
            hi = tau
        rate = s[axis + 3]
        nxt = tau - g / rate if rate != 0 else -1.0
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)  # Newton left the bracket (grazing crossing): bisect instead
        tau = nxt
    # Snap the event coordinate onto the level: removes the ≤ 1e-10 m residual so later checks see it exactly.
    if axis == 1:
        return tau, (s[0], level, s[2], s[3], s[4], s[5])
    return tau, (s[0], s[1], level, s[3], s[4], s[5])


@jit
def table_bounce(vx, vy, vz, wx, wy, wz, r, e, mu):
    """`ballistics.table_bounce` on floats (the same model; see its docstring): velocity and spin after."""
    k = 2.0 / 3.0
    slip_x = vx - r * wy
    slip_y = vy + r * wx
    slip = hypot(slip_x, slip_y)
    vz_abs = abs(vz)
    alpha = min(0.4, mu * (1.0 + e) * vz_abs / slip) if slip > 0 else 0.0
    return (
        (vx - alpha * slip_x, vy - alpha * slip_y, e * vz_abs),
        (wx - alpha * slip_y / (k * r), wy + alpha * slip_x / (k * r), wz),
    )


@jit
def over_table(s, m):
    return abs(s[0]) <= m[4] and abs(s[1]) <= m[5]


@jit
def off_table_throughout(s0, h, c, m):
    """True if every RK4 sub-step of length τ ∈ [0, h] from s0 ends with the centre beside the table, so the
    contact ``locate`` would find (always at such a τ) is not a bounce: the exact outcome, without locating.

    The sub-step's position is p0 + τ v0 + τ²/6 (a₁ + a₂ + a₃) with stage accelerations
    |aᵢ| ≤ k|uᵢ|² + |C_M ω| |uᵢ| + g at stage velocities |u₂| ≤ |v0| + h|a₁|/2, |u₃| ≤ |v0| + h|a₂|/2; a
    coordinate further from the table than h |v0_i| + h²/6 Σ|aᵢ| (plus a rounding margin) stays off it.
    """
    x, y, _, vx, vy, vz = s0
    kd, mx, my, mz, g = c
    spin = math.sqrt(mx * mx + my * my + mz * mz)
    u = math.sqrt(vx * vx + vy * vy + vz * vz)
    a1 = (kd * u + spin) * u + g
    u2 = u + 0.5 * h * a1
    a2 = (kd * u2 + spin) * u2 + g
    u3 = u + 0.5 * h * a2
    a3 = (kd * u3 + spin) * u3 + g
    reach = h * h / 6.0 * (a1 + a2 + a3) * (1.0 + 1e-9) + 1e-9
    return abs(x) - h * abs(vx) - reach > m[4] or abs(y) - h * abs(vy) - reach > m[5]


@jit
def bounce_in(s0, s1, h, c, m):
    """(True, τ, state at contact) if the ball bottom reaches the table top within this step, else (False, 0, s1)."""
    contact_z = m[3]
    g1 = s1[2] - contact_z
    if g1 > 0:
        return False, 0.0, s1
    g0 = s0[2] - contact_z
    if g0 <= 0:
        # Starting in contact: a filter estimate a little low at the bounce, moving down, bounces now. Moving
        # up it has just bounced (the bounced state sits exactly on the table); centre below the top: under it.
        if s0[5] < 0 and g0 > -m[6] and over_table(s0, m):
            return True, 0.0, s0
        return False, 0.0, s1
    if off_table_throughout(s0, h, c, m):
        return False, 0.0, s1  # wherever in the step the ball reaches the table plane, it is beside the table
    tau, s = locate(s0, g0, g1, h, 2, contact_z, c)
    if over_table(s, m):
        return True, tau, s
    return False, 0.0, s1


@jit
def advance(s, w, c, t, h, bounce, crossing, plane_y, direction, first, m, bounces, nb):
    """Advance the ball (s, w, c at time t) by h, bouncing on the table if ``bounce``; with ``crossing``, stop at the
    crossing of the plane y = plane_y moving in ``direction`` if it is within the step. ``first``: the RK4 step of
    length h from s, already taken. Bounces are appended to the rows of ``bounces`` from row nb on.

    Returns (crossed, s, w, c, t, nb) after the step. A step holds at most one bounce: the bounced state starts
    the rest of the step on the table moving up, which the contact test ignores (ballistics' docstring on rolling).
    """
    remaining = h
    s1 = first
    while True:
        s0 = s
        hit = False
        seg_len, seg_end = remaining, s1
        if bounce and s1[2] <= m[3]:   # cheap test first: most steps end above the table plane
            hit, tau, at = bounce_in(s0, s1, remaining, c, m)
            if hit:
                seg_len, seg_end = tau, at
        if crossing:
            g0 = s0[1] - plane_y
            g1 = seg_end[1] - plane_y
            if g0 * direction < 0 <= g1 * direction:
                tau, s = locate(s0, g0, g1, seg_len, 1, plane_y, c)
                return True, s, w, c, t + tau, nb
        if not hit:
            return False, s1, w, c, t + remaining, nb
        t += seg_len
        remaining -= seg_len
        v_out, w = table_bounce(seg_end[3], seg_end[4], seg_end[5], w[0], w[1], w[2], m[6], m[7], m[8])
        row = bounces[nb]
        row[0] = t
        for i in range(6):
            row[1 + i] = seg_end[i]
        for i in range(3):
            row[7 + i] = v_out[i]
        nb += 1
        s = (seg_end[0], seg_end[1], seg_end[2], v_out[0], v_out[1], v_out[2])
        c = coefficients(w, m)
        if remaining <= 0:
            return False, s, w, c, t, nb
        s1 = rk4(s, remaining, c)


@jit
def n_steps(duration, dt):
    # The 1e-9 keeps a duration that is a multiple of dt (up to rounding) from gaining an extra tiny step.
    return max(1, math.ceil(duration / dt - 1e-9))


@jit
def propagate_final(x, y, z, vx, vy, vz, wx, wy, wz, duration, dt, bounce, m):
    """The state (9 floats: p, v, ω) after ``duration`` in equal steps of at most dt, and the bounce rows."""
    s, w = (x, y, z, vx, vy, vz), (wx, wy, wz)
    c = coefficients(w, m)
    n = n_steps(duration, dt) if duration > 0 else 0
    h = duration / n if n else 0.0
    bounces = np.empty((n, BOUNCE_COLUMNS))
    nb, t = 0, 0.0
    for _ in range(n):
        _, s, w, c, t, nb = advance(s, w, c, t, h, bounce, False, 0.0, -1, rk4(s, h, c), m, bounces, nb)
    return (s[0], s[1], s[2], s[3], s[4], s[5], w[0], w[1], w[2]), bounces[:nb]


@jit
def positions_at(x, y, z, vx, vy, vz, wx, wy, wz, t0, times, max_step, m):
    """Positions (len(times), 3) at each of ``times`` of the ball with state (p, v, ω) at t0, each from the state at
    the time before by `propagate_final` over the gap, in steps of at most max_step (and at least 1 µs), table
    bounces included."""
    out = np.empty((len(times), 3))
    s = (x, y, z, vx, vy, vz, wx, wy, wz)
    t = t0
    for i in range(len(times)):
        gap = times[i] - t
        s, _ = propagate_final(s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], gap,
                               min(max(gap, 1e-6), max_step), True, m)
        out[i, 0], out[i, 1], out[i, 2] = s[0], s[1], s[2]
        t = times[i]
    return out


@jit
def propagate_grid(x, y, z, vx, vy, vz, wx, wy, wz, duration, dt, bounce, m):
    """States (n + 1, 6) and spins (n + 1, 3) on the grid of ``duration`` in n equal steps of at most dt, and
    the bounce rows."""
    s, w = (x, y, z, vx, vy, vz), (wx, wy, wz)
    c = coefficients(w, m)
    n = n_steps(duration, dt) if duration > 0 else 0
    h = duration / n if n else 0.0
    states, spins = np.empty((n + 1, 6)), np.empty((n + 1, 3))
    bounces = np.empty((n, BOUNCE_COLUMNS))
    nb, t = 0, 0.0
    for i in range(n + 1):
        if i:
            _, s, w, c, t, nb = advance(s, w, c, t, h, bounce, False, 0.0, -1, rk4(s, h, c), m, bounces, nb)
        for j in range(6):
            states[i, j] = s[j]
        for j in range(3):
            spins[i, j] = w[j]
    return states, spins, bounces[:nb]


@jit
def crossing(x, y, z, vx, vy, vz, wx, wy, wz, plane_y, direction, max_time, dt, bounce, m):
    """The first crossing of the plane y = plane_y moving in ``direction`` within max_time, in steps of dt from
    t = 0 (the last one cut at max_time): (found, time, state, spin, bounce rows); the last state if not found.
    ``crossings`` with one plane."""
    found, times, states, spins, counts, rows = crossings(x, y, z, vx, vy, vz, wx, wy, wz, np.array([plane_y]),
                                                          direction, max_time, dt, bounce, m)
    st, sw = states[0], spins[0]
    # plain floats, as a Python caller's arithmetic on them is fastest
    return (bool(found[0]), float(times[0]),
            (float(st[0]), float(st[1]), float(st[2]), float(st[3]), float(st[4]), float(st[5])),
            (float(sw[0]), float(sw[1]), float(sw[2])), rows[:counts[0]])


@jit
def crossings(x, y, z, vx, vy, vz, wx, wy, wz, planes, direction, max_time, dt, bounce, m):
    """The first crossing of each plane y = planes[k] moving in ``direction`` within max_time, from one flight in
    steps of dt from t = 0 (the last one cut at max_time): (found (n,), time (n,), state (n, 6), spin (n, 3),
    bounce rows before each crossing (n,), bounce rows); a plane not found has the flight's last state and time.
    Each plane's figures are those of its own flight integrated alone, bit for bit: every plane sees the same
    steps, and a step in which a plane is crossed is located for it from the step's start as alone.

    Fast path: a step without a bounce that crosses no plane is the same RK4 step that ``advance`` would take
    (``rk4`` written out on local floats, operation for operation, so the result is bit-identical), taken here
    without its bookkeeping; any other step (a bounce, or a crossing inside it) goes through ``advance`` from the
    same state, reusing that first RK4 step.
    """
    n = len(planes)
    found = np.zeros(n, dtype=np.bool_)
    times = np.empty(n)
    states, spins = np.empty((n, 6)), np.empty((n, 3))
    counts = np.zeros(n, dtype=np.int64)
    left = n
    w = (wx, wy, wz)
    c = coefficients(w, m)
    bounces = np.empty((math.ceil(max_time / dt) + 1, BOUNCE_COLUMNS))
    nb, t = 0, 0.0
    contact_z = m[3]
    sq = math.sqrt
    nk, mx, my, mz, g = c
    nk = -nk
    hh, p, q = 0.5 * dt, dt * dt / 6.0, dt / 6.0
    while t < max_time and left:
        h = max_time - t
        if dt <= h:
            h = dt
        elif h <= 1e-12:
            break
        else:  # the last step, cut at max_time
            hh, p, q = 0.5 * h, h * h / 6.0, h / 6.0
        k = nk * sq(vx * vx + vy * vy + vz * vz)
        a1x = k * vx + my * vz - mz * vy
        a1y = k * vy + mz * vx - mx * vz
        a1z = k * vz + mx * vy - my * vx - g
        ux, uy, uz = vx + hh * a1x, vy + hh * a1y, vz + hh * a1z
        k = nk * sq(ux * ux + uy * uy + uz * uz)
        a2x = k * ux + my * uz - mz * uy
        a2y = k * uy + mz * ux - mx * uz
        a2z = k * uz + mx * uy - my * ux - g
        ux, uy, uz = vx + hh * a2x, vy + hh * a2y, vz + hh * a2z
        k = nk * sq(ux * ux + uy * uy + uz * uz)
        a3x = k * ux + my * uz - mz * uy
        a3y = k * uy + mz * ux - mx * uz
        a3z = k * uz + mx * uy - my * ux - g
        ux, uy, uz = vx + h * a3x, vy + h * a3y, vz + h * a3z
        k = nk * sq(ux * ux + uy * uy + uz * uz)
        a4x = k * ux + my * uz - mz * uy
        a4y = k * uy + mz * ux - mx * uz
        a4z = k * uz + mx * uy - my * ux - g
        y1 = y + h * vy + p * (a1y + a2y + a3y)
        z1 = z + h * vz + p * (a1z + a2z + a3z)
        s0 = (x, y, z, vx, vy, vz)
        s1 = (x + h * vx + p * (a1x + a2x + a3x), y1, z1, vx + q * (a1x + 2.0 * (a2x + a3x) + a4x),
              vy + q * (a1y + 2.0 * (a2y + a3y) + a4y), vz + q * (a1z + 2.0 * (a2z + a3z) + a4z))
        # a step ending at the table plane may hold a bounce: from above it is located in ``advance``; from at or
        # below it (a ball past the table, falling) ``bounce_in`` decides without locating anything
        slow = bounce and z1 <= contact_z and (z > contact_z or bounce_in(s0, s1, h, c, m)[0])
        for i in range(n):
            if found[i] or not (slow or (y - planes[i]) * direction < 0 <= (y1 - planes[i]) * direction):
                continue
            crossed, s, sw, _, st, snb = advance(s0, w, c, t, h, bounce, True, planes[i], direction, s1, m,
                                                  bounces, nb)
            if crossed:
                found[i], times[i], counts[i] = True, st, snb
                for j in range(6):
                    states[i, j] = s[j]
                for j in range(3):
                    spins[i, j] = sw[j]
                left -= 1
        if slow:
            _, s, w, c, t, nb = advance(s0, w, c, t, h, bounce, False, 0.0, direction, s1, m, bounces, nb)
            x, y, z, vx, vy, vz = s
            nk, mx, my, mz, g = c
            nk = -nk
        else:
            x, y, z, vx, vy, vz = s1
            t += h
    for i in range(n):
        if not found[i]:
            times[i], counts[i] = t, nb
            states[i, 0], states[i, 1], states[i, 2], states[i, 3], states[i, 4], states[i, 5] = x, y, z, vx, vy, vz
            spins[i, 0], spins[i, 1], spins[i, 2] = w[0], w[1], w[2]
    return found, times, states, spins, counts, bounces[:nb]
