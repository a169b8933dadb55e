"""Choosing where along the ball's flight to hit, and with which strikes of the library.

`HitCost` scores a feasible hitting plan (the planner has already checked reach, joint range, the hitting speeds
and the net; the supervisor that the offset stroke starts in range): the lower, the better. Its terms, each
weighted by a `strategy.cost_*` key and each about 1 where the arm is at its limit:

- time: how much of the nominal strike plus swing back the hit leaves no time for (a hit that comes early
  forces a short, fast swing back);
- range: how close the hitting posture, or the strike's start posture, comes to a joint's range (within
  RANGE_MARGIN rad);
- speed: the fastest joint hitting velocity over its limit (`strategy.max_joint_speed`);
- accel: the swing back's peak acceleration, a quintic from the current posture to the strike's start in the
  time left, over the MPI limit of 200 rad/s²;
- torque: the inverse-dynamics torque at the hit, with the demonstrated acceleration there, over the motors'
  limits;
- racket: the racket speed over `strategy.max_racket_speed`;
- fallback: a shot that gave up the flight or the target it was asked for (the predicted landing is then
  elsewhere).

`StrikeSelector` gives each plan its strikes' shares: none for a library of one (the first strike), the nearest
demonstration, or the gating's mixture (`strategy.selection`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wam_tt.strategy.gating import Gating, nearest
from wam_tt.strategy.library import Strike, augmented_state

if TYPE_CHECKING:
    from wam_tt.config import StrategyConfig
    from wam_tt.robot.model import RobotModel
    from wam_tt.strategy.hitting import HittingPlan
    from wam_tt.strategy.supervisor import Supervisor

RANGE_MARGIN = 0.3        # [rad] a joint this close to its range costs (1 at the range)
ACCEL_LIMIT = 200.0       # [rad/s²] MPI
QUINTIC_PEAK = 5.7735     # peak |q̈| of a rest-to-rest quintic over distance d and time T is 5.77 d / T²


class HitCost:
    def __init__(self, strategy: StrategyConfig, robot: RobotModel, supervisor: Supervisor):
        self.s = strategy
        self.robot = robot
        self.supervisor = supervisor

    def candidates(self) -> np.ndarray:
        """The planes y = const the chosen hitting point is looked for on, from the net side to the robot's:
        a tie goes to the earlier hit, which leaves the ball less time to stray from its prediction."""
        near, far = self.s.hitting_region
        n = int(np.floor((far - near) / self.s.hitting_step + 1e-9)) + 1
        return far - self.s.hitting_step * np.arange(n)

    def terms(self, plan: HittingPlan, t: float, q_now: np.ndarray) -> dict[str, float]:
        s, sup = self.s, self.supervisor
        time_left = plan.time - t
        nominal = s.strike_time + s.swing_back_time
        start, _ = sup.offset_start(plan, clip=False)
        lo, hi = sup.q_min, sup.q_max
        margin = min(float(np.min(np.minimum(plan.q - lo, hi - plan.q))),
                     float(np.min(np.minimum(start - lo, hi - start))))
        swing_time = max(time_left - s.strike_time, s.min_swing_back_time)
        accel = QUINTIC_PEAK * float(np.max(np.abs(start - q_now))) / swing_time**2
        mix = sup.mix_of(plan)
        qdd_hit = sum(share * sup.strikes[i].demo.qdd[sup.strikes[i].demo.hit_index] for i, share in mix)
        torque = self.robot.inverse_dynamics(plan.q, plan.qd, qdd_hit)
        return {"time": max(0.0, nominal - time_left) / nominal,
                "range": max(0.0, 1.0 - margin / RANGE_MARGIN),
                "speed": float(np.max(np.abs(plan.qd))) / s.max_joint_speed,
                "accel": accel / ACCEL_LIMIT,
                "torque": float(np.max(np.abs(torque) / self.robot.torque_limits)),
                "racket": float(np.linalg.norm(plan.racket_vel)) / s.max_racket_speed,
                "fallback": 1.0 if plan.fallback else 0.0}

    def __call__(self, plan: HittingPlan, t: float, q_now: np.ndarray) -> float:
        s = self.s
        weights = {"time": s.cost_time, "range": s.cost_range, "speed": s.cost_speed, "accel": s.cost_accel,
                   "torque": s.cost_torque, "racket": s.cost_racket, "fallback": s.cost_fallback}
        return float(sum(weights[k] * v for k, v in self.terms(plan, t, q_now).items()))


class StrikeSelector:
    """Each plan's shares of the library's strikes (None: a library of one, its only strike)."""

    def __init__(self, strikes: list[Strike], selection: str, gating: Gating | None = None):
        self.selection = selection
        self.states = [k.state for k in strikes]
        if len(strikes) > 1 and any(x is None for x in self.states):
            missing = [k.name for k, x in zip(strikes, self.states) if x is None]
            raise ValueError(f"strategy.library: the demonstrations of {', '.join(missing)} do not record the "
                             "ball they hit (hit_ball_vel, hit_after_bounce), which choosing among strikes needs")
        if gating is None and len(strikes) > 1:
            gating = Gating.initial(self.states)
        if gating is not None and gating.n_strikes != len(strikes):
            raise ValueError(f"strategy.gating: the gating weighs {gating.n_strikes} strikes, the library holds "
                             f"{len(strikes)}")
        self.gating = gating
        self.single = len(strikes) == 1

    def weights(self, ball_pos, ball_vel, bounce_y: float | None) -> np.ndarray | None:
        if self.single:
            return None
        # the time from the bounce to the hit, from the predicted crossing (the speed along y hardly changes
        # after the bounce); a ball predicted to arrive without a bounce on this half has none
        after = (bounce_y - ball_pos[1]) / -ball_vel[1] if bounce_y is not None else 0.0
        x = augmented_state(ball_pos, ball_vel, after)
        if self.selection == "nearest":
            return nearest(self.states, x)
        return self.gating.weights(x)
