"""Inverse kinematics of the racket: a racket position and face normal to joint angles, racket velocity to joint
velocities.

A round racket has 5 task dimensions (position, and the normal's direction); on a 7-joint arm the remaining
freedom is spent moving toward a preferred posture (the demonstration's hitting posture), in the null space of
the task. Damped least squares keeps the steps bounded near singularities; joint limits are enforced by clamping
every iterate. Warm-starting from the previous solution makes the online re-targeting cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wam_tt.robot.model import RobotModel


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~15 us on 3-vectors, and indexing numpy scalars a third of that; this is the hot loop of the
    # online re-targeting. Python floats multiply and subtract as numpy's float64 do (IEEE): the same numbers
    (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


@dataclass
class IKResult:
    q: np.ndarray
    position_error: float   # [m]
    normal_error: float     # angle between the racket normal and the target normal [rad]
    iterations: int
    converged: bool


class RacketIK:
    def __init__(self, model: RobotModel, preferred: np.ndarray | None = None,
                 preferred_velocity: np.ndarray | None = None, *, damping: float = 1e-3,
                 nullspace_gain: float = 0.5, limit_margin: float = 0.02, tol_position: float = 1e-4,
                 tol_normal: float = 1e-3, tol_null: float = 2e-3, max_iterations: int = 40):
        self.model = model
        n = model.nq
        self.preferred = np.zeros(n) if preferred is None else np.asarray(preferred, dtype=float)
        if self.preferred.shape != (n,):
            raise ValueError(f"preferred posture needs {n} joint angles, got shape {self.preferred.shape}")
        self.preferred_velocity = (np.zeros(n) if preferred_velocity is None
                                   else np.asarray(preferred_velocity, dtype=float))
        if self.preferred_velocity.shape != (n,):
            raise ValueError(f"preferred velocity needs {n} joint velocities, got {self.preferred_velocity.shape}")
        self.lo = model.q_min + limit_margin
        self.hi = model.q_max - limit_margin
        self.damping = damping
        self.nullspace_gain = nullspace_gain
        self.tol_position, self.tol_normal, self.tol_null = tol_position, tol_normal, tol_null
        self.max_iterations = max_iterations

    def solve(self, position: np.ndarray, normal: np.ndarray, q_start: np.ndarray | None = None,
              either_face: bool = True) -> IKResult:
        """Joint angles putting the racket centre at `position` with its face normal along `normal`.

        With `either_face` the racket may show either side (a round blade has two faces): the target normal's
        sign is chosen to match the start posture.
        """
        target_n = np.asarray(normal, dtype=float)
        target_n = target_n / np.linalg.norm(target_n)
        target_p = np.asarray(position, dtype=float)
        q = np.clip(self.preferred if q_start is None else np.asarray(q_start, dtype=float), self.lo, self.hi)
        lam2 = self.damping**2
        sign = 1.0
        pos_err = ang_err = np.inf
        null_step = np.inf
        for it in range(1, self.max_iterations + 1):
            p, rot, jac = self.model.racket_pose_and_jacobian(q)
            n = rot[:, 2]
            if it == 1 and either_face and n @ target_n < 0:
                sign = -1.0
            tn = sign * target_n
            e_p = target_p - p
            e_n = _cross(n, tn)   # rotation that turns n onto tn (small-angle axis times angle)
            pos_err = math.sqrt(e_p @ e_p)
            ang_err = math.atan2(math.sqrt(e_n @ e_n), n @ tn)
            # done when on target and the posture no longer drifts toward the preferred one: the answer then
            # depends on the target, not on where the search started
            if pos_err < self.tol_position and ang_err < self.tol_normal and null_step < self.tol_null:
                return IKResult(q, pos_err, ang_err, it, True)
            # spin about the normal does not matter: drop it by projecting the angular rows
            task = jac.copy()
            task[3:] -= n[:, None] * (n @ jac[3:])   # np.outer's products, without its Python-level wrapper
            rhs = np.empty((6, 2))
            rhs[:3, 0], rhs[3:, 0] = e_p, e_n
            z = self.nullspace_gain * (self.preferred - q)
            rhs[:, 1] = task @ z
            jjt = task @ task.T
            jjt.flat[::7] += lam2
            # J+ e + (I - J+ J) z with J+ = J^T (J J^T + lambda^2)^-1, both from one solve
            sol = np.linalg.solve(jjt, rhs)
            null = z - task.T @ sol[:, 1]
            dq = task.T @ sol[:, 0] + null
            null_step = math.sqrt(null @ null)
            q = np.minimum(np.maximum(q + dq, self.lo), self.hi)
        return IKResult(q, pos_err, ang_err, self.max_iterations, False)

    def joint_velocity(self, q: np.ndarray, racket_velocity: np.ndarray,
                       racket_angular_velocity: np.ndarray | None = None) -> np.ndarray:
        """Joint velocity giving the racket centre `racket_velocity` while its face does not turn.

        The racket's spin about its own normal is free (a round blade), so the task has 5 rows; the 2 spare
        DoFs are spent staying close to `preferred_velocity` (the demonstration's joint hitting velocity):
        the hitting primitive's moving target then changes little from ball to ball, and with it the
        acceleration the re-targeted primitive asks for. Damped pseudo-inverse.
        """
        _, rot, jac = self.model.racket_pose_and_jacobian(q)
        n = rot[:, 2]
        task = jac.copy()
        task[3:] -= n[:, None] * (n @ jac[3:])
        twist = np.zeros(6)
        twist[:3] = racket_velocity
        if racket_angular_velocity is not None:
            w = np.asarray(racket_angular_velocity, dtype=float)
            twist[3:] = w - n * (n @ w)
        z = self.preferred_velocity
        jjt = task @ task.T
        jjt.flat[::7] += self.damping**2
        return task.T @ np.linalg.solve(jjt, twist - task @ z) + z
