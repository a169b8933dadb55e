"""The brain's Pinocchio model (wam_tt.robot.model) against MuJoCo on the mounted arm with its racket.

The MuJoCo side is built here from `assets.arm_spec` with the mount set directly on the base body, independently
of `robot.model`; MuJoCo's quantities are the ground truth.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from wam_tt import assets
from wam_tt.config import RacketConfig, RobotConfig
from wam_tt.robot import RobotModel

N_SAMPLES = 100
TOL = 1e-8  # relative, as the issue asks


def mujoco_arm(robot: RobotConfig, racket: RacketConfig) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = assets.arm_spec(robot.model, racket)
    base = spec.body("wam_base")
    base.pos = list(robot.mount_pos)
    base.quat = assets.rpy_to_quat(robot.mount_rpy)
    m = spec.compile()
    return m, mujoco.MjData(m)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def samples(m: mujoco.MjModel, seed: int, n: int = N_SAMPLES):
    """Random (q, qd, qdd): q uniform within the joint ranges, qd up to ~10 rad/s, qdd ~50 rad/s^2."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1]), rng.normal(0, 3, m.nv),
               rng.normal(0, 50, m.nv))


@pytest.fixture(scope="module")
def default():
    robot, racket = RobotConfig(), RacketConfig()
    m, d = mujoco_arm(robot, racket)
    return RobotModel.from_config(robot, racket), m, d


def test_names_limits_from_model(default):
    rm, m, _ = default
    assert rm.nq == m.nq == 7
    assert rm.joint_names == [m.joint(i).name for i in range(m.njnt)]
    np.testing.assert_array_equal(rm.q_min, m.jnt_range[:, 0])
    np.testing.assert_array_equal(rm.q_max, m.jnt_range[:, 1])
    np.testing.assert_array_equal(rm.torque_limits, m.actuator_ctrlrange[:, 1])
    np.testing.assert_array_equal(rm.damping, m.dof_damping)
    np.testing.assert_array_equal(rm.model.armature, m.dof_armature)
    np.testing.assert_array_equal(rm.clip_torque(np.full(7, 1e3)), m.actuator_ctrlrange[:, 1])


def test_limits_follow_an_edited_model():
    """No arm constants in the code: edit the spec's ranges and ctrlranges and the model follows."""
    robot = RobotConfig()
    spec = assets.arm_spec(robot.model, RacketConfig())
    spec.joint("wam_j3").range = [-1.25, 0.75]
    spec.actuator("wam_m5").ctrlrange = [-3.5, 3.5]
    spec.joint("wam_j2").damping = [2.5, 0.3, 0.1]  # linear and MuJoCo's polynomial terms
    rm = RobotModel.from_spec(spec, tool_site="wam_tool")
    assert spec.compiler.savecompiled  # the caller's spec is left as it was
    assert (rm.q_min[2], rm.q_max[2]) == (-1.25, 0.75)
    assert rm.torque_limits[4] == 3.5
    assert rm.damping[1] == 2.5
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qvel[:] = np.linspace(-3, 3, m.nv)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(rm.damping_torque(d.qvel), -d.qfrc_passive, rtol=1e-12, atol=1e-15)


