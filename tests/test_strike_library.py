"""The strike library: demonstrations that record their ball, a mixed stroke that meets its plan, a chosen
hitting point that is legal and better placed than the fixed plane, the configuration's checks."""

import dataclasses
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from wam_tt import ballistics, config, episode
from wam_tt.config import Config
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.strategy.hitting import HittingParams, HittingPlanner
from wam_tt.strategy.library import Strike
from wam_tt.strategy.supervisor import Supervisor, SupervisorParams
from wam_tt.strategy.table_clearance import TableClearance

DT = 0.002
IDEAL = CONFIGS_DIR / "ideal.toml"


@pytest.fixture(scope="module")
def library():
    cfg = Config()
    return cfg, episode.strike_library(cfg)


def test_every_strike_records_its_ball_and_starts_from_rest(library):
    cfg, demos = library
    assert len(demos) >= 4
    rest = np.array(cfg.robot.rest_posture)
    table = cfg.table
    for d in demos:
        assert d.hit_ball_vel is not None and d.hit_after_bounce is not None
        assert d.hit_ball_vel[1] < 0 and d.hit_after_bounce > 0.05   # coming at the robot, after its bounce
        assert d.hit_racket_pos[2] - table.height >= 0.1 + cfg.ball.radius   # above the table
        strike = d.segment("strike")
        assert np.allclose(d.q[strike.start], rest, atol=1e-9)
        assert np.abs(d.qd).max() <= 10.0 and np.abs(d.qdd).max() <= 200.0     # MPI limits


def test_each_imitation_is_its_own_primitive_and_the_fresh_one(library):
    """A process imitates each demonstration once (`Strike.imitate` keeps it): every strike made from it gets a
    primitive of its own, stepping one leaves the next strike's untouched, and each steps as a primitive imitated
    afresh does."""
    from wam_tt.primitives.dmp import DMP

    _, demos = library
    demo, n = demos[1], SupervisorParams.n_weights
    first, second = Strike.imitate("a", demo, n), Strike.imitate("b", demo, n)
    assert first.primitive is not second.primitive
    strike = demo.segment("strike")
    fresh = DMP(demo.q.shape[1], formulation="kober2010_safe", n_weights=n, amplitude="unit")
    fresh.imitate(demo.t[strike] - demo.t[strike.start], demo.q[strike], demo.qd[strike], demo.qdd[strike])
    for _ in range(50):
        first.primitive.step(DT)
    third = Strike.imitate("c", demo, n)
    for _ in range(50):
        got, want = third.primitive.step(DT), fresh.step(DT)
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(second.primitive.weights, fresh.weights)
    assert second.primitive.time == 0.0
    learned = Strike.imitate("d", demo, n, weights=fresh.weights * 1.5)
    np.testing.assert_array_equal(learned.primitive.weights, fresh.weights * 1.5)
    np.testing.assert_array_equal(Strike.imitate("e", demo, n).primitive.weights, fresh.weights)


def test_a_mixed_stroke_meets_the_plan_as_each_strike_does(library):
    cfg, demos = library
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    rest = np.array(cfg.robot.rest_posture)
    first, second = demos[0], demos[6]   # the forehand and the high ball: two different strokes
    ik = RacketIK(robot, preferred=first.q[first.hit_index], preferred_velocity=first.qd[first.hit_index])
    planner = HittingPlanner(HittingParams.from_config(cfg.strategy), ballistics.from_config(cfg), ik,
                             cfg.table.net_height, racket_half_thickness=cfg.racket.thickness / 2)
    plan = planner.plan(0.0, 1.0, np.array([0.1, -1.45, 1.05]), np.array([0.05, -2.5, 1.0]), np.zeros(3), rest)
    assert plan is not None
    strikes = [Strike.imitate(f"s{i}", d, SupervisorParams.n_weights) for i, d in enumerate((first, second))]
    hit_states = []
    for weights in ([1.0, 0.0], [0.0, 1.0], [0.5, 0.5]):
        sup = Supervisor(strikes, (ik.lo, ik.hi), rest, DT, SupervisorParams.from_config(cfg.strategy))
        mixed = dataclasses.replace(plan, weights=np.array(weights))
        trace, t = [], 0.0
        while t < 1.3:
            q, qd, qdd = sup.desired(t, None, None, mixed if t >= 0.1 else None)
            trace.append((t, q.copy(), qd.copy(), qdd.copy()))
            t = round(t + DT, 9)
        _, q_hit, qd_hit, _ = min(trace, key=lambda row: abs(row[0] - plan.time))
        assert np.allclose(q_hit, plan.q, atol=3e-3) and np.allclose(qd_hit, plan.qd, atol=0.06)
        q = np.array([row[1] for row in trace])
        qd = np.array([row[2] for row in trace])
        assert np.abs(np.diff(q, axis=0)).max() < 10.0 * DT and np.abs(np.diff(qd, axis=0)).max() < 200.0 * DT
        hit_states.append(np.array([row[1] for row in trace if 0.5 < row[0] < 0.9]))
        assert sup.mix == [(i, w) for i, w in enumerate(weights) if w > 0]
    # the mixed stroke is the mean of the two strokes on the way, not one of them
    assert np.allclose(hit_states[2], 0.5 * (hit_states[0] + hit_states[1]), atol=1e-9)
    assert np.abs(hit_states[0] - hit_states[1]).max() > 0.05


