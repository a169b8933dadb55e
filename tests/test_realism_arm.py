"""The realistic world's arm (world.arm_truth, world.sim) and the brain's own joint velocities (robot.velocity),
against physical ground truth: MuJoCo's own mass matrix, actuator forces and masses, and known trajectories."""

from __future__ import annotations

import dataclasses
import functools
import json

import mujoco
import numpy as np
import pytest

from wam_tt.config import REALISM_SOURCES, Config, RealismConfig, load
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.robot.velocity import JointVelocityEstimator
from wam_tt.world import arm_truth
from wam_tt.world import scene as scene_mod
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World
from wam_tt.world.truth import Truth

ARM_SOURCES = arm_truth.SOURCES
CONTROL_DT = 1.0 / Config().robot.control_rate


def realistic(*sources: str, **realism) -> Config:
    cfg = Config()
    return cfg.replace(realism=dataclasses.replace(cfg.realism, profile="realistic", sources=tuple(sources),
                                                   **realism))


@functools.cache
def scene() -> scene_mod.Scene:
    return scene_mod.build(Config())


def world_of(truth: arm_truth.ArmTruth | None, gravity: bool = True) -> World:
    world = World(Config(), scene(), truth=Truth(arm=truth))
    if not gravity:
        world.model.opt.gravity[:] = 0.0
    world.reset(BallState(pos=np.array([0.0, 2.0, 1.0]), vel=np.zeros(3), spin=np.zeros(3)), rest())
    return world


def rest() -> np.ndarray:
    return np.array(Config().robot.rest_posture)


def arm_bodies(model: mujoco.MjModel) -> np.ndarray:
    return model.jnt_bodyid[scene().arm_joint_ids]


# ---------------------------------------------------------------------------------------------- the draws
def test_ideal_world_and_other_groups_draw_no_arm():
    assert arm_truth.draw(Config().replace(realism=dataclasses.replace(Config().realism, profile="ideal")), 3) is None
    others = [s for s in REALISM_SOURCES if s not in ARM_SOURCES]
    assert arm_truth.draw(realistic(*others), 3) is None


def test_draws_are_per_installation_within_their_ranges():
    cfg = realistic(*ARM_SOURCES)
    truth, r = arm_truth.draw(cfg, 1), cfg.realism
    # the arm is the installation's: the same whatever the trial; its description is plain JSON
    assert truth.describe() == arm_truth.draw(cfg, 2).describe()
    assert json.loads(json.dumps(truth.describe())) == truth.describe()
    assert np.all((truth.coulomb[:4] >= r.coulomb_proximal[0]) & (truth.coulomb[:4] <= r.coulomb_proximal[1]))
    assert np.all((truth.coulomb[4:] >= r.coulomb_distal[0]) & (truth.coulomb[4:] <= r.coulomb_distal[1]))
    assert np.all(np.abs(truth.damping_scale - 1) <= r.viscous_error)
    for scale in (truth.link_mass_scale, truth.link_inertia_scale):
        size = np.abs(scale - 1)
        assert np.all((size >= r.inertial_error[0]) & (size <= r.inertial_error[1]))
    assert abs(truth.racket_mass_scale - 1) <= r.racket_mass_error
    assert np.all(np.abs(truth.racket_centre_offset) <= r.racket_centre_error)
    assert np.all(np.abs(truth.torque_constant - 1) <= r.torque_constant_error)
    assert truth.actuation_delay == r.actuation_delay
    other = arm_truth.draw(dataclasses.replace(cfg, realism=dataclasses.replace(r, installation=7)), 1)
    assert not np.array_equal(other.coulomb, truth.coulomb)


