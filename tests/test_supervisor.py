"""The stages and the hitting primitive on the arm, driven by hand-made plans (no simulator)."""

import dataclasses

import numpy as np
import pytest

from wam_tt import ballistics
from wam_tt.config import Config
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.strategy import demonstration
from wam_tt.strategy.hitting import HittingParams, HittingPlanner
from wam_tt.strategy.library import Strike
from wam_tt.strategy.supervisor import STAGES, Supervisor, SupervisorParams

DT = 0.002


@pytest.fixture(scope="module")
def parts():
    cfg = Config()
    demo = demonstration.load(PACKAGE_DIR / cfg.strategy.demonstration)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    ik = RacketIK(robot, preferred=demo.q[demo.hit_index], preferred_velocity=demo.qd[demo.hit_index])
    planner = HittingPlanner(HittingParams.from_config(cfg.strategy), ballistics.from_config(cfg), ik,
                             cfg.table.net_height, racket_half_thickness=cfg.racket.thickness / 2)
    rest = np.array(cfg.robot.rest_posture)
    return cfg, demo, robot, planner, rest


def _plan(planner, rest, hit_time, ball_pos, ball_vel):
    planner.reset()
    plan = planner.plan(0.0, hit_time, np.asarray(ball_pos, float), np.asarray(ball_vel, float), np.zeros(3), rest)
    assert plan is not None
    return plan


def _run(supervisor, plans, until):
    """plans: list of (time from which it is offered, plan)."""
    out, t = [], 0.0
    while t < until:
        offered = [p for t0, p in plans if t >= t0]
        q, qd, qdd = supervisor.desired(t, None, None, offered[-1] if offered else None)
        out.append((t, supervisor.stage, q.copy(), qd.copy(), qdd.copy()))
        t = round(t + DT, 9)
    return out


def _supervisor(cfg, demo, planner, rest, demos=None):
    strikes = [Strike.imitate(f"strike {i}", d, SupervisorParams.n_weights) for i, d in enumerate(demos or [demo])]
    return Supervisor(strikes, (planner.ik.lo, planner.ik.hi), rest, DT, SupervisorParams.from_config(cfg.strategy))


def test_stages_in_order_and_the_primitive_reaches_the_plan(parts):
    cfg, demo, robot, planner, rest = parts
    plan = _plan(planner, rest, 1.3, [0.1, -1.45, 1.05], [0.05, -2.5, 1.0])
    sup = _supervisor(cfg, demo, planner, rest)
    trace = _run(sup, [(0.2, plan)], 3.3)
    names = [s.name for s in sup.log.stages]
    assert names == ["await", "swing_back", "strike", "follow_through", "return", "await"]
    assert set(names) == set(STAGES)
    # at the hitting time the desired state is the joint hitting posture and velocity
    _t, _, q, qd, _ = min(trace, key=lambda row: abs(row[0] - plan.time))
    assert np.allclose(q, plan.q, atol=2e-3) and np.allclose(qd, plan.qd, atol=0.05)
    # so the racket is on the predicted ball with the planned velocity
    pos, _ = robot.racket_pose(q)
    v, _ = robot.racket_velocity(q, qd)
    face = plan.ball_pos - planner.contact_offset * plan.normal
    assert np.linalg.norm(pos - face) < 5e-3 and np.linalg.norm(v - plan.racket_vel) < 0.1
    # back at rest at the end, within the MPI limits throughout
    assert np.allclose(trace[-1][2], rest) and np.allclose(trace[-1][3], 0.0)
    assert max(np.abs(row[3]).max() for row in trace) <= 10.0
    assert max(np.abs(row[4]).max() for row in trace) <= 200.0


