"""The ball filter learns the table's friction from a bounce it tracked (perception.learn_bounce, issue 12).

Ground truth is a table of known friction: the analytic model's flights of the real serves on a table of μ 0.1 and
0.3 (the brain believes 0.2) seen as noisy 3D points, and MuJoCo flights on a table whose friction the realistic
world drew, seen through the camera rig. The estimate after the serve's first bounce (on the server's half) must
be near the truth, and the prediction of the second bounce (on the robot's half) better than the belief's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from run_cli import script

from wam_tt import ballistics, belief, config
from wam_tt.package_data import DATA_DIR
from wam_tt.perception import BallFilter, Point3, Tracker
from wam_tt.world import physics_truth
from wam_tt.world.launcher import BallState, load_ball_states

ROOT = Path(__file__).resolve().parent.parent
SIGMA = 0.002  # m per axis: a triangulated point of the four-camera rig at 2-3 m
RATE = 200.0
FAR_PLANE_Y = -2.5  # beyond the table's end: the MuJoCo flights are recorded to it


@pytest.fixture(scope="module")
def cfg():
    return config.load([ROOT / "configs" / "serves.toml", ROOT / "configs" / "ideal.toml"])


@pytest.fixture(scope="module")
def serves(cfg):
    return load_ball_states(DATA_DIR / "real_serves.json", cfg)


def _filter(cfg, learn: bool, model=None) -> BallFilter:
    b = belief.of(cfg)
    p = dataclasses.replace(b.perception, learn_bounce=learn)
    return BallFilter(p, model or ballistics.from_config(b), cfg.racket.thickness / 2)


def _analytic_flight(cfg, state: BallState, friction: float):
    truth = dataclasses.replace(ballistics.from_config(belief.of(cfg)), table_friction=friction)
    return ballistics.propagate(state.pos, state.vel, state.spin, 1.2, truth, dt=1.0 / RATE)


def _feed(filt: BallFilter, traj, until: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cov = np.eye(3) * SIGMA**2
    for t, x in zip(traj.times, traj.positions):
        if t > until:
            break
        filt.update(Point3(x + rng.normal(0.0, SIGMA, 3), cov, (0, 1, 2, 3), float(t), 0.5))


def _robot_half_bounce_predicted(filt: BallFilter) -> float:
    """Where the filter's estimate, flown on with the filter's model, bounces on the robot's half (y)."""
    bounces = ballistics.propagate(filt.position, filt.velocity, filt.spin, 1.0, filt.model).bounces
    return next(float(b.position[1]) for b in bounces if b.position[1] < 0)


def _second_bounce_error(filt: BallFilter, traj) -> float:
    return abs(_robot_half_bounce_predicted(filt) - float(traj.bounces[1].position[1]))


@pytest.mark.parametrize("friction, min_accepted", [(0.1, 0.95), (0.3, 0.7)])
def test_the_first_bounce_tells_the_table_friction(cfg, serves, friction, min_accepted):
    """Serves on a table of μ 0.1 or 0.3: after the first bounce the fit is within 3 of its stated σ (and 0.07) of
    the truth, the filter's friction is nearer the truth than the belief's 0.2, and it predicts where the ball
    bounces on the robot's half at least 40 % better (median) than the belief does. At μ 0.3 some serves roll
    off the first bounce and tell nothing: those are refused (the belief stays)."""
    accepted, errors, learned_err, belief_err = 0, [], [], []
    n = 0
    for i, state in enumerate(serves[:30]):
        traj = _analytic_flight(cfg, state, friction)
        if len(traj.bounces) < 2:
            continue
        n += 1
        until = traj.bounces[0].time + 0.12  # the learning window (0.1 s) has passed, the second bounce has not
        learner, believer = _filter(cfg, True), _filter(cfg, False)
        _feed(learner, traj, until, i)
        _feed(believer, traj, until, i)
        est = learner.bounce_estimates[0]
        assert est.time < traj.bounces[0].time < est.time + 1.5 / RATE, "the estimate is of the first bounce"
        if est.accepted:
            accepted += 1
            assert abs(est.friction - friction) < min(3 * est.friction_std, 0.07)
            errors.append(abs(learner.model.table_friction - friction))
        else:
            assert learner.model.table_friction == cfg.table.friction
        learned_err.append(_second_bounce_error(learner, traj))
        belief_err.append(_second_bounce_error(believer, traj))
    assert n >= 25
    assert accepted >= min_accepted * n
    assert max(errors) < abs(cfg.table.friction - friction)
    assert np.median(errors) < 0.02
    assert np.median(learned_err) < 0.6 * np.median(belief_err)


def test_a_rolling_bounce_leaves_the_belief(cfg):
    """Heavy topspin: the contact point hardly slips, so the ball leaves the table rolling at any μ from 0.1 up
    and its bounce says nothing of μ. Flown on a table of μ 0.3, the filter keeps the belief's 0.2."""
    r = cfg.ball.radius
    # slip v_y + r ω_x = -3 + 0.02 · 110 = -0.8 m/s against μ (1 + e) |v_z| ≈ 0.1 · 1.97 · 3 = 0.6 m/s: rolling
    state = BallState(np.array([0.1, 1.3, 1.0]), np.array([0.0, -3.0, -1.0]), np.array([110.0 * 0.02 / r, 0.0, 0.0]))
    traj = _analytic_flight(cfg, state, 0.3)
    assert np.allclose(traj.bounces[0].velocity_out, _analytic_flight(cfg, state, 0.1).bounces[0].velocity_out), "rolls"
    filt = _filter(cfg, True)
    _feed(filt, traj, traj.bounces[0].time + 0.12, 0)
    assert len(filt.bounce_estimates) == 1
    est = filt.bounce_estimates[0]
    assert not est.accepted
    assert filt.model.table_friction == cfg.table.friction
    assert filt.friction_std == pytest.approx(0.1)