def test_dynamics_match_mujoco(default):
    """Mass matrix (armature included), gravity, bias, RNEA and the racket Jacobian at 100 configurations."""
    rm, m, d = default
    site = m.site(assets.RACKET_SITE).id
    M = np.zeros((m.nv, m.nv))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    worst = dict.fromkeys(["M", "g", "bias", "rnea", "inverse", "J", "pos", "rot", "vel", "one_pass"], 0.0)
    for q, qd, qdd in samples(m, seed=2):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        gravity = d.qfrc_bias.copy()
        mujoco.mj_fullM(m, d, M)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        worst["M"] = max(worst["M"], rel_err(rm.mass_matrix(q), M))
        worst["g"] = max(worst["g"], rel_err(rm.gravity(q), gravity))
        worst["J"] = max(worst["J"], rel_err(rm.racket_jacobian(q), np.vstack([jacp, jacr])))
        pos, rot = rm.racket_pose(q)
        worst["pos"] = max(worst["pos"], float(np.max(np.abs(pos - d.site_xpos[site]))))
        worst["rot"] = max(worst["rot"], float(np.max(np.abs(rot - d.site_xmat[site].reshape(3, 3)))))

        d.qvel[:] = qd
        mujoco.mj_forward(m, d)  # qfrc_bias: Coriolis + gravity, no passive damping
        bias = d.qfrc_bias.copy()
        worst["bias"] = max(worst["bias"], rel_err(rm.bias(q, qd), bias))
        worst["rnea"] = max(worst["rnea"], rel_err(rm.rnea(q, qd, qdd), M @ qdd + bias))
        v = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, v, 0)  # world frame: (angular, linear)
        lin, ang = rm.racket_velocity(q, qd)
        worst["vel"] = max(worst["vel"], rel_err(np.concatenate([lin, ang]), np.concatenate([v[3:], v[:3]])))
        # the one-pass racket check of the brain: pose and linear velocity together
        pos1, rot1, lin1 = rm.racket_pose_and_velocity(q, qd)
        worst["one_pass"] = max(worst["one_pass"], float(np.max(np.abs(pos1 - d.site_xpos[site]))),
                                float(np.max(np.abs(rot1 - d.site_xmat[site].reshape(3, 3)))), rel_err(lin1, v[3:]))

        # the full inverse dynamics of the simulated arm, damping included (qfrc_inverse has it)
        d.qacc[:] = qdd
        mujoco.mj_inverse(m, d)
        worst["inverse"] = max(worst["inverse"], rel_err(rm.inverse_dynamics(q, qd, qdd), d.qfrc_inverse))
    print("max relative error:", {k: f"{v:.1e}" for k, v in worst.items()})
    for key, err in worst.items():
        assert err < TOL, (key, err)


def test_damping_torque_is_mujocos_passive_force(default):
    rm, m, d = default
    qd = np.linspace(-2, 2, m.nv)
    d.qpos[:], d.qvel[:] = 0.1, qd
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(rm.damping_torque(qd), -d.qfrc_passive, rtol=1e-12, atol=1e-15)


def test_tool_pose_and_normal(default):
    rm, m, d = default
    tool, racket = m.site("wam_tool").id, m.site(assets.RACKET_SITE).id
    for q, _, _ in samples(m, seed=3, n=10):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos, rot = rm.tool_pose(q)
        np.testing.assert_allclose(pos, d.site_xpos[tool], atol=1e-12)
        np.testing.assert_allclose(rot, d.site_xmat[tool].reshape(3, 3), atol=1e-12)
        normal = rm.racket_normal(q)
        np.testing.assert_allclose(normal, d.site_xmat[racket].reshape(3, 3)[:, 2], atol=1e-12)
        assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-12)


def test_reach_sphere_holds_every_posture(default):
    """No posture puts the racket centre (MuJoCo's site) outside `reach_radius` of the first joint's anchor, and
    the bound is tight enough to be worth checking (the stretched arm comes within 5 % of it)."""
    rm, m, d = default
    racket = m.site(assets.RACKET_SITE).id
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(rm.reach_centre, d.xanchor[0], atol=1e-12)
    rng = np.random.default_rng(7)
    farthest = 0.0
    for q in [np.zeros(m.nq), *rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1], (5000, m.nq))]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        farthest = max(farthest, float(np.linalg.norm(d.site_xpos[racket] - d.xanchor[0])))
    assert farthest <= rm.reach_radius
    assert farthest >= 0.95 * rm.reach_radius



