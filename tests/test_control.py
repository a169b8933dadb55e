"""Inverse-dynamics control (wam_tt.robot.control) driving the arm in MuJoCo, MuJoCo's quantities the ground truth.

The arm is the simulated one of a trial (`world.sim.World` on the compiled scene); the ball is parked on the floor
far from the arm. The controller sees only the joint encoders, as in a trial.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wam_tt import config
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.strategy.demonstration import eval_quintic, quintic_coefficients
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World

PARKED_BALL = BallState(pos=np.array([4.0, 4.0, 0.02]), vel=np.zeros(3), spin=np.zeros(3))


@pytest.fixture(scope="module")
def cfg():
    # the arm as the MPI player mounted it, far from the table: the strokes below meet nothing
    return config.load(CONFIGS_DIR / "mpi_plane.toml")


@pytest.fixture(scope="module")
def robot(cfg):
    return RobotModel.from_config(cfg.robot, cfg.racket)


def _controller(cfg, robot):
    return InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))


def _run(cfg, world, controller, reference, duration):
    """Drive the arm at the control rate along reference(t) -> (q, qd, qdd); the worst joint error [rad]."""
    substeps = round(1.0 / (cfg.robot.control_rate * world.timestep))
    worst = 0.0
    for _ in range(round(duration * cfg.robot.control_rate)):
        q, qd = world.encoders()
        q_des, qd_des, qdd_des = reference(world.time)
        worst = max(worst, float(np.max(np.abs(q - q_des))))
        world.step(controller.torque(q, qd, q_des, qd_des, qdd_des), substeps)
    return worst


def test_holding_a_pose_asks_for_mujocos_gravity_torque(cfg, robot):
    """At rest on the desired pose the command is the torque that holds the arm against gravity, as MuJoCo
    computes it (qfrc_bias at zero velocity), and the arm then stays where it is."""
    q0 = np.array(cfg.robot.rest_posture)
    world = World(cfg)
    world.reset(PARKED_BALL, q0)
    dof = world.scene.arm_dof
    mujoco.mj_forward(world.model, world.data)
    gravity = world.data.qfrc_bias[dof].copy()
    assert np.max(np.abs(gravity)) > 5.0   # the posture is one gravity matters in [N m]
    controller = _controller(cfg, robot)
    q, qd = world.encoders()
    tau = controller.torque(q, qd, q0, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(tau, gravity, rtol=1e-8, atol=1e-9)
    zero = np.zeros(7)
    drift = _run(cfg, world, controller, lambda t: (q0, zero, zero), 0.5)
    assert drift < 1e-4
    assert controller.saturation_fraction == 0.0


def test_a_fast_stroke_is_tracked_within_5_milliradians(cfg, robot):
    """A 0.4 s quintic from the rest posture to a posture 0.8 rad away in every joint (peak ~3.8 rad/s).

    Measured worst joint error: 1.8 mrad with the full inverse dynamics (what is left comes from holding each
    torque over the 2 ms control period); leaving out a term of the model costs far more: joint damping
    28 mrad, Coriolis 142, Coriolis and gravity 178, gravity compensation alone 227, the inertia 276."""
    q0 = np.array(cfg.robot.rest_posture)
    q1 = np.clip(q0 + 0.8 * np.array([1, -1, 1, -1, 1, -1, 1]), robot.q_min + 0.1, robot.q_max - 0.1)
    duration = 0.4
    coef = quintic_coefficients(duration, (q0, np.zeros(7), np.zeros(7)), (q1, np.zeros(7), np.zeros(7)))
    world = World(cfg)
    world.reset(PARKED_BALL, q0)
    controller = _controller(cfg, robot)
    worst = _run(cfg, world, controller, lambda t: eval_quintic(coef, min(t, duration)), duration + 0.1)
    assert worst < 5e-3
    assert controller.saturation_fraction == 0.0


def test_torques_beyond_the_motors_are_clipped_to_the_actuator_limits(cfg, robot):
    world = World(cfg)
    model, acts = world.model, world.scene.arm_actuators
    limits = np.abs(model.actuator_ctrlrange[acts, 1] * model.actuator_gear[acts, 0])
    controller = _controller(cfg, robot)
    q0 = np.array(cfg.robot.rest_posture)
    # a desired pose 3 rad away: the PD term alone asks for far more than any motor gives
    tau = controller.torque(q0, np.zeros(7), q0 + 3.0, np.zeros(7), np.zeros(7))
    np.testing.assert_array_equal(np.abs(tau), limits)
    controller.torque(q0, np.zeros(7), q0, np.zeros(7), np.zeros(7))
    assert controller.saturation_fraction == 0.5


@pytest.mark.parametrize("friction_rate", [0.0, 5.0])
def test_the_control_law_is_its_equations_bit_for_bit(cfg, robot, friction_rate, python_then_compiled):
    """Torques, as Python and compiled, against the equations of the module docstring written out here, on random
    states: inverse dynamics + PD + the friction feed-forward + the viscous term, clipped; saturation counted,
    and the adapted friction, float for float."""
    python, fast = python_then_compiled(lambda: _control_law_against_its_equations(cfg, robot, friction_rate))
    assert python == fast and 0 < fast < 200


def _control_law_against_its_equations(cfg, robot, friction_rate) -> int:
    rng = np.random.default_rng(6)
    kp, kd = np.array(cfg.robot.kp), np.array(cfg.robot.kd)
    coulomb, viscous = rng.uniform(0.0, 1.0, 7), rng.uniform(-0.2, 0.2, 7)
    controller = InverseDynamicsController(robot, kp, kd, friction_rate=friction_rate, dt=0.002,
                                           friction=coulomb, viscous=viscous)
    friction, saturated = coulomb.copy(), 0
    for step in range(200):
        q = rng.uniform(-1.5, 1.5, 7)
        q_des = q + rng.normal(0, 0.02 if step % 2 else 0.5, 7)   # every other step a large error: saturation
        qd, qd_des, qdd_des = rng.normal(0, 2, 7), rng.normal(0, 2, 7), rng.normal(0, 20, 7)
        pf, vf = kp * (q_des - q), kd * (qd_des - qd)
        direction = np.tanh(qd_des / 0.05)
        want = robot.inverse_dynamics(q, qd, qdd_des) + pf + vf + friction * direction + viscous * qd_des
        if friction_rate:
            friction = np.maximum(friction + friction_rate * 0.002 * (pf + vf) * direction * (np.abs(qd_des) > 0.2),
                                  0.0)
        if (np.abs(want) > robot.torque_limits).any():
            saturated += 1
            want = np.clip(want, -robot.torque_limits, robot.torque_limits)
        assert controller.torque(q, qd, q_des, qd_des, qdd_des).tolist() == want.tolist()
        assert controller.friction.tolist() == friction.tolist()
    assert controller.saturated_steps == saturated
    return saturated
