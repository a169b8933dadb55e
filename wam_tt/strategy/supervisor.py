"""The supervisory level: the movement stages of Mülling et al. 2010 around the hitting primitive.

await ──ball coming──▶ swing back ──strike start──▶ strike ──T──▶ follow through ──▶ return ──▶ await

- await: hold the rest posture until there is a plan (the brain plans once the filter sees a ball coming).
- swing back: a quintic to the state from which the strike is the demonstrated stroke offset to the plan
  (`_back_state`), timed to end when the strike must begin; it is re-aimed while the plan improves.
- strike: the acceleration-safe hitting primitive of Kober et al. 2010, learned from the demonstration's strike
  segment; its goal (joint hitting posture), goal velocity (joint hitting velocity) and duration (time left to
  the hit) are re-targeted at every new plan, without a jump in position or velocity (DMP.configure). The goal
  and goal velocity reach a new plan through a first-order filter (as the goal filter of Schaal's SL DMPs):
  the correction after the table bounce, often a few tenths of a radian, would otherwise ask for several
  hundred rad/s² in one step.
  The primitives start at their offset start (`Strike.start_offset` over the strike's duration), so that the
  stroke is the demonstrated one moved onto the plan; where the strike begins elsewhere (at once from rest, when
  a ball leaves no time to swing back, as every real serve does), the difference fades out by a quintic over
  80 % of the stroke rather than by the primitive's spring at its start. A stroke that would pass its blade
  lower than `strategy.strike_clearance` over the table's top is lifted there by a via offset that is gone by the
  hit (strategy.table_clearance).
  With `strategy.generator = "seds"` the strike is the hitting dynamical system instead (strategy.seds_strike:
  the same goal filter and strike time, the swing back to the start of its demonstrated approach, where its
  timing law holds it until its path needs the time left), and it ends when the stroke passes the hitting
  plane, not at T.
- follow through: from the state at the hit, a quintic that brings the arm to rest (the demonstration's
  follow-through time), instead of Kober's moving target running on: it cannot carry a joint into its stop.
- return: a quintic back to the rest posture over `return_time` (MPI: 1 s).

The supervisor sees only the current hitting plan (made by the planner from the ball filter's predictions)
and the joint encoders.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from wam_tt.compiled import jit
from wam_tt.primitives.dmp import DMP
from wam_tt.strategy import table_clearance
from wam_tt.strategy.demonstration import Quintic, quintic_coefficients
from wam_tt.strategy.hitting import HittingPlan
from wam_tt.strategy.library import Strike
from wam_tt.strategy.seds_strike import SedsLibrary, SedsStrike
from wam_tt.strategy.table_clearance import Lift

if TYPE_CHECKING:
    from wam_tt.config import StrategyConfig
    from wam_tt.strategy.table_clearance import TableClearance

STAGES = ("await", "swing_back", "strike", "follow_through", "return")
#: a hitting DS that has not passed its target this long after the planned hit has missed the ball: follow
#: through from where it is [s]
SEDS_LATE = 0.15
#: a strike whose gating weight is below this share is left out of the mix
MIN_SHARE = 1e-3
#: the difference between where a strike starts and its offset start fades out over this share of the strike:
#: done before the hit even when a later plan brings the hit this much earlier
CORRECTION_SHARE = 0.8
#: a strike is predicted (its lift planned, its cost weighed) at this many times (10 ms apart over 0.6 s)
STROKE_SAMPLES = 61


class Stroke(NamedTuple):
    """A strike's desired joint motion at STROKE_SAMPLES times over its duration, (T, n) each."""
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class SupervisorParams:
    """The stages' tunables, all from the configuration's `strategy` section (no defaults of their own)."""

    strike_time: float          # nominal strike duration [s]
    min_strike_time: float      # a later start than this before the hit is not attempted [s]
    follow_through_time: float  # [s]
    return_time: float          # [s] (MPI time2return)
    freeze_before_hit: float    # no re-targeting in the last moments [s]
    goal_filter_time: float     # time constant of the goal filter on re-targeting [s]
    max_start_speed: float      # fastest joint speed the swing back may hand over to the strike [rad/s]
    min_swing_back_time: float  # with less time than this before the strike, strike without a swing back [s]
    min_reaim_time: float       # the swing back is re-aimed at a new plan only this long before its end [s]
    generator: str              # what drives the strike: "dmp" (Kober 2010) or "seds" (the hitting DS)
    max_swing_speed: float      # the MPI limit on joint speed outside the hit [rad/s] (the seds reference's cap)
    max_swing_accel: float      # the MPI limit on joint acceleration [rad/s²] (the seds reference's cap)
    strike_clearance: float     # a DMP strike's blade is lifted to pass this high over the table's top [m] (0: off)
    #: weights per DoF of the strike primitive: its shape, not a tunable (a learned primitive file fixes it)
    n_weights: ClassVar[int] = 30

    @classmethod
    def from_config(cls, strategy: StrategyConfig) -> SupervisorParams:
        return cls(**{f.name: getattr(strategy, f.name) for f in fields(cls)})