def test_retargeting_mid_strike_keeps_position_and_velocity_continuous(parts):
    cfg, demo, robot, planner, rest = parts
    first = _plan(planner, rest, 1.3, [0.1, -1.45, 1.05], [0.05, -2.5, 1.0])
    second = _plan(planner, rest, 1.31, [0.15, -1.45, 1.03], [0.07, -2.55, 0.95])
    sup = _supervisor(cfg, demo, planner, rest)
    trace = _run(sup, [(0.2, first), (0.95, second)], 1.6)
    q = np.array([row[2] for row in trace])
    qd = np.array([row[3] for row in trace])
    # steps of the desired position and velocity stay those of a smooth motion (|q̇| dt, |q̈| dt)
    assert np.abs(np.diff(q, axis=0)).max() < 10.0 * DT
    assert np.abs(np.diff(qd, axis=0)).max() < 200.0 * DT
    # the new hitting time and posture are met: the racket is on the new ball point with the new velocity
    _, _, q_hit, qd_hit, _ = min(trace, key=lambda row: abs(row[0] - second.time))
    pos, _ = robot.racket_pose(q_hit)
    v, _ = robot.racket_velocity(q_hit, qd_hit)
    face = second.ball_pos - planner.contact_offset * second.normal
    assert np.linalg.norm(pos - face) < 0.01 and np.linalg.norm(v - second.racket_vel) < 0.15


def test_no_strike_without_time(parts):
    cfg, demo, _robot, planner, rest = parts
    plan = _plan(planner, rest, 1.0, [0.1, -1.45, 1.05], [0.05, -2.5, 1.0])
    late = dataclasses.replace(plan, time=0.1)   # offered when the hit is due in 0.1 s
    sup = _supervisor(cfg, demo, planner, rest)
    trace = _run(sup, [(0.0, late)], 0.3)
    assert {row[1] for row in trace} == {"await"}
    assert all(np.allclose(row[2], rest) for row in trace)


def test_a_strike_from_rest_reaches_the_plan_smoothly_and_is_costed_as_made(parts):
    """With no time to swing back the supervisor strikes at once from rest: the stroke starts at rest, fades the
    offset from its demonstrated start out smoothly, arrives at the plan's hitting state at the hit, and the
    hitting cost's feasibility check sees that stroke's peaks."""
    from wam_tt.strategy.hitting_point import HitCost
    from wam_tt.strategy.table_clearance import TableClearance

    cfg, demo, robot, planner, rest = parts
    hit_time = cfg.strategy.strike_time + cfg.strategy.min_swing_back_time - 0.05   # too soon to swing back
    plan = _plan(planner, rest, hit_time, [0.3, -1.4, 1.1], [0.2, -3.0, 1.2])
    sup = _supervisor(cfg, demo, planner, rest)
    trace = _run(sup, [(0.0, plan)], hit_time + DT / 2)
    assert [s.name for s in sup.log.stages][:2] == ["await", "strike"]
    strike = [row for row in trace if row[1] == "strike"]
    assert np.allclose(strike[0][2], rest, atol=1e-3) and np.allclose(strike[0][3], 0.0, atol=0.05)
    _t, _, q, qd, _ = min(trace, key=lambda row: abs(row[0] - plan.time))
    assert np.allclose(q, plan.q, atol=2e-3) and np.allclose(qd, plan.qd, atol=0.05)
    velocity = np.array([row[3] for row in strike])
    assert np.abs(np.diff(velocity, axis=0)).max() / DT <= cfg.strategy.max_swing_accel
    peak_speed = np.abs(velocity).max()
    peak_accel = max(np.abs(row[4]).max() for row in strike)
    cost = HitCost(cfg.strategy, robot, _supervisor(cfg, demo, planner, rest),
                   TableClearance(robot, cfg.table, cfg.racket))
    speed, accel, _ = cost.swing(plan, 0.0, rest, sup.offset_start(plan, clip=False)[0])
    assert speed == pytest.approx(peak_speed, rel=0.05) and accel == pytest.approx(peak_accel, rel=0.1)