def test_a_switched_off_source_leaves_the_others_draws_unchanged():
    every = arm_truth.draw(realistic(*ARM_SOURCES), 0)
    fields = {"joint_friction": ("coulomb", "damping_scale"), "inertia": ("link_mass_scale", "link_inertia_scale"),
              "racket_inertia": ("racket_mass_scale", "racket_centre_offset"), "torque_constant": ("torque_constant",)}
    for source, names in fields.items():
        alone = arm_truth.draw(realistic(source), 0)
        without = arm_truth.draw(realistic(*(s for s in ARM_SOURCES if s != source)), 0)
        for name in names:
            np.testing.assert_array_equal(getattr(alone, name), getattr(every, name))
            assert getattr(without, name) is None
            for other in set(fields) - {source}:
                for other_name in fields[other]:
                    np.testing.assert_array_equal(getattr(without, other_name), getattr(every, other_name))


# ---------------------------------------------------------------------------------------------- encoders
def test_encoders_give_whole_counts_within_half_a_count_and_no_velocity():
    truth = arm_truth.draw(realistic("encoders"), 0)
    quantum = truth.encoder_resolution
    np.testing.assert_allclose(quantum, 2 * np.pi / (4096 * np.array([42.0, 28.25, 28.25, 18.0, 9.7, 9.7, 14.93])))
    world = world_of(truth)
    rng = np.random.default_rng(5)
    for _ in range(20):
        world.step(rng.normal(0.0, 2.0, 7), 3)
        q, qd = world.encoders()
        assert qd is None
        counts = q / quantum
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
        q_true = world.data.qpos[scene().arm_qpos]
        assert np.all(np.abs(q - q_true) <= quantum / 2 * (1 + 1e-9))
        np.testing.assert_array_equal(world.joint_velocity_truth(), world.data.qvel[scene().arm_dof])


def test_exact_encoders_without_the_source():
    world = world_of(arm_truth.draw(realistic("inertia"), 0))
    q, qd = world.encoders()
    np.testing.assert_array_equal(q, world.data.qpos[scene().arm_qpos])
    np.testing.assert_array_equal(qd, world.data.qvel[scene().arm_dof])


# ---------------------------------------------------------------------------------------------- actuation
@pytest.mark.parametrize("delay", [0, 1, 3])
def test_a_command_step_reaches_the_joints_after_the_delay_scaled_by_the_torque_constant(delay):
    truth = arm_truth.draw(realistic("delay", "torque_constant", actuation_delay=delay), 0)
    world = world_of(truth)
    substeps = round(CONTROL_DT / world.timestep)
    command = np.array([3.0, -2.0, 1.5, 1.0, 0.2, -0.1, 0.05])
    dof = scene().arm_dof
    world.step(np.zeros(7), substeps)
    for period in range(delay + 2):
        world.step(command, substeps)
        expected = command * truth.torque_constant if period >= delay else np.zeros(7)
        np.testing.assert_allclose(world.data.qfrc_actuator[dof], expected, rtol=1e-12, atol=0)


def test_the_first_commands_are_zero_torque_and_a_reset_forgets_the_pending_ones():
    world = world_of(arm_truth.draw(realistic("delay", actuation_delay=2), 0))
    for _ in range(2):
        world.step(np.full(7, 1.0), 1)
        assert not world.data.qfrc_actuator[scene().arm_dof].any()
    world.reset(BallState(pos=np.array([0.0, 2.0, 1.0]), vel=np.zeros(3), spin=np.zeros(3)), rest())
    world.step(np.full(7, 0.5), 1)
    assert not world.data.qfrc_actuator[scene().arm_dof].any()


# ---------------------------------------------------------------------------------------------- friction
def _inverse_inertia(world: World, j: int) -> float:
    """(M^-1)_jj of the arm's joint j now, from MuJoCo's own mass matrix (armature included)."""
    nv = world.model.nv
    unit, out = np.zeros((1, nv)), np.zeros((1, nv))
    unit[0, scene().arm_dof[j]] = 1.0
    mujoco.mj_solveM(world.model, world.data, out, unit)
    return float(out[0, scene().arm_dof[j]])