@dataclass
class Stage:
    name: str
    start: float


@jit
def _approach_bands(q, qd, bent_up, band_up, bent_down, band_down, approach, braking, q_min, q_max):
    """`Supervisor._within_limits`'s approach bands (a joint bent onto an edge keeps its band; the others get
    the wider of `approach` and braking v²) and their knees, which joints are in them, and whether any is (a
    kernel: `wam_tt.compiled`)."""
    band_up = np.where(bent_up, band_up, np.maximum(approach, braking * np.maximum(qd, 0.0) ** 2))
    band_down = np.where(bent_down, band_down, np.maximum(approach, braking * np.minimum(qd, 0.0) ** 2))
    upper, lower = q_max - band_up, q_min + band_down
    up, down = q > upper, q < lower
    return band_up, band_down, upper, lower, up, down, bool(up.any() or down.any())


class _Spline:
    """A quintic between two joint states, evaluated at absolute time."""

    def __init__(self, t0: float, duration: float, start, end):
        self.t0, self.duration = t0, max(duration, 1e-3)
        self._quintic = Quintic(quintic_coefficients(self.duration, start, end))

    def __call__(self, t: float):
        return self._quintic.at(min(max(t - self.t0, 0.0), self.duration))

    def sample(self, times: np.ndarray):
        """Position, velocity and acceleration at many times at once: (T, n) each."""
        return self._quintic(np.clip(np.asarray(times, float) - self.t0, 0.0, self.duration))

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration


@dataclass
class SupervisorLog:
    stages: list[Stage] = field(default_factory=list)
    plans: list[tuple[float, HittingPlan]] = field(default_factory=list)


