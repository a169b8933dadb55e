"""The Unitree G1's right arm (`robot.model = "g1"`, configs/g1.toml): the model against its URDF and MuJoCo, the
racket in its hand, the standing robot, one launcher trial it returns, a bad model name.

The ground truths: the URDF file itself (read here with ElementTree, not through the code under test), the Unitree
figures of the 29-DoF G1's arm (speed limits 37 and 22 rad/s, torques 25 and 5 N m), and MuJoCo's dynamics of the
compiled model; the MuJoCo side is mounted here directly on the pelvis, independently of `robot.model`.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from run_cli import wam_tt

from wam_tt import assets, g1
from wam_tt.config import load
from wam_tt.episode import run_trial
from wam_tt.robot import RobotModel

N_SAMPLES = 100
TOL = 1e-8   # relative, as for the WAM
#: the right arm of the 29-DoF G1 (Unitree): shoulder pitch, roll, yaw, elbow, wrist roll, pitch, yaw
RIGHT_ARM = ("right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint",
             "right_elbow_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint")
SPEED_LIMITS = (37.0, 37.0, 37.0, 37.0, 37.0, 22.0, 22.0)    # [rad/s]
TORQUE_LIMITS = (25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0)     # [N m]


@pytest.fixture(scope="module")
def cfg():
    return load("g1")


@pytest.fixture(scope="module")
def arm(cfg):
    """The brain's model, and MuJoCo's of the same arm mounted by hand."""
    spec = assets.arm_spec("g1", cfg.racket)
    pelvis = spec.body("pelvis")
    pelvis.pos = list(cfg.robot.mount_pos)
    pelvis.quat = assets.rpy_to_quat(cfg.robot.mount_rpy)
    m = spec.compile()
    return RobotModel.from_config(cfg.robot, cfg.racket), m, mujoco.MjData(m)


def urdf_joints() -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(g1.urdf_path()).getroot().iter("joint")}


def rel_err(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def test_dynamics_agree_with_mujoco_at_100_random_postures(arm):
    """Mass matrix, bias forces (Coriolis, centrifugal, gravity) and the racket Jacobian, Pinocchio vs MuJoCo."""
    rm, m, d = arm
    site = m.site(assets.RACKET_SITE).id
    M = np.zeros((m.nv, m.nv))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    rng = np.random.default_rng(17)
    worst = dict.fromkeys(["M", "bias", "J", "pos"], 0.0)
    for _ in range(N_SAMPLES):
        q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        qd = rng.normal(0.0, 5.0, m.nv)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        worst["M"] = max(worst["M"], rel_err(rm.mass_matrix(q), M))
        worst["bias"] = max(worst["bias"], rel_err(rm.bias(q, qd), d.qfrc_bias))
        worst["J"] = max(worst["J"], rel_err(rm.racket_jacobian(q), np.vstack([jacp, jacr])))
        worst["pos"] = max(worst["pos"], float(np.max(np.abs(rm.racket_pose(q)[0] - d.site_xpos[site]))))
    print("max relative error:", {k: f"{v:.1e}" for k, v in worst.items()})
    for key, err in worst.items():
        assert err < TOL, (key, err)


def test_joints_and_limits_are_the_urdfs(arm):
    rm, m, _ = arm
    joints = urdf_joints()
    assert rm.joint_names == list(RIGHT_ARM) == assets.joint_names(m, "g1")
    limits = [joints[name].find("limit") for name in RIGHT_ARM]
    np.testing.assert_array_equal(rm.q_min, [float(lim.get("lower")) for lim in limits])
    np.testing.assert_array_equal(rm.q_max, [float(lim.get("upper")) for lim in limits])
    np.testing.assert_array_equal(rm.torque_limits, [float(lim.get("effort")) for lim in limits])
    np.testing.assert_array_equal(rm.torque_limits, TORQUE_LIMITS)
    np.testing.assert_array_equal(g1.velocity_limits(), SPEED_LIMITS)
    # the URDF has none: the stated values, in both models
    np.testing.assert_array_equal(rm.model.armature, g1.ARMATURE)
    np.testing.assert_array_equal(rm.damping, g1.DAMPING)


def test_only_the_right_arm_moves_and_the_robot_stands_on_the_floor(cfg):
    """Legs, waist and left arm welded: 7 joints in the whole model; the soles at the floor at the mount."""
    spec = assets.arm_spec("g1", cfg.racket)
    spec.body("pelvis").pos = list(cfg.robot.mount_pos)
    spec.body("pelvis").quat = assets.rpy_to_quat(cfg.robot.mount_rpy)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.njnt == m.nq == m.nu == 7
    lowest = min(d.geom_xpos[g][2] - m.geom_rbound[g] for g in range(m.ngeom)
                 if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and "ankle_roll" in m.body(m.geom_bodyid[g]).name)
    assert abs(lowest) < 0.01, lowest
    # standing at the robot's end, behind the table, facing the opponent (+y)
    table_end = -cfg.table.length / 2
    assert d.body("torso_link").xpos[1] < table_end - 0.3
    facing = d.body("pelvis").xmat.reshape(3, 3)[:, 0]
    np.testing.assert_allclose(facing, [0, 1, 0], atol=1e-9)


def test_the_racket_is_in_the_right_hand(arm, cfg):
    """The racket rides on the hand link; its centre keeps its distance to the palm whatever the posture, and its
    face looks along the forearm."""
    rm, m, d = arm
    racket = m.body(assets.RACKET_BODY)
    assert m.body(racket.parentid[0]).name == "right_wrist_yaw_link"
    palm, centre = m.site(g1.TOOL_SITE).id, m.site(assets.RACKET_SITE).id
    rng = np.random.default_rng(3)
    for _ in range(10):
        d.qpos[:] = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        mujoco.mj_kinematics(m, d)
        assert np.linalg.norm(d.site_xpos[centre] - d.site_xpos[palm]) == pytest.approx(cfg.racket.offset, abs=1e-12)
        forearm = d.body("right_wrist_yaw_link").xmat.reshape(3, 3)[:, 0]
        assert abs(float(forearm @ rm.racket_normal(d.qpos))) == pytest.approx(1.0, abs=1e-9)


def test_a_launcher_trial_is_returned():
    run = wam_tt("trial", "--config", "g1", "--seed", "3", "--json")
    assert run.returncode == 0, run.stderr
    trial = json.loads(run.stdout.strip().splitlines()[-1])
    assert trial["outcome"] == "returned", trial
    assert trial["joint_limit_violation_rad"] == 0.0
    assert trial["peak_joint_speed"] < min(SPEED_LIMITS)


#: launcher balls (eval seed 0) on which the arm passed its limits before the stroke was kept on one strike and one
#: IK branch once committed, the swing back's re-aim and a strike from rest were costed as the supervisor makes
#: them, and the references kept 0.1 rad inside the ranges: wrist pitch at 27.9-33.1 rad/s (four balls), wrist
#: yaw at 28.2, a wrist joint 0.017-0.040 rad past its range (two)
PAST_LIMITS = (7977528021357610235, 7926267000311306365, 8862057797079003808, 1855274164273949465,
               2250389099436481066, 8192984880067415351, 562965276569881621, 6484740676274968407)


@pytest.mark.parametrize("seed", PAST_LIMITS)
def test_the_arm_stays_inside_its_speed_torque_and_range_limits(cfg, seed):
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    _, episode = run_trial(cfg, "launcher", seed, keep_episode=True)
    assert np.all(np.abs(episode.qd).max(axis=0) <= np.array(SPEED_LIMITS))
    assert np.all(np.abs(episode.torque).max(axis=0) <= np.array(TORQUE_LIMITS) + 1e-9)
    assert np.all(episode.q >= robot.q_min) and np.all(episode.q <= robot.q_max)


#: real serves (`--scenario replay`, configs/real_table.toml) whose wrist ran 0.023-0.034 rad into its stop while
#: the reference was held at the soft range's edge (it arrived there at 7-11 rad/s, the 5 N m wrist's PD too soft
#: to stop it in time); bent onto the range over the margin before it, each stays 0.03 rad or more inside
SERVES_INTO_STOP = (5855508971597870112, 5231384784097021183, 5351271039676313353, 5423452338663918761)


@pytest.mark.parametrize("seed", SERVES_INTO_STOP)
def test_a_wrist_arriving_fast_at_its_soft_range_stays_out_of_its_stop(seed):
    cfg = load(["g1", "real_table"])
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    _, episode = run_trial(cfg, "replay", seed, keep_episode=True)
    assert np.all(episode.q >= robot.q_min) and np.all(episode.q <= robot.q_max)


def test_a_bad_model_name_is_one_line_and_exit_2():
    run = wam_tt("trial", "--set", 'robot.model="atlas"', "--json")
    assert run.returncode == 2
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "robot.model" in lines[0], run.stderr
