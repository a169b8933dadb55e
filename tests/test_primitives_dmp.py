"""Discrete primitives against docs/primitives.md: the reference numbers and analytic facts (P1-P4)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wam_tt.primitives import DMP, FORMULATIONS

T, DT = 0.5, 1e-4
Y0, G, GD = 0.2, 1.0, 3.0
NEW_TARGETS = [(1.5, 3.0), (0.5, 5.0), (2.5, -1.0)]
REF_KOBER_YDD0 = [493.0, 1017.0, 2528.0]
REF_SAFE_PEAK = [110.0, 186.0, 502.0]
VELOCITY_FORMS = ("kober2010", "kober2010_safe", "muelling2013")


def quintic(t, duration, start, goal, goal_velocity, start_acceleration=0.0):
    """Quintic with y(0) = start, ẏ(0) = 0, ÿ(0) = start_acceleration, y(T) = goal, ẏ(T) = goal_velocity, ÿ(T) = 0."""
    a2 = start_acceleration / 2.0
    A = np.array([[duration**3, duration**4, duration**5], [3 * duration**2, 4 * duration**3, 5 * duration**4],
                  [6 * duration, 12 * duration**2, 20 * duration**3]])
    rhs = [goal - start - a2 * duration**2, goal_velocity - 2 * a2 * duration, -2 * a2]
    c3, c4, c5 = np.linalg.solve(A, rhs)
    y = start + a2 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    yd = 2 * a2 * t + 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
    ydd = 2 * a2 + 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
    return y[:, None], yd[:, None], ydd[:, None]


@pytest.fixture(scope="module")
def demo():
    t = np.arange(0.0, T + DT / 2, DT)
    return (t, *quintic(t, T, Y0, G, GD))


@pytest.fixture(scope="module")
def imitated(demo):
    t, Y, Yd, Ydd = demo
    return {f: DMP(1, formulation=f, n_weights=30).imitate(t, Y, Yd, Ydd) for f in FORMULATIONS}


def retarget(dmp, goal, goal_velocity):
    dmp.configure(goal=goal, goal_velocity=goal_velocity)
    return dmp


def homogeneous_error_at_T(e0, ed0, alpha_y=25.0):
    """P1: e = g_m - y obeys τ²ë + α τ ė + α β e = 0 without forcing; its closed-form value and rate at T."""
    w = alpha_y / (2 * T)
    decay = math.exp(-w * T)
    e = (e0 * (1 + w * T) + ed0 * T) * decay
    ed = (ed0 * (1 - w * T) - w * w * T * e0) * decay
    return e, ed


# ----------------------------------------------------------------------------------------------- reproduction
@pytest.mark.parametrize("form", FORMULATIONS)
def test_each_formulation_reproduces_its_demonstration(demo, imitated, form):
    t, Y, _, _ = demo
    dmp = imitated[form]
    dmp.configure(goal=G, goal_velocity=GD if form in VELOCITY_FORMS else 0.0)
    y, _, _ = dmp.rollout(t)
    assert np.abs(y - Y).max() <= 5e-5  # reference: reproduced to 5e-5


@pytest.mark.parametrize("form", FORMULATIONS)
def test_rollout_matches_an_independent_integration_of_the_reference_equations(demo, imitated, form):
    t = demo[0]
    dmp = imitated[form]
    gd = 2.0 if form in VELOCITY_FORMS else 0.0
    dmp.configure(goal=1.3, goal_velocity=gd)
    a_s, ay, by = dmp.alpha_s, dmp.alpha_y, dmp.beta_y
    a = 1.0 if form == "pastor2009" else 1.3 - Y0
    w = dmp.weights

    def f(s):
        psi = np.exp(-dmp.widths * (s - dmp.centres) ** 2)
        return s * (psi @ w) / psi.sum()

    def quintic_goal(tt):
        x = min(tt / T, 1.0)
        yp = Y0 + (1.3 - Y0) * (10 * x**3 - 15 * x**4 + 6 * x**5) + gd * T * (-4 * x**3 + 7 * x**4 - 3 * x**5)
        ypd = (1.3 - Y0) * (30 * x**2 - 60 * x**3 + 30 * x**4) / T + gd * (-12 * x**2 + 28 * x**3 - 15 * x**4)
        ypdd = (1.3 - Y0) * (60 * x - 180 * x**2 + 120 * x**3) / T**2 + gd * (-24 * x + 84 * x**2 - 60 * x**3) / T
        return (yp, ypd if tt <= T else 0.0, ypdd)

    def rhs(tt, x):
        y, yd = x
        s = math.exp(-a_s * tt / T)
        if form == "ijspeert2002":
            acc = ay * (by * (1.3 - y) - T * yd) + a * f(s)
        elif form == "pastor2009":
            K, D = ay * by, ay
            acc = K * (1.3 - y) - D * T * yd - K * (1.3 - Y0) * s + K * f(s)
        elif form in ("kober2010", "kober2010_safe"):
            gm = 1.3 - gd * (T - tt)
            c = 1 - s if form == "kober2010_safe" else 1.0
            acc = c * ay * (by * (gm - y) + T * (gd - yd)) + a * f(s)
        else:
            yp, ypd, ypdd = quintic_goal(tt)
            acc = ay * (by * (yp - y) + T * (ypd - yd)) + T * T * ypdd + a * f(s)
        return [yd, acc / T**2]

    tt = t[::50]
    sol = solve_ivp(rhs, (0, T), [Y0, 0.0], t_eval=tt, rtol=1e-11, atol=1e-12, max_step=2e-3)
    y, yd, _ = dmp.rollout(t)
    assert np.abs(sol.y[0] - y[::50, 0]).max() < 1e-7
    assert np.abs(sol.y[1] - yd[::50, 0]).max() < 1e-5


# ------------------------------------------------------------------------------------------------------- P1
@pytest.mark.parametrize("form", ["kober2010", "kober2010_safe"])
@pytest.mark.parametrize("case", range(3))
def test_p1_kober_primitives_reach_new_hitting_targets(demo, imitated, form, case):
    t, _, _, _ = demo
    g, gd = NEW_TARGETS[case]
    y, yd, _ = retarget(imitated[form], g, gd).rollout(t)
    dy, dyd = abs(y[-1, 0] - g), abs(yd[-1, 0] - gd)
    if form == "kober2010_safe":
        assert dy <= 4.4e-4 and dyd <= 7.1e-3  # reference bounds
    else:
        # Exact P1: the new initial error decays homogeneously; the demo's forced response scales with a.
        e_new, ed_new = homogeneous_error_at_T((g - gd * T) - Y0, gd)
        e_demo, ed_demo = homogeneous_error_at_T((G - GD * T) - Y0, GD)
        scale = (g - Y0) / (G - Y0)
        assert dy == pytest.approx(abs(e_new - scale * e_demo), abs=3e-6)
        assert dyd == pytest.approx(abs(ed_new - scale * ed_demo), abs=3e-4)
        if case < 2:
            assert dy <= 1.2e-4 and dyd <= 4.6e-3  # reference bounds


@pytest.mark.parametrize("case", range(3))
def test_p1_kober_initial_acceleration_matches_reference(demo, imitated, case):
    g, gd = NEW_TARGETS[case]
    _, _, ydd = retarget(imitated["kober2010"], g, gd).rollout(demo[0][:10])
    # analytic: the demo has ÿ(0) = ẏ(0) = 0, so a f(1) = -α(β(g_m(0) - y0) + τ ġ) of the demonstration
    af_demo = -25.0 * (6.25 * (G - GD * T - Y0) + T * GD)
    expected = (25.0 * (6.25 * (g - gd * T - Y0) + T * gd) + af_demo * (g - Y0) / (G - Y0)) / T**2
    assert ydd[0, 0] == pytest.approx(expected, rel=3e-3)  # the fit's residual at s = 1
    assert abs(ydd[0, 0]) == pytest.approx(REF_KOBER_YDD0[case], rel=3e-3)


# ------------------------------------------------------------------------------------------------------- P2
def test_p2_acceleration_safe_starts_with_forcing_only_and_cuts_the_peak(demo, imitated):
    t = demo[0]
    for case, (g, gd) in enumerate(NEW_TARGETS):
        _, _, ydd_k = retarget(imitated["kober2010"], g, gd).rollout(t)
        _, _, ydd_s = retarget(imitated["kober2010_safe"], g, gd).rollout(t)
        peak_k, peak_s = np.abs(ydd_k).max(), np.abs(ydd_s).max()
        assert peak_k / peak_s >= 4.4
        assert peak_s == pytest.approx(REF_SAFE_PEAK[case], rel=0.15)


def test_p2_initial_acceleration_is_independent_of_the_target():
    t = np.arange(0.0, T + DT / 2, DT)
    Y, Yd, Ydd = quintic(t, T, Y0, G, GD, start_acceleration=40.0)
    dmp = DMP(1, formulation="kober2010_safe").imitate(t, Y, Yd, Ydd)
    psi = np.exp(-dmp.widths * (1.0 - dmp.centres) ** 2)
    f1 = psi @ dmp.weights / psi.sum()
    for g, gd in NEW_TARGETS + [(G, -4.0)]:
        _, _, ydd = retarget(dmp, g, gd).rollout(t[:3])
        # c(0) = 0: ÿ(0) = a f(1)/τ², whatever ġ and the moving target
        assert ydd[0, 0] == pytest.approx((g - Y0) * f1 / T**2, rel=1e-12)
        # ...which is the demonstration's ÿ(0), rescaled by a, up to the fit at s = 1
        assert ydd[0, 0] == pytest.approx(40.0 * (g - Y0) / (G - Y0), rel=0.03)


@pytest.mark.parametrize("form", FORMULATIONS)
def test_unaltered_dynamics_initial_acceleration_jump_and_its_removal(form):
    dmp = DMP(1, formulation=form)
    dmp.configure(start=0.0, goal=1.0, duration=T)
    y, _, ydd = dmp.rollout(np.linspace(0, 3 * T, 3001))
    jump = 25.0 * 6.25 * 1.0 / T**2  # α β (g - y0) / τ²
    assert ydd[0, 0] == pytest.approx(jump if form in ("ijspeert2002", "kober2010") else 0.0, abs=1e-9)
    assert y[-1, 0] == pytest.approx(1.0, abs=1e-3)


# ------------------------------------------------------------------------------------------- goal = start
def test_pastor_moves_when_goal_equals_start_where_ijspeert_cannot(demo, imitated):
    t = demo[0]
    ij, pa = imitated["ijspeert2002"], imitated["pastor2009"]
    for dmp in (ij, pa):
        dmp.configure(goal=Y0)
    y_ij, _, _ = ij.rollout(t)
    y_pa, _, _ = pa.rollout(t)
    assert np.abs(y_ij - Y0).max() < 1e-12
    assert np.abs(y_pa - Y0).max() > 0.3
    for dmp in (ij, pa):
        dmp.configure(goal=G)


def test_zero_amplitude_demonstration_needs_unit_amplitude():
    t = np.linspace(0, 1, 200)
    Y = (np.sin(np.pi * t) ** 2)[:, None]
    with pytest.raises(ValueError, match="amplitude"):
        DMP(1, formulation="ijspeert2002").imitate(t, Y)
    dmp = DMP(1, formulation="ijspeert2002", amplitude="unit", n_weights=30).imitate(t, Y)
    assert np.abs(dmp.rollout(t)[0] - Y).max() < 2e-3
    assert np.allclose(DMP(1, amplitude=0.5).amplitude, 1.5)


# ------------------------------------------------------------------------------------------------------- P4
@pytest.mark.parametrize("form", FORMULATIONS)
def test_p4_temporal_scaling_reproduces_the_shape_in_time(demo, imitated, form):
    t = demo[0][::10]
    dmp = imitated[form]
    gd = GD if form in VELOCITY_FORMS else 0.0
    dmp.configure(goal=G, goal_velocity=gd, duration=T)
    y1, yd1, ydd1 = dmp.rollout(t)
    dmp.configure(goal_velocity=gd / 2, duration=2 * T)
    y2, yd2, ydd2 = dmp.rollout(2 * t)
    dmp.configure(goal_velocity=gd, duration=T)
    assert np.abs(y2 - y1).max() < 1e-7
    assert np.abs(2 * yd2 - yd1).max() < 1e-5
    assert np.abs(4 * ydd2 - ydd1).max() < 1e-3


# ------------------------------------------------------------------------------------------------------- P3
def run_online(dmp, dt, n_steps, change_at=None, change=None):
    dmp.reset()
    ys, yds = [dmp.start], [dmp.start_velocity]
    for k in range(n_steps):
        if k == change_at:
            dmp.configure(**change)
        y, yd, _ = dmp.step(dt)
        ys.append(y)
        yds.append(yd)
    return np.array(ys), np.array(yds)


@pytest.mark.parametrize("form", VELOCITY_FORMS)
def test_p3_retargeting_during_step_keeps_position_and_velocity_continuous(demo, imitated, form):
    dmp = imitated[form]
    dt, n = 1e-3, 500
    dmp.configure(goal=G, goal_velocity=GD, duration=T)
    base_y, base_yd = run_online(dmp, dt, n)
    change = {"goal": 1.4, "goal_velocity": 4.0, "duration": 0.55}
    y, yd = run_online(dmp, dt, n, change_at=250, change=change)
    # Up to the change identical; one step later the states differ only by O(dt²) and O(dt).
    assert np.array_equal(y[:251], base_y[:251])
    assert abs(y[251, 0] - base_y[251, 0]) < 5e3 * dt**2
    assert abs(yd[251, 0] - base_yd[251, 0]) < 5e3 * dt
    assert np.abs(np.diff(y[:, 0])).max() < 1.05 * np.abs(yd).max() * dt
    if form != "muelling2013":
        # ...and still meets the new target at the new hitting time (P1)
        for _ in range(50):
            y_end, yd_end, _ = dmp.step(dt)
        assert abs(y_end[0] - 1.4) < 2e-3 and abs(yd_end[0] - 4.0) < 5e-2
    dmp.configure(goal=G, goal_velocity=GD, duration=T)


@pytest.mark.parametrize("form", FORMULATIONS)
def test_step_and_rollout_agree(form):
    rng = np.random.default_rng(1)
    dmp = DMP(3, formulation=form, n_weights=20)
    dmp.weights = rng.normal(0, 50, 60)
    dmp.configure(start=[0.1, -0.2, 0.3], start_velocity=[0.5, 0, -1], goal=[1, 0.5, -0.5],
                  goal_velocity=[1, -1, 0] if form in VELOCITY_FORMS else 0.0, duration=0.8)
    t = np.arange(0, 1.0 + 1e-9, 2e-3)
    Y = dmp.rollout(t)[0]
    ys = run_online(dmp, 2e-3, t.size - 1)[0]
    # Mülling's goal clamps to (g, 0, 0) at T: a jump in the input that rounding of t puts in either step.
    upto = t < 0.8 - 1e-9 if form == "muelling2013" else t >= 0
    assert np.abs(ys - Y)[upto].max() < 1e-9


@pytest.mark.parametrize("form", FORMULATIONS)
def test_the_online_step_matrix_is_the_exact_transition_of_the_frozen_system(form):
    """`step` evaluates its per-step matrix as polynomials in the mean spring factor c̄ (built once per dt and
    duration); at every c̄ it must be the exact transition of ÿ = -c̄ (k y + d ẏ) + u with a first-order hold on
    u: the exponential of the augmented (y, ẏ, u, u̇) system, taken here by scipy's expm."""
    import scipy.linalg

    dmp = DMP(2, formulation=form, n_weights=10)
    dmp.configure(duration=0.37)
    h, k, d = 2e-3, dmp.alpha_y * dmp.beta_y / 0.37**2, dmp.alpha_y / 0.37
    for cbar in (1e-6, 0.03, 0.4, 0.97, 1.0):
        g = dmp._step_matrix(h, cbar)
        aug = np.zeros((4, 4))
        aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2], aug[2, 3] = h, -cbar * k * h, -cbar * d * h, h, h
        e = scipy.linalg.expm(aug)
        g1 = e[:2, 3] / h
        exact = np.column_stack([e[:2, :2], e[:2, 2] - g1, g1])   # (y', ẏ') from (y, ẏ, u, u')
        assert np.allclose(g[:2], exact, rtol=1e-11, atol=1e-14)


