"""The gating of the strike library and the episodic Natural Actor-Critic that learns it (no simulator)."""

import numpy as np
import pytest

from wam_tt.learning import credits, trial_return
from wam_tt.primitives.nac import EpisodicNAC
from wam_tt.strategy.gating import Gating, GatingError, load_gating


def _states(n=5, d=7, seed=0):
    return list(np.random.default_rng(seed).normal(size=(n, d)) * 1.5)


def test_shares_are_a_mixture_whatever_the_parameters():
    states = _states()
    g = Gating.initial(states)
    rng = np.random.default_rng(1)
    for _ in range(50):
        theta = rng.normal(scale=5.0, size=g.theta.shape)
        w = g.weights(rng.normal(size=7) * 2, theta)
        assert np.all(w >= 0) and w.sum() == pytest.approx(1.0)


def test_initial_gating_gives_each_demonstrated_ball_to_its_own_strike():
    states = _states()
    g = Gating.initial(states)
    for i, x in enumerate(states):
        assert int(np.argmax(g.weights(x))) == i


def test_hard_initial_gating_is_the_nearest_demonstration_near_and_far():
    states = _states()
    hard = Gating.initial(states, hard=True)
    rng = np.random.default_rng(2)
    for scale in (0.5, 2.0, 5.0):   # far from every demonstration too, where the basis functions are ~1e-30
        for _ in range(50):
            x = rng.normal(size=7) * scale
            truth = int(np.argmin([np.linalg.norm(x - s) for s in states]))   # brute force
            w = hard.weights(x)
            assert w[truth] == 1.0 and w.sum() == 1.0


def test_gating_file_round_trip_and_bad_files(tmp_path):
    g = Gating.initial(_states(3), hard=True)
    g.save(tmp_path / "g.npz", rollouts=7)
    back = load_gating(tmp_path / "g.npz")
    assert np.array_equal(back.theta, g.theta) and np.array_equal(back.centres, g.centres) and back.hard
    np.savez(tmp_path / "bad.npz", theta=np.ones((3, 2)), centres=np.ones((3, 7)), width=1.0)
    with pytest.raises(GatingError, match="centres \\+ 1"):
        load_gating(tmp_path / "bad.npz")
    with pytest.raises(GatingError, match="gating file"):
        load_gating(tmp_path / "missing.npz")


def test_nac_climbs_to_the_optimum_of_a_known_return():
    """R = 1 - |θ - θ*|² / 50 for θ in R^6: the learner must end near θ*, from 3 away."""
    target = np.array([1.0, -2.0, 0.5, 0.0, 1.5, -1.0])
    nac = EpisodicNAC(np.zeros(6), sigma=0.3, batch=12, step=1.0, rng=np.random.default_rng(0))
    start = np.linalg.norm(nac.theta - target)
    for _ in range(12 * 40):
        theta = nac.ask()
        nac.tell(theta, 1.0 - np.sum((theta - target) ** 2) / 50.0)
    assert start > 2.9 and np.linalg.norm(nac.theta - target) < 0.6


def test_nac_credits_each_block_with_its_own_return():
    """Two blocks with separate returns: each block goes to its own optimum, which a shared return would
    not tell apart from the other block's noise as well."""
    targets = [np.array([1.0, 1.0]), np.array([-1.0, 2.0])]
    nac = EpisodicNAC(np.zeros(4), sigma=0.2, batch=10, blocks=2, rng=np.random.default_rng(3))
    for _ in range(10 * 40):
        theta = nac.ask()
        nac.tell(theta, [1.0 - np.sum((theta[2 * b:2 * b + 2] - targets[b]) ** 2) for b in range(2)])
    assert np.linalg.norm(nac.theta[:2] - targets[0]) < 0.4
    assert np.linalg.norm(nac.theta[2:] - targets[1]) < 0.4


def test_nac_resumes_to_the_same_run():
    def run(n, nac):
        for _ in range(n):
            theta = nac.ask()
            nac.tell(theta, -np.sum(theta**2))
        return nac

    whole = run(37, EpisodicNAC(np.ones(3), 0.5, batch=8, rng=np.random.default_rng(5)))
    first = run(20, EpisodicNAC(np.ones(3), 0.5, batch=8, rng=np.random.default_rng(5)))
    resumed = EpisodicNAC(np.ones(3), 0.5, batch=8, rng=np.random.default_rng(99))
    resumed.restore(first.state())
    run(17, resumed)
    assert np.array_equal(whole.theta, resumed.theta)


def test_credit_by_contribution_splits_the_trial_return_by_shares():
    returned = {"hit": True, "returned": True, "landing_xy": [0.0, 0.685], "target_xy": [0.0, 0.685],
                "racket_speed_error": 0.0, "torque_saturation": 0.0, "strike_shares": [0.25, 0.75, 0.0]}
    missed = {"hit": False, "returned": False, "landing_xy": None, "target_xy": [0.0, 0.685],
              "torque_saturation": 0.0, "strike_shares": [0.0, 0.0, 1.0]}
    no_stroke = {**missed, "strike_shares": None}
    assert trial_return(returned) == pytest.approx(1.0)   # hit, returned, on the target
    c = credits([returned, missed, no_stroke], 3)
    assert np.allclose(c, [0.25 / 3, 0.75 / 3, 0.0])
