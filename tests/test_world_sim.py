"""The running world's doors (world.sim): the encoders and motors read and write the arm's own joints."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wam_tt import ballistics
from wam_tt.config import load
from wam_tt.episode import initial_ball, scene_for
from wam_tt.world.sim import SimulationError, World, _as_slice


def test_consecutive_indices_become_a_slice_and_others_stay_as_they_are():
    assert _as_slice(np.array([3, 4, 5])) == slice(3, 6)
    for index in ([0, 2, 3], [5, 4, 3], [1, 1, 2]):
        np.testing.assert_array_equal(_as_slice(np.array(index)), index)


def test_encoders_and_motors_address_the_named_joints_and_actuators():
    cfg = load(None, [])
    world = World(cfg, scene_for(cfg))
    q0 = np.linspace(-0.5, 0.7, 7)
    world.reset(initial_ball(cfg, "launcher", 0, None), q0, np.linspace(1.0, 2.0, 7))
    q, qd = world.encoders()
    names = [f"wam_j{i}" for i in range(1, 8)]
    np.testing.assert_array_equal(q, [world.data.joint(n).qpos[0] for n in names])
    np.testing.assert_array_equal(qd, [world.data.joint(n).qvel[0] for n in names])
    q[:] = 9.0   # a copy, not a view into the simulation
    assert world.data.joint("wam_j1").qpos[0] == q0[0]
    tau = np.arange(1.0, 8.0)
    world.step(tau, 0)
    np.testing.assert_array_equal([world.data.actuator(f"wam_m{i}").ctrl[0] for i in range(1, 8)], tau)


def test_the_ball_position_view_follows_the_simulation():
    cfg = load(None, [])
    world = World(cfg, scene_for(cfg))
    world.reset(initial_ball(cfg, "launcher", 0, None), np.array(cfg.robot.rest_posture))
    world.step(None, 5)
    np.testing.assert_array_equal(world.ball_position_view, world.ball_truth().pos)


def _fresh_world() -> World:
    cfg = load(None, [])
    world = World(cfg, scene_for(cfg))
    world.reset(initial_ball(cfg, "launcher", 0, None), np.array(cfg.robot.rest_posture))
    return world


def test_a_healthy_step_is_stable_and_mujocos_own_blow_up_is_not(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working directory
    world = _fresh_world()
    world.step(None, 2)
    world.check_stable()
    # an absurd joint velocity: MuJoCo itself flags the state (mjWARN_BADQVEL) and resets it
    world.data.qvel[world.scene.arm_dof[0]] = 1e30
    world.step(None, 1)
    assert world.data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number > 0
    with pytest.raises(SimulationError):
        world.check_stable()


@pytest.mark.parametrize("warning", [mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                     mujoco.mjtWarning.mjWARN_BADQVEL])
def test_each_instability_warning_is_seen(warning):
    world = _fresh_world()
    world.data.warning[warning].number = 1
    with pytest.raises(SimulationError):
        world.check_stable()


def test_a_non_finite_acceleration_without_a_warning_is_seen():
    world = _fresh_world()
    world.data.qacc[0] = np.nan
    with pytest.raises(SimulationError):
        world.check_stable()


def test_the_ball_velocity_is_the_true_states_and_follows_gravity():
    """`ball_velocity_truth` is `ball_truth().vel` float for float, and after 0.1 s of flight it is the analytic
    flight's (gravity, drag and Magnus) from the launched state."""
    cfg = load()
    world = World(cfg, scene_for(cfg))
    ball = initial_ball(cfg, "launcher", 0, None)
    world.reset(ball, np.array(cfg.robot.rest_posture))
    v0 = world.ball_velocity_truth()
    np.testing.assert_allclose(v0, ball.vel, atol=1e-5)   # the half step back and forth (World.set_ball)
    world.step(None, 100)
    assert world.ball_velocity_truth().tolist() == world.ball_truth().vel.tolist()
    flown = ballistics.propagate_state(ball.pos, ball.vel, ball.spin, world.time, ballistics.from_config(cfg))[1]
    np.testing.assert_allclose(world.ball_velocity_truth(), flown, atol=2e-3)
