"""The robot's side of Ball-Paddling: the demonstration, the rhythmic primitive imitated from it, and the
controller that plays it open-loop on the arm: the Ball-Paddling task of Kober & Peters (2010, "Imitation and
reinforcement learning", IEEE Robotics & Automation Magazine).

The primitive is the rhythmic DMP (primitives.rhythmic) with 10 shape parameters per joint, imitated from the
demonstration's periodic part (its last whole periods). The demonstration starts from rest with the ball resting
on the racket, so it begins with a start-up, slower and larger than the rhythm; its amplitude and period, cycle
by cycle, give the discrete start-up primitive (goal 0) that is added to the rhythm's amplitude and period and
vanishes once the start-up is over. Nothing here sees the ball: the controller reads the arm's joint encoders
and nothing else, and it is built from the robot's belief (its arm model and gains).
"""

from __future__ import annotations

import copy
import functools
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wam_tt.belief import Belief, RobotState
from wam_tt.primitives.rhythmic import RhythmicDMP, estimate_period
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.velocity import JointVelocityEstimator
from wam_tt.strategy import npz
from wam_tt.strategy.brain import robot_model

#: shape parameters per joint of the rhythmic primitive (Kober & Peters: 10 for Ball-Paddling)
N_WEIGHTS = 10
#: the start-up is over once every cycle's amplitude and period are within this of the rhythm's (relative)
STARTUP_SETTLED = 0.02
#: width h of the von Mises bases: at the rhythmic primitive's default (2.5 per basis, 25 here) the normalised
#: bases leave a ripple at 10 times the rhythm's frequency that its spring passes, and the joints' desired
#: accelerations come out 5 times the demonstration's (rms 150 against 31 rad/s^2 on J4, twice its motor's torque
#: limit, measured); h = 6 gives the demonstration's (30.6 rad/s^2) and its racket height swing to 0.1 mm
BASIS_WIDTH = 6.0


class DemonstrationError(ValueError):
    """A paddling demonstration that cannot be used, in one line naming the file."""


@dataclass(frozen=True)
class PaddleDemonstration:
    """A paddling motion in joint space, from rest (evenly sampled)."""

    time: np.ndarray                 # (T,) [s], from 0
    q: np.ndarray                    # (T, n) joint angles [rad]
    racket_position: np.ndarray      # (3,) the racket centre of the paddle posture it was made for [m]


def load_demonstration(path: Path, joints: tuple[tuple[str, float, float], ...]) -> PaddleDemonstration:
    """The demonstration at `path` for an arm with `joints` ((name, lower, upper), `config.arm_joints`): one
    column per joint, inside the joint ranges (DemonstrationError in one line naming the file)."""
    where = f"paddling demonstration '{path}'"
    try:
        fields = npz.read(path, "paddling demonstration")
        npz.require(fields, ("time", "q", "racket_position"), where)
        t = npz.shaped(fields, "time", where, (None,))
        q = npz.shaped(fields, "q", where, (t.size, len(joints)))
        centre = npz.shaped(fields, "racket_position", where, (3,))
    except npz.NpzError as exc:
        raise DemonstrationError(str(exc)) from None
    if t.size < 8 or t[0] != 0.0 or not np.allclose(np.diff(t), t[1] - t[0], rtol=1e-6):
        raise DemonstrationError(f"{where}: 'time' must start at 0 and be evenly spaced")
    for j, (name, lower, upper) in enumerate(joints):
        if q[:, j].min() < lower or q[:, j].max() > upper:
            raise DemonstrationError(f"{where}: joint {name} leaves its range [{lower:g}, {upper:g}]")
    return PaddleDemonstration(time=t, q=q, racket_position=centre)


@dataclass(frozen=True)
class Cycles:
    """The demonstration's cycles, from one upward crossing of the baseline to the next, on its leading joint."""

    mid_time: np.ndarray     # (C,) [s]
    amplitude: np.ndarray    # (C,) half of the peak-to-peak excursion [rad]
    period: np.ndarray       # (C,) [s]


