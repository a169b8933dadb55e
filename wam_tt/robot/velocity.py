"""The brain's joint velocities, made from its encoders' angles: a real arm's encoders count, they do not measure
speed.

A plain backward difference of two readings is the velocity half a control period ago, and quantisation makes it
jump by up to one count per period (1.6e-4 rad at 500 Hz: 0.08 rad/s) whenever a slow joint crosses a count. A
low-pass on it (a 2nd-order Butterworth) smooths the jumps but lags: over a strike, where joints accelerate at
100 rad/s^2 and more, a cutoff of 120 Hz still leaves 0.2 rad/s rms of error on a 6 rad/s sinusoid, nearly all
of it lag. So the estimate here is a tracking filter of angle, velocity and acceleration (constant-acceleration
model: the fading-memory polynomial filter of degree 2, N. Morrison, "Introduction to Sequential Smoothing and
Prediction", McGraw-Hill 1969, an alpha-beta-gamma filter whose three poles sit at theta = exp(-2 pi bandwidth
dt)): it follows a constant acceleration with no lag, so what is left is the jerk's and the quantisation's.

Measured on the WAM's encoder resolutions at 500 Hz (bounds in tests/test_realism_arm.py), the rms error against the true
derivative (the worst joint) on a 6 rad/s, 3 Hz sinusoid from rest (the strike's speed) and on the forehand
demonstration (2.6 rad/s at most):

    bandwidth [Hz]      20     40     60     70     80    100    150
    sinusoid [rad/s]   0.26   0.061  0.030  0.026  0.027  0.030  0.042
    forehand [rad/s]   0.013  0.010  0.017  0.020  0.023  0.029  0.041

Below 50 Hz the filter is too slow for the onset of a strike; above 100 Hz the quantisation comes through. The
default, 70 Hz, is the best at strike speed.
"""

from __future__ import annotations

import math

import numpy as np

from wam_tt.compiled import jit

#: the filter's bandwidth [Hz] (its poles at exp(-2 pi bandwidth dt)): measured over a strike, see above
DEFAULT_BANDWIDTH = 70.0


class JointVelocityEstimator:
    """Joint velocities from joint angles read every `dt` seconds (the control period).

    The arm starts at rest: the first reading starts the filter with zero velocity and acceleration."""

    def __init__(self, n_joints: int, dt: float, bandwidth: float = DEFAULT_BANDWIDTH):
        if dt <= 0:
            raise ValueError(f"velocity estimator: dt must be positive, got {dt}")
        if bandwidth <= 0:
            raise ValueError(f"velocity estimator: bandwidth must be positive, got {bandwidth}")
        self.dt, self.bandwidth = dt, bandwidth
        theta = math.exp(-2.0 * math.pi * bandwidth * dt)
        # the fading-memory gains of a 2nd-degree polynomial (Morrison): angle, velocity and acceleration
        self._gain_q = 1.0 - theta ** 3
        self._gain_v = 1.5 * (1.0 - theta) ** 2 * (1.0 + theta) / dt
        self._gain_a = (1.0 - theta) ** 3 / dt ** 2
        self._q: np.ndarray | None = None
        self._v = np.zeros(n_joints)
        self._a = np.zeros(n_joints)

    def update(self, q: np.ndarray) -> np.ndarray:
        """The velocity now, after the reading `q` (taken `dt` after the previous one)."""
        q = np.asarray(q, dtype=float)
        if self._q is None:
            self._q = q.copy()
            return self._v.copy()
        self._q, self._v, self._a = _track(q, self._q, self._v, self._a, self.dt, 1.0 - self._gain_q,
                                           self._gain_v, self._gain_a)
        return self._v.copy()


@jit
def _track(q, q_est, v, a, dt, keep_q, gain_v, gain_a):
    """One step of the filter: predict one period ahead, then correct by the reading's residual. Returns the new
    (angle, velocity, acceleration) estimates (a kernel: `wam_tt.compiled`)."""
    v_predicted = v + a * dt
    residual = q - (q_est + (v + 0.5 * a * dt) * dt)
    return q - keep_q * residual, v_predicted + gain_v * residual, a + gain_a * residual
