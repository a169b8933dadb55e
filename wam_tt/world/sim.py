"""The running world: one MuJoCo model and data, reset to a ball state and arm posture, stepped under torques.

Three doors lead out: `encoders()` gives what the robot may know of itself (joint angles and velocities; in a world
with the `encoders` source, angles in whole counts and no velocity), `ball_truth()` the ball's true state and
`joint_velocity_truth()` the arm's, for the judge, the recorder and the metrics only. The motors act on the
commands given to `step` (in a world with the `delay` source, on those of a few control periods before).
"""

from __future__ import annotations

import copy
import math
from collections import deque

import mujoco
import numpy as np

from wam_tt.config import Config
from wam_tt.world import perturbation as perturbation_mod
from wam_tt.world import scene as scene_mod
from wam_tt.world.arm_truth import ArmTruth
from wam_tt.world.launcher import BallState
from wam_tt.world.truth import Truth


class SimulationError(RuntimeError):
    """The physics went numerically unstable (MuJoCo warned or produced non-finite values)."""


_BADQACC, _BADQPOS, _BADQVEL = (int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                                   mujoco.mjtWarning.mjWARN_BADQVEL))
# the three are neighbours in MuJoCo's warning list: one slice of the counters holds them
_BAD_STATE = slice(min(_BADQACC, _BADQPOS, _BADQVEL), max(_BADQACC, _BADQPOS, _BADQVEL) + 1)
assert _BAD_STATE.stop - _BAD_STATE.start == 3


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """Consecutive ascending indices as the slice they are (a view, cheaper than a fancy-index copy), else as is."""
    index = np.asarray(index)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


