"""The strike driven by the hitting dynamical system of Khansari-Zadeh & Billard (2011) instead of the DMP.

In joint space: each strike of the library gets a `HittingDS` learned from its demonstration's final approach
(`approach`: the strike segment's 7-D joint positions and velocities from where its distance to the hitting
posture starts to fall for good; target the demonstrated joint hitting posture). For a plan the field is moved
onto the plan's joint hitting posture (translated: ξ − q_goal + q_hit) and, near it, turned onto the direction of
the plan's joint hitting velocity (`MixedField`); the stroke starts from the demonstrated approach's start, moved
likewise (`SedsLibrary.start_state`, where the swing back ends), or from wherever the arm is when there is
no time to swing back. The stroke begins the DMP's strike time before the hit, and the timing law below spreads
it over that time. Joint space, not the racket's Cartesian space
with the IK, because the planner already hands over the joint hitting state (IK solved once per plan, with the
strike's preferred posture), the demonstration is a joint trajectory, and a Cartesian field would need the IK at
500 Hz inside the loop, where the arm's redundancy (7 joints, a 6-D racket pose) lets the posture drift and a
joint limit is met without warning.

A mixture of strikes (`strategy.selection = "mixture"`) mixes their fields with the gating's shares: every
field passes the same target along the same direction, so their weighted sum does too.

**Meeting the ball at the planned time.** The DS has no clock; the ball does. The field gives the path (its
streamline from wherever the reference is) and the direction at the target; the speed along the path is set by
a timing law from the path length left L and the time left T: s = 2 L / T − v_hit, the speed from which a
uniform acceleration covers L in T and arrives at the hitting speed v_hit. Recomputed at every control step from
the current state, it holds the arm while the path needs less than the time left, catches up after a
perturbation (at most MAX_SPEED_RATIO × v_hit), and hands over to the hitting speed between twice the lock
radius and the lock radius of the target. L is measured by one rollout of the streamline at the start (again when the goal has moved), the
progress along the field counted off it.

Why not the seed's strength factor v(ξ), scaled: it is the regression of the demonstrated speed on the position,
and a demonstrated strike starts at rest, so v is ~0 at the demonstrated start and falls to its floor (5 % of the
mean speed, 0.11 rad/s here) everywhere away from the demonstrated path: from the rest posture toward a new
hitting posture the field crawled at 0.11 rad/s for more than a second.

**Feedback.** The reference state ξ is pulled toward the measured joint angles at `PULL_RATE` beyond twice the
lock radius, less and less from there to the lock radius: after a perturbation the stroke goes on from where the arm is (the DS property), instead of a reference
that runs on ahead of it as a time-indexed primitive does.

**Acceleration.** The reference turns toward the field's velocity no faster than `strategy.max_swing_accel` in any
joint (`SedsStrike._turn`): a field learned from one demonstration turns sharply where its Gaussians hand over
to each other away from the demonstrated path.
"""

from __future__ import annotations

import functools
import hashlib
import math

import numpy as np

from wam_tt.primitives.seds import HittingDS
from wam_tt.strategy.library import Strike

