"""The racket's blade over the table: how high a stroke passes over the table's top, and the lift that raises it.

A demonstrated stroke moved onto a hitting point over the table (`Strike.start_offset`) comes up to the ball from
where its demonstration swung from, below and behind the ball, and for a ball over the table that is inside the
table. Measured on 500 rally balls (`configs/real_balls.toml`): the racket struck the table before the hit in 74,
61 of them struck at once from rest, their blades 1-24 cm into the table's end 0.2-0.4 s into the stroke.

`Lift` is what the supervisor adds to such a stroke: a joint-space via offset made of smooth bumps, each rising
from nothing at the strike's start to its peak and falling to nothing before the hit, so that the hit itself (the
posture, velocity and acceleration the plan asks there) is the primitive's alone. `TableClearance.lift` builds
it: at the stroke's lowest point over the table it moves the joints along the direction that raises the blade's
lowest point for the least torque of the motors (`raising`: the gradient of its height, from the racket's
Jacobian, in the metric of the mass matrix scaled by the torque limits), by as much as the blade is short of the
clearance asked, within the joints' range and a share of the speed and acceleration limits, and looks again, a
few bumps at most. The lift keeps its own clock, which the supervisor runs faster only when a re-plan brings the
hit too early for it. It is a via point in the sense of the movement-primitive literature (a coupling term added to
the primitive's output), planned once when the strike starts and again wherever the stroke is predicted
(`HitCost`), not a reactive avoidance. Measured with it: the racket struck the table first on 30 of those 500, and
22 more were returned (docs/strike_library.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wam_tt.config import RacketConfig, TableConfig
    from wam_tt.robot.model import RobotModel

#: bumps one stroke's lift is built from at most (each makes up the largest shortfall left)
MAX_BUMPS = 4
#: a bump rises over at least this long from the strike's start [s] (a faster rise asks more acceleration
#: than the stroke has to spare: 0.2 rad in 0.1 s peaks at 115 rad/s²)
MIN_RISE = 0.1
#: and falls to nothing over at least this long before its end [s]
MIN_FALL = 0.1
#: every bump has fallen to nothing this long before the hit [s]: the lift's fall asks accelerations that an arm
#: whose inertia is known to 5-10 % tracks a few centimetres late, and this leaves the tracking time to settle
#: (measured, paired on 500 rally balls and 200 serves: 0.1 s returned 356 and 169, 0.07 s 366 and 169, 0.05 s
#: 366 and 169 with the serves' p95 desired acceleration 145, 155 and 170 rad/s²)
GONE_BEFORE_HIT = 0.07
#: the share of the speed and acceleration limits the lift alone may take: planned on the strike's first plan, it
#: adds to a stroke that the re-plans move after it is planned (with no share of its own, lifts of 0.8 rad of the
#: wrist at 9 rad/s took one serve in four past 10 rad/s)
LIFT_SHARE = 0.6
#: linearised steps a swing back's end is raised in (`TableClearance.raised`)
RAISE_STEPS = 3
#: each bump lifts by this much more than the shortfall it makes up: the neighbouring samples of the lowest one
#: are lifted less (the bump's flanks), and the lift moves the racket sideways too
OVERLIFT = 1.25


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest-to-rest quintic 10s³ - 15s⁴ + 6s⁵ on s in [0, 1] (clipped outside), with its first two
    derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    s2 = s * s
    return (s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s2 * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))


def _smoothstep_float(s: float) -> tuple[float, float, float]:
    """`_smoothstep` of one s in [0, 1]."""
    s2 = s * s
    return s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s2 * (1.0 - s) ** 2, 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)


def _bump(peak: float, end: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bump's share (0-1) and its first two time derivatives at times `tau` since its start: up from 0 at 0 to 1
    at `peak`, down to 0 at `end`."""
    rise, drise, ddrise = _smoothstep(tau / peak)
    fall, dfall, ddfall = _smoothstep((tau - peak) / (end - peak))
    before = tau < peak
    return (np.where(before, rise, 1.0 - fall),
            np.where(before, drise / peak, -dfall / (end - peak)),
            np.where(before, ddrise / peak**2, -ddfall / (end - peak) ** 2))


