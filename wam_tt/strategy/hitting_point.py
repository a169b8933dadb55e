"""Choosing where along the ball's flight to hit, and with which strikes of the library.

`HitCost` scores a feasible hitting plan (the planner has already checked reach, joint range, the hitting speeds
and the net; the supervisor that the offset stroke starts in range): the lower, the better. Its terms, each
weighted by a `strategy.cost_*` key and each about 1 where the arm is at its limit:

- time: how much of the nominal strike plus swing back the hit leaves no time for (a hit that comes early
  forces a short, fast swing back);
- range: how close the hitting posture, or the strike's start posture, comes to a joint's range (within
  RANGE_MARGIN rad);
- speed: the fastest joint hitting velocity over its limit (`strategy.max_joint_speed`);
- accel: the swing back's peak acceleration and speed, a quintic from the current posture to the strike's start
  in the time left, over `strategy.max_swing_accel` and `max_swing_speed` (the MPI WAM's 200 rad/s² and
  10 rad/s; the larger); a swing back past either limit makes the point infeasible (its cost None);
- torque: the inverse-dynamics torque at the hit, with the demonstrated acceleration there, over the motors'
  limits;
- racket: the racket speed over `strategy.max_racket_speed`;
- bounce: how much less than `strategy.correction_time` the hit leaves after the ball's bounce on the robot's
  half (the bounce is where the prediction is least sure, and a real table's restitution and friction are known
  only roughly: a hit right after it cannot be corrected for what the bounce did);
- fallback: a shot that gave up the flight or the target it was asked for (the predicted landing is then
  elsewhere);
- table: how far the strike's racket would dip below 1 cm over the table's top on its way to the ball
  (`TableClearance.clearance`, over TABLE_SCALE), after the lift that the supervisor gives such a stroke
  (`Supervisor.stroke`): the demonstrated stroke moved onto a hitting point over the table can sweep its blade
  into the table (measured: 50 of 168 real serves lost had the racket strike the table before the hit), and the
  lift cannot raise every stroke (not at its very start, nor within its last 0.17 s). A cost, not a veto: the
  stroke is predicted as planned, and the re-plans of the strike move it (as a veto it turned away strokes that
  had passed clear, and returned no more serves). A point chosen again during the strike, where the stroke is
  rehearsed as it will go on, is turned away if it would strike the table.

`StrikeSelector` gives each plan its strikes' shares: none for a library of one (the first strike), the nearest
demonstration, or the gating's mixture (`strategy.selection`).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import numpy as np

from wam_tt.strategy.gating import Gating
from wam_tt.strategy.library import Strike, augmented_state
from wam_tt.strategy.supervisor import Stroke

if TYPE_CHECKING:
    from wam_tt.config import StrategyConfig
    from wam_tt.robot.model import RobotModel
    from wam_tt.strategy.hitting import HittingPlan
    from wam_tt.strategy.supervisor import Supervisor
    from wam_tt.strategy.table_clearance import TableClearance

RANGE_MARGIN = 0.3        # [rad] a joint this close to its range costs (1 at the range)
QUINTIC_PEAK = 5.7735     # peak |q̈| of a rest-to-rest quintic over distance d and time T is 5.77 d / T²
QUINTIC_SPEED = 1.875     # and its peak |q̇| 1.875 d / T
TABLE_CLEARANCE = 0.01    # [m] the racket's blade kept at least this far above the table's top on its strike
TABLE_SCALE = 0.05        # [m] a blade this far below the clearance costs 1
REHEARSAL_STEP = 0.01     # [s] a strike under way is looked ahead at this step for a point chosen again


class HitCost:
    def __init__(self, strategy: StrategyConfig, robot: RobotModel, supervisor: Supervisor, table: TableClearance):
        """`table`: the blade against the table, as the brain believes them."""
        self.s = strategy
        self.robot = robot
        self.supervisor = supervisor
        self.table = table
        self._scratch: list | None = None
        self.weights = {"time": strategy.cost_time, "range": strategy.cost_range, "speed": strategy.cost_speed,
                        "accel": strategy.cost_accel, "torque": strategy.cost_torque,
                        "racket": strategy.cost_racket, "bounce": strategy.cost_bounce,
                        "fallback": strategy.cost_fallback, "table": strategy.cost_table}

    def candidates(self) -> np.ndarray:
        """The planes y = const the chosen hitting point is looked for on, from the net side to the robot's:
        a tie goes to the earlier hit, which leaves the ball less time to stray from its prediction."""
        near, far = self.s.hitting_region
        n = int(np.floor((far - near) / self.s.hitting_step + 1e-9)) + 1
        return far - self.s.hitting_step * np.arange(n)

    def terms(self, plan: HittingPlan, t: float, q_now: np.ndarray) -> dict[str, float] | None:
        """The cost's terms, or None where getting to the strike breaks the swing-back limits."""
        s, sup = self.s, self.supervisor
        start, _ = sup.offset_start(plan, clip=False)
        if sup.stage in ("await", "swing_back"):
            swing_speed, accel, stroke = self.swing(plan, t, q_now, start)
            if swing_speed > s.max_swing_speed or accel > s.max_swing_accel:
                return None
            dip = 0.0
            if s.generator == "dmp" and self.table.near(plan.ball_pos):
                # (the hitting DS's path is its field's, not the primitives': not costed here)
                if stroke is None:
                    stroke = self.stroke(plan, sup.lead(plan), from_rest=False)
                dip = max(0.0, TABLE_CLEARANCE - self.table.clearance(stroke.q))
        else:
            # the strike is under way: its start is behind the arm, and the re-planned point only moves its goal
            # (a point chosen again is checked against the table by the brain: strike_clears_table)
            swing_speed = accel = dip = 0.0
        time_left = plan.time - t
        nominal = s.strike_time + s.swing_back_time
        lo, hi = sup.q_min, sup.q_max
        margin = min(float(np.min(np.minimum(plan.q - lo, hi - plan.q))),
                     float(np.min(np.minimum(start - lo, hi - start))))
        mix = sup.mix_of(plan)
        qdd_hit = sum(share * sup.strikes[i].demo.qdd[sup.strikes[i].demo.hit_index] for i, share in mix)
        torque = self.robot.inverse_dynamics(plan.q, plan.qd, qdd_hit)
        return {"time": max(0.0, nominal - time_left) / nominal,
                "range": max(0.0, 1.0 - margin / RANGE_MARGIN),
                "speed": float(np.max(np.abs(plan.qd))) / s.max_joint_speed,
                "accel": max(accel / s.max_swing_accel, swing_speed / s.max_swing_speed),
                "torque": float(np.max(np.abs(torque) / self.robot.torque_limits)),
                "racket": float(np.linalg.norm(plan.racket_vel)) / s.max_racket_speed,
                "bounce": max(0.0, 1.0 - (plan.after_bounce or 0.0) / s.correction_time),
                "fallback": 1.0 if plan.fallback else 0.0,
                "table": dip / TABLE_SCALE}

    def swing(self, plan: HittingPlan, t: float, q_now: np.ndarray, start: np.ndarray
              ) -> tuple[float, float, Stroke | None]:
        """Peak joint speed and acceleration of getting from the current posture to the strike's `start`: a
        quintic swing back over the time the strike leaves, or, where the supervisor will not swing there, the
        offset the strike itself must take up on its way. From rest that is with less than the shortest swing
        back (the supervisor then strikes at once: the stroke it makes is returned too); during the swing back,
        with less than the shortest re-aim (the swing back then keeps its course, and a new start would be
        re-aimed at over the time left: 2.4 rad in 0.16 s, measured, threw the G1's wrist past its speed
        limit)."""
        s = self.s
        distance = float(np.max(np.abs(start - q_now)))
        time_left = plan.time - t
        swing_time = time_left - s.strike_time
        if self.supervisor.stage != "swing_back" and swing_time < s.min_swing_back_time and s.generator == "dmp":
            stroke = self.stroke(plan, time_left, from_rest=True)
            return float(np.max(np.abs(stroke.qd))), float(np.max(np.abs(stroke.qdd))), stroke
        shortest = s.min_reaim_time if self.supervisor.stage == "swing_back" else s.min_swing_back_time
        if swing_time <= shortest:
            swing_time = time_left
        return QUINTIC_SPEED * distance / swing_time, QUINTIC_PEAK * distance / swing_time**2, None

    def stroke(self, plan: HittingPlan, duration: float, from_rest: bool) -> Stroke:
        """The strike the supervisor makes for `plan` over `duration` (`Supervisor.stroke`), on copies of the
        primitives (the supervisor's own are running state): struck at once from rest (no time to swing back),
        or from its offset start at the end of a swing back (raised over the table where it is in or near it). A
        quintic from rest to the offset start over the time left, the estimate of a swing back, misses the
        stroke's own speed on top of it."""
        sup = self.supervisor
        if self._scratch is None:
            self._scratch = [copy.deepcopy(k.primitive) for k in sup.strikes]
        duration = max(duration, sup.params.min_strike_time * 0.5)
        primitives = [self._scratch[i] for i, _ in sup.mix_of(plan)]
        start = (sup.rest, np.zeros_like(sup.rest)) if from_rest else sup.raised_start(plan)
        return sup.stroke(plan, 0.0, duration, primitives, start)[2]

    def strike_clears_table(self, plan: HittingPlan, t: float) -> bool:
        """Whether the strike under way, moved onto a point chosen again for it at t, keeps the racket above the
        table on its way (`Supervisor.rehearse`: the goal and duration follow the new point from where the
        stroke is, unlike a stroke planned from its start)."""
        if self.s.generator != "dmp" or not self.table.near(plan.ball_pos):
            return True
        return self.table.clearance(self.supervisor.rehearse(plan, t, REHEARSAL_STEP)) >= TABLE_CLEARANCE

    def __call__(self, plan: HittingPlan, t: float, q_now: np.ndarray) -> float | None:
        """The plan's hitting cost; None for an infeasible one (`terms`)."""
        terms = self.terms(plan, t, q_now)
        return None if terms is None else float(sum(self.weights[k] * v for k, v in terms.items()))


