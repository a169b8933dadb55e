"""The RL interface (wam_tt.rl): specs, determinism, the scene it simulates, and the rule of honesty."""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

from wam_tt import rl
from wam_tt.config import Config
from wam_tt.episode import initial_ball, scene_for
from wam_tt.world import truth as world_truth
from wam_tt.world.sim import World

# 0.6 s: the launched ball is still in the air on its way to the robot, so only the duration can end it
SHORT = dataclasses.replace(Config().trial, duration=0.6)


def short_cfg() -> Config:
    return Config().replace(trial=SHORT)


def random_torques(spec, rng: np.random.Generator) -> np.ndarray:
    # the whole range and a little beyond, so that the clipping is exercised
    return rng.uniform(1.2 * spec.minimum, 1.2 * spec.maximum)


def rollout(env, seed: int, steps: int | None = None) -> list:
    rng = np.random.default_rng(seed)
    spec = env.action_spec()
    out = [env.reset()]
    while not out[-1].last() and (steps is None or len(out) <= steps):
        out.append(env.step(random_torques(spec, rng)))
    return out


@pytest.fixture(scope="module")
def short_run():
    env = rl.make_env(short_cfg(), seed=11)
    return env, rollout(env, seed=0)


def test_specs_random_rollout_and_duration(short_run):
    env, steps = short_run
    act = env.action_spec()
    assert act.shape == (7,) and act.dtype == np.float64
    assert act.name.split("\t") == [f"wam_m{i}" for i in range(1, 8)]
    model = env.task.scene.model
    np.testing.assert_array_equal(act.maximum, model.actuator_ctrlrange[env.task.scene.arm_actuators, 1])

    obs_spec = env.observation_spec()
    assert tuple(obs_spec) == rl.OBSERVATION_KEYS
    for ts in steps:
        for key, spec in obs_spec.items():
            spec.validate(ts.observation[key])   # shape and dtype
            assert np.isfinite(ts.observation[key]).all(), key

    # one step = one control period; the episode ends by the duration, exactly
    assert len(steps) - 1 == rl.control_steps(short_cfg()) == 300
    times = np.array([ts.observation["time"][0] for ts in steps])
    np.testing.assert_allclose(np.diff(times), 0.002, atol=1e-12)
    assert steps[0].first() and steps[-1].last() and all(ts.mid() for ts in steps[1:-1])
    assert not env.task.judge.decided
    assert steps[-1].reward == 0.0 and steps[-1].discount == 0.0   # nothing hit in 0.6 s
    assert all(ts.reward == 0.0 and ts.discount == 1.0 for ts in steps[1:-1])

    # the motors saturate: commands beyond the limits are clipped
    ctrl = env.physics.data.ctrl[env.task.scene.arm_actuators]
    assert np.all(ctrl <= act.maximum) and np.all(ctrl >= act.minimum)


def test_ball_estimate_becomes_valid_from_camera_frames(short_run):
    _, steps = short_run
    valid = np.array([ts.observation["ball_valid"][0] for ts in steps])
    assert valid[0] == 0.0   # no frame has arrived at t = 0
    first = int(np.argmax(valid))
    # init_points frames at 200 Hz plus the latency: valid after ~30 ms, and from then on
    assert 0 < first <= 40
    assert valid[first:].all()
    assert not steps[first - 1].observation["ball_pos"].any()


def test_same_seed_same_episode():
    a = rollout(rl.make_env(short_cfg(), seed=5), seed=1, steps=120)
    b = rollout(rl.make_env(short_cfg(), seed=5), seed=1, steps=120)
    for x, y in zip(a, b, strict=True):
        for key in rl.OBSERVATION_KEYS:
            np.testing.assert_array_equal(x.observation[key], y.observation[key])
    c = rollout(rl.make_env(short_cfg(), seed=6), seed=1, steps=120)
    assert not np.array_equal(a[-1].observation["ball_pos"], c[-1].observation["ball_pos"])


def test_use_seed_runs_that_trial():
    env = rl.make_env(short_cfg(), seed=0)
    env.task.use_seed(42)
    env.reset()
    assert env.task.episode_seed == 42
    expected = initial_ball(short_cfg(), "launcher", 42, None).pos
    np.testing.assert_array_equal(env.task._world.ball_truth().pos, expected)
    env.reset()
    assert env.task.episode_seed != 42   # only the next episode