def _short_ball_trials(files, seeds):
    cfg = config.load([*files, IDEAL], ["launcher.velocity_min=[-0.3,-4.2,3.0]",
                                         "launcher.velocity_max=[0.3,-3.8,3.4]"])
    return [episode.run_trial(cfg, "launcher", s)[0] for s in seeds], cfg


def test_the_chosen_point_returns_short_balls_the_fixed_plane_cannot():
    """Short balls (3.8-4.2 m/s) bounce mid-table and drop below the table's height before the MPI setup's plane
    behind it (configs/mpi_plane.toml: measured, 16 % returned over 200). The robot of default.toml chooses the
    point along the flight: it hits them over the table, past their bounce and above the table."""
    seeds = range(6)
    plane, _ = _short_ball_trials([CONFIGS_DIR / "mpi_plane.toml"], seeds)
    chosen, cfg = _short_ball_trials([], seeds)
    assert sum(r.returned for r in chosen) >= 5
    assert sum(r.returned for r in chosen) >= sum(r.returned for r in plane) + 3
    for r in chosen:
        if r.extra["hit_point"] is not None:
            _, y, z = r.extra["hit_point"]
            assert z - cfg.table.height >= cfg.strategy.min_hit_height - 1e-9
            assert y > -cfg.table.length / 2 - 0.1   # at or over the table's end: behind it they drop too low


def test_a_serve_mispredicted_before_its_bounce_is_chosen_again_during_the_strike():
    """Four real serves (on their table) that a serve's short flight makes the robot strike at once, from
    predictions made before the bounce; each then did not pass the chosen point legally, and with the point kept
    for the strike they were missed, the racket aimed 11-44 cm from where the ball was (measured). Chosen again
    during the strike, the racket meets each where the ball really is (the truth at the hit, within 3 cm). (Two
    of them have been hittable at their first point since the IK's candidates start from the kept plan's
    posture: then the point is kept, and met as well.)"""
    cfg = config.load(CONFIGS_DIR / "real_table.toml")
    results = [episode.run_trial(cfg, "replay", seed)[0]
               for seed in (393993162160420442, 8142604097345658565, 2819294243869843898, 7782202735427560156)]
    assert sum(r.extra["strike_rechoices"] >= 1 for r in results) >= 2
    assert all(r.prediction_error_m < 0.03 for r in results)
    assert sum(r.returned for r in results) >= 3


def test_a_choice_to_wait_holds_for_the_replan_period_and_no_point_is_tried_again_at_once(monkeypatch):
    """A fresh track's choice that found a feasible point but waits for a surer prediction is not made again
    before `strategy.replan_period` (planning every candidate at each frame while waiting had cost 30 % of a
    launcher trial's CPU); a choice that found no feasible point is tried again at the next frame, where a ball
    at the edge of the reach may be feasible for a frame or two."""
    from wam_tt.strategy import brain

    calls = []
    choose, plan_for = brain.Brain._choose, brain.Brain._plan_for

    def counted_plan_for(self, *args):
        plan = plan_for(self, *args)
        calls[-1][2] += 1
        calls[-1][3] += plan is not None
        return plan

    def logged_choose(self, t, q):
        calls.append([t, None, 0, 0])
        calls[-1][1] = choose(self, t, q)
        return calls[-1][1]

    monkeypatch.setattr(brain.Brain, "_choose", logged_choose)
    monkeypatch.setattr(brain.Brain, "_plan_for", counted_plan_for)
    cfg = config.load(CONFIGS_DIR / "real_balls.toml")
    period = cfg.strategy.replan_period
    after_wait, after_none = [], []
    for seed in range(3):
        calls.clear()
        episode.run_trial(cfg, "launcher", seed)
        for (t, plan, tried, feasible), (t_next, *_) in itertools.pairwise(calls):
            if plan is None and feasible:
                after_wait.append(t_next - t)
            elif plan is None and tried:
                after_none.append(t_next - t)
    assert after_wait and after_none
    assert min(after_wait) >= period - 1e-9
    assert min(after_none) < period / 2


