"""Racket inverse kinematics checked against forward kinematics (the model's own FK is ground truth here,
itself checked against MuJoCo and Barrett's DH table in test_robot_model / test_wam_model)."""

import numpy as np
import pytest

from wam_tt.config import Config
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel


@pytest.fixture(scope="module")
def setup():
    cfg = Config()
    model = RobotModel.from_config(cfg.robot, cfg.racket)
    rest = np.array(cfg.robot.rest_posture)
    return model, RacketIK(model, preferred=rest), rest


def test_reaches_random_targets_in_the_hitting_region(setup):
    model, ik, rest = setup
    rng = np.random.default_rng(1)
    solved = 0
    for _ in range(60):
        target = np.array([rng.uniform(-0.1, 0.6), rng.uniform(-2.25, -1.95), rng.uniform(0.85, 1.25)])
        normal = np.array([rng.uniform(-0.3, 0.3), -1.0, rng.uniform(-0.2, 0.5)])
        normal /= np.linalg.norm(normal)
        result = ik.solve(target, normal, rest)
        if not result.converged:
            continue
        solved += 1
        pos, rot = model.racket_pose(result.q)
        assert np.linalg.norm(pos - target) < 2e-4
        assert abs(abs(rot[:, 2] @ normal) - 1) < 1e-5
        assert np.all(result.q >= model.q_min) and np.all(result.q <= model.q_max)
    assert solved >= 57


def test_redundancy_goes_to_the_preferred_posture(setup):
    model, ik, rest = setup
    pos, rot = model.racket_pose(rest)
    result = ik.solve(pos, rot[:, 2], rest + 0.2)
    assert result.converged
    assert np.linalg.norm(result.q - rest) < 0.05   # the preferred posture itself reaches this target


def test_joint_velocity_produces_the_racket_velocity_without_turning_the_face(setup):
    model, ik, rest = setup
    v = np.array([0.3, 2.0, 0.8])
    for preferred in (np.zeros(7), np.linspace(-1.0, 1.0, 7)):
        ik.preferred_velocity = preferred
        qd = ik.joint_velocity(rest, v)
        lin, ang = model.racket_velocity(rest, qd)
        normal = model.racket_normal(rest)
        assert np.allclose(lin, v, atol=1e-3)
        # the face normal does not turn (n' = w x n = 0); spin about the normal is left free
        assert np.allclose(np.cross(ang, normal), 0.0, atol=1e-3)
    ik.preferred_velocity = np.zeros(7)


def test_spare_joint_velocity_goes_to_the_preferred_one(setup):
    model, ik, rest = setup
    v = np.array([0.3, 2.0, 0.8])
    base = ik.joint_velocity(rest, v)
    ik.preferred_velocity = base + 0.5
    moved = ik.joint_velocity(rest, v)
    ik.preferred_velocity = np.zeros(7)
    # closer to the preference than the minimum-norm answer, same racket motion
    assert np.linalg.norm(moved - (base + 0.5)) < np.linalg.norm(base - (base + 0.5))
    assert np.allclose(model.racket_velocity(rest, moved)[0], v, atol=1e-3)


def test_unreachable_target_is_reported_not_faked(setup):
    _, ik, rest = setup
    result = ik.solve(np.array([0.0, 0.5, 1.0]), np.array([0.0, -1.0, 0.0]), rest)  # over the far half
    assert not result.converged and result.position_error > 0.5


def test_bad_preferred_posture_is_rejected(setup):
    model, _, _ = setup
    with pytest.raises(ValueError, match="preferred"):
        RacketIK(model, preferred=np.zeros(3))