def test_seven_dofs_are_seven_independent_primitives_on_one_phase():
    rng = np.random.default_rng(2)
    W = rng.normal(0, 30, (7, 25))
    start, goal, gd = rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    t = np.linspace(0, 0.7, 351)
    big = DMP(7, formulation="kober2010_safe", n_weights=25)
    big.weights = W.ravel()
    big.configure(start=start, goal=goal, goal_velocity=gd, duration=0.6)
    Y = big.rollout(t)
    for d in range(7):
        one = DMP(1, formulation="kober2010_safe", n_weights=25)
        one.weights = W[d]
        one.configure(start=start[d], goal=goal[d], goal_velocity=gd[d], duration=0.6)
        for a, b in zip(Y, one.rollout(t)):
            assert np.allclose(a[:, d], b[:, 0], rtol=0, atol=1e-10)


def test_batch_rollout_equals_single_rollouts():
    rng = np.random.default_rng(3)
    dmp = DMP(2, formulation="muelling2013", n_weights=10)
    dmp.configure(start=[0, 1], goal=[1, 0], goal_velocity=[2, -1], duration=0.5)
    batch = rng.normal(0, 20, (5, 20))
    t = np.linspace(0, 0.6, 301)
    out = dmp.rollout(t, batch)
    assert out[0].shape == (5, 301, 2)
    for b in range(5):
        for a, single in zip(out, dmp.rollout(t, batch[b])):
            assert np.allclose(a[b], single, atol=1e-10)


