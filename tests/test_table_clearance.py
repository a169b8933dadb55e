"""The lift that keeps a strike's blade over the table (strategy.table_clearance), against ground truth: finite
differences for the bumps and the height's gradient, the blade drawn as points (tests/test_strike_library), and
the simulator's own contacts of the racket with the table in whole trials."""

import numpy as np
import pytest
from test_supervisor import _run

from wam_tt import config, episode
from wam_tt.config import Config
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.robot.model import RobotModel
from wam_tt.strategy.table_clearance import GONE_BEFORE_HIT, MIN_FALL, Lift, TableClearance

DT = 1e-4
LIMITS = (np.full(7, -np.inf), np.full(7, np.inf))


def _derivative(values: np.ndarray) -> np.ndarray:
    return np.gradient(values, DT, axis=0)


def test_a_lift_is_smooth_starts_and_ends_at_rest_and_peaks_as_asked():
    """Two bumps: nothing (offset, velocity, acceleration) at t0 and from the end on, the asked amplitude at a
    lone bump's peak, and velocity and acceleration the offset's derivatives (finite differences) throughout,
    across each peak too."""
    lift = Lift(t0=0.3)
    lift.add(0.15, 0.4, [0.2, -0.1, 0.0])
    lift.add(0.3, 0.4, [0.0, 0.05, 0.1])
    times = 0.3 + np.arange(0.0, 0.5, DT)
    q, qd, qdd = lift.sample(times)
    for value in (q, qd, qdd):
        assert np.allclose(value[0], 0.0, atol=1e-9)
        assert np.allclose(value[times >= 0.7 - 1e-12], 0.0, atol=1e-9)
    inner = slice(2, -2)
    assert np.allclose(_derivative(q)[inner], qd[inner], atol=2e-3 * np.abs(qd).max())
    assert np.allclose(_derivative(qd)[inner], qdd[inner], atol=2e-2 * np.abs(qdd).max())
    lone = Lift(t0=0.0)
    lone.add(0.15, 0.4, [0.2, -0.1, 0.0])
    at_peak = lone(0.15)
    assert np.allclose(at_peak[0], [0.2, -0.1, 0.0]) and np.allclose(at_peak[1], 0.0, atol=1e-12)
    assert not Lift() and lone


@pytest.fixture(scope="module")
def table():
    cfg = Config()
    return TableClearance(RobotModel.from_config(cfg.robot, cfg.racket), cfg.table, cfg.racket), cfg


def test_the_height_gradient_is_the_heights_derivative(table):
    """`height_gradient` against central differences of `heights`, at postures whose blade is over the table."""
    clearance, cfg = table
    rng = np.random.default_rng(5)
    rest = np.array(cfg.robot.rest_posture)
    checked = 0
    for q in rest + rng.uniform(-0.7, 0.7, size=(60, rest.size)):
        if not np.isfinite(clearance.heights(q)[0]):
            continue
        eps = 1e-6
        numeric = np.array([(clearance.heights(q + eps * e)[0] - clearance.heights(q - eps * e)[0]) / (2 * eps)
                            for e in np.eye(rest.size)])
        if not np.all(np.isfinite(numeric)):
            continue   # at the table's edge: over it on one side only
        assert np.allclose(clearance.height_gradient(q), numeric, atol=1e-5)
        checked += 1
    assert checked >= 10