#: Gaussian components of each strike's target field and speed model; a strike demonstration is one smooth
#: stroke of 226 samples, which three components follow (fitting: ~2 s per strike)
N_COMPONENTS = 3
#: every second sample of the 500 Hz demonstration (halves the fit; the stroke's shape is unchanged)
SUBSAMPLE = 2
MAX_ITER = 500
#: the HittingDS funnel onto the hitting direction reaches this share of the stroke's extent (the diagonal of its
#: bounding box in joint space) from the target, and fades out over as much again. The primitive's default, 20 %,
#: turned the streamlines from the arm's start onto the hitting direction within a few centimetres at several
#: rad/s (thousands of rad/s²); half the extent spreads the turn over the last part of the stroke
FUNNEL_SHARE = 0.5
#: the funnel's lateral rate m and backward drift β (the primitive's defaults are 6 and 4). From the rest posture,
#: which lies beside and ahead of the hitting plane, the stroke's path bent with a curvature of 18 /rad where
#: the funnel took over (at 4 rad/s some 300 rad/s²); m = β = 2 halves it (9 /rad) and keeps the streamline
#: from the demonstrated start within 0.016 rad of the demonstration
FUNNEL_RATE = 2.0
FUNNEL_BACKWARD = 2.0
#: within this share of the extent of the target the field runs at the hitting speed (the lock radius)
LOCK_SHARE = 0.2
#: and at most this far [rad]: the pull toward the arm lets go from twice it, and on the library's longest
#: approaches (1.25 rad across) twice a fifth of the extent is 0.5 rad, the last 0.17 s of a serve: stalled
#: there, the arm fell 0.1 rad behind a reference that no longer waited for it
MAX_LOCK_RADIUS = 0.1
#: at most this many Euler sub-steps per control step (taken only near the target)
MAX_SUBSTEPS = 8
#: the timing law asks for at most this multiple of the hitting speed along the path (a late stroke that asks for
#: more loses the arm: it lagged the reference by 0.2-0.3 rad at 10-15 rad/s)
MAX_SPEED_RATIO = 1.5
#: the shortest stroke after a swing back [s]: a demonstrated approach (0.66 rad for the forehand) from rest at a
#: uniform acceleration to a hitting speed of 4.5 rad/s takes 0.3 s
MIN_STROKE_TIME = 0.3
#: the timing law's guidance ends this long before the lock radius is due [s] (see `SedsStrike._asked_speed`)
MIN_GUIDANCE_TIME = 0.02
#: time constant with which a re-measured path length takes over from the progress counted [s]
PATH_BLEND = 0.03
#: the path rollout's step along the streamline [rad]
PATH_STEP = 0.01
#: the path left is measured again when the goal has moved this far since it was last measured [rad]
RETARGET_DISTANCE = 0.05
#: the rollout gives up after this much path [rad] (a streamline that has not reached its target by then won't)
PATH_HORIZON = 6.0
#: a step is the hit when the hitting plane lies within this many steps along the velocity (as in HittingDS)
HIT_LOOKAHEAD = 1.5
#: the pull of the reference toward the measured joint angles [1/s]: 50 ms, the scale of the perturbations
PULL_RATE = 20.0
#: time constant of the path speed's response to the timing law [s]: a jump in the asked speed (after a
#: perturbation) would ask for an acceleration step the motors cannot give
SPEED_FILTER = 0.02