@pytest.mark.parametrize("j", range(7))
def test_coulomb_friction_holds_a_joint_below_it_and_slows_it_by_it_above(j):
    truth = arm_truth.draw(realistic("joint_friction"), 0)
    f = truth.coulomb[j]
    # below the friction loss: the joint stays put (MuJoCo's soft constraint creeps by far less than a count)
    world = world_of(truth, gravity=False)
    tau = np.zeros(7)
    tau[j] = 0.8 * f
    world.step(tau, 500)
    moved = abs(world.data.qpos[scene().arm_qpos[j]] - rest()[j])
    assert moved < 0.1 * RealismConfig().encoder_resolution[j]
    # above it, with friction in this joint alone (the others move freely with it): the joint accelerates from
    # rest at (tau - f) (M^-1)_jj
    only_j = np.where(np.arange(7) == j, truth.coulomb, 0.0)
    world = world_of(dataclasses.replace(truth, coulomb=only_j), gravity=False)
    tau[j] = 1.5 * f
    world.data.ctrl[scene().arm_actuators] = tau
    mujoco.mj_forward(world.model, world.data)
    np.testing.assert_allclose(world.data.qacc[scene().arm_dof[j]], (tau[j] - f) * _inverse_inertia(world, j),
                               rtol=1e-9)


def test_viscous_friction_is_the_modelled_damping_scaled():
    truth = arm_truth.draw(realistic("joint_friction"), 0)
    world = world_of(truth)
    dof = scene().arm_dof
    np.testing.assert_array_equal(world.model.dof_damping[dof], scene().model.dof_damping[dof] * truth.damping_scale)
    world.data.qvel[dof] = 1.0
    mujoco.mj_forward(world.model, world.data)
    np.testing.assert_allclose(world.data.qfrc_damper[dof], -scene().model.dof_damping[dof] * truth.damping_scale)


# ---------------------------------------------------------------------------------------------- inertials
def test_link_and_racket_masses_and_the_racket_centre_are_applied():
    truth = arm_truth.draw(realistic("inertia", "racket_inertia"), 0)
    world = world_of(truth)
    nominal, model = scene().model, world.model
    links, racket = arm_bodies(model), model.body("racket").id
    expected = nominal.body_mass[links] @ truth.link_mass_scale + nominal.body_mass[racket] * truth.racket_mass_scale
    # MuJoCo's own subtree mass of the first link: the whole moving arm with its racket
    assert model.body_subtreemass[links[0]] == pytest.approx(expected, rel=1e-12)
    assert model.body_subtreemass[links[0]] != pytest.approx(nominal.body_subtreemass[links[0]], rel=1e-3)
    np.testing.assert_allclose(model.body_inertia[links],
                               nominal.body_inertia[links] * truth.link_inertia_scale[:, None], rtol=1e-15)
    # the racket's centre of mass in the world: the nominal one moved by the drawn offset in the racket's frame
    nominal_world = World(Config(), scene())
    nominal_world.reset(BallState(pos=np.array([0.0, 2.0, 1.0]), vel=np.zeros(3), spin=np.zeros(3)), rest())
    shift = world.data.xipos[racket] - nominal_world.data.xipos[racket]
    np.testing.assert_allclose(shift, world.data.xmat[racket].reshape(3, 3) @ truth.racket_centre_offset,
                               atol=1e-12)


def test_torque_constants_are_the_actuators_gears():
    truth = arm_truth.draw(realistic("torque_constant"), 0)
    world = world_of(truth)
    acts = scene().arm_actuators
    np.testing.assert_array_equal(world.model.actuator_gear[acts, 0], truth.torque_constant)


def _model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    return {name: np.array(getattr(model, name)) for name in dir(model)
            if not name.startswith("_") and isinstance(getattr(model, name), np.ndarray)}