def test_until_a_bounce_is_learned_the_filter_is_the_old_one(cfg, serves):
    """learn_bounce = false keeps the belief through every bounce; with it on, the estimate is the same bit for
    bit as without until the first bounce's window has passed (nothing else in the filter changes)."""
    traj = _analytic_flight(cfg, serves[0], 0.1)
    off, on = _filter(cfg, False), _filter(cfg, True)
    _feed(off, traj, traj.bounces[0].time + 0.05, 0)
    _feed(on, traj, traj.bounces[0].time + 0.05, 0)
    assert on.bounce_estimates == [] and np.array_equal(on.kf.x, off.kf.x) and np.array_equal(on.kf.P, off.kf.P)
    _feed(off, traj, traj.bounces[1].time + 0.2, 0)
    assert off.bounce_estimates == [] and off.model.table_friction == cfg.table.friction


# ------------------------------------------------------------------------------------------------------ MuJoCo


def _bench_module():
    return script("bench_perception")


def _robot_half_bounce(flight) -> float:
    """Ground truth: where MuJoCo's ball turns upward on the robot's half (y of its bounce there)."""
    vz = flight.vel[:, 2]
    i = np.flatnonzero((vz[:-1] < 0) & (vz[1:] >= 0) & (flight.pos[1:, 1] < 0))
    return float(flight.pos[i[0] + 1, 1])


def test_in_mujoco_a_serve_teaches_the_drawn_table_friction(serves):
    """MuJoCo on a table whose friction the realistic world drew (far from the believed 0.2), seen through the
    camera rig: the filter estimates it from the serve's first bounce, on the server's half, to 0.03, and
    predicts the bounce on the robot's half better than the belief does."""
    cfg = config.load([ROOT / "configs" / "serves.toml", ROOT / "configs" / "ideal.toml"],
                      ["realism.profile=realistic", 'realism.sources=["table"]', "realism.table_cor=[0.97,0.97]"])
    seeds = [s for s in range(40) if abs(physics_truth.draw(cfg, s).table_friction - cfg.table.friction) > 0.06][:3]
    bench = _bench_module().Bench(cfg)
    learned_err, belief_err = [], []
    for seed in seeds:
        truth = physics_truth.draw(cfg, seed).table_friction
        flight = bench.record(serves[seed], seed, FAR_PLANE_Y)
        frames = sorted(flight.frames, key=lambda f: f.delivery_time)
        second = _robot_half_bounce(flight)
        b = belief.of(cfg)
        learner = Tracker(dataclasses.replace(b, perception=dataclasses.replace(b.perception, learn_bounce=True)))
        believer = Tracker(dataclasses.replace(b, perception=dataclasses.replace(b.perception, learn_bounce=False)))
        for f in frames:
            learner.process(f)
            believer.process(f)
            if learner.filter.bounce_estimates:
                break
        est = learner.filter.bounce_estimates[0]
        k = np.searchsorted(flight.times, est.time)
        assert flight.pos[k, 1] > 0, "the first bounce learned from is the serve's own, on the server's half"
        assert est.accepted
        assert abs(est.friction - truth) < 0.03
        assert abs(learner.filter.model.table_friction - truth) < abs(cfg.table.friction - truth)
        learned_err.append(abs(_robot_half_bounce_predicted(learner.filter) - second))
        belief_err.append(abs(_robot_half_bounce_predicted(believer.filter) - second))
    assert len(seeds) == 3
    assert np.mean(learned_err) < np.mean(belief_err)


def test_the_first_bounce_tells_the_table_restitution(serves):
    """A brain that believes the ITTF table (e 0.88) meets serves on the measured table they came from (e 0.97,
    the analytic model's flights): after the server-side bounce the filter's restitution is within 0.03 of the
    truth on nearly every serve, and where it predicts the ball after its bounce on the robot's half (its height
    where it crosses y = -1.3 m, where it is hit) is at least twice as good (median) as with the belief."""
    believed = config.load([ROOT / "configs" / "ideal.toml"], ["table.cor=0.88", "table.friction=0.1"])
    truth = dataclasses.replace(ballistics.from_config(belief.of(believed)), table_cor=0.97)
    near, learned_err, belief_err, n = 0, [], [], 0

    def height_error(filt, traj):
        c = ballistics.plane_crossing(filt.position, filt.velocity, filt.spin, filt.model, plane_y=-1.3)
        true = ballistics.plane_crossing(traj.positions[0], traj.velocities[0], state.spin, truth, plane_y=-1.3)
        return abs(c.position[2] - true.position[2])

    for i, state in enumerate(serves[:30]):
        traj = ballistics.propagate(state.pos, state.vel, state.spin, 1.2, truth, dt=1.0 / RATE)
        if len(traj.bounces) != 2 or not traj.bounces[1].position[1] > -1.3:
            continue
        n += 1
        until = traj.bounces[0].time + 0.12
        learner, believer = _filter(believed, True), _filter(believed, False)
        _feed(learner, traj, until, i)
        _feed(believer, traj, until, i)
        near += abs(learner.model.table_cor - 0.97) < 0.03
        learned_err.append(height_error(learner, traj))
        belief_err.append(height_error(believer, traj))
    assert n >= 20
    assert near >= 0.9 * n
    assert np.median(learned_err) < 0.5 * np.median(belief_err)