def test_a_stroke_into_the_table_is_lifted_clear_and_keeps_its_end(table):
    """A straight joint-space stroke whose blade passes 10 cm into the table: lifted, every posture up to where
    the lift must be gone is at least the asked clearance over the top (the lifted postures' own heights), the
    stroke's last posture is untouched, and a stroke that is clear is not lifted at all."""
    clearance, cfg = table
    robot = clearance.robot
    rest = np.array(cfg.robot.rest_posture)
    # a racket posture over the table's end, then one that puts it 10 cm lower: a stroke through the two
    low = rest.copy()
    for _ in range(200):
        h = clearance.heights(low)[0]
        if np.isfinite(h) and abs(h + 0.10) < 1e-3:
            break
        centre, _ = robot.racket_pose(low)
        if not np.isfinite(h):
            step = np.array([0.0, -1.25, 0.0]) - centre       # toward the table's end, behind the net
        else:
            step = np.array([0.0, 0.0, -0.10 - h])
        low = low + 0.3 * np.linalg.pinv(robot.racket_jacobian(low)[:3]) @ step
    assert abs(clearance.heights(low)[0] + 0.10) < 1e-3
    duration = 0.6
    tau = np.linspace(0.0, duration, 61)
    s = np.sin(np.pi * tau / duration) ** 2           # out to the low posture and back, at rest at both ends
    stroke = rest + s[:, None] * (low - rest)
    assert clearance.clearance(stroke) < -0.09
    end = duration - GONE_BEFORE_HIT
    at_rest = np.zeros_like(stroke)
    lift = clearance.lift(0.0, tau, (stroke, at_rest, at_rest), end, 0.03, LIMITS, 10.0, 200.0)
    assert lift
    lifted = stroke + lift.sample(tau)[0]
    heights = clearance.heights(lifted)
    assert heights[tau <= end].min() >= 0.03 - 2e-3
    assert np.allclose(lifted[-1], stroke[-1]) and np.allclose(lifted[0], stroke[0])
    assert min(lift.ends) - max(lift.peaks) >= MIN_FALL - 1e-9
    clear = rest + s[:, None] * 0.05
    assert clearance.clearance(clear) > 0.03
    assert not clearance.lift(0.0, tau, (clear, 0 * clear, 0 * clear), end, 0.03, LIMITS, 10.0, 200.0)


#: rally balls (configs/real_balls.toml) struck at once from rest for a hit over the table, whose stroke swept the
#: racket into the table's end before the hit when it was not lifted (measured on the simulator's contacts: the
#: desired blade 9 and 14 cm into it; the first ball sent out, the second missed)
RALLY_INTO_THE_TABLE = (643151210108794342, 5154769897726004787)


@pytest.mark.parametrize("seed", RALLY_INTO_THE_TABLE)
def test_a_strike_from_rest_over_the_table_is_lifted_over_its_end(racket_table_contacts, seed):
    """Unlifted (strategy.strike_clearance = 0) the racket strikes the table before the hit; lifted, it does not,
    and the ball is returned: the simulator's contacts of the racket with the table."""
    contacts = racket_table_contacts
    path = CONFIGS_DIR / "real_balls.toml"
    unlifted, _ = episode.run_trial(config.load(path, ["strategy.strike_clearance=0"]), "launcher", seed)
    assert contacts and (unlifted.hit_time_s is None or contacts[0] < unlifted.hit_time_s)
    contacts.clear()
    lifted, _ = episode.run_trial(config.load(path), "launcher", seed)
    assert lifted.hit and not any(t < lifted.hit_time_s for t in contacts), contacts[:1]
    assert lifted.returned


def test_a_posture_in_the_table_is_raised_to_the_clearance_and_a_clear_one_kept(table):
    """`raised`: a posture whose blade is 5 cm into the table comes out with its blade at least the clearance over
    the top (its own heights; by linearised steps, so up to a centimetre or two more), and only as far as the
    limits it is given let it; a clear posture is returned as it is."""
    clearance, cfg = table
    robot = clearance.robot
    q = np.array(cfg.robot.rest_posture)
    for _ in range(200):
        h = clearance.heights(q)[0]
        if np.isfinite(h) and abs(h + 0.05) < 1e-3:
            break
        centre, _ = robot.racket_pose(q)
        step = np.array([0.0, -1.25, 0.0]) - centre if not np.isfinite(h) else np.array([0.0, 0.0, -0.05 - h])
        q = q + 0.3 * np.linalg.pinv(robot.racket_jacobian(q)[:3]) @ step
    assert abs(clearance.heights(q)[0] + 0.05) < 1e-3
    raised = clearance.raised(q, 0.03, LIMITS)
    assert 0.03 - 1e-3 <= clearance.heights(raised)[0] <= 0.05
    tight = (np.minimum(q, raised) - 1e-9, np.maximum(q, q + 0.5 * (raised - q)))
    half = clearance.raised(q, 0.03, tight)
    assert np.all(half <= tight[1] + 1e-9) and clearance.heights(half)[0] < 0.03 - 5e-3
    rest = np.array(cfg.robot.rest_posture)
    assert clearance.raised(rest, 0.03, LIMITS) is rest