def test_the_blades_clearance_is_its_lowest_rim_point_over_the_table():
    """`TableClearance.clearance` against the blade drawn as points: its rim (radius) at both faces (thickness), in the
    racket frame of each posture, the lowest over the table less the table's height."""
    cfg = config.Config()
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    table = TableClearance(robot, cfg.table, cfg.racket)
    rng = np.random.default_rng(3)
    rest = np.array(cfg.robot.rest_posture)
    postures = rest + rng.uniform(-0.8, 0.8, size=(40, rest.size))
    angles = np.linspace(0.0, 2.0 * np.pi, 3601)
    rim = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1) * cfg.racket.radius
    faces = [rim + [0.0, 0.0, side * cfg.racket.thickness / 2] for side in (-1.0, 1.0)]
    centre, rotation = robot.racket_pose(postures)
    lowest, over = [], []
    for c, rot in zip(centre, rotation):
        points = np.concatenate([c + f @ rot.T for f in faces])
        lowest.append(points[:, 2].min())
        over.append(abs(c[0]) < cfg.table.width / 2 + cfg.racket.radius and
                    abs(c[1]) < cfg.table.length / 2 + cfg.racket.radius)
    assert any(over) and not all(over)
    expected = min(z for z, o in zip(lowest, over) if o) - cfg.table.height
    assert table.clearance(postures) == pytest.approx(expected, abs=1e-6)
    assert table.clearance(postures[~np.array(over)]) == np.inf


#: real serves (on their table) whose strike, moved onto a hitting point over the table, swept the racket into the
#: table's top before the hit and sent the ball out (the arm, held back by the table, met it late), measured on the
#: simulator's contacts; with the strike's racket path costed against the table, each is met clear of it
SERVES_INTO_THE_TABLE = (1412326431788319655, 2166971069779467371, 3760100592943725384, 7104230133245689087)


def test_a_strike_through_the_table_is_not_chosen(racket_table_contacts):
    """The simulator's contacts of the racket with the table, before the hit: none, and each serve returned."""
    cfg = config.load(CONFIGS_DIR / "real_table.toml")
    contacts = racket_table_contacts
    for seed in SERVES_INTO_THE_TABLE:
        contacts.clear()
        result, _ = episode.run_trial(cfg, "replay", seed)
        assert result.hit and not any(t < result.hit_time_s for t in contacts), (seed, contacts[:1])
        assert result.returned


@pytest.mark.parametrize("overrides, message", [
    (["strategy.hitting_region=[-0.6,-2.3]"], "strategy.hitting_region"),
    (["strategy.selection='best'"], "strategy.selection"),
])
def test_bad_strategy_keys_fail_in_one_line(overrides, message):
    args = [sys.executable, "-m", "wam_tt", "trial", "--json"] + [a for o in overrides for a in ("--set", o)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_learn_gating_needs_a_library_and_writes_its_comparison(tmp_path):
    one = subprocess.run([sys.executable, "-m", "wam_tt", "learn", "--gating", "--out", str(tmp_path / "a"),
                          "--set", "strategy.library=[]"], capture_output=True, text=True, timeout=120, check=False)
    assert one.returncode == 2 and "at least 2 are needed" in one.stderr
    out = tmp_path / "g"
    run = subprocess.run([sys.executable, "-m", "wam_tt", "learn", "--gating", "--out", str(out), "--rollouts", "4",
                          "--batch", "2", "--trials-per-rollout", "1", "--heldout", "2", "--workers", "1",
                          "--config", str(IDEAL)], capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("heldout_return_rate_before", "heldout_return_rate_after", "heldout_return_rate_nearest",
                "heldout_returned_only_learned_not_nearest"):
        assert key in summary
    rows = [json.loads(line) for line in (out / "rollouts.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and all(len(r["credits"]) == len(Config().strategy.library) for r in rows)
    # the credits split each rollout's return by the strikes' shares: together they are the return
    assert all(sum(r["credits"]) == pytest.approx(r["return"]) or r["returned"] == 0 for r in rows)
    resumed = subprocess.run([sys.executable, "-m", "wam_tt", "learn", "--gating", "--out", str(out), "--rollouts",
                              "4", "--batch", "2", "--trials-per-rollout", "1", "--heldout", "2", "--workers", "1",
                              "--config", str(IDEAL), "--resume"], capture_output=True, text=True, timeout=600, check=False)
    assert resumed.returncode == 0, resumed.stderr
    assert (out / "gating.npz").exists()