def test_non_critical_damping_and_coarse_steps_use_the_general_path():
    dmp = DMP(1, formulation="kober2010", beta_y=3.0, n_weights=10)
    dmp.weights = np.linspace(-20, 20, 10)
    dmp.configure(start=0, goal=1, goal_velocity=1, duration=1.0)

    def rhs(tt, x):
        s = math.exp(-dmp.alpha_s * tt)
        psi = np.exp(-dmp.widths * (s - dmp.centres) ** 2)
        f = s * (psi @ dmp.weights) / psi.sum()
        gm = 1 - (1 - tt)
        return [x[1], 25 * (3 * (gm - x[0]) + (1 - x[1])) + f]

    for t in (np.linspace(0, 1.2, 1201), np.linspace(0, 1.2, 7)):
        sol = solve_ivp(rhs, (0, 1.2), [0, 0], t_eval=t, rtol=1e-11, atol=1e-12, max_step=1e-3)
        err = np.abs(dmp.rollout(t)[0][:, 0] - sol.y[0]).max()
        assert err < (1e-6 if t.size > 100 else 5e-2)


def test_weights_round_trip_and_rollout_accepts_a_start_after_zero():
    dmp = DMP(2, n_weights=4)
    w = np.arange(8.0)
    dmp.weights = w
    assert np.array_equal(dmp.weights, w)
    full = dmp.rollout(np.linspace(0, 1, 1001))[0]
    part = dmp.rollout(np.linspace(0.5, 1, 501))[0]
    assert np.allclose(part, full[500:], atol=1e-9)