def test_the_racket_moves_at_most_the_reach_radius_times_the_joint_motion(default):
    """|c(q) - c(q')| <= reach_radius |q - q'|_1 for the racket centre c (MuJoCo's site), as the brain's racket
    check relies on (`Brain._ball_far_from_racket`): from large posture changes to small ones; the largest
    ratio seen within 10 % of the bound (1.14 against 1.198 m)."""
    rm, m, d = default
    racket = m.site(assets.RACKET_SITE).id
    rng = np.random.default_rng(3)

    def centre(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[racket].copy()

    worst = 0.0
    for scale in (1.0, 0.1, 0.01):
        for _ in range(1000):
            q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
            q2 = q + rng.normal(0.0, scale, m.nq) * (rng.random(m.nq) < 0.5)
            moved = np.abs(q2 - q).sum()
            if moved > 0:
                worst = max(worst, float(np.linalg.norm(centre(q2) - centre(q))) / moved)
    assert worst <= rm.reach_radius
    assert worst >= 0.9 * rm.reach_radius

def test_batches_equal_single_calls(default):
    rm, m, _ = default
    qs = np.stack([q for q, _, _ in samples(m, seed=4, n=5)])
    qds = np.stack([qd for _, qd, _ in samples(m, seed=4, n=5)])
    pos, rot = rm.racket_pose(qs)
    lin, ang = rm.racket_velocity(qs, qds)
    assert pos.shape == (5, 3) and rot.shape == (5, 3, 3) and rm.racket_jacobian(qs).shape == (5, 6, 7)
    assert rm.racket_normal(qs).shape == (5, 3)
    for i in range(5):
        p, r = rm.racket_pose(qs[i])
        np.testing.assert_array_equal(pos[i], p)
        np.testing.assert_array_equal(rot[i], r)
        np.testing.assert_array_equal(lin[i], rm.racket_velocity(qs[i], qds[i])[0])
        np.testing.assert_array_equal(ang[i], rm.racket_velocity(qs[i], qds[i])[1])


def test_results_are_not_overwritten_by_the_next_call(default):
    """The shared pin.Data is reused; what a method returned must not change with the next call."""
    rm, _, _ = default
    q1, q2 = np.full(7, 0.2), np.full(7, -0.3)
    first = [rm.racket_pose(q1)[0], rm.racket_jacobian(q1), rm.mass_matrix(q1), rm.gravity(q1),
             rm.rnea(q1, q1, q1), *rm.racket_pose_and_velocity(q1, q1)]
    copies = [a.copy() for a in first]
    rm.racket_pose(q2), rm.racket_jacobian(q2), rm.mass_matrix(q2), rm.gravity(q2), rm.rnea(q2, q2, q2)
    rm.racket_pose_and_velocity(q2, q2)
    for a, b in zip(first, copies):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("mount_pos, mount_rpy", [
    ((0.4, -2.2, 1.5), (math.pi, 0.0, 0.7)),
    ((-0.3, -2.6, 1.2), (2.8, 0.35, -0.4)),  # tilted: gravity no longer along the first axis
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # standing upright at the origin
])
def test_other_mount(default, mount_pos, mount_rpy):
    """Another mount moves the racket by the mount transform, and the dynamics still match MuJoCo's."""
    rm0, _, _ = default
    robot0 = RobotConfig()
    robot = RobotConfig(mount_pos=mount_pos, mount_rpy=mount_rpy)
    rm = RobotModel.from_config(robot, RacketConfig())
    m, d = mujoco_arm(robot, RacketConfig())

    def mount(cfg):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, assets.rpy_to_quat(cfg.mount_rpy))
        return np.asarray(cfg.mount_pos), rot.reshape(3, 3)

    (p0, r0), (p1, r1) = mount(robot0), mount(robot)
    site = m.site(assets.RACKET_SITE).id
    M = np.zeros((m.nv, m.nv))
    for q, qd, _ in samples(m, seed=5, n=20):
        pos0, rot0 = rm0.racket_pose(q)
        pos, rot = rm.racket_pose(q)
        # the same pose in the base frame, carried by the new mount
        np.testing.assert_allclose(pos, p1 + r1 @ r0.T @ (pos0 - p0), atol=1e-12)
        np.testing.assert_allclose(rot, r1 @ r0.T @ rot0, atol=1e-12)
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(pos, d.site_xpos[site], atol=1e-12)
        assert rel_err(rm.gravity(q), d.qfrc_bias) < TOL
        mujoco.mj_fullM(m, d, M)
        assert rel_err(rm.mass_matrix(q), M) < TOL
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        assert rel_err(rm.bias(q, qd), d.qfrc_bias) < TOL