class World:
    def __init__(self, cfg: Config, scene: scene_mod.Scene | None = None, model: mujoco.MjModel | None = None,
                 data: mujoco.MjData | None = None, truth: Truth | None = None):
        """The running world. By default on its own copy of the scene's compiled model (0.6 ms): a scene is shared
        by every trial of a configuration (episode.scene_for caches it), and a trial changes its model (the
        hanging ball's string, place_string; the trial's truth, set_truth). A caller that owns a model and data of
        the same structure (the dm-control composer's) passes both, and the world acts on them."""
        self.cfg = cfg
        self.scene = scene or scene_mod.build(cfg)
        if (model is None) != (data is None):
            raise ValueError("World: pass both model and data, or neither")
        self.model = copy.copy(self.scene.model) if model is None else model
        self.data = mujoco.MjData(self.model) if data is None else data
        self.timestep = self.model.opt.timestep
        s = self.scene
        self._bq = slice(s.ball_qpos, s.ball_qpos + 7)
        self._bv = slice(s.ball_dof, s.ball_dof + 6)
        self._bv_linear = slice(s.ball_dof, s.ball_dof + 3)
        # the encoders and motors are read and written at the control rate
        self._arm_q, self._arm_v, self._arm_u = (_as_slice(s.arm_qpos), _as_slice(s.arm_dof),
                                                 _as_slice(s.arm_actuators))
        # the arm's angles and velocities as live views of qpos and qvel where they are consecutive (the scene's
        # arm), else read through the indices: the encoders are read every control period
        self._arm_qpos = self.data.qpos[self._arm_q] if isinstance(self._arm_q, slice) else None
        self._arm_qvel = self.data.qvel[self._arm_v] if isinstance(self._arm_v, slice) else None
        #: the true ball centre, a live view into MuJoCo's qpos (ground truth: the world's side only). The trial
        #: loop copies it every physics step, where a method call and a fresh array per step would cost more.
        self.ball_position_view = self.data.qpos[self._bq][:3]
        # live views of MuJoCo's bad-state warning counters and accelerations, read after every control period
        self._bad_state_counts = self.data.warning.number[_BAD_STATE]
        self._qacc = self.data.qacc
        self._zeros = np.zeros(self.model.nv)   # qacc · 0 is 0 while every qacc is finite, NaN otherwise
        self.truth = Truth()
        # the arm's encoder quantum (None: exact angles and velocities) and the commands on their way to the
        # motors (None: no delay), from the truth's arm
        self._encoder_quantum: np.ndarray | None = None
        self._commands_in_flight: deque | None = None
        #: the torques the motors are commanded now (after any actuation delay); a stall replaces them
        self.motor_command = np.zeros(len(self.scene.arm_actuators))
        #: the trial's disturbance of the arm (world.perturbation), or None; made anew by `reset`
        self.perturbation: perturbation_mod.Perturbation | None = None
        if truth is not None:
            self.set_truth(truth)

    def set_truth(self, truth: Truth) -> None:
        """Make the world the one of `truth` (before `reset`): its physics and its arm.

        Each part writes its values into this world's model from the scene's nominal model, so a world reused
        for trial after trial (the dm-control composer's) carries nothing of one trial's truth into the next."""
        previous, self.truth = self.truth, truth
        if truth.physics is not None:
            truth.physics.apply(self.model, self.scene)
        elif previous.physics is not None:   # back to the configured ball, table and racket
            scene_mod.apply_ball_table_racket(self.model, self.scene, self.scene.config)
        if truth.arm is not None:
            truth.arm.apply(self.model, self.scene)
        elif previous.arm is not None:       # back to the modelled arm
            ArmTruth().apply(self.model, self.scene)
        arm = truth.arm
        self._encoder_quantum = None if arm is None else arm.encoder_resolution

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, ball: BallState, arm_q: np.ndarray, arm_qd: np.ndarray | None = None) -> None:
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        d.qpos[s.arm_qpos] = arm_q
        d.qvel[s.arm_dof] = 0.0 if arm_qd is None else arm_qd
        self.set_ball(ball)
        mujoco.mj_forward(m, d)
        delay = 0 if self.truth.arm is None else self.truth.arm.actuation_delay
        # before the first command has come through, the motors give nothing
        self._commands_in_flight = (deque(np.zeros(len(s.arm_actuators)) for _ in range(delay)) if delay
                                    else None)
        self.motor_command = np.zeros(len(s.arm_actuators))
        self.perturbation = perturbation_mod.from_config(self.cfg, s)

    def set_ball(self, ball: BallState) -> None:
        """Put the ball at `ball` (its state at the current time).

        MuJoCo's semi-implicit Euler advances v first and then x with the new v, so the velocity it stores is
        the mean over the coming step, v(t + h/2) in effect. Starting it with v(t) would shift every position by
        a h t / 2 (2.5 mm after 0.5 s from gravity alone); starting it half a step back, v(t) - a h/2, makes the
        flight second-order accurate. `ball_truth` undoes the half step when it reads the velocity.
        """
        m, d = self.model, self.data
        d.qpos[self._bq] = np.concatenate([ball.pos, [1.0, 0.0, 0.0, 0.0]])
        # a free joint's angular velocity is in the body frame; with the identity orientation it equals world
        d.qvel[self._bv] = np.concatenate([ball.vel, ball.spin])
        mujoco.mj_forward(m, d)
        d.qvel[self._bv] -= 0.5 * self.timestep * d.qacc[self._bv]

    def step(self, torque: np.ndarray | None = None, n: int = 1) -> None:
        """Advance n physics steps; `torque` (joint order) is the next motor command if given: the motors act on
        it now, or, with an actuation delay of k control periods, on the command given k calls before."""
        d = self.data
        if torque is not None:
            in_flight = self._commands_in_flight
            if in_flight is not None:
                in_flight.append(np.array(torque, dtype=float))
                torque = in_flight.popleft()
            d.ctrl[self._arm_u] = torque
            self.motor_command = torque
        perturbation = self.perturbation
        for _ in range(n):
            if perturbation is not None:
                perturbation.before_step(d, self.motor_command)
            mujoco.mj_step(self.model, d)

    def ball_position(self) -> np.ndarray:
        """The ball centre now (ground truth), without the rest of `ball_truth`: cheap enough for every step."""
        return self.data.qpos[self._bq][:3].copy()

    def check_stable(self) -> None:
        """Raise SimulationError if MuJoCo warned of bad accelerations or states (call once in a while)."""
        if self._bad_state_counts.any() or not math.isfinite(self._qacc @ self._zeros):
            raise SimulationError(f"simulation unstable at t = {self.data.time:.4f} s")

    def encoders(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The arm's joint angles and velocities as its encoders give them: exact, or (the `encoders` source)
        angles rounded to whole counts and no velocity (None), which the brain must make itself."""
        quantum = self._encoder_quantum
        q = self._arm_qpos if self._arm_qpos is not None else self.data.qpos[self._arm_q]
        if quantum is None:
            return q.copy(), self._arm_velocity().copy()
        # rint: np.round to whole counts without its Python-level dispatch (the same halves-to-even rounding)
        return np.rint(q / quantum) * quantum, None

    def joint_velocity_truth(self) -> np.ndarray:
        """The arm's true joint velocities: for the metrics and the recorder only, never for the brain."""
        return self._arm_velocity().copy()

    def _arm_velocity(self) -> np.ndarray:
        # MuJoCo's joint velocities of the arm (a live view where they are consecutive): exact encoders give
        # them, and the metrics read them as truth
        return self._arm_qvel if self._arm_qvel is not None else self.data.qvel[self._arm_v]

    def ball_truth(self) -> BallState:
        """Ground truth of the ball: never to be passed to the robot's brain."""
        d = self.data
        # qpos, not xpos: after mj_step the kinematics (xpos, xmat) still describe the state before the step
        qpos = d.qpos[self._bq]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, qpos[3:])
        vel = self._velocity_now(self._bv)
        return BallState(pos=qpos[:3].copy(), vel=vel[:3].copy(), spin=rot.reshape(3, 3) @ vel[3:])

    def ball_velocity_truth(self) -> np.ndarray:
        """The ball's true velocity, `ball_truth().vel` without the rest (the cameras' blur and exposure timing
        want it at every frame)."""
        return self._velocity_now(self._bv_linear)

    def _velocity_now(self, dofs: slice) -> np.ndarray:
        # from the step-mean velocity back to the velocity at this instant (see set_ball)
        return self.data.qvel[dofs] + 0.5 * self.timestep * self.data.qacc[dofs]

    def site_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        site = self.data.site(name)
        return site.xpos.copy(), site.xmat.reshape(3, 3).copy()