def time_after_bounce(ball_pos, ball_vel, bounce_y: float | None) -> float:
    """The time from the bounce to a predicted crossing, from the crossing itself (the speed along y hardly
    changes after the bounce); 0 for a ball predicted to arrive without a bounce on this half."""
    return (bounce_y - ball_pos[1]) / -ball_vel[1] if bounce_y is not None else 0.0


class StrikeSelector:
    """Each plan's shares of the library's strikes (None: a library of one, its only strike)."""

    def __init__(self, strikes: list[Strike], selection: str, gating: Gating | None = None):
        self.selection = selection
        self.states = [k.state for k in strikes]
        if len(strikes) > 1 and any(x is None for x in self.states):
            missing = [k.name for k, x in zip(strikes, self.states) if x is None]
            raise ValueError(f"strategy.library: the demonstrations of {', '.join(missing)} do not record the "
                             "ball they hit (hit_ball_vel, hit_after_bounce), which choosing among strikes needs")
        if selection == "nearest" and len(strikes) > 1:
            gating = Gating.initial(self.states, hard=True)
        elif gating is None and len(strikes) > 1:
            gating = Gating.initial(self.states)
        if gating is not None and gating.n_strikes != len(strikes):
            raise ValueError(f"strategy.gating: the gating weighs {gating.n_strikes} strikes, the library holds "
                             f"{len(strikes)}")
        self.gating = gating
        self.single = len(strikes) == 1

    def weights(self, ball_pos, ball_vel, after_bounce: float) -> np.ndarray | None:
        if self.single:
            return None
        return self.gating.weights(augmented_state(ball_pos, ball_vel, after_bounce))
