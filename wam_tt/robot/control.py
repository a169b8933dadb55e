"""Joint control: inverse dynamics on the desired trajectory plus PD feedback, saturated at the torque limits.

tau = M(q) q̈_d + C(q, q̇) q̇ + g(q) + D q̇  (RNEA on the measured state with the desired acceleration, plus the
modelled joint damping) + Kp (q_d - q) + Kd (q̇_d - q̇), clipped to the actuator limits. Saturation is counted, so
that a trial can report how often the arm asked for more than its motors give.

The model has no dry friction; a real arm's joints have it (docs/realism.md: 0.5-2 N m on the WAM's shoulder and
elbow, 0.05-0.3 N m on its wrist), and the PD pays for it with a tracking error of f / Kp (0.1 rad on the last
joint). With `friction_rate` > 0 the controller identifies it from its own joint data as it moves: the PD torque
that pushes along the desired motion is what the model left out, and integrating it at `friction_rate` (1/s)
estimates each joint's Coulomb friction f̂ (kept >= 0: friction only resists), which is then added as a
feed-forward f̂ tanh(q̇_d / v_s) (the desired velocity's sign, smooth: no chatter where the joint is to rest).
This is the classic adaptive Coulomb compensation with the sign of the desired velocity as its regressor; in
steady sliding f̂ approaches the true friction as exp(-friction_rate t).

The friction identified once per installation (robot/friction_id.py, the robot's state between trials) is given
as `friction` (the Coulomb f̂ the feed-forward starts from, and keeps with `friction_rate` 0) and `viscous` (the
viscous friction off the modelled damping, fed forward as viscous q̇_d).
"""

from __future__ import annotations

import numpy as np

from wam_tt.compiled import jit
from wam_tt.robot.model import RobotModel

#: the desired speed [rad/s] over which the friction feed-forward changes sign (tanh(qd_des / v_s))
FRICTION_SIGN_SPEED = 0.05
#: the estimate learns only where the joint is to slide faster than this [rad/s]: around a reversal, where the
#: joint sticks and the PD's torque also pays for its inertia, it would learn too much (measured: the landing
#: error over 20 launcher trials, 0.077 m learning everywhere, 0.030 m above 0.2 rad/s, at friction_rate 5)
FRICTION_ADAPT_SPEED = 0.2


class InverseDynamicsController:
    def __init__(self, model: RobotModel, kp: np.ndarray, kd: np.ndarray, friction_rate: float = 0.0,
                 dt: float | None = None, friction: np.ndarray | None = None,
                 viscous: np.ndarray | None = None):
        n = model.nq
        self.model = model
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        if self.kp.shape != (n,) or self.kd.shape != (n,):
            raise ValueError(f"kp and kd need {n} gains, one per joint; got {self.kp.shape} and {self.kd.shape}")
        if friction_rate < 0:
            raise ValueError(f"friction_rate must be >= 0, got {friction_rate}")
        if friction_rate > 0 and (dt is None or dt <= 0):
            raise ValueError("friction identification needs the control period dt > 0")
        self.friction_rate, self.dt = friction_rate, dt
        #: the Coulomb friction fed forward per joint [N m]: the given one (or zero), adapted with friction_rate > 0
        self.friction = np.zeros(n) if friction is None else np.array(friction, dtype=float)
        self.viscous = None if viscous is None else np.array(viscous, dtype=float)
        for name, values in (("friction", self.friction), ("viscous", self.viscous)):
            if values is not None and values.shape != (n,):
                raise ValueError(f"{name} needs {n} values, one per joint; got {values.shape}")
        self._friction_feed_forward = friction_rate > 0 or bool(self.friction.any())
        self.steps = 0
        self.saturated_steps = 0

    def torque(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
               qdd_des: np.ndarray) -> np.ndarray:
        q_des, qd_des = np.asarray(q_des, dtype=float), np.asarray(qd_des, dtype=float)
        feed_forward = self._friction_feed_forward
        # numpy's tanh, not the compiled kernel's (the C library's): the feed-forward stays what it was
        direction = np.tanh(qd_des / FRICTION_SIGN_SPEED) if feed_forward else _NOTHING
        viscous = self.viscous if self.viscous is not None else _NOTHING
        tau, feedback, saturated = _control_law(
            self.model.inverse_dynamics(q, qd, qdd_des), np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
            q_des, qd_des, self.kp, self.kd, feed_forward, self.friction, direction, self.viscous is not None,
            viscous, self.model.torque_limits)
        if self.friction_rate > 0:
            sliding = np.abs(qd_des) > FRICTION_ADAPT_SPEED
            self.friction = np.maximum(
                self.friction + self.friction_rate * self.dt * feedback * direction * sliding, 0.0)
        self.steps += 1
        self.saturated_steps += saturated
        return tau

    @property
    def saturation_fraction(self) -> float:
        return self.saturated_steps / self.steps if self.steps else 0.0


_NOTHING = np.zeros(0)   # the place of a term the controller does not have


@jit
def _control_law(inverse_dynamics, q, qd, q_des, qd_des, kp, kd, feed_forward, friction, direction, has_viscous,
                 viscous, limits):
    """tau = inverse dynamics + Kp (q_d - q) + Kd (q̇_d - q̇) [+ f̂ direction] [+ viscous q̇_d], added in that order,
    then clipped to ±limits. Returns tau, the PD feedback, and whether any joint saturated (a kernel:
    `wam_tt.compiled`)."""
    position_feedback, velocity_feedback = kp * (q_des - q), kd * (qd_des - qd)
    tau = inverse_dynamics + position_feedback + velocity_feedback
    if feed_forward:
        tau = tau + friction * direction
    if has_viscous:
        tau = tau + viscous * qd_des
    saturated = bool((np.abs(tau) > limits).any())
    if saturated:
        tau = np.minimum(np.maximum(tau, -limits), limits)
    return tau, position_feedback + velocity_feedback, saturated