class Supervisor:
    def __init__(self, strikes: list[Strike], limits: tuple[np.ndarray, np.ndarray], rest: np.ndarray,
                 control_dt: float, params: SupervisorParams, approach: float = 0.0,
                 table: TableClearance | None = None):
        """`strikes`: the library (one or more); `limits`: the joints' soft range (lower, upper) [rad], which
        the reference approaches smoothly over its last `approach` rad (0: held at its edge); `table`: the
        blade against the table as the brain believes it, which a strike is lifted over (None: never lifted)."""
        self.params = params
        self.table = table
        self.strikes = list(strikes)
        self.rest = np.asarray(rest, dtype=float)
        self.q_min, self.q_max = limits
        self.approach = float(approach)
        self.dt = control_dt
        n = self.rest.size
        # each joint's approach band onto its upper and lower edge (`_within_limits`), held while it is bent there
        self._band_up, self._band_down = np.full(n, self.approach), np.full(n, self.approach)
        self._bent_up, self._bent_down = np.zeros(n, bool), np.zeros(n, bool)
        self.log = SupervisorLog()
        self.stage = "await"
        self.plan: HittingPlan | None = None
        self._spline: _Spline | None = None
        self._strike_start = 0.0
        self._correction: _Spline | None = None
        self._lift = Lift()
        # the lift runs on its own clock (time since the strike's start at rate 1), which runs faster only when a
        # re-plan brings the hit so much earlier that the lift would not be gone `freeze_before_hit` before it
        self._lift_clock, self._lift_rate, self._lift_rate_goal = 0.0, 1.0, 1.0
        self._zero = np.zeros(n)
        # the strikes (index, share) the current stroke is mixed from, fixed when the strike starts
        self._mix: list[tuple[int, float]] = [(0, 1.0)]
        # the hitting DS of each strike (learned once per process), when it drives the strike
        self._seds_library = SedsLibrary(self.strikes) if params.generator == "seds" else None
        self._seds: SedsStrike | None = None
        self._seds_lead = params.strike_time
        self._enter("await", 0.0)

    @property
    def mix(self) -> list[tuple[int, float]]:
        """(strike index, share) of the last stroke started (the first strike before any)."""
        return list(self._mix)

    @property
    def primitive(self) -> DMP:
        """The first strike's primitive (a library of one: the strike primitive)."""
        return self.strikes[0].primitive

    # ------------------------------------------------------------------------------------------------ stages
    def _enter(self, stage: str, t: float) -> None:
        self.stage = stage
        self.log.stages.append(Stage(stage, t))

    def _to(self, stage: str, t: float, q, qd, qdd, target, duration) -> None:
        self._spline = _Spline(t, duration, (q, qd, qdd), target)
        self._enter(stage, t)

    def desired(self, t: float, q: np.ndarray, qd: np.ndarray, plan: HittingPlan | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired joint position, velocity and acceleration at control time t, given the latest plan."""
        p = self.params
        zero = self._zero
        if self.stage == "await":
            if plan is None or plan.time - t < p.min_strike_time:
                return self.rest, zero, zero
            self._adopt(plan, t)
            if self._seds_library is not None:
                self._seds_lead = self._seds_library.lead(self.mix_of(plan), plan.qd, p.strike_time)
            start_strike = plan.time - self.lead(plan)
            if start_strike - t < p.min_swing_back_time:
                # no time to swing back (a fast serve): strike at once from where the arm is, over the time left
                self._start_strike(t, self.rest, zero)
                return self.rest, zero, zero
            # the swing back ends when the strike begins: no pause in between, and time to re-aim
            self._to("swing_back", t, self.rest, zero, zero, self._back_state(plan),
                     max(start_strike - t, 0.05))
        if self.stage == "swing_back":
            if plan is not None and plan is not self.plan:
                self._adopt(plan, t)
                remaining = self.plan.time - self.lead(self.plan) - t
                if remaining > p.min_reaim_time:
                    # re-aim from the current reference: position, velocity and acceleration stay continuous
                    self._spline = _Spline(t, remaining, self._spline(t), self._back_state(self.plan))
            due = t >= self.plan.time - self.lead(self.plan) - 1e-9
            if self._seds_library is not None and self._spline.done(t):
                # the plan moved the hit later after the swing back's last re-aim: the hitting DS starts from
                # where the swing back ended (its start is fixed once the swing back can no longer be re-aimed)
                # and its timing law holds it there for the time left over
                due = True
            if due:
                # the primitive starts from the swing-back reference, not the measured state: the reference
                # is what the controller has been tracking, so the desired trajectory stays continuous
                ref = self._within_limits(*self._spline(t))
                self._start_strike(t, ref[0], ref[1])
                return ref
            return self._within_limits(*self._spline(t))
        if self.stage == "strike":
            return self._strike_step(t, q, plan)
        if self._spline.done(t):
            if self.stage == "follow_through":
                pos, vel, acc = self._spline(t)
                self._to("return", t, pos, vel, acc, (self.rest, zero, zero), p.return_time)
            else:
                self._enter("await", t)
                self.plan = None
                return self.rest, zero, zero
        return self._spline(t)

    def committed_mix(self, t: float) -> list[tuple[int, float]] | None:
        """The strikes the stroke is committed to, once its start can no longer move: the strike under way, or a
        swing back too close to its end to be re-aimed (None before). A plan for another strike is solved with
        that strike's preferred posture, often another IK branch: struck from this start it asks a jump of
        a radian or two of the stroke, more than the motors' torques give (measured on the G1's 5 N m wrist)."""
        if self.stage == "strike":
            return self.mix
        if self.stage == "swing_back" and self.plan.time - self.lead(self.plan) - t <= self.params.min_reaim_time:
            return self.mix_of(self.plan)
        return None

    def can_strike(self, plan: HittingPlan) -> bool:
        """Whether the demonstrated stroke (the plan's mix of strikes), offset to this plan, starts inside the
        joint limits and at a speed the arm can reach in its swing back (a plan far from the demonstration
        cannot be struck cleanly)."""
        start, speed = self.offset_start(plan, clip=False)
        return bool(np.all(start >= self.q_min) and np.all(start <= self.q_max)
                    and np.max(np.abs(speed)) <= self.params.max_start_speed)

    def mix_of(self, plan: HittingPlan) -> list[tuple[int, float]]:
        """The strikes a plan is struck with and their shares (summing to 1): its gating weights, or the first."""
        if plan.weights is None:
            return [(0, 1.0)]
        w = np.asarray(plan.weights, float)
        active = [(i, float(v)) for i, v in enumerate(w) if v > MIN_SHARE]
        total = sum(v for _, v in active)
        return [(i, v / total) for i, v in active]

    def lead(self, plan: HittingPlan) -> float:
        """How long before the hit the strike begins: the nominal strike time, for the DMP (stretched over it)
        and the hitting DS alike. The DS's timing law holds it at its start until the path left needs the time
        left: its own stroke time at the planned hitting speed (0.13-0.2 s on launcher balls) left it late
        whenever the plan after the bounce slowed the hit or brought it forward, and its swing back chased a
        start that moved with the hitting speed."""
        if self._seds_library is not None:
            return self._seds_lead
        return self.params.strike_time

    def offset_start(self, plan: HittingPlan, clip: bool) -> tuple[np.ndarray, np.ndarray]:
        """The strike's start posture and velocity for this plan: each strike's offset start, mixed (for the
        hitting DS its approach's start: SedsLibrary.start_state)."""
        mix = self.mix_of(plan)
        if self._seds_library is not None:
            q, qd = self._seds_library.start_state(mix, plan.q, plan.qd)
            return (np.clip(q, self.q_min, self.q_max) if clip else q), qd
        T = self.params.strike_time
        if len(mix) == 1:
            q, qd = self.strikes[mix[0][0]].start_offset(plan.q, plan.qd, T)
            return (np.clip(q, self.q_min, self.q_max) if clip else q), qd
        q, qd = np.zeros_like(self.rest), np.zeros_like(self.rest)
        for i, share in mix:
            qi, qdi = self.strikes[i].start_offset(plan.q, plan.qd, T)
            q += share * (np.clip(qi, self.q_min, self.q_max) if clip else qi)
            qd += share * qdi
        return q, qd

    def _within_limits(self, q, qd, qdd):
        """The swing back ends moving, a quintic that ends moving can overshoot, and a stroke that takes up a
        large offset can bulge past a joint's range: the reference is bent smoothly onto the soft range over its
        last `approach` rad (a tanh, with the velocity and acceleration that go with it), so that a joint arriving
        fast is slowed by the reference before the edge rather than stopped by it there (held at the edge, a 5 N m
        wrist arriving at 7-11 rad/s ran 0.03 rad into its stop). The band is wider for a reference that comes
        fast, v² / (2 `max_swing_accel`) at the speed it enters with, so that it is slowed over about the distance
        the arm stops in at its acceleration limit (measured: a re-timed strike sent the 5 N m wrist pitch at
        8-9 rad/s into a 0.02 rad band, its reference stopped within 20 ms, and it overshot by 0.06-0.08 rad);
        the band is held while the joint is in it (a band that moved under a bent reference would move it without
        a velocity to show for it). Without an approach band: held at the edge."""
        if self.approach <= 0.0:
            out = (q < self.q_min) | (q > self.q_max)
            if out.any():
                q = np.clip(q, self.q_min, self.q_max)
                qd, qdd = np.where(out, 0.0, qd), np.where(out, 0.0, qdd)
            return q, qd, qdd
        band_up, band_down, upper, lower, up, down, bends = _approach_bands(
            q, qd, self._bent_up, self._band_up, self._bent_down, self._band_down, self.approach,
            0.5 / self.params.max_swing_accel, self.q_min, self.q_max)
        self._band_up, self._band_down, self._bent_up, self._bent_down = band_up, band_down, up, down
        if not bends:
            return q, qd, qdd
        bent = up | down
        band = np.where(up, band_up, band_down)
        side = np.where(up, 1.0, -1.0)          # toward the edge the joint is bent onto
        knee = np.where(up, upper, lower)
        depth = np.tanh(np.where(bent, side * (q - knee) / band, 0.0))
        slope = 1.0 - depth * depth             # d(bent q)/dq
        q = np.where(bent, knee + side * band * depth, q)
        qdd = np.where(bent, qdd * slope - side * 2.0 * qd * qd * slope * depth / band, qdd)
        qd = np.where(bent, qd * slope, qd)
        return q, qd, qdd

    def _follow_through_time(self, y: np.ndarray, yd: np.ndarray) -> float:
        """Come to rest over the follow-through time, covering half the distance the hitting velocity would;
        sooner where a joint would otherwise reach its stop (a clipped target would make the spline overshoot)."""
        room = np.where(yd > 0, self.q_max - y, y - self.q_min)
        speed = np.abs(yd)
        with np.errstate(divide="ignore", invalid="ignore"):
            limit = np.where(speed > 1e-9, 2.0 * np.maximum(room, 0.0) / speed, np.inf)
        return float(np.clip(min(self.params.follow_through_time, limit.min()), 0.05, self.params.follow_through_time))

    def _back_state(self, plan: HittingPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the swing back must end for the strike to be the demonstrated one, offset to the plan
        (`Strike.start_offset`, mixed over the plan's strikes); raised over the table where that start has the
        blade in or near it (the strike's fade then takes the raise out, and its lift keeps the rest clear)."""
        q, qd, _ = self._start_raised(plan)
        return q, qd, self._zero

    def raised_start(self, plan: HittingPlan) -> tuple[np.ndarray, np.ndarray] | None:
        """The swing back's end (`_back_state`) where it is the offset start raised over the table, with its
        velocity; None where it needs no raise."""
        q, qd, raised = self._start_raised(plan)
        return (q, qd) if raised else None

    def _start_raised(self, plan: HittingPlan) -> tuple[np.ndarray, np.ndarray, bool]:
        """The offset start (clipped to the range) and its velocity, the posture raised until its blade is
        `strike_clearance` over the table where it is lower; and whether it was."""
        q, qd = self.offset_start(plan, clip=True)
        if self._lifts(plan):
            raised = self.table.raised(q, self.params.strike_clearance, self._soft_range())
            return raised, qd, raised is not q
        return q, qd, False

    def _lifts(self, plan: HittingPlan) -> bool:
        """Whether a DMP strike for this plan is kept over the table (it can come near it, and a clearance is
        asked)."""
        return (self.table is not None and self.params.strike_clearance > 0.0 and self._seds_library is None
                and self.table.near(plan.ball_pos))

    def _soft_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' range less the approach band at its narrowest, inside which a reference is not bent (one
        that comes fast is bent from farther out: `_within_limits`)."""
        return self.q_min + self.approach, self.q_max - self.approach

    def _adopt(self, plan: HittingPlan, t: float) -> None:
        """Take a new plan, unless the hit it replaces is too close to change course."""
        if plan is self.plan:
            return
        if self.plan is not None and self.plan.time - t < self.params.freeze_before_hit:
            return
        self.plan = plan
        self.log.plans.append((t, plan))

    def _start_strike(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        plan = self.plan
        self._strike_start = t
        self._goal, self._goal_velocity = plan.q.copy(), plan.qd.copy()
        self._mix = self.mix_of(plan)
        self._enter("strike", t)
        if self._seds_library is not None:
            self._seds = SedsStrike(self._seds_library.field(self._mix), self.dt, self.params.max_swing_speed,
                                    self.params.max_swing_accel)
            self._seds.start(t, q, qd, plan.q, plan.qd, plan.time)
            return
        duration = max(plan.time - t, self.params.min_strike_time * 0.5)
        primitives = [self.strikes[i].primitive for i, _ in self._mix]
        self._correction, self._lift, _ = self.stroke(plan, t, duration, primitives, (q, qd))
        self._lift_clock, self._lift_rate, self._lift_rate_goal = 0.0, 1.0, 1.0
        for primitive in primitives:
            primitive.reset()

    def stroke(self, plan: HittingPlan, t: float, duration: float, primitives: list[DMP],
               start: tuple[np.ndarray, np.ndarray] | None) -> tuple[_Spline | None, Lift, Stroke]:
        """The DMP strike for `plan` from t over `duration`, made with `primitives` (configured here: the strikes'
        own when it starts, copies where it is predicted): each primitive runs its demonstrated stroke offset to
        the plan (Strike.start_offset over this duration); the difference between where the arm is (`start`,
        position and velocity; None: at the offset start) and that start fades out by a quintic over most of the
        stroke (a primitive started away from its offset start takes the difference up at once, with its spring:
        measured on a strike from rest, 1.3 rad at 15 rad/s in the first 0.1 s, the wrist thrown past its
        limits); and where the stroke's blade comes lower over the table than `strategy.strike_clearance`, the
        lift raises it (`TableClearance.lift`, its bumps gone GONE_BEFORE_HIT before the hit). Returns the fade
        (None without `start`), the lift (empty where none is needed) and the stroke at STROKE_SAMPLES times."""
        times = np.linspace(0.0, duration, STROKE_SAMPLES)
        q = np.zeros((STROKE_SAMPLES, self.rest.size))
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        start_q, start_qd = np.zeros_like(self.rest), np.zeros_like(self.rest)
        for primitive, share in self.configure_stroke(plan, duration, primitives):
            y, yd, ydd = primitive.rollout(times)
            q += share * y
            qd += share * yd
            qdd += share * ydd
            start_q, start_qd = start_q + share * primitive.start, start_qd + share * primitive.start_velocity
        correction = None
        if start is not None:
            correction = self.correction(t, duration, start[0] - start_q, start[1] - start_qd)
            fade = correction.sample(t + times)
            q, qd, qdd = q + fade[0], qd + fade[1], qdd + fade[2]
        lift = Lift(t)
        if self._lifts(plan):
            lift = self.table.lift(t, t + times, (q, qd, qdd), duration - table_clearance.GONE_BEFORE_HIT,
                                   self.params.strike_clearance, self._soft_range(),
                                   self.params.max_swing_speed, self.params.max_swing_accel)
            if lift:
                offset = lift.sample(t + times)
                q, qd, qdd = q + offset[0], qd + offset[1], qdd + offset[2]
        return correction, lift, Stroke(q, qd, qdd)

    def rehearse(self, plan: HittingPlan, t: float, dt: float) -> np.ndarray:
        """The desired joint postures of the DMP strike under way from t to the hit, were `plan` offered from t
        on, stepped every `dt` (coarser than the control step: a look ahead, not a reference), played on a
        copy: the supervisor's own primitives are running state."""
        rehearsal = copy.copy(self)
        rehearsal.strikes = [replace(k, primitive=copy.deepcopy(k.primitive)) for k in self.strikes]
        rehearsal.log = SupervisorLog()
        rehearsal._goal, rehearsal._goal_velocity = self._goal.copy(), self._goal_velocity.copy()
        rehearsal.dt = dt
        postures = []
        for k in range(int(np.floor((plan.time - t) / dt + 1e-9))):
            postures.append(rehearsal._strike_step(t + k * dt, None, plan)[0])
            if rehearsal.stage != "strike":
                break
        return np.array(postures).reshape(-1, self.rest.size)

    def configure_stroke(self, plan: HittingPlan, duration: float, primitives: list[DMP]
                         ) -> list[tuple[DMP, float]]:
        """Configure the primitives of the plan's mix (given in its order: the strikes' own, or copies) for the
        strike: each its demonstrated stroke offset to the plan over `duration`; with their shares."""
        out = []
        for primitive, (i, share) in zip(primitives, self.mix_of(plan)):
            qi, qdi = self.strikes[i].start_offset(plan.q, plan.qd, duration)
            primitive.configure(start=qi, start_velocity=qdi, goal=plan.q, goal_velocity=plan.qd, duration=duration)
            out.append((primitive, share))
        return out

    def correction(self, t: float, duration: float, offset: np.ndarray, offset_velocity: np.ndarray) -> _Spline:
        """The quintic that fades a strike's start offset (where it starts less its offset start) to nothing."""
        return _Spline(t, CORRECTION_SHARE * duration, (offset, offset_velocity, self._zero),
                       (self._zero, self._zero, self._zero))

    def _retarget(self, t: float, plan: HittingPlan | None) -> bool:
        """Adopt a new plan mid-strike (not in the last moments) and move the filtered goal toward the current
        plan; returns whether a new plan was adopted."""
        p = self.params
        adopted = False
        if (plan is not None and plan is not self.plan and self.plan.time - t > p.freeze_before_hit
                and plan.time - t > p.freeze_before_hit):
            self._adopt(plan, t)
            adopted = True
        if self.plan.time - t > p.freeze_before_hit:
            k = min(self.dt / p.goal_filter_time, 1.0)
            self._goal += k * (self.plan.q - self._goal)
            self._goal_velocity += k * (self.plan.qd - self._goal_velocity)
        return adopted

    def _strike_step(self, t, q, plan):
        if self._seds is not None:
            return self._seds_step(t, q, plan)
        p = self.params
        primitives = [self.strikes[i].primitive for i, _ in self._mix]
        if self._retarget(t, plan):
            for primitive in primitives:
                primitive.configure(duration=self.plan.time - self._strike_start)
            if self._lift:
                left = max(self._lift.ends) - self._lift_clock
                available = self.plan.time - self.params.freeze_before_hit - t
                self._lift_rate_goal = max(1.0, left / max(available, 1e-3))
        if self.plan.time - t > p.freeze_before_hit:
            for primitive in primitives:
                primitive.configure(goal=self._goal, goal_velocity=self._goal_velocity)
        if len(primitives) == 1:
            y, yd, ydd = primitives[0].step(self.dt)
        else:
            # every strike starts where the stroke is and ends at the same goal: their mix does too
            y, yd, ydd = (np.zeros_like(self.rest) for _ in range(3))
            for primitive, (_, share) in zip(primitives, self._mix):
                yi, ydi, yddi = primitive.step(self.dt)
                y, yd, ydd = y + share * yi, yd + share * ydi, ydd + share * yddi
        e, ed, edd = self._correction(t)
        y, yd, ydd = y + e, yd + ed, ydd + edd
        if self._lift:
            # the rate follows its goal through the goal filter: a step in it would be a step in the velocity
            self._lift_rate += min(self.dt / p.goal_filter_time, 1.0) * (self._lift_rate_goal - self._lift_rate)
            e, ed, edd = self._lift(self._lift.t0 + self._lift_clock)
            rate = self._lift_rate
            y, yd, ydd = y + e, yd + rate * ed, ydd + rate * rate * edd
            self._lift_clock += rate * self.dt
        # a stroke that takes up a large offset from rest on its way (no time to swing back) can bulge past a
        # range between its start and its goal, both of which are inside (measured: the G1's wrist pitch)
        y, yd, ydd = self._within_limits(y, yd, ydd)
        if t + self.dt >= self.plan.time - 1e-9:
            self._follow_through(t, y, yd, ydd)
        return y, yd, ydd

    def _seds_step(self, t, q, plan):
        """The hitting DS's step: re-targeted like the DMP (same plans, same goal filter), timed to the plan's
        hit, over when the reference passes the hitting plane (or long after the planned hit)."""
        seds = self._seds
        if self.plan.time - t > self.params.freeze_before_hit:
            self._retarget(t, plan)
            seds.retarget(self._goal, self._goal_velocity, self.plan.time)
        y, yd, ydd = seds.step(t, q)
        y, yd, ydd = self._within_limits(y, yd, ydd)
        if seds.passed or t >= self.plan.time + SEDS_LATE:
            self._follow_through(t, y, yd, ydd)
            self._seds = None
        return y, yd, ydd

    def _follow_through(self, t, y, yd, ydd) -> None:
        # (y, yd, ydd) is the strike's state at t: the spline that continues from it starts at t
        duration = self._follow_through_time(y, yd)
        self._to("follow_through", t, y, yd, ydd, (y + yd * duration / 2, self._zero, self._zero), duration)
