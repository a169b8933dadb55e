"""Identification of the joints' friction, once per installation, the way a real robot does it before it plays.

The strike starts from rest and is over in a few tenths of a second: within a trial there is no slow motion to
learn friction from, and learning during the fast strike learns the inertial errors too (control.py's online
adaptation). So, like a real arm's identification run, the brain moves its own joints slowly with its own
controller (inverse dynamics from the nominal model plus PD) and reads its own encoders; what the PD has to add at
constant velocity is what the model left out there.

The run: all joints at once (the inverse dynamics decouples them, and one run costs a seventh of a run per joint)
go from the rest posture to rest - A, then sweep up to rest + A and back down at each of two speeds, then return
to rest. On a constant-velocity stretch the PD torque is d = f sign(v) + db v + e(q): the Coulomb friction f,
the viscous friction off the modelled damping db, and the model's static error e(q) (gravity of mis-estimated
links). Averaged over the same central band of angles (|q_des - rest| <= A/2) going up and going down, e(q)
cancels in the half-difference, which is f + db v; two speeds separate f from db. The band leaves the joint time
to break free after each reversal: a wrist joint with its soft PD (Kp 2.5 N m/rad) sticks until its error reaches
f / Kp (0.12 rad for 0.3 N m) and then settles.

The run is made twice. In the first the joints stick at each reversal and break free with a jolt that rings
for a second in the stiff but lightly damped shoulder (J1: Kp 200, Kd 7, damping ratio ~0.2), so its fast
sweeps still carry that transient in their band (measured: 0.2 N m on J1, a viscous error of -0.4 N m s/rad).
The second run feeds the first one's estimate forward, as the brain will in play: the joints hardly stick, the
PD measures only what is left, and that residual is added to the first estimate.

The friction found is what the controller must command (a motor of a torque constant off by k gives 1/k of it
back in the half-difference): control.py feeds it forward as f tanh(qd_des / v_s) + db qd_des.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.robot.velocity import JointVelocityEstimator

#: half the sweep about the rest posture [rad]: the central band (A/2) starts 0.2 rad into each sweep, beyond
#: the largest wrist stick (0.12 rad) and its settling
DEFAULT_AMPLITUDE = 0.4
#: the two sweep speeds [rad/s]: slow enough that the model's velocity terms are small, far enough apart to
#: separate the viscous from the Coulomb part
DEFAULT_SPEEDS = (0.3, 0.6)
#: the time [s] over which a sweep's speed rises from zero (and falls back), a raised cosine
RAMP_TIME = 0.2
#: the time [s] of the moves from the rest posture to the sweeps' start and back (a quintic)
TRANSFER_TIME = 1.0
#: the runs: the first from nothing, each later one with the estimate so far fed forward (see above)
PASSES = 2


@dataclass(frozen=True)
class FrictionEstimate:
    """Per joint: the Coulomb friction [N m] (>= 0) and the viscous friction off the model [N m s/rad]."""

    coulomb: np.ndarray
    viscous: np.ndarray


def _quintic(t: float, duration: float) -> tuple[float, float, float]:
    """The rest-to-rest quintic from 0 to 1 over `duration`: position, velocity, acceleration."""
    s = min(max(t / duration, 0.0), 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
            (60 * s - 180 * s**2 + 120 * s**3) / duration**2)


class FrictionIdentification:
    """The identification runs as a stepping controller: `torque(t, q, qd)` every control tick from t = 0 (the
    arm at rest in `rest`) until `duration`, then `estimate()`."""

    def __init__(self, model: RobotModel, kp: np.ndarray, kd: np.ndarray, rest: np.ndarray, dt: float,
                 amplitude: float = DEFAULT_AMPLITUDE, speeds: tuple[float, float] = DEFAULT_SPEEDS):
        if len(speeds) != 2 or not 0 < speeds[0] < speeds[1]:
            raise ValueError(f"friction identification needs two increasing positive speeds, got {speeds}")
        sweep_time = [2 * amplitude / v + RAMP_TIME for v in speeds]   # the ramps take v RAMP_TIME / 2 each
        if min(2 * amplitude / v for v in speeds) <= RAMP_TIME:
            raise ValueError(f"friction identification: amplitude {amplitude} too short for speeds {speeds}")
        self.model = model
        self.kp, self.kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
        self.rest, self.dt, self.amplitude, self.speeds = np.asarray(rest, dtype=float), dt, amplitude, speeds
        self.velocity = JointVelocityEstimator(model.nq, dt)
        # the sweeps: (start time, speed, direction), up then down at each speed, after the move to rest - A
        self._sweeps, start = [], TRANSFER_TIME
        for v, duration in zip(speeds, sweep_time):
            for direction in (1.0, -1.0):
                self._sweeps.append((start, v, direction, duration))
                start += duration
        self.pass_duration = start + TRANSFER_TIME
        self.duration = PASSES * self.pass_duration
        self._pass = 0
        self._fed_forward = FrictionEstimate(coulomb=np.zeros(model.nq), viscous=np.zeros(model.nq))
        self._start_pass()

    def _start_pass(self) -> None:
        f = self._fed_forward
        self.controller = InverseDynamicsController(self.model, self.kp, self.kd, friction=f.coulomb,
                                                    viscous=f.viscous)
        # the PD torque summed over each sweep's central band, and the number of ticks in it
        self._sums = np.zeros((len(self._sweeps), self.model.nq))
        self._counts = np.zeros(len(self._sweeps))

    def desired(self, t: float) -> tuple[float, float, float, int | None]:
        """The common offset from rest of every joint (rad), its velocity and acceleration at `t` (from the
        start of a run), and the index of the sweep whose constant-velocity central band `t` is in (else None)."""
        a = self.amplitude
        first = self._sweeps[0][0]
        if t < first:
            s, sd, sdd = _quintic(t, TRANSFER_TIME)
            return -a * s, -a * sd, -a * sdd, None
        for i, (start, v, direction, duration) in enumerate(self._sweeps):
            if t < start + duration:
                tau = t - start
                origin = -a * direction
                steady = False
                if tau < RAMP_TIME:   # speeding up: v (1 - cos(pi tau / T)) / 2
                    phase = np.pi * tau / RAMP_TIME
                    vel = 0.5 * v * (1 - np.cos(phase))
                    pos = 0.5 * v * (tau - RAMP_TIME / np.pi * np.sin(phase))
                    acc = 0.5 * v * np.pi / RAMP_TIME * np.sin(phase)
                elif tau > duration - RAMP_TIME:   # slowing down, the mirror image
                    left = duration - tau
                    phase = np.pi * left / RAMP_TIME
                    vel = 0.5 * v * (1 - np.cos(phase))
                    pos = 2 * a - 0.5 * v * (left - RAMP_TIME / np.pi * np.sin(phase))
                    acc = -0.5 * v * np.pi / RAMP_TIME * np.sin(phase)
                else:
                    vel, acc, steady = v, 0.0, True
                    pos = 0.5 * v * RAMP_TIME + v * (tau - RAMP_TIME)
                offset = origin + direction * pos
                band = i if steady and abs(offset) <= 0.5 * a else None
                return offset, direction * vel, direction * acc, band
        # back from rest - A (where the last, downward, sweep ends) to rest
        s, sd, sdd = _quintic(t - self._sweeps[-1][0] - self._sweeps[-1][3], TRANSFER_TIME)
        return -a * (1 - s), a * sd, a * sdd, None

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray | None) -> np.ndarray:
        """The torques of this control tick from the encoders' angles and velocities (None: angles only, the
        velocities estimated as the Brain does)."""
        if qd is None:
            qd = self.velocity.update(q)
        run = min(int(t // self.pass_duration), PASSES - 1)
        if run > self._pass:   # a run ends at rest: the next one starts from what it found
            self._fed_forward, self._pass = self._estimate(), run
            self._start_pass()
        offset, vel, acc, band = self.desired(t - run * self.pass_duration)
        n = len(self.rest)
        q_des, qd_des, qdd_des = self.rest + offset, np.full(n, vel), np.full(n, acc)
        if band is not None:
            self._sums[band] += self.kp * (q_des - q) + self.kd * (qd_des - qd)
            self._counts[band] += 1
        return self.controller.torque(q, qd, q_des, qd_des, qdd_des)

    def estimate(self) -> FrictionEstimate:
        """The friction from the runs' PD torques (call after `duration`)."""
        if self._pass < PASSES - 1:
            raise RuntimeError("friction identification: the runs are not complete")
        return self._estimate()

    def _estimate(self) -> FrictionEstimate:
        """The friction fed forward in this run plus what the PD paid for beyond it."""
        if (self._counts == 0).any():
            raise RuntimeError("friction identification: the run is not complete")
        mean = self._sums / self._counts[:, None]
        # per speed: half the difference of the upward and the downward sweep, f + db v
        half_difference = 0.5 * (mean[0::2] - mean[1::2])
        (slow, fast), (v1, v2) = half_difference, self.speeds
        viscous = (fast - slow) / (v2 - v1)
        f = self._fed_forward
        return FrictionEstimate(coulomb=np.maximum(f.coulomb + slow - viscous * v1, 0.0),
                                viscous=f.viscous + viscous)