def cycles(t: np.ndarray, y: np.ndarray, baseline: float) -> Cycles:
    """The whole cycles of the oscillation `y` about `baseline`: from one upward crossing of the baseline to the
    next, counted once `y` has been below the baseline by a tenth of its largest excursion (noise about the
    baseline, and the slow rise from rest, make none)."""
    above = y > baseline
    ups = np.flatnonzero(~above[:-1] & above[1:]) + 1
    dip = baseline - 0.1 * np.abs(y - baseline).max()
    starts: list[int] = []
    for i in ups:
        if y[starts[-1] if starts else 0:i].min() < dip:
            starts.append(int(i))
    amp, mid, period = [], [], []
    for a, b in itertools.pairwise(starts):
        segment = y[a:b + 1]
        amp.append(0.5 * (segment.max() - segment.min()))
        mid.append(0.5 * (t[a] + t[b]))
        period.append(t[b] - t[a])
    return Cycles(np.array(mid), np.array(amp), np.array(period))


@dataclass(frozen=True)
class PaddlePrimitive:
    """The imitated rhythm with its start-up, and what imitation found."""

    dmp: RhythmicDMP
    period: float              # the rhythm's period [s]
    amplitude: np.ndarray      # (n,) the rhythm's amplitude per joint [rad]
    startup_duration: float    # [s]
    startup_amplitude: float   # the start-up modifier's initial amplitude deficit m_A(0) (1: from rest)
    startup_period: float      # its initial offset of tau = period / 2 pi [s]


def imitate(demo: PaddleDemonstration) -> PaddlePrimitive:
    """The rhythmic primitive of `demo` (10 weights per joint) and its discrete start-up primitive."""
    t, q = demo.time, demo.q
    late = t >= t[-1] / 2
    lead = int(np.argmax(q[late].std(axis=0)))
    period = estimate_period(t[late], q[late, lead])
    found = cycles(t, q[:, lead], float(q[late, lead].mean()))
    ratio_a = found.amplitude / np.median(found.amplitude[-4:])
    ratio_t = found.period / period
    unsettled = np.flatnonzero((np.abs(ratio_a - 1) > STARTUP_SETTLED) | (np.abs(ratio_t - 1) > STARTUP_SETTLED))
    if unsettled.size == 0 or unsettled[-1] + 4 > found.mid_time.size:
        raise DemonstrationError("paddling demonstration: no start-up followed by at least three steady cycles")
    # the periodic part: the whole cycles after the start-up, from an upward crossing (the rhythm's phase 0)
    first = unsettled[-1] + 1
    startup_end = float(found.mid_time[first] - found.period[first] / 2)
    periodic = t >= startup_end - 1e-9
    q_p = q[periodic]
    # the periodic part's own clock, from 0 on the demonstration's grid (rhythmic.imitate fits a start-up over
    # its first samples too, and needs three of them: an offset clock can leave it two by rounding)
    t_p = np.arange(q_p.shape[0]) * (t[1] - t[0])
    steady_periods = 0.7 * t_p[-1] / period   # imitate takes at most the last three quarters as steady
    dmp = RhythmicDMP(q.shape[1], n_weights=N_WEIGHTS, width=BASIS_WIDTH)
    try:
        dmp.imitate(t_p, q_p, period=period, steady_periods=steady_periods)
    except ValueError as exc:
        raise DemonstrationError(f"paddling demonstration: {exc}") from None
    # what imitate takes as the rhythm's amplitude: the largest excursion about the baseline over the steady span
    steady = t_p >= t_p[-1] - steady_periods * period
    amplitude = np.abs(q_p[steady] - q_p[steady].mean(axis=0)).max(axis=0)
    # the arm rests at the demonstration's start: that is the baseline the rhythm starts from and swings about
    # (the mean of its joint angles over a cycle is a few mrad off it, the inverse kinematics not being linear,
    # and a step to it at the rhythm's stiffness would jolt the arm)
    dmp.configure(goal=q[0])
    # the start-up modifier from the cycles' amplitude and period, m_A = 1 - A/A_r and m_tau = (T - T_r) / 2 pi:
    # from rest (no amplitude) at t = 0 to (0, 0) where the periodic part begins
    knots_t = np.concatenate([[0.0], found.mid_time[:first], [startup_end]])
    knots_a = np.concatenate([[1.0], 1.0 - ratio_a[:first], [0.0]])
    knots_tau = np.concatenate([[found.period[0] - period], found.period[:first] - period, [0.0]]) / (2 * np.pi)
    grid = t[t <= startup_end]
    target = np.column_stack([np.interp(grid, knots_t, knots_a), np.interp(grid, knots_t, knots_tau)])
    dmp.startup.imitate(grid, target, regularization=1e-6)
    dmp.configure(start=q[0], start_velocity=np.zeros(q.shape[1]), startup_duration=startup_end,
                  startup_amplitude=float(target[0, 0]), startup_period=float(target[0, 1]))
    return PaddlePrimitive(dmp=dmp, period=period, amplitude=amplitude, startup_duration=startup_end,
                           startup_amplitude=float(target[0, 0]), startup_period=float(target[0, 1]))