def _assert_models_equal(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    arrays_a, arrays_b = _model_arrays(a), _model_arrays(b)
    different = [n for n in arrays_a if not np.array_equal(arrays_a[n], arrays_b[n], equal_nan=True)]
    assert not different, f"fields differ: {different}"
    for field in ("meaninertia", "meanmass", "meansize", "extent"):
        assert getattr(a.stat, field) == getattr(b.stat, field)


def test_a_nominal_truth_restores_the_nominal_model_bit_for_bit():
    world = world_of(arm_truth.draw(realistic(*ARM_SOURCES), 0))
    nominal = arm_truth.ArmTruth(coulomb=np.zeros(7), damping_scale=np.ones(7), link_mass_scale=np.ones(7),
                                 link_inertia_scale=np.ones(7), racket_mass_scale=1.0,
                                 racket_centre_offset=np.zeros(3), torque_constant=np.ones(7))
    world.set_truth(Truth(arm=nominal))
    _assert_models_equal(world.model, scene().model)


def test_truth_a_then_b_gives_b_and_applying_twice_changes_nothing():
    a = arm_truth.draw(realistic(*ARM_SOURCES), 0)
    b = arm_truth.draw(realistic("inertia", installation=4), 0)
    fresh = world_of(b)
    world = world_of(a)
    world.set_truth(Truth(arm=b))
    world.set_truth(Truth(arm=b))
    _assert_models_equal(world.model, fresh.model)
    # the scene's own model is never touched
    _assert_models_equal(scene().model, scene_mod.build(Config()).model)


# ---------------------------------------------------------------------------------------------- velocities
RESOLUTION = np.array(RealismConfig().encoder_resolution)


def _estimate(q: np.ndarray, dt: float = CONTROL_DT) -> np.ndarray:
    estimator = JointVelocityEstimator(q.shape[1], dt)
    return np.array([estimator.update(row) for row in np.round(q / RESOLUTION) * RESOLUTION])


def _lag(estimate: np.ndarray, truth: np.ndarray, dt: float) -> float:
    """The delay [s] that best aligns the estimate with the truth (least squares over whole samples)."""
    shifts = range(6)
    errors = [np.mean((estimate[5 + s:] - truth[5:len(truth) - s]) ** 2) for s in shifts]
    return dt * shifts[int(np.argmin(errors))]


def test_velocities_of_a_strike_speed_sinusoid_from_quantised_angles():
    # from rest to 6 rad/s and back at 3 Hz (113 rad/s^2 at the start): the strike's joint speeds
    t = np.arange(0.0, 1.0, CONTROL_DT)
    w, peak = 2 * np.pi * 3.0, 6.0
    q = rest() + (peak / w) * (1 - np.cos(w * t))[:, None] * np.ones(7)
    qd = peak * np.sin(w * t)[:, None] * np.ones(7)
    estimate = _estimate(q)
    rms = np.sqrt(np.mean((estimate[5:] - qd[5:]) ** 2, axis=0))
    assert np.all(rms < 0.04), rms
    assert np.abs(estimate[5:] - qd[5:]).max() < 0.12
    assert _lag(estimate, qd, CONTROL_DT) == 0.0
    # the backward difference alone, for scale: half a period late, and its rms error several times larger
    difference = np.diff(np.round(q / RESOLUTION) * RESOLUTION, axis=0) / CONTROL_DT
    assert np.sqrt(np.mean((difference[5:] - qd[6:]) ** 2)) > 2 * rms.max()


def test_velocities_of_the_forehand_demonstration():
    demo = np.load(PACKAGE_DIR / "models" / "demos" / "forehand.npz")
    dt = float(demo["t"][1] - demo["t"][0])
    estimate = _estimate(demo["q"], dt)
    rms = np.sqrt(np.mean((estimate[5:] - demo["qd"][5:]) ** 2, axis=0))
    assert np.all(rms < 0.025), rms
    assert _lag(estimate, demo["qd"], dt) == 0.0


def test_a_joint_at_rest_or_at_constant_speed_is_read_without_bias():
    t = np.arange(0.0, 0.6, CONTROL_DT)
    speeds = np.array([0.0, 1e-3, 0.05, 0.5, 2.0, -3.0, 6.0])
    estimate = _estimate(rest() + t[:, None] * speeds)
    # after the start, the mean over a tenth of a second is the speed to a small part of a count per period
    np.testing.assert_allclose(estimate[-50:].mean(axis=0), speeds, atol=0.05 * RESOLUTION.max() / CONTROL_DT)
    assert not _estimate(np.tile(rest(), (10, 1))).any()


def test_velocity_estimator_rejects_bad_rates():
    with pytest.raises(ValueError, match="dt"):
        JointVelocityEstimator(7, 0.0)
    with pytest.raises(ValueError, match="bandwidth"):
        JointVelocityEstimator(7, 0.002, bandwidth=-1.0)


# ---------------------------------------------------------------------------------------------- in the loop
def test_a_trial_in_the_realistic_arm_gives_the_brain_angles_only_and_is_returned(monkeypatch):
    from wam_tt import episode
    from wam_tt.strategy.brain import Brain

    seen = []
    tick = Brain.tick

    def recording_tick(self, t, q, qd, frames, keep_log=False):
        seen.append((q.copy(), qd))
        return tick(self, t, q, qd, frames, keep_log=keep_log)

    monkeypatch.setattr(Brain, "tick", recording_tick)
    cfg = realistic(*ARM_SOURCES)
    result, ep = episode.run_trial(cfg, "launcher", 3, keep_episode=True)
    assert result.returned, result.outcome
    assert all(qd is None for _, qd in seen)
    quantum = arm_truth.draw(cfg, 3).encoder_resolution
    q = np.array([q for q, _ in seen])
    np.testing.assert_allclose(q / quantum, np.round(q / quantum), rtol=0, atol=1e-9)
    # the metrics' joint speeds are the world's true ones: smooth, where counts would jump by whole quanta
    assert result.extra["peak_joint_speed"] > 1.0
    assert not np.allclose(ep.qd[1:] * CONTROL_DT, np.round(np.diff(ep.q, axis=0) / quantum) * quantum)


def test_the_rl_environment_delays_and_scales_its_actions_and_estimates_joint_velocities():
    from wam_tt import rl

    cfg = realistic("delay", "torque_constant", "encoders", actuation_delay=1)
    cfg = cfg.replace(trial=dataclasses.replace(cfg.trial, duration=0.1))
    truth = arm_truth.draw(cfg, 0)
    env = rl.make_env(cfg, seed=2)
    env.reset()
    physics = env.physics
    dof = env.task.scene.arm_dof
    action = np.array([2.0, -1.0, 0.5, 0.5, 0.1, -0.1, 0.02])
    env.step(action)
    assert not physics.data.qfrc_actuator[dof].any()
    ts = env.step(np.zeros(7))
    np.testing.assert_allclose(physics.data.qfrc_actuator[dof], action * truth.torque_constant, rtol=1e-12)
    # the observed joint velocities are the brain's estimate from counts, close to the truth but not it
    observed, true = ts.observation["joint_vel"], physics.data.qvel[dof]
    assert np.isfinite(observed).all() and not np.array_equal(observed, true)
    np.testing.assert_allclose(observed, true, atol=0.05)


# ---------------------------------------------------------------------------------------------- friction compensation
def _track_sinusoid(truth: arm_truth.ArmTruth, friction_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The brain's controller on the world's arm of `truth`, tracking 0.3 rad at 0.5 Hz on every joint for 3 s:
    the rms tracking error over the last second per joint, and the friction the controller identified."""
    from wam_tt.robot.control import InverseDynamicsController
    from wam_tt.robot.model import RobotModel

    cfg = Config()
    controller = InverseDynamicsController(RobotModel.from_config(cfg.robot, cfg.racket), np.array(cfg.robot.kp),
                                           np.array(cfg.robot.kd), friction_rate=friction_rate, dt=CONTROL_DT)
    world = world_of(truth)
    substeps = round(CONTROL_DT / world.timestep)
    amplitude, w = 0.3, 2 * np.pi * 0.5
    errors = []
    for k in range(1500):
        t = k * CONTROL_DT
        q_des = rest() + amplitude * np.sin(w * t)
        qd_des, qdd_des = np.full(7, amplitude * w * np.cos(w * t)), np.full(7, -amplitude * w * w * np.sin(w * t))
        q, qd = world.encoders()
        world.step(controller.torque(q, qd, q_des, qd_des, qdd_des), substeps)
        if t >= 2.0:
            errors.append(q - q_des)
    return np.sqrt(np.mean(np.square(errors), axis=0)), controller.friction


def test_the_controller_identifies_the_joints_coulomb_friction_from_its_own_tracking():
    # Coulomb friction alone (the modelled damping true): what the controller identifies is the drawn friction
    truth = dataclasses.replace(arm_truth.draw(realistic("joint_friction"), 0), damping_scale=None)
    error_without, unidentified = _track_sinusoid(truth, 0.0)
    error_with, identified = _track_sinusoid(truth, 5.0)
    assert not unidentified.any()
    np.testing.assert_allclose(identified, truth.coulomb, rtol=0.1)
    # the PD alone lags by f / Kp (0.1 rad on the last joint); compensated, every joint follows to a milliradian
    assert error_without.max() > 0.05
    assert error_with.max() < 0.003 < 0.1 * error_without.max()


def test_without_friction_in_the_world_the_identified_friction_stays_small():
    _, identified = _track_sinusoid(arm_truth.ArmTruth(), 5.0)
    lower = np.array([RealismConfig().coulomb_proximal[0]] * 4 + [RealismConfig().coulomb_distal[0]] * 3)
    assert np.all(identified < 0.5 * lower)


def test_friction_identification_needs_a_period_and_a_rate_of_zero_or_more():
    from wam_tt.robot.control import InverseDynamicsController
    from wam_tt.robot.model import RobotModel

    cfg = Config()
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    with pytest.raises(ValueError, match="dt"):
        InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd), friction_rate=5.0)
    with pytest.raises(ValueError, match="friction_rate"):
        InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd), friction_rate=-1.0,
                                  dt=CONTROL_DT)


def test_a_world_back_in_the_configured_world_carries_nothing_of_the_last_truth():
    """set_truth with no physics and no arm after a realistic trial restores the configured model bit for bit."""
    from wam_tt.episode import scene_for
    from wam_tt.world import truth as world_truth
    from wam_tt.world.sim import World

    cfg = load()
    scene = scene_for(cfg)
    world = World(cfg, scene, truth=world_truth.draw(cfg, 3))
    assert not np.array_equal(world.model.dof_frictionloss, scene.model.dof_frictionloss)
    world.set_truth(world_truth.Truth())
    for name in ("dof_frictionloss", "dof_damping", "body_mass", "body_inertia", "body_ipos", "actuator_gear",
                 "geom_size", "geom_fluid", "pair_solref", "pair_friction", "body_invweight0"):
        np.testing.assert_array_equal(getattr(world.model, name), getattr(scene.model, name), err_msg=name)


def test_joint_velocity_filter_is_its_equations_bit_for_bit(python_then_compiled):
    """The filter step, as Python and compiled, against its vector equations written out here, over quantised
    readings of a fast sinusoid: the same floats."""
    python, fast = python_then_compiled(_velocity_filter_against_its_equations)
    assert python == fast == 399


def _velocity_filter_against_its_equations() -> int:
    dt, n = 0.002, 7
    est = JointVelocityEstimator(n, dt)
    t = np.arange(400) * dt
    readings = np.round(np.sin(2 * np.pi * 3 * t[:, None] + np.arange(n)) / 1.6e-4) * 1.6e-4
    g_q, g_v, g_a = est._gain_q, est._gain_v, est._gain_a
    q_est, v, a = readings[0].copy(), np.zeros(n), np.zeros(n)
    est.update(readings[0])
    for q in readings[1:]:
        v_predicted = v + a * dt
        residual = q - (q_est + (v + 0.5 * a * dt) * dt)
        q_est = q - (1.0 - g_q) * residual
        v = v_predicted + g_v * residual
        a = a + g_a * residual
        assert est.update(q).tolist() == v.tolist()
    return len(readings) - 1
