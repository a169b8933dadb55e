"""Where, when and how to hit (Mülling et al. 2010; MPI `calc_racket_strategy`).

From the ball filter's predicted crossing of the virtual hitting plane (a plane y = const in front of the
robot), the planner takes the hitting point and time; solves, with the same ball model the filter uses (drag
and Magnus), for the outgoing ball velocity that lands the ball on a target point of the opponent's half while
clearing the net; and turns that into a racket normal and velocity by the inverse mirror law with the racket's
restitution. The racket face is put on the predicted ball at the hitting time (MPI puts the centre of its thin
racket on the ball centre; here the face is offset by the ball radius and half the blade's thickness, or the
contact would come early). A feasibility check (reach through IK,
joint limits, speed, time left) gives a defined fallback: first a longer, higher flight, then the table
centre as target, and finally no strike (the arm stays where it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from wam_tt import ballistics
from wam_tt.robot.ik import RacketIK

if TYPE_CHECKING:
    from wam_tt.config import StrategyConfig


#: why `HittingPlanner.attempt` found no plan, in the order it checks: too little time; no outgoing velocity that
#: lands on the target (or its fallbacks) over the net; a racket faster than the limit; no converged IK for the
#: racket pose (out of the arm's reach, or only through a joint range); a joint hitting speed over the limit
WHY_NOT = ("too late", "no shot", "racket speed", "reach", "joint speed")


@dataclass(frozen=True)
class HittingParams:
    """The planner's tunables, all from the configuration's `strategy` section (no defaults of their own)."""

    plane_y: float              # virtual hitting plane [m]
    target: tuple[float, float]  # landing point on the opponent's half [m]
    landing_time: float         # desired flight time from racket to landing [s]
    net_clearance: float        # margin above the net for the ball's underside [m]
    max_racket_speed: float     # [m/s]
    max_joint_speed: float      # [rad/s]
    min_time_to_hit: float      # the strike needs at least this long [s]

    @classmethod
    def from_config(cls, strategy: StrategyConfig) -> HittingParams:
        return cls(**{f.name: getattr(strategy, f.name) for f in fields(cls)})


@dataclass
class HittingPlan:
    time: float                 # absolute hitting time [s]
    ball_pos: np.ndarray        # predicted ball centre at the hit [m]
    ball_vel_in: np.ndarray     # predicted incoming ball velocity [m/s]
    ball_vel_out: np.ndarray    # outgoing velocity that lands the ball on target [m/s]
    normal: np.ndarray          # racket face normal (unit)
    racket_vel: np.ndarray      # racket velocity at the hit [m/s]
    target: np.ndarray          # landing target (x, y)
    landing_time: float         # the flight time the outgoing velocity was solved for [s]
    q: np.ndarray               # joint hitting posture
    qd: np.ndarray              # joint hitting velocity
    fallback: str = ""          # "" when the plan is as asked, else what was given up
    weights: np.ndarray | None = None  # the strike library's gating weights for this hit (None: the first strike)
    cost: float = 0.0           # the hitting-point cost it was chosen by (strategy.hitting = "chosen")
    after_bounce: float | None = None  # predicted time from the ball's bounce on the robot's half to the hit [s]
    spread: float = 0.0         # std of the predicted hitting point it was made from [m]


def outgoing_velocity(start: np.ndarray, target_xy: np.ndarray, flight_time: float, spin: np.ndarray,
                      model: ballistics.BallModel, guess: np.ndarray | None = None,
                      iterations: int = 8) -> np.ndarray | None:
    """Velocity leaving `start` that puts the ball on the table at `target_xy` after `flight_time`.

    A shooting method: Newton on the landing point with a finite-difference Jacobian, started from the vacuum
    solution (or a previous answer). None if it does not converge to 1 mm.
    """
    goal = np.array([target_xy[0], target_xy[1], model.contact_height])
    if guess is None:
        guess = (goal - start) / flight_time + np.array([0.0, 0.0, 0.5 * model.effective_gravity * flight_time])
    v = np.array(guess, dtype=float)
    eps = 1e-4
    # the plain-float integrator: four of these cost less than one small vectorised numpy batch
    landing = ballistics.landing_function(start, spin, flight_time, model)
    for _ in range(iterations):
        end = landing(v)
        err = goal - end
        if err @ err < 1e-6:
            return v
        jac = np.empty((3, 3))
        for k in range(3):
            dv = v.copy()
            dv[k] += eps
            jac[:, k] = (landing(dv) - end) / eps
        v = v + np.linalg.solve(jac, err)
    err = goal - landing(v)
    return v if err @ err < 1e-6 else None


def net_clearance(start: np.ndarray, vel: np.ndarray, spin: np.ndarray, model: ballistics.BallModel,
                  net_height: float, dt: float = 0.01) -> float | None:
    """Height of the ball's underside above the net top when it crosses y = 0 (None if it never does)."""
    crossing = ballistics.plane_crossing(start, vel, spin, model, plane_y=0.0, direction=1, max_time=2.0,
                                         dt=dt, bounce=False)
    if crossing is None:
        return None
    return float(crossing.position[2] - model.radius - (model.table_height + net_height))