class Lift:
    """A sum of bumps added to a strike's joint reference from `t0` on: bump k rises from 0 at t0 to its full
    `amplitude` (rad per joint) at t0 + peak, and falls back to 0 at t0 + end, with zero velocity and acceleration
    at all three instants."""

    def __init__(self, t0: float = 0.0):
        self.t0 = float(t0)
        self.peaks: list[float] = []
        self.ends: list[float] = []
        self.amplitudes: list[np.ndarray] = []

    def __bool__(self) -> bool:
        return bool(self.amplitudes)

    def add(self, peak: float, end: float, amplitude: np.ndarray) -> None:
        self.peaks.append(float(peak))
        self.ends.append(float(end))
        self.amplitudes.append(np.asarray(amplitude, float))

    def sample(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offset, its velocity and acceleration at absolute `times`: (T, n) each (n,) for a scalar time."""
        times = np.asarray(times, float)
        tau = np.atleast_1d(times - self.t0)
        n = self.amplitudes[0].size if self.amplitudes else 0
        out = [np.zeros((tau.size, n)) for _ in range(3)]
        for peak, end, amplitude in zip(self.peaks, self.ends, self.amplitudes):
            for acc, share in zip(out, _bump(peak, end, tau)):
                acc += share[:, None] * amplitude
        if times.ndim == 0:
            return out[0][0], out[1][0], out[2][0]
        return out[0], out[1], out[2]

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`sample` at one time, in plain floats per bump (the supervisor calls it at every control step of a
        lifted strike, where `sample`'s arrays cost ten times as much)."""
        tau = t - self.t0
        n = self.amplitudes[0].size if self.amplitudes else 0
        q, qd, qdd = np.zeros(n), np.zeros(n), np.zeros(n)
        for peak, end, amplitude in zip(self.peaks, self.ends, self.amplitudes):
            if not 0.0 < tau < end:
                continue
            if tau < peak:
                b, db, ddb = _smoothstep_float(tau / peak)
                share, rate, accel = b, db / peak, ddb / peak**2
            else:
                fall = end - peak
                b, db, ddb = _smoothstep_float((tau - peak) / fall)
                share, rate, accel = 1.0 - b, -db / fall, -ddb / fall**2
            q += share * amplitude
            qd += rate * amplitude
            qdd += accel * amplitude
        return q, qd, qdd


class TableClearance:
    """The blade (a disc of the racket's radius and thickness) against the table's top, from the brain's belief of
    both and its own kinematics."""

    def __init__(self, robot: RobotModel, table: TableConfig, racket: RacketConfig):
        self.robot, self.table, self.racket = robot, table, racket

    def near(self, ball_pos: np.ndarray) -> bool:
        """Whether a strike to a ball here can come near the table's top: it swings forward (+y) up to the ball,
        so a hit farther behind the table's end than a blade's width has its whole strike behind it."""
        return bool(ball_pos[1] > -self.table.length / 2 - 2.0 * self.racket.radius)

    def heights(self, postures: np.ndarray) -> np.ndarray:
        """The height of the blade's lowest point above the table's top at each posture (T,), inf where the blade
        is not over the table (nor within its radius of it)."""
        centre, rotation = self.robot.racket_pose(np.atleast_2d(postures))
        normal_z = np.abs(rotation[:, 2, 2])
        lowest = (centre[:, 2] - self.racket.radius * np.sqrt(np.maximum(0.0, 1.0 - normal_z ** 2))
                  - 0.5 * self.racket.thickness * normal_z)
        table, r = self.table, self.racket.radius
        over = (np.abs(centre[:, 0]) < table.width / 2 + r) & (np.abs(centre[:, 1]) < table.length / 2 + r)
        return np.where(over, lowest - table.height, np.inf)

    def clearance(self, postures: np.ndarray) -> float:
        """The least height of the blade above the table's top over the postures (inf where it never is over it)
        [m]."""
        return float(np.min(self.heights(postures))) if len(postures) else np.inf

    def height_gradient(self, q: np.ndarray) -> np.ndarray:
        """d(height of the blade's lowest point)/dq at one posture (nq,): the racket centre's vertical velocity
        row, and the tilt of the disc (its normal's vertical component n_z turns with the angular velocity
        columns: d n/dq_j = ω_j × n)."""
        _, rotation, jac = self.robot.racket_pose_and_jacobian(q)
        n = rotation[:, 2]
        dnz = jac[3, :] * n[1] - jac[4, :] * n[0]          # z of ω_j × n
        nz = n[2]
        sin = np.sqrt(max(1e-12, 1.0 - nz * nz))
        r, half = self.racket.radius, 0.5 * self.racket.thickness
        dh_dnz = r * nz / sin - half * np.sign(nz)
        return jac[2, :] + dh_dnz * dnz

    def raising(self, q: np.ndarray, height: float) -> np.ndarray:
        """The joint offset (nq,) that raises the blade's lowest point by `height` at posture q, to first order:
        along the direction that asks the least torque of the motors for their strength (the metric
        M diag(1/tau_max²) M, not the joints' own: the joints' own put 0.3 rad on the shoulder, which tracked it
        16 cm late; the inertia's alone put it all on the wrist's roll, at 190 rad/s²)."""
        grad = self.height_gradient(q)
        inertia = self.robot.mass_matrix(q) / self.robot.torque_limits[:, None]
        direction = np.linalg.solve(inertia.T @ inertia, grad)
        return direction * (height / float(grad @ direction))

    def raised(self, q: np.ndarray, clearance: float, limits: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Posture q, raised (`raising`, a few steps) until its blade is `clearance` over the table's top where it
        is over the table, as far as the joints' `limits` let it be; q itself where it is clear."""
        for _ in range(RAISE_STEPS):
            shortfall = clearance - self.heights(q)[0]
            if not shortfall > 0.0:
                break
            step = self.raising(q, shortfall)
            raised = q + step * _largest_scale(q[None], step[None], limits[0][None], limits[1][None])
            if np.allclose(raised, q):
                break
            q = raised
        return q

    def lift(self, t0: float, times: np.ndarray, stroke: tuple[np.ndarray, np.ndarray, np.ndarray], end: float,
             clearance: float, limits: tuple[np.ndarray, np.ndarray], max_speed: float, max_accel: float) -> Lift:
        """The lift that keeps a stroke's blade `clearance` over the table's top: `stroke` its positions,
        velocities and accelerations (T, n) at `times` (absolute, from its start t0 on), `end` the time since t0
        by which every bump has fallen to nothing. Shortfalls closer to the end than MIN_FALL, or to the start
        than MIN_RISE, are raised at the nearest instant that can be (by enough that they are raised there too);
        a bump that would take the stroke out of the joints' `limits` (lower, upper) [rad], or its speed or
        acceleration past `max_speed` [rad/s] or `max_accel` [rad/s²], is made smaller (its shortfall only
        partly made up: the hitting cost weighs what is left); empty where the stroke is clear or too short to
        lift."""
        lift = Lift(t0)
        tau = np.asarray(times, float) - t0
        if end < MIN_RISE + MIN_FALL:
            return lift
        liftable = tau <= end
        bounds = (limits, (-max_speed, max_speed), (-max_accel, max_accel))
        own = (LIFT_SHARE * max_speed, LIFT_SHARE * max_accel)
        for _ in range(MAX_BUMPS):
            offset = lift.sample(times) if lift else tuple(np.zeros_like(x) for x in stroke)
            q = stroke[0] + offset[0]
            shortfall = np.where(liftable, clearance - self.heights(q), -np.inf)
            k = int(np.argmax(shortfall))
            if shortfall[k] <= 0.0:
                break
            peak = float(np.clip(tau[k], MIN_RISE, end - MIN_FALL))
            share = float(_bump(peak, end, tau[k:k + 1])[0][0])
            if share < 0.25:
                # a shortfall at the stroke's very start or end: a bump cannot reach it without a jerk
                liftable &= np.arange(tau.size) != k
                continue
            amplitude = self.raising(q[k], OVERLIFT * shortfall[k] / share)
            bump = [part[:, None] * amplitude for part in _bump(peak, end, tau)]
            # the lift with this bump, as `sample` would sum it; the limits are checked on what it adds to the rest
            lifted = [o + added for o, added in zip(offset, bump)]
            scale = min(_largest_scale(x + o - added, added, *bound)
                        for x, o, added, bound in zip(stroke, lifted, bump, bounds))
            scale = min(scale, *(_largest_scale(o - added, added, -limit, limit)
                                 for o, added, limit in zip(lifted[1:], bump[1:], own)))
            if scale <= 0.0:
                break
            lift.add(peak, end, amplitude * scale)
        return lift


def _largest_scale(base: np.ndarray, added: np.ndarray, lower, upper) -> float:
    """The largest c in [0, 1] with lower <= base + c added <= upper wherever base itself is inside (where the
    stroke alone is outside, the lift is not what it is held to)."""
    lower, upper = np.broadcast_to(lower, base.shape), np.broadcast_to(upper, base.shape)
    inside = (base >= lower) & (base <= upper)
    up, down = inside & (added > 0.0), inside & (added < 0.0)
    bounds = np.concatenate([(upper[up] - base[up]) / added[up], (lower[down] - base[down]) / added[down], [1.0]])
    return float(max(0.0, bounds.min()))