# -------------------------------------------------------------------------------------------- invalid input
@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: DMP(1, formulation="hoffmann"), "formulation"),
        (lambda: DMP(0), "n_dofs"),
        (lambda: DMP(1, n_weights=0), "n_weights"),
        (lambda: DMP(1, alpha_y=-1.0), "alpha_y"),
        (lambda: DMP(1, amplitude="huge"), "amplitude"),
        (lambda: DMP(2).configure(duration=0.0), "duration"),
        (lambda: DMP(2).configure(duration=-1.0), "duration"),
        (lambda: DMP(2).configure(goal=[1, 2, 3]), "goal"),
        (lambda: DMP(1, formulation="pastor2009").configure(goal_velocity=1.0), "goal_velocity"),
        (lambda: DMP(2).imitate(np.linspace(0, 1, 10), np.ones((10, 3))), "Y"),
        (lambda: DMP(1).imitate(np.linspace(0, 1, 10), np.r_[np.linspace(0, 1, 9), np.nan]), "Y"),
        (lambda: DMP(1).imitate(np.linspace(0, 1, 10), np.linspace(0, 1, 10), Yd=np.ones(9)), "Yd"),
        (lambda: DMP(1).imitate(np.linspace(1, 0, 10), np.linspace(0, 1, 10)), "t"),
        (lambda: DMP(1).imitate(np.linspace(0, 1, 10), np.linspace(0, 1, 10), regularization=-1), "regularization"),
        (lambda: DMP(2, n_weights=3).rollout(np.linspace(0, 1, 5), np.ones((4, 5))), "weights"),
        (lambda: setattr(DMP(2, n_weights=3), "weights", np.ones(5)), "weights"),
        (lambda: DMP(1).rollout(np.array([0.0, np.nan])), "t"),
        (lambda: DMP(1).step(0.0), "dt"),
        (lambda: DMP(1).step(float("nan")), "dt"),
    ],
)
def test_invalid_arguments_raise_one_clear_value_error(make, name):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize("amplitude", ["unit", "goal_minus_start"])
def test_a_goal_moved_every_step_steps_as_a_wholly_refreshed_primitive(amplitude):
    """The supervisor moves a strike's goal every control step: `configure(goal=...)` refreshes the forcing
    term only where its scaling follows the goal (a = g - y0) or the duration changed, and the primitive steps
    bit for bit as one whose whole configuration is folded in again after each change."""
    import copy

    rng = np.random.default_rng(6)
    dmp = DMP(3, formulation="kober2010_safe", n_weights=20, amplitude=amplitude)
    dmp.weights = rng.normal(0, 50, 60)
    dmp.configure(start=[0.1, -0.2, 0.3], start_velocity=[0.5, 0.0, -1.0], goal=[1.0, 0.5, -0.5],
                  goal_velocity=[1.0, -1.0, 0.0], duration=0.5)
    whole = copy.deepcopy(dmp)
    for k in range(200):
        goal = np.array([1.0, 0.5, -0.5]) + 0.2 * np.sin(0.05 * k + np.arange(3))
        change = {"goal": goal, "goal_velocity": [1.0, -1.0, 0.1 * k / 200]}
        if k == 120:
            change["duration"] = 0.45
        dmp.configure(**change)
        whole.configure(**change)
        whole._refresh()
        for got, want in zip(dmp.step(2e-3), whole.step(2e-3)):
            np.testing.assert_array_equal(got, want)