def test_a_reference_is_bent_smoothly_onto_the_soft_range_before_its_edge(parts):
    """A reference that runs past a joint's soft range at 10-11 rad/s: with an approach band it is the unbent one
    until it comes within the band, here the distance it stops in at the arm's acceleration limit
    (v² / (2 max_swing_accel), wider than the configured band), never reaches the edge, slows to a stop at it no
    harder than about that limit, and its velocity and acceleration are the derivatives of its position (finite
    differences, also where the unbent one slows down inside the band); without a band it is held at the edge."""
    cfg, demo, _robot, planner, rest = parts
    strikes = [Strike.imitate("strike 0", demo, SupervisorParams.n_weights)]
    band = 0.1
    limit = cfg.strategy.max_swing_accel
    lo, hi = planner.ik.lo, planner.ik.hi
    bent = Supervisor(strikes, (lo, hi), rest, DT, SupervisorParams.from_config(cfg.strategy), approach=band)
    held = Supervisor(strikes, (lo, hi), rest, DT, SupervisorParams.from_config(cfg.strategy))
    h = 1e-5
    times = np.arange(0.0, 0.2, h)
    joint = 3
    # joint 4 passes its upper edge at t = 0.1 s, 10 rad/s, slowing at 50 rad/s², and joint 1 its lower edge
    path = np.zeros((times.size, rest.size)) + 0.5 * (lo + hi)
    path[:, joint] = hi[joint] + 10.0 * (times - 0.1) - 25.0 * (times - 0.1) ** 2
    path[:, 0] = lo[0] - 10.0 * (times - 0.1)
    velocity = np.zeros_like(path)
    velocity[:, joint] = 10.0 - 50.0 * (times - 0.1)
    velocity[:, 0] = -10.0
    accel = np.zeros_like(path)
    accel[:, joint] = -50.0
    q, qd, qdd = (np.array(x) for x in zip(*(bent._within_limits(*row) for row in zip(path, velocity, accel))))
    assert np.all(q <= hi) and np.all(q >= lo)
    stop = np.maximum(band, velocity**2 / (2.0 * limit))
    for j, room in ((0, path[:, 0] - lo[0]), (joint, hi[joint] - path[:, joint])):
        entered = int(np.argmax(room < stop[:, j]))
        assert room[entered] > band + 0.1   # the wider band: 0.25-0.32 rad
        assert np.array_equal(q[:entered, j], path[:entered, j]) and np.array_equal(qd[:entered, j],
                                                                                   velocity[:entered, j])
        assert np.allclose(np.gradient(q[:, j], h), qd[:, j], atol=1e-3)
        assert np.allclose(np.gradient(qd[:, j], h)[2:-2], qdd[2:-2, j], rtol=1e-3, atol=0.5)
        assert np.abs(np.gradient(np.gradient(q[:, j], h), h)[2:-2]).max() <= 2.0 * limit
        assert abs(qd[-1, j]) < 0.05 * 10.0    # 0.1 s past the edge: nearly stopped, short of it
    assert np.array_equal(q[:, 1], path[:, 1])
    hq, hqd, _ = held._within_limits(path[-1], velocity[-1], accel[-1])
    assert hq[joint] == hi[joint] and hqd[joint] == 0.0 and hq[0] == lo[0]


def test_the_approach_bands_are_the_same_compiled_or_not(python_then_compiled):
    """`Supervisor._within_limits`'s band kernel as Python (numpy) and compiled, over references near and
    inside the bands of both edges, fast and slow, a band held while bent."""
    from wam_tt.strategy.supervisor import _approach_bands

    rng = np.random.default_rng(11)
    lo, hi = np.full(7, -1.5), np.full(7, 1.5)
    cases = [(rng.uniform(-1.6, 1.6, 7), rng.normal(0.0, 6.0, 7), rng.random(7) < 0.3, rng.uniform(0.02, 0.2, 7),
              rng.random(7) < 0.3, rng.uniform(0.02, 0.2, 7)) for _ in range(300)]

    def bands():
        return [_approach_bands(q, qd, bu, wu, bd, wd, 0.02, 0.5 / 200.0, lo, hi) for q, qd, bu, wu, bd, wd in cases]

    python, compiled_form = python_then_compiled(bands)
    assert any(out[-1] for out in python) and not all(out[-1] for out in python)
    for a, b in zip(python, compiled_form):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