class HittingPlanner:
    def __init__(self, params: HittingParams, model: ballistics.BallModel, ik: RacketIK, net_height: float,
                 racket_half_thickness: float = 0.0):
        self.params = params
        self.model = model
        self.ik = ik
        self.net_height = net_height
        # the face touches the ball when the racket centre is this far behind the ball centre along the normal
        self.contact_offset = model.radius + racket_half_thickness
        self._last_vout: np.ndarray | None = None
        self._last_q: np.ndarray | None = None

    def reset(self) -> None:
        self._last_vout = self._last_q = None

    def remember(self, plan: HittingPlan) -> None:
        """Warm-start the next plan from this one (after candidates that were tried and not taken)."""
        self._last_vout, self._last_q = plan.ball_vel_out, plan.q

    def _shot(self, pos, spin, target, flight_time):
        vout = outgoing_velocity(pos, target, flight_time, spin, self.model, guess=self._last_vout)
        if vout is None:
            return None
        clearance = net_clearance(pos, vout, spin, self.model, self.net_height)
        if clearance is None or clearance < self.params.net_clearance:
            return None
        return vout

    def _within_reach(self, ball_pos: np.ndarray) -> bool:
        """Whether the racket centre, `contact_offset` from the ball, may reach it at all (`RobotModel.reach_radius`:
        a bound on the workspace, so a point outside is out of reach for the IK too). Most candidate points of a
        real ball lie far outside it (measured: 7,628 of the 8,913 points the IK found out of reach on 20 rally
        balls), and the IK spends its every iteration on each before it gives up."""
        model = self.ik.model
        offset = np.asarray(ball_pos, float) - model.reach_centre
        return math.sqrt(offset @ offset) <= model.reach_radius + self.contact_offset

    def plan(self, now: float, crossing_time: float, ball_pos: np.ndarray, ball_vel: np.ndarray,
             ball_spin: np.ndarray, q_now: np.ndarray) -> HittingPlan | None:
        """A plan for hitting the ball at its predicted plane crossing (absolute time `crossing_time`)."""
        return self.attempt(now, crossing_time, ball_pos, ball_vel, ball_spin, q_now)[0]

    def attempt(self, now: float, crossing_time: float, ball_pos: np.ndarray, ball_vel: np.ndarray,
                ball_spin: np.ndarray, q_now: np.ndarray) -> tuple[HittingPlan | None, str]:
        """`plan`, and why there is none: the first check that failed, one of `WHY_NOT` ("" with a plan)."""
        p = self.params
        if crossing_time - now < p.min_time_to_hit:
            return None, "too late"
        if not self._within_reach(ball_pos):
            return None, "reach"
        target = np.array(p.target, dtype=float)
        fallback = ""
        vout = None
        for t_flight, tgt, why in ((p.landing_time, target, ""),
                                   (p.landing_time * 1.25, target, "longer flight"),
                                   (p.landing_time * 1.25, np.array([0.0, target[1]]), "centre target")):
            vout = self._shot(ball_pos, ball_spin, tgt, t_flight)
            if vout is not None:
                target, fallback = tgt, why
                break
        if vout is None:
            return None, "no shot"
        normal, racket_vel = ballistics.racket_for_outgoing(ball_vel, vout, self.model.racket_cor)
        if np.linalg.norm(racket_vel) > p.max_racket_speed:
            return None, "racket speed"
        ik = self.ik.solve(ball_pos - self.contact_offset * normal, normal,
                           self._last_q if self._last_q is not None else q_now)
        if not ik.converged:
            return None, "reach"
        qd = self.ik.joint_velocity(ik.q, racket_vel)
        if np.max(np.abs(qd)) > p.max_joint_speed:
            return None, "joint speed"
        self._last_vout, self._last_q = vout, ik.q
        return HittingPlan(time=crossing_time, ball_pos=np.asarray(ball_pos, float), ball_vel_in=np.asarray(ball_vel),
                           ball_vel_out=vout, normal=normal, racket_vel=racket_vel, target=target,
                           landing_time=t_flight, q=ik.q, qd=qd, fallback=fallback), ""


    def plan_static(self, hit_time: float, ball_pos: np.ndarray, racket_vel: np.ndarray, q_now: np.ndarray
                    ) -> HittingPlan | None:
        """A plan for a ball at rest (the hanging ball): meet it at `hit_time` with the racket velocity given.

        The face is turned to the velocity (a head-on hit), so the ball leaves along it at (1 + e) times its
        speed.
        """
        racket_vel = np.asarray(racket_vel, dtype=float)
        speed = float(np.linalg.norm(racket_vel))
        if speed == 0 or speed > self.params.max_racket_speed:
            return None
        normal = racket_vel / speed
        ik = self.ik.solve(ball_pos - self.contact_offset * normal, normal, q_now)
        if not ik.converged:
            return None
        qd = self.ik.joint_velocity(ik.q, racket_vel)
        if np.max(np.abs(qd)) > self.params.max_joint_speed:
            return None
        zero = np.zeros(3)
        vout = ballistics.racket_rebound(zero, racket_vel, normal, self.model.racket_cor)
        return HittingPlan(time=hit_time, ball_pos=np.asarray(ball_pos, float), ball_vel_in=zero, ball_vel_out=vout,
                           normal=normal, racket_vel=racket_vel, target=np.full(2, np.nan), landing_time=np.nan,
                           q=ik.q, qd=qd)


def speed_and_angle_error(actual: np.ndarray, desired: np.ndarray) -> tuple[float, float]:
    """Relative speed error and direction error [rad] of a velocity against the desired one."""
    sa, sd = float(np.linalg.norm(actual)), float(np.linalg.norm(desired))
    if sd == 0:
        return math.inf, math.inf
    cos = float(np.clip(actual @ desired / max(sa * sd, 1e-12), -1.0, 1.0))
    return abs(sa - sd) / sd, math.acos(cos)