def approach(strike: Strike) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated stroke's final approach (joint positions and velocities): its strike segment from the
    last sample after which the distance to the hitting posture only falls. A SEDS field's distance to its target
    falls along every trajectory, so it cannot learn a stroke that first winds up away from it (one of the
    library's, `high`, does over its first 0.26 s); that part is left to the swing back."""
    segment = strike.demo.segment("strike")
    q, qd = strike.demo.q[segment], strike.demo.qd[segment]
    falling = np.diff(np.linalg.norm(q - q[-1], axis=1)) < 0
    start = len(falling)
    while start > 0 and falling[start - 1]:
        start -= 1
    return np.ascontiguousarray(q[start:], dtype=float), np.ascontiguousarray(qd[start:], dtype=float)


def _extent(q: np.ndarray) -> float:
    """The diagonal of a stroke's bounding box in joint space [rad]."""
    return float(np.linalg.norm(q.max(0) - q.min(0)))


@functools.lru_cache(maxsize=32)
def _fit(digest: str, q: bytes, qd: bytes, n: int) -> HittingDS:
    positions = np.frombuffer(q).reshape(-1, n)
    velocities = np.frombuffer(qd).reshape(-1, n)
    return HittingDS(N_COMPONENTS, seed=0, subsample=SUBSAMPLE, max_iter=MAX_ITER,
                     funnel_radius=FUNNEL_SHARE * _extent(positions), funnel_rate=FUNNEL_RATE,
                     funnel_backward=FUNNEL_BACKWARD).fit([positions], [velocities], positions[-1])


def hitting_ds(q: np.ndarray, qd: np.ndarray) -> HittingDS:
    """The HittingDS of a demonstrated approach, learned once per process (cached by the demonstration's bytes:
    two strikes from the same file share one fit).

    Shared between trials: `MixedField` configures its direction and speed before every use, so nothing of one
    trial's configuration survives into another's."""
    digest = hashlib.sha1(q.tobytes() + qd.tobytes()).hexdigest()
    return _fit(digest, q.tobytes(), qd.tobytes(), q.shape[1])


def _cosine_fade(u: float) -> float:
    """1 for u <= 0, 0 for u >= 1, a half cosine between."""
    return 0.5 * (1.0 + math.cos(math.pi * min(max(u, 0.0), 1.0)))


def _lock_ramp(distance: float, lock_radius: float) -> float:
    """0 within the lock radius, 1 beyond twice it, linear between: how much of the timing law and of the pull
    toward the arm a stroke at this distance from its target keeps."""
    return min(max(distance / lock_radius - 1.0, 0.0), 1.0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


class MixedField:
    """The unit field E of the strikes' hitting systems, mixed by their shares, moved onto one goal, and turned
    onto one hitting direction near it.

    Each system's field is translated onto the goal; it is turned by R(u_c, u_d) (`HittingDS.configure`) only
    within its turn radius of the goal, and blended (cosine) into the untouched field out to twice that. Turning
    the whole field, as the seed does in the 3-D putter space, turns the stroke's start too: in joint space a
    0.4-1 rad stroke turned by the 10-30° between demonstrated and planned joint velocities moves its start by
    0.1-0.5 rad, and with every new plan during the swing back (measured: the swing back ended 0.23-0.65 rad
    from the start its last plan asked for)."""

    def __init__(self, systems: list[HittingDS], shares: list[float], lock_radius: float,
                 turn_radii: list[float]):
        self.systems, self.shares, self.lock_radius, self.turn_radii = systems, shares, lock_radius, turn_radii
        self.goal = systems[0].target.copy()
        self.direction = systems[0].direction
        self.speed = systems[0].speed

    def configure(self, goal: np.ndarray, goal_velocity: np.ndarray) -> None:
        """Target the joint hitting posture `goal`, passed along the joint hitting velocity `goal_velocity`."""
        self.speed = float(np.linalg.norm(goal_velocity))
        self.goal = np.asarray(goal, float).copy()
        self.direction = np.asarray(goal_velocity, float) / max(self.speed, 1e-9)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """E(x): the direction of the mixed velocity field v E at x (a unit vector)."""
        out = np.zeros_like(x)
        r = self.distance(x)
        speed = max(self.speed, 1e-3)
        for system, share, turn in zip(self.systems, self.shares, self.turn_radii):
            local = x - self.goal + system.target
            w = _cosine_fade(r / turn - 1.0)
            e = np.zeros_like(x)
            if w > 0.0:
                system.configure(direction=self.direction, speed=speed)
                e += w * _unit(system.velocity(local))
            if w < 1.0:
                system.configure(direction=system.demonstrated_direction, speed=speed)
                e += (1.0 - w) * _unit(system.velocity(local))
            out += share * e
        return _unit(out)

    def distance(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(x - self.goal))

    def ahead(self, x: np.ndarray) -> float:
        """The signed distance of x past the hitting plane (through the goal, normal to the hitting direction)."""
        return float((x - self.goal) @ self.direction)

    def hits(self, x: np.ndarray, step: np.ndarray) -> bool:
        """Whether moving by `step` from x meets the hitting plane from behind, near the target (a start ahead of
        the plane, or beside it, is carried round behind it by the field first)."""
        ahead, rate = self.ahead(x), float(step @ self.direction)
        return ahead < 0.0 < rate and -ahead <= HIT_LOOKAHEAD * rate and self.distance(x) < self.lock_radius


class SedsLibrary:
    """The hitting systems of a strike library, and where and for how long each stroke runs for a plan."""

    def __init__(self, strikes: list[Strike]):
        approaches = [approach(k) for k in strikes]
        self.systems = [hitting_ds(q, qd) for q, qd in approaches]
        #: the demonstrated start of each approach and its velocity, relative to the hitting posture and speed
        self.starts = [q[0] - q[-1] for q, _ in approaches]
        self.start_speeds = [float(np.linalg.norm(qd[0]) / np.linalg.norm(qd[-1])) for _, qd in approaches]
        self.path_lengths = [float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()) for q, _ in approaches]
        #: within LOCK_SHARE of each approach's extent of the target the field runs at the hitting speed; within
        #: FUNNEL_SHARE it is turned onto the plan's hitting direction
        self.lock_radii = [min(LOCK_SHARE * _extent(q), MAX_LOCK_RADIUS) for q, _ in approaches]
        self.turn_radii = [FUNNEL_SHARE * _extent(q) for q, _ in approaches]

    def lead(self, mix: list[tuple[int, float]], goal_velocity: np.ndarray, strike_time: float) -> float:
        """How long before the hit the stroke begins: the time its demonstrated approach (its path length L,
        mixed) needs under the timing law from its demonstrated start speed σ v to the planned hitting speed v,
        3 L / ((1 + 2 σ) v) (it sets off with no acceleration: `SedsStrike._asked_speed`), within [MIN_STROKE_TIME, strike_time]. The swing back takes the
        time before it, so that the stroke starts from its approach's demonstrated start: from the rest posture
        the field's path is not the demonstrated one (on launcher balls it wound J1 back and turned it round in
        the last 0.05-0.1 s at 3.5 times the DMP's accelerations)."""
        length = sum(share * self.path_lengths[i] for i, share in mix)
        start_share = sum(share * self.start_speeds[i] for i, share in mix)
        need = 3.0 * length / (max(float(np.linalg.norm(goal_velocity)), 1e-6) * (1.0 + 2.0 * start_share))
        return float(np.clip(need, MIN_STROKE_TIME, strike_time))

    def start_state(self, mix: list[tuple[int, float]], goal: np.ndarray, goal_velocity: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Where the stroke starts and how fast: each approach's demonstrated start moved with its field onto
        the plan's hitting posture, moving along the field there at its demonstrated share of the hitting speed;
        mixed."""
        field = self.field(mix)
        field.configure(goal, goal_velocity)
        speed = float(np.linalg.norm(goal_velocity))
        q = goal + sum(share * self.starts[i] for i, share in mix)
        return q, sum(share * self.start_speeds[i] for i, share in mix) * speed * field(q)

    def field(self, mix: list[tuple[int, float]]) -> MixedField:
        return MixedField([self.systems[i] for i, _ in mix], [share for _, share in mix],
                          min(self.lock_radii[i] for i, _ in mix), [self.turn_radii[i] for i, _ in mix])


class SedsStrike:
    """One stroke: the reference (ξ, ξ̇, ξ̈) along the mixed field, timed to the planned hit, at the control rate.

    ξ̇ = s E(ξ) + pull: the path is the field's streamline from wherever the reference is, its speed s is set
    by the timing law (`_asked_speed`) and the reference is pulled toward the measured joints.
    """

    def __init__(self, field: MixedField, dt: float, max_joint_speed: float, max_joint_accel: float):
        self.field, self.dt = field, dt
        self.max_joint_speed = max_joint_speed   # [rad/s] no joint of the reference moves faster
        self.max_joint_accel = max_joint_accel   # [rad/s²] nor changes its speed faster (`_turn`)
        self.passed = False
        self.speed = 0.0
        self._path = 0.0
        self._path_error = 0.0

    def start(self, t: float, q: np.ndarray, qd: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray,
              hit_time: float) -> None:
        self.field.configure(goal, goal_velocity)
        self._x = np.asarray(q, float).copy()
        self._velocity = np.asarray(qd, float).copy()
        # the speed the stroke has along the field's direction when it takes over
        self.speed = max(float(self._velocity @ self.field(self._x)), 0.0)
        self._lateral = self._velocity - self.speed * self.field(self._x)
        self.hit_time = hit_time
        self._measure_path()
        self._path_error = 0.0

    def retarget(self, goal: np.ndarray, goal_velocity: np.ndarray, hit_time: float) -> None:
        self.field.configure(goal, goal_velocity)
        self.hit_time = hit_time
        if float(np.linalg.norm(self.field.goal - self._measured_goal)) > RETARGET_DISTANCE:
            self._measure_path()

    def _measure_path(self) -> None:
        """The path length from the reference to the target along the field's streamline (one rollout in steps
        of PATH_STEP); the progress along the field from here on is counted off it."""
        f = self.field
        x, length = self._x.copy(), 0.0
        for _ in range(int(PATH_HORIZON / PATH_STEP)):
            step = PATH_STEP * f(x)
            if f.hits(x, step):
                length += PATH_STEP * -f.ahead(x) / float(step @ f.direction)
                break
            x = x + step
            length += PATH_STEP
        # a re-measured path takes over gradually (PATH_BLEND): at once, a 0.07 rad jump 30 ms before the hit
        # asked the timing law for 450 rad/s² in one step
        self._path_error = self.path_left() - length
        self._path, self._measured_goal = length, f.goal.copy()

    def path_left(self) -> float:
        """The path length from the reference to the target [rad]."""
        return max(self._path + self._path_error, 0.0)

    def _asked_speed(self, x: np.ndarray, time_left: float, lag: float) -> float:
        """The path speed at the next control step. Guidance to the lock radius, crossed at the hitting speed
        v_hit (the path within it is ~straight): the cubic in time from the path speed s now to v_hit there,
        covering the path L to it in the time T left to it, planned again at every step from the current state;
        its acceleration now is a = (6 L − 4 s T − 2 v_hit T) / T². From rest it sets off when T = 3 L / v_hit,
        with no acceleration, holds before (a < 0 at s = 0), and asks for more when late (at most MAX_SPEED_RATIO
        v_hit); in its last MIN_GUIDANCE_TIME it keeps its speed. Within the lock radius, the hitting speed, and
        between it and twice it (in distance or in time at the hitting speed) a linear blend of the two: near the
        lock radius the guidance divides a short path by a short time.

        The law it replaced, s = 2 L / T − v_hit (the speed from which a uniform acceleration arrives at v_hit),
        set off only at T = 2 L / v_hit: every later plan that slowed the hit or brought it forward left it late
        (launcher ball 1: 0.16 s before the hit, the bounce's plan 26 ms earlier at 3.5 instead of 4.6 rad/s),
        and from rest a late stroke jumped to its speed at once."""
        f, dt, s = self.field, self.dt, self.speed
        v_hit = f.speed
        limit = min(self.max_joint_speed / max(float(np.max(np.abs(f(x)))), 1e-9), MAX_SPEED_RATIO * v_hit)
        locked = min(v_hit, limit)
        # locked only when the hit is near in time too: a plan after the bounce can move the goal onto the
        # reference with a third of a second left (a real serve: 0.25 rad from it 0.37 s before the hit), and at
        # the hitting speed from there it passed the target 0.11 s early
        share = max(_lock_ramp(f.distance(x), f.lock_radius), _lock_ramp(v_hit * time_left, f.lock_radius))
        if share <= 0.0:
            return locked
        length = self.path_left() + lag - f.lock_radius
        time_to_lock = time_left - f.lock_radius / max(v_hit, 1e-6)
        if time_to_lock <= MIN_GUIDANCE_TIME:
            # (nearly) out of guidance time short of the lock radius: keep the speed and let the blend hand over
            # to the hitting speed. The cubic's acceleration grows as 1 / T²: in its last few milliseconds it
            # swung between stopping and the fastest, and stepped the speed by 0.2 rad/s in one control step
            law = s
        else:
            a = (6.0 * length - 4.0 * s * time_to_lock - 2.0 * v_hit * time_to_lock) / time_to_lock ** 2
            law = float(np.clip(s + a * dt, 0.0, limit))
        return share * law + (1.0 - share) * locked

    def _turn(self, velocity: np.ndarray) -> np.ndarray:
        """The velocity the reference takes toward the field's `velocity` within one control step, no joint
        faster than max_joint_accel. A SEDS field learned from one demonstration turns sharply where the
        responsibility of its Gaussians passes from one to the next away from the demonstrated path (measured:
        0.7 rad of direction over 3 mm of joint space, 800 rad/s² in one step on launcher ball 23; p95 of the
        strikes' peak 611 rad/s² over 100 launcher balls): the reference follows the turn at the limit."""
        change = velocity - self._velocity
        largest = float(np.max(np.abs(change)))
        cap = self.max_joint_accel * self.dt
        return velocity if largest <= cap else self._velocity + change * (cap / largest)

    def step(self, t: float, q_measured: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at control time t; the reference is then advanced to the next control step."""
        f, dt = self.field, self.dt
        x = self._x
        direction = f(x)
        # the law times the arm, not the reference: the path left is counted from the measured joints (the
        # reference's path left plus how far the arm lags it along the field). Timed from the reference, a stroke
        # stalled 0.15 s before the hit left the arm 0.04 rad behind a reference that arrived on time
        lag = 0.0 if q_measured is None else float((x - np.asarray(q_measured, float)) @ direction)
        asked = self._asked_speed(x, self.hit_time - t, lag)
        self._lateral *= math.exp(-dt / SPEED_FILTER)   # a start velocity off the field's direction dies out
        self._path_error *= math.exp(-dt / PATH_BLEND)
        velocity = self._turn(asked * direction + self._lateral)
        # the speed along the field that the reference has (the asked one, unless the turn held it back): the
        # timing law's next step starts from it
        self.speed = max(float(velocity @ direction), 0.0)
        acceleration = (velocity - self._velocity) / dt
        self._velocity = velocity
        out = (x.copy(), velocity.copy(), acceleration)
        # the pull lets go within the lock radius: there the field turns onto the hitting direction, and a
        # lagging arm pulling the reference sideways would keep it from arriving along it
        pull_rate = PULL_RATE * _lock_ramp(f.distance(x), f.lock_radius)
        pull = 0.0 if q_measured is None else pull_rate * (np.asarray(q_measured, float) - x)
        # Euler steps of at most a quarter of the distance to the target: near it the field turns within one
        # control step's travel, and a longer step overshoots sideways, back and forth
        n = min(int(np.ceil(4.0 * dt * float(np.linalg.norm(velocity)) / max(f.distance(x), 1e-9))), MAX_SUBSTEPS)
        h = dt / max(n, 1)
        self.passed = False
        for i in range(max(n, 1)):
            e = direction if i == 0 else f(x)
            step = h * ((velocity if i == 0 else self.speed * e + self._lateral) + pull)
            if f.hits(x, step):
                self.passed = True
                break
            self._path -= float(step @ e)   # progress along the field (a pull back counts against it)
            x = x + step
        self._x = x
        return out