def test_a_lifted_strike_from_rest_clears_the_table_and_is_gone_by_the_hit_even_an_earlier_one():
    """A strike from rest (the short-ball demonstration) to a low ball over the table whose blade dips 5 cm into
    the table unlifted: the brain's supervisor lifts it out of the table (its lowest point lies within 0.1 s of
    where the lift must be gone, where a bump can raise it only partly: clear, not by the whole clearance), meets
    the plan's posture at the hit, and when a re-plan brings the hit 0.15 s earlier the lift's clock
    runs faster: gone by that hit too (a lift kept on the first hit's clock would still be up there)."""
    from dataclasses import replace

    from wam_tt import belief
    from wam_tt.package_data import PACKAGE_DIR
    from wam_tt.strategy import demonstration
    from wam_tt.strategy.brain import Brain

    demo = demonstration.load(PACKAGE_DIR / "models/demos/short.npz")
    hit_time, ball, incoming = 0.55, np.array([-0.3, -1.1, 0.88]), np.array([0.0, -4.5, 1.0])

    def brain_and_plan(cfg):
        brain = Brain(belief.of(cfg), demo)
        plan = brain.planner.plan(0.0, hit_time, ball, incoming, np.zeros(3), brain.rest)
        assert plan is not None
        return brain, plan

    unlifted, plan = brain_and_plan(config.load(None, ["strategy.strike_clearance=0"]))
    table = unlifted.supervisor.table
    assert table.clearance(unlifted.hit_cost.stroke(plan, hit_time, from_rest=True).q) < -0.04
    brain, plan = brain_and_plan(Config())
    trace = _run(brain.supervisor, [(0.0, plan)], hit_time + 0.01)
    assert brain.supervisor._lift, "the strike was not lifted"
    postures = np.array([q for t, stage, q, _, _ in trace if stage == "strike" and t <= hit_time - GONE_BEFORE_HIT])
    assert table.clearance(postures) >= -2e-3
    q_hit = min(trace, key=lambda row: abs(row[0] - plan.time))[2]
    assert np.allclose(q_hit, plan.q, atol=5e-3)
    earlier = replace(plan, time=hit_time - 0.15)
    at_hit = []
    for cfg in (config.load(None, ["strategy.strike_clearance=0"]), Config()):
        brain, plan = brain_and_plan(cfg)
        trace = _run(brain.supervisor, [(0.0, plan), (0.2, earlier)], earlier.time + 0.01)
        at_hit.append(min(trace, key=lambda row: abs(row[0] - earlier.time))[2])
    lift = brain.supervisor._lift
    assert lift and np.abs(lift.sample(earlier.time)[0]).max() > 0.01     # on the first hit's clock: not yet gone
    assert np.allclose(at_hit[1], at_hit[0], atol=1e-3)                    # on its own: gone, as unlifted


def test_a_lift_at_one_time_is_its_sample_there():
    """The supervisor's per-step call (plain floats) against `sample` (arrays), before, inside and after the
    bumps."""
    lift = Lift(t0=0.2)
    lift.add(0.12, 0.35, [0.2, -0.1, 0.05])
    lift.add(0.3, 0.35, [0.0, 0.05, 0.1])
    for t in np.linspace(0.0, 0.7, 141):
        for one, many in zip(lift(t), lift.sample(np.array([t]))):
            assert np.allclose(one, many[0], atol=1e-12)


def test_a_bump_is_scaled_to_the_largest_share_the_limits_allow():
    """`_largest_scale` against a brute-force search over c in [0, 1]: the largest c with base + c added inside the
    bounds wherever base is inside (elements already outside do not hold it back)."""
    from wam_tt.strategy.table_clearance import _largest_scale

    rng = np.random.default_rng(11)
    grid = np.linspace(0.0, 1.0, 20001)
    for _ in range(30):
        base = rng.uniform(-1.2, 1.2, size=(8, 3))
        added = rng.uniform(-2.0, 2.0, size=(8, 3))
        inside = np.abs(base) <= 1.0
        ok = [np.all(np.abs(base + c * added)[inside] <= 1.0) for c in grid]
        expected = grid[np.flatnonzero(ok)].max() if ok[0] else 0.0
        assert _largest_scale(base, added, -1.0, 1.0) == pytest.approx(expected, abs=1e-4)
