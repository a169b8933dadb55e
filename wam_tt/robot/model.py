"""The arm as the brain knows it: a Pinocchio model of the very MJCF the simulation integrates.

`RobotModel` is built from the `mujoco.MjSpec` of `assets.arm_spec` (arm + racket) with the base body placed at the
configured mount, so Pinocchio's world is MuJoCo's world and gravity acts on the hanging arm as in the simulation.
Everything about the robot (joint count, names, order, limits, armature, damping, sites) is read from the model; the
code holds no constant of a particular arm.

How the spec becomes a Pinocchio model, and why each step is there:

- The spec is saved as written (``savecompiled = false``), not as compiled: MuJoCo 4 saves compiled values with six
  significant digits, which alone costs ~1e-6 relative in the mass matrix. Saved as written, every number is exact.
  The canonical notation stays on (``fullinertia`` becomes ``diaginertia`` + ``quat``, ``fromto`` becomes pos/quat),
  which is the subset of MJCF Pinocchio's parser reads.
- ``saveinertial = true`` writes the inertial MuJoCo infers from geoms (the racket has only geom masses). Pinocchio
  would infer it from the collision geoms only, and the racket's geoms are visual to it (contype 0): it would lose the
  racket's 0.17 kg.
- Pinocchio's parser fixes the root body of the tree at the world origin (its pose is dropped, as a URDF root link
  has none). The mount is therefore put back on the joints and frames that hang from the universe.
- Pinocchio leaves joint damping out of its dynamics; the damping vector is kept (`damping`, `damping_torque`).

The constructor checks the result against MuJoCo (mass matrix and gravity at two configurations) and refuses a
model that disagrees, so a parser change cannot silently give the brain other dynamics than the world's.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from wam_tt import assets
from wam_tt.config import RacketConfig, RobotConfig

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: relative disagreement with MuJoCo above which the constructor refuses the Pinocchio model
_CHECK_TOL = 1e-9


def mounted_arm_spec(robot: RobotConfig, racket: RacketConfig | None = None) -> mujoco.MjSpec:
    """`assets.arm_spec` with its base body at the configured mount (`robot.mount_pos`, `robot.mount_rpy`)."""
    spec = assets.arm_spec(robot.model, racket or RacketConfig())
    base = spec.body(assets.BASE_BODY[robot.model])
    base.pos = np.asarray(robot.mount_pos, dtype=float)
    base.quat = assets.rpy_to_quat(robot.mount_rpy)
    return spec


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


class RobotModel:
    """Kinematics and rigid-body dynamics of the arm with its racket, in the world frame.

    Arguments ``q``, ``qd``, ``qdd`` are joint vectors of length `nq` in the model's joint order (`joint_names`).
    Kinematic queries also accept a batch ``(T, nq)`` and then return arrays with a leading ``T``.
    """

    def __init__(self, spec: mujoco.MjSpec, *, racket_site: str = assets.RACKET_SITE,
                 tool_site: str | None = None):
        spec = spec.copy()  # the caller's spec is not touched (save flags, compilation)
        mj = spec.compile()
        self.mj_model = mj  # the arm alone (no world, no ball), compiled from the same spec: for reference

        # Pinocchio's parser reads only the first body of the worldbody
        roots = spec.worldbody.bodies
        if len(roots) != 1:
            raise ValueError("the robot spec must have exactly one body in its worldbody (the base)")
        self.base_body: str = roots[0].name

        self.model = self._load_pinocchio(spec)
        self._mount_root(mj)
        self.model.gravity = pin.Motion(np.concatenate([mj.opt.gravity, np.zeros(3)]))
        self.data = self.model.createData()

        # joint order and names: Pinocchio's tree order must be MuJoCo's (qpos addresses)
        self.joint_names: list[str] = list(self.model.names)[1:]
        mj_names = [mj.joint(i).name for i in range(mj.njnt)]
        if self.joint_names != mj_names or self.model.nq != mj.nq or self.model.nv != mj.nv:
            raise ValueError(f"Pinocchio joints {self.joint_names} differ from MuJoCo's {mj_names}")
        if mj.nq != mj.nv:
            raise ValueError("only joints with nq == nv (hinge, slide) are supported")
        dof = mj.jnt_dofadr

        # armature: Pinocchio 4.1 reads it from the MJCF (checked); set it from MuJoCo regardless, so that the
        # two agree whatever a parser version does with it
        self.model.armature = mj.dof_armature[dof].copy()
        #: linear joint damping [N m s/rad], which Pinocchio's dynamics leave out (MuJoCo applies -damping * qd)
        self.damping: np.ndarray = mj.dof_damping[dof].copy()
        #: MuJoCo's higher-order damping coefficients (b, c) of -(a v + b v|v| + c v^3), per joint (nq, 2)
        self.damping_poly: np.ndarray = mj.dof_dampingpoly[dof].copy()
        self._damping_is_linear = not self.damping_poly.any()

        limited = mj.jnt_limited.astype(bool)
        self.q_min: np.ndarray = np.where(limited, mj.jnt_range[:, 0], -np.inf)
        self.q_max: np.ndarray = np.where(limited, mj.jnt_range[:, 1], np.inf)
        self.torque_limits: np.ndarray = self._torque_limits(mj)
        self.model.lowerPositionLimit = self.q_min.copy()
        self.model.upperPositionLimit = self.q_max.copy()
        self.model.effortLimit = self.torque_limits.copy()

        tool_site = tool_site or f"{self.base_body.removesuffix('_base')}_tool"
        self.racket_site, self.tool_site = racket_site, tool_site
        self._racket_frame = self._frame_id(racket_site)
        self._tool_frame = self._frame_id(tool_site)

        self._check_against(mj)
        self.reach_centre, self.reach_radius = self._racket_reach()

    @classmethod
    def from_config(cls, robot: RobotConfig, racket: RacketConfig | None = None) -> RobotModel:
        """The configured arm (model, mount) with the configured racket."""
        return cls(mounted_arm_spec(robot, racket), tool_site=f"{assets.ARM_PREFIX[robot.model]}_tool")

    @classmethod
    def from_spec(cls, spec: mujoco.MjSpec, **kwargs) -> RobotModel:
        """Any arm spec whose worldbody holds the base body, already placed where it is mounted."""
        return cls(spec, **kwargs)

    # ------------------------------------------------------------------------------------------ building

    @staticmethod
    def _load_pinocchio(spec: mujoco.MjSpec) -> pin.Model:
        spec.compiler.savecompiled = False  # exact numbers (compiled values are saved with 6 digits)
        spec.compiler.savecanonical = True  # quat + diaginertia: the notation Pinocchio's parser reads
        spec.compiler.saveinertial = True  # geom-inferred inertials (the racket) written out
        xml = spec.to_xml()
        # Pinocchio parses MJCF from a file only
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "robot.xml"
            path.write_text(xml)
            return pin.buildModelFromMJCF(str(path))

    def _mount_root(self, mj: mujoco.MjModel) -> None:
        """Put the base body's world pose back, which Pinocchio's parser drops for the root body."""
        root_id = self.model.getFrameId(self.base_body)
        body = mj.body(self.base_body)
        mount = pin.SE3(pin.Quaternion(*body.quat).normalized().matrix(), body.pos.copy())
        # whatever the parser kept of the root pose (identity today) is replaced, not composed twice
        fix = mount * self.model.frames[root_id].placement.inverse()
        for j in range(1, self.model.njoints):
            if self.model.parents[j] == 0:
                self.model.jointPlacements[j] = fix * self.model.jointPlacements[j]
        for f in range(1, self.model.nframes):
            frame = self.model.frames[f]
            if frame.parentJoint == 0:
                frame.placement = fix * frame.placement
                self.model.frames[f] = frame

    @staticmethod
    def _torque_limits(mj: mujoco.MjModel) -> np.ndarray:
        """Joint torque limits from the actuators' ctrlrange x gear (inf for a joint no motor drives)."""
        limits = np.full(mj.nv, np.inf)
        for a in range(mj.nu):
            if mj.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or not mj.actuator_ctrllimited[a]:
                continue
            dof = mj.jnt_dofadr[mj.actuator_trnid[a, 0]]
            bound = np.max(np.abs(mj.actuator_ctrlrange[a])) * abs(mj.actuator_gear[a, 0])
            limits[dof] = bound if np.isinf(limits[dof]) else limits[dof] + bound
        return limits

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise ValueError(f"robot model has no site '{name}'")
        return self.model.getFrameId(name)

    def _check_against(self, mj: mujoco.MjModel) -> None:
        """Mass matrix and gravity against MuJoCo at the zero and a generic posture."""
        d = mujoco.MjData(mj)
        mid = np.where(np.isfinite(self.q_min + self.q_max), (self.q_min + self.q_max) / 2, 0.0)
        for q in (np.zeros(self.nq), mid + 0.3 * np.sin(np.arange(1, self.nq + 1))):
            d.qpos[:] = q
            mujoco.mj_forward(mj, d)
            M = np.zeros((mj.nv, mj.nv))
            mujoco.mj_fullM(mj, d, M)
            err_m = _relative_error(self.mass_matrix(q), M)
            err_g = _relative_error(self.gravity(q), d.qfrc_bias)
            if max(err_m, err_g) > _CHECK_TOL:
                raise RuntimeError(f"Pinocchio model disagrees with MuJoCo (mass matrix {err_m:.1e}, "
                                   f"gravity {err_g:.1e} relative): check the MJCF export")

    def _racket_reach(self) -> tuple[np.ndarray, float]:
        """A sphere the racket centre never leaves, whatever the joint angles (limits aside): centred on the first
        joint's origin, which a revolute joint does not move, with the chain's length from there to the racket
        centre as radius (each revolute joint turns what follows it about its own origin, so no posture puts the
        racket farther than the sum of the offsets between successive origins). Not the workspace, only a bound
        on it: a target outside it needs no inverse kinematics to be found out of reach. Infinite for a chain
        with a joint that is not revolute."""
        frame = self.model.frames[self._racket_frame]
        chain = []   # the joints from the racket's back to the first
        joint = frame.parentJoint
        while joint != 0:
            chain.append(joint)
            joint = self.model.parents[joint]
        first = chain[-1]
        # the first joint hangs from the world: its placement is its origin
        centre = self.model.jointPlacements[first].translation.copy()
        if not all(self.model.joints[j].shortname().startswith("JointModelR") for j in chain):
            return centre, np.inf
        radius = float(np.linalg.norm(frame.placement.translation))
        for j in chain[:-1]:
            radius += float(np.linalg.norm(self.model.jointPlacements[j].translation))
        return centre, radius

    # ---------------------------------------------------------------------------------------- properties

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    # -------------------------------------------------------------------------------------- kinematics

    def _frame_pose(self, frame: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            poses = [self._frame_pose(frame, qi) for qi in q]
            return np.stack([p for p, _ in poses]), np.stack([r for _, r in poses])
        pin.forwardKinematics(self.model, self.data, q)
        oMf = pin.updateFramePlacement(self.model, self.data, frame)
        return oMf.translation.copy(), oMf.rotation.copy()

    def racket_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the racket centre (site `racket_site`)."""
        return self._frame_pose(self._racket_frame, q)

    def racket_normal(self, q: np.ndarray) -> np.ndarray:
        """World unit normal of the racket face: the z axis of the blade frame."""
        return self.racket_pose(q)[1][..., :, 2]

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of the tool plate (site `tool_site`)."""
        return self._frame_pose(self._tool_frame, q)

    def racket_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, nq) Jacobian of the racket centre, world-aligned: rows linear velocity then angular velocity."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            return np.stack([self.racket_jacobian(qi) for qi in q])
        return pin.computeFrameJacobian(self.model, self.data, q, self._racket_frame, _LWA)

    def racket_pose_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Racket position, rotation and (6, nq) world-aligned Jacobian from one kinematics pass (for IK)."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        oMf = pin.updateFramePlacement(self.model, self.data, self._racket_frame)
        jac = pin.getFrameJacobian(self.model, self.data, self._racket_frame, _LWA)
        return oMf.translation.copy(), oMf.rotation.copy(), jac

    def racket_pose_and_velocity(self, q: np.ndarray, qd: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Racket position, rotation and linear velocity (single q) from one kinematics pass: the Jacobian's
        forward kinematics also place the racket frame, so `racket_pose` + `racket_velocity` in one call."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        jac = pin.computeFrameJacobian(self.model, self.data, q, self._racket_frame, _LWA)
        oMf = pin.updateFramePlacement(self.model, self.data, self._racket_frame)
        return oMf.translation.copy(), oMf.rotation.copy(), (jac @ qd)[:3]

    def racket_velocity(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World linear velocity of the racket centre (3,) and angular velocity of the racket (3,)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if q.ndim == 2:
            twists = np.stack([np.concatenate(self.racket_velocity(qi, vi)) for qi, vi in zip(q, qd)])
            return twists[:, :3], twists[:, 3:]
        twist = self.racket_jacobian(q) @ qd
        return twist[:3], twist[3:]

    # ---------------------------------------------------------------------------------------- dynamics

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix (nq, nq), armature included, symmetric."""
        return pin.crba(self.model, self.data, np.asarray(q, dtype=float))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalised gravity force g(q): the torque that holds the arm still."""
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float))

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity forces C(q, qd) qd + g(q) (MuJoCo's qfrc_bias); no damping."""
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, dtype=float),
                                    np.asarray(qd, dtype=float))

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Inverse dynamics M(q) qdd + C(q, qd) qd + g(q), armature included, damping not (`damping_torque`)."""
        return pin.rnea(self.model, self.data, np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                        np.asarray(qdd, dtype=float))

    def damping_torque(self, qd: np.ndarray) -> np.ndarray:
        """The torque the motors spend against joint damping at velocity qd (any leading batch shape).

        The negative of MuJoCo's passive damping force, a qd + b qd|qd| + c qd^3 (b = c = 0 for linear damping);
        add it to `rnea` for the full inverse dynamics.
        """
        qd = np.asarray(qd, dtype=float)
        tau = self.damping * qd
        if not self._damping_is_linear:
            b, c = self.damping_poly.T
            tau += b * qd * np.abs(qd) + c * qd**3
        return tau

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques that produce qdd in the simulated arm: `rnea` plus `damping_torque`."""
        return self.rnea(q, qd, qdd) + self.damping_torque(qd)

    def clip_torque(self, tau: np.ndarray) -> np.ndarray:
        """Torques clipped to the actuator limits."""
        return np.clip(tau, -self.torque_limits, self.torque_limits)