def test_scene_and_physics_identical_to_the_world():
    cfg = short_cfg()
    env = rl.make_env(cfg, seed=0)
    env.task.use_seed(3)
    env.reset()
    scene = scene_for(cfg)
    # the world of trial 3, its drawn truth included, as episode.run_trial builds it
    world = World(cfg, scene, truth=world_truth.draw(cfg, 3))
    mine = env.physics.model.ptr
    for name in dir(world.model):
        value = getattr(world.model, name)
        if isinstance(value, np.ndarray) and not name.startswith(("_", "name")) and name not in ("paths",):
            np.testing.assert_array_equal(getattr(mine, name), value, err_msg=name)

    world.reset(initial_ball(cfg, "launcher", 3, None), np.array(cfg.robot.rest_posture))
    rng = np.random.default_rng(9)
    spec = env.action_spec()
    for _ in range(100):
        tau = rng.uniform(spec.minimum, spec.maximum)
        env.step(tau)
        world.step(tau, 2)
        np.testing.assert_array_equal(env.physics.data.qpos, world.data.qpos)
        np.testing.assert_array_equal(env.physics.data.qvel, world.data.qvel)


def test_honesty_observations_are_the_brains(monkeypatch):
    # observation keys: the encoders, the filter's estimate and the clock, nothing of the simulator's ball
    env = rl.make_env(short_cfg(), seed=2)
    assert set(env.observation_spec()) == {"joint_pos", "joint_vel", "ball_pos", "ball_vel", "ball_valid", "time"}
    # the environment itself never reads the ball's true state (the rig gets the position, the judge contacts)
    monkeypatch.setattr(World, "ball_truth", lambda self: pytest.fail("ball_truth read by the environment"))
    ts = env.reset()
    truth_world = env.task._world
    errors = []
    rng = np.random.default_rng(4)
    while not ts.last():
        ts = env.step(random_torques(env.action_spec(), rng))
        if ts.observation["ball_valid"][0]:
            errors.append(np.linalg.norm(ts.observation["ball_pos"] - truth_world.ball_position()))
    errors = np.array(errors)
    # an estimate from noisy, delayed pixels: close to the truth, never equal to it
    assert len(errors) > 200
    assert np.all(errors > 0.0)
    assert np.median(errors) < 0.01 and errors.max() < 0.05
    assert np.median(errors) > 1e-5


def test_full_episode_ends_with_the_judges_outcome():
    env = rl.make_env(Config(), seed=0)
    env.task.use_seed(1)
    ts = env.reset()
    n = 0
    while not ts.last():
        ts = env.step(np.zeros(7))   # a limp arm: the ball flies past it
        n += 1
    verdict = env.task.verdict()
    assert env.task.judge.decided and n < rl.control_steps(Config())   # ended early: the ball reached the floor
    assert verdict.outcome == "missed"
    assert ts.reward == rl.OUTCOME_REWARD.get(verdict.outcome, 0.0) == 0.0 and ts.discount == 0.0
    assert env.step(np.zeros(7)).first()   # dm_env: a step after the last one starts a new episode


@pytest.mark.skipif(importlib.util.find_spec("gymnasium") is None,
                    reason="gymnasium is not installed (optional: the wrapper imports it lazily)")
def test_gymnasium_wrapper():
    from gymnasium.utils.env_checker import check_env

    env = rl.make_gymnasium_env(short_cfg())
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=8)
    assert info["trial_seed"] == 8 and env.observation_space.contains(obs)
    env.action_space.seed(0)
    done, n = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        done, n = terminated or truncated, n + 1
    assert truncated and not terminated and n == 300 and info["outcome"] == "missed" and reward == 0.0
    env.close()


def test_the_world_watches_the_composers_own_physics_for_blow_ups():
    """The task's World acts on composer's model and data, so a bad acceleration there is a sim_error."""
    import mujoco

    env = rl.make_env(short_cfg(), seed=0)
    env.reset()
    task, physics = env.task, env.physics
    assert task._world.data is physics.data.ptr
    physics.data.ptr.warning.number[mujoco.mjtWarning.mjWARN_BADQACC] = 1
    task.after_step(physics, np.random.RandomState(0))
    assert task.verdict().outcome == "sim_error" and task.should_terminate_episode(physics)
