"""The hitting planner: outgoing velocity by shooting with drag and spin, the inverse mirror law, net, fallback."""

import numpy as np
import pytest

from wam_tt import ballistics
from wam_tt.config import Config
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.strategy.hitting import HittingParams, HittingPlanner, net_clearance, outgoing_velocity
from wam_tt.world.launcher import Launcher


@pytest.fixture(scope="module")
def planner():
    cfg = Config()
    model = RobotModel.from_config(cfg.robot, cfg.racket)
    ik = RacketIK(model, preferred=np.array(cfg.robot.rest_posture))
    hp = HittingPlanner(HittingParams.from_config(cfg.strategy), ballistics.from_config(cfg), ik,
                        cfg.table.net_height, racket_half_thickness=cfg.racket.thickness / 2)
    return cfg, ballistics.from_config(cfg), hp, model


def test_vacuum_shot_equals_the_parabola():
    model = ballistics.BallModel(drag_k=0.0, magnus=0.0)
    start = np.array([0.2, -2.0, 1.0])
    v = outgoing_velocity(start, np.array([0.0, 0.685]), 0.8, np.zeros(3), model)
    g, t = model.gravity, 0.8
    expected = np.array([(0 - 0.2) / t, (0.685 + 2.0) / t, (model.contact_height - 1.0 + 0.5 * g * t * t) / t])
    assert np.allclose(v, expected, atol=1e-5)


def test_shot_with_drag_and_topspin_lands_on_target():
    model = ballistics.BallModel()
    start, spin = np.array([0.3, -2.0, 1.0]), np.array([60.0, 0.0, 0.0])
    v = outgoing_velocity(start, np.array([-0.2, 0.9]), 0.7, spin, model)
    trajectory = ballistics.propagate(start, v, spin, 1.0, model, dt=1e-3)
    land = trajectory.bounces[0]
    assert np.allclose(land.position[:2], [-0.2, 0.9], atol=2e-3) and abs(land.time - 0.7) < 2e-3


def test_plans_for_launcher_balls_send_them_to_the_target(planner):
    cfg, model, hp, robot = planner
    launcher, planned = Launcher(cfg.launcher), 0
    for seed in range(30):
        s = launcher.sample(seed)
        c = ballistics.plane_crossing(s.pos, s.vel, s.spin, model, plane_y=cfg.strategy.plane_y)
        if c is None or c.n_bounces != 1:
            continue
        hp.reset()
        plan = hp.plan(0.0, c.time, c.position, c.velocity, c.spin, np.array(cfg.robot.rest_posture))
        if plan is None:
            continue
        planned += 1
        # the mirror law with this racket state gives the planned outgoing velocity ...
        out = ballistics.racket_rebound(c.velocity, plan.racket_vel, plan.normal, model.racket_cor)
        assert np.allclose(out, plan.ball_vel_out, atol=1e-9)
        # ... which clears the net and lands on the target
        assert net_clearance(c.position, out, c.spin, model, cfg.table.net_height) >= cfg.strategy.net_clearance
        land = ballistics.propagate(c.position, out, c.spin, 1.5, model, dt=1e-3).bounces[0]
        assert np.linalg.norm(np.array(land.position[:2]) - plan.target) < 5e-3
        # the joint goal puts the racket face on the ball (the centre a ball radius and half the blade's
        # thickness behind it) with the planned normal and velocity
        pos, rot = robot.racket_pose(plan.q)
        face_offset = cfg.ball.radius + cfg.racket.thickness / 2
        assert np.linalg.norm(pos - (c.position - face_offset * plan.normal)) < 1e-3
        assert abs(abs(rot[:, 2] @ plan.normal) - 1) < 1e-4
        v, _ = robot.racket_velocity(plan.q, plan.qd)
        assert np.allclose(v, plan.racket_vel, atol=2e-2)
    assert planned >= 25


def test_no_plan_when_too_late_or_unreachable(planner):
    cfg, _, hp, _ = planner
    rest = np.array(cfg.robot.rest_posture)
    hp.reset()
    too_late = 0.9 * cfg.strategy.min_time_to_hit
    assert hp.plan(0.0, too_late, np.array([0.2, -2.0, 1.0]), np.array([0, -4.0, 1.0]), np.zeros(3), rest) is None
    hp.reset()
    assert hp.plan(0.0, 0.5, np.array([1.8, -2.0, 1.0]), np.array([0, -4.0, 1.0]), np.zeros(3), rest) is None


def test_points_outside_the_reach_sphere_skip_the_ik(planner):
    """A point the racket cannot reach from any posture is out of reach without an IK search (which would spend
    its every iteration on it); one inside the sphere is still searched."""
    cfg, _, hp, model = planner
    rest = np.array(cfg.robot.rest_posture)
    calls = []
    solve = hp.ik.solve
    hp.ik.solve = lambda *a, **k: calls.append(a) or solve(*a, **k)
    try:
        direction = np.array([0.6, -0.3, -0.2]) / np.linalg.norm([0.6, -0.3, -0.2])
        far = model.reach_centre + (model.reach_radius + hp.contact_offset + 0.01) * direction
        hp.reset()
        assert hp.attempt(0.0, 0.5, far, np.array([0, -4.0, 1.0]), np.zeros(3), rest) == (None, "reach")
        assert calls == []
        hp.reset()
        near = model.reach_centre + 0.8 * model.reach_radius * direction
        hp.attempt(0.0, 0.5, near, np.array([0, -4.0, 1.0]), np.zeros(3), rest)
        assert len(calls) == 1
    finally:
        del hp.ik.solve