def configured(primitive: PaddlePrimitive, amplitude_scale: float = 1.0, frequency_scale: float = 1.0,
               startup: bool = True) -> RhythmicDMP:
    """A copy of the primitive's DMP with its amplitude and frequency scaled; without the start-up (`startup`
    false) its modifier starts at 0 and stays there: the rhythm alone, from rest."""
    dmp = copy.deepcopy(primitive.dmp)
    dmp.configure(amplitude=primitive.amplitude * amplitude_scale, period=primitive.period / frequency_scale)
    if not startup:
        dmp.startup.weights = np.zeros_like(dmp.startup.weights)
        dmp.configure(startup_amplitude=0.0, startup_period=0.0)
    return dmp


class PaddleController:
    """The arm's side of a paddle trial: the primitive's trajectory, rolled out once, tracked by inverse dynamics
    control from the joint encoders alone (angles, and velocities where the encoders give them)."""

    def __init__(self, belief: Belief, dmp: RhythmicDMP, duration: float, state: RobotState | None = None):
        robot = belief.robot
        state = state or RobotState()
        self.dt = 1.0 / robot.control_rate
        self.model = robot_model(robot, belief.racket)
        self.time = np.arange(round(duration * robot.control_rate) + 1) * self.dt
        self.q_des, self.qd_des, self.qdd_des = dmp.rollout(self.time)
        self.controller = InverseDynamicsController(self.model, np.array(robot.kp), np.array(robot.kd),
                                                    friction_rate=robot.friction_adaptation, dt=self.dt,
                                                    friction=state.coulomb or None, viscous=state.viscous or None)
        self.joint_velocity = JointVelocityEstimator(self.model.nq, self.dt)

    @property
    def start(self) -> np.ndarray:
        """The posture the arm rests in before the motion (the demonstration's first)."""
        return self.q_des[0].copy()

    def tick(self, t: float, q: np.ndarray, qd: np.ndarray | None) -> np.ndarray:
        """The torques of the control period starting at `t` from the encoders' angles and velocities (None:
        encoders that give angles only, and the controller estimates the velocities itself)."""
        if qd is None:
            qd = self.joint_velocity.update(q)
        k = self.tick_at(t)
        return self.controller.torque(q, qd, self.q_des[k], self.qd_des[k], self.qdd_des[k])

    def tick_at(self, t: float) -> int:
        """The index of the desired trajectory's sample for the control period starting at `t`."""
        return min(round(t / self.dt), self.time.size - 1)


@functools.lru_cache(maxsize=4)
def primitive_of(path: str, joints: tuple[tuple[str, float, float], ...]) -> PaddlePrimitive:
    """The primitive imitated from the demonstration file `path` (cached per process: a batch imitates once)."""
    return imitate(load_demonstration(Path(path), joints))
