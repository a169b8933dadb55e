"""SEDS and the hitting DS of Khansari-Zadeh & Billard (2011): stability by construction, convergence, hitting velocity, perturbations.

All demonstrations here are synthetic (the LASA benchmark is scripts/bench_lasa.py, which needs the `bench` extra).
"""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import scipy.optimize
from run_cli import script

from wam_tt.primitives.dmp import DMP
from wam_tt.primitives.seds import SEDS, HittingDS, _Layout, _mse_and_gradient, fit_gmm, rotation_between

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = np.array([0.3, -0.2])


def min_jerk(u):
    return 10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4)


def spiral_demos(n=200, duration=2.0):
    """Four planar motions to TARGET that turn a quarter while they shrink, ending at rest."""
    t = np.linspace(0.0, duration, n)
    s, ds = min_jerk(t / duration)
    ds = ds / duration
    positions, velocities = [], []
    for angle in (0.3, 1.2, 2.0, 2.9):
        p0 = 0.5 * np.array([math.cos(angle), math.sin(angle)])
        a = 0.5 * math.pi * s
        rot = np.stack([np.cos(a), -np.sin(a), np.sin(a), np.cos(a)], -1).reshape(-1, 2, 2)
        drot = np.stack([-np.sin(a), -np.cos(a), np.cos(a), -np.sin(a)], -1).reshape(-1, 2, 2)
        x = (1 - s)[:, None] * (rot @ p0)
        v = (-(rot @ p0) + (1 - s)[:, None] * 0.5 * math.pi * (drot @ p0)) * ds[:, None]
        positions.append(x + TARGET)
        velocities.append(v)
    return positions, velocities


def hitting_demos(n=300, duration=0.6):
    """Four strokes from x = -1 that arrive at TARGET along +x at 1/0.6 m/s (y ∝ (1 - s)², s' = 1/T at the end)."""
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s, ds = u**2 * (2 - u), (4 * u - 3 * u**2) / duration
    positions, velocities = [], []
    for y0 in (-0.4, -0.15, 0.15, 0.4):
        positions.append(np.column_stack([-1.0 * (1 - s), y0 * (1 - s) ** 2]) + TARGET)
        velocities.append(np.column_stack([1.0 * ds, -2 * y0 * (1 - s) * ds]))
    return t, positions, velocities


def box(positions, grow=1.5):
    lo = np.min([p.min(0) for p in positions], axis=0)
    hi = np.max([p.max(0) for p in positions], axis=0)
    return 0.5 * (lo + hi), 0.5 * grow * (hi - lo), float(np.linalg.norm(hi - lo))


@pytest.fixture(scope="module")
def seds():
    positions, velocities = spiral_demos()
    return SEDS(4, seed=0, subsample=4, max_iter=300).fit(positions, velocities, TARGET), positions, velocities


@pytest.fixture(scope="module")
def hitting():
    t, positions, velocities = hitting_demos()
    return HittingDS(4, seed=0, subsample=3, max_iter=300).fit(positions, velocities, TARGET), t, positions, velocities


# --------------------------------------------------------------------------------------------------- SEDS
def test_the_stability_conditions_hold_for_every_component_of_the_learned_mixture(seds):
    model, _, _ = seds
    priors, means, covs = model.joint_gmm()
    assert priors.shape == (4,) and np.isclose(priors.sum(), 1.0)
    for mu, cov in zip(means, covs):
        assert np.all(np.linalg.eigvalsh(cov) > 0)  # a valid joint Gaussian
        A = cov[2:, :2] @ np.linalg.inv(cov[:2, :2])  # Σ^{ξ̇ξ} (Σ^ξ)⁻¹
        b = mu[2:] - A @ mu[:2]
        assert np.allclose(b, -A @ TARGET, atol=1e-9)  # b_k = −A_k ξ*
        assert np.linalg.eigvalsh(A + A.T).max() < 0  # A_k + A_kᵀ negative definite


def test_every_parameter_vector_is_stable_and_the_gradient_is_exact():
    rng = np.random.default_rng(3)
    layout = _Layout(3, 3, margin=0.05)
    theta = rng.normal(0.0, 1.0, 3 * layout.per_component)
    _, _, _, _, A = layout.unpack(theta)
    for a in A:
        assert np.linalg.eigvalsh(a + a.T).max() <= -2 * 0.05 + 1e-12
    x, v = rng.normal(size=(40, 3)), rng.normal(size=(40, 3))
    _, grad = _mse_and_gradient(theta, layout, x, v)
    numeric = scipy.optimize.approx_fprime(theta, lambda th: _mse_and_gradient(th, layout, x, v)[0], 1e-7)
    assert np.allclose(grad, numeric, atol=2e-5 * np.abs(numeric).max())


def test_rollouts_from_random_starts_in_the_grown_box_converge_within_the_lyapunov_bound(seds):
    model, positions, _ = seds
    centre, half, extent = box(positions)
    starts = centre + np.random.default_rng(1).uniform(-1, 1, (60, 2)) * half
    A, _ = model.linear_systems()
    rate = -max(np.linalg.eigvalsh(0.5 * (a + a.T)).max() for a in A)  # ‖ξ − ξ*‖ falls at least like e^{−rate t}
    tol = 0.01 * extent
    horizon = math.log(np.linalg.norm(starts - TARGET, axis=1).max() / tol) / rate
    dt = 0.01
    paths = model.rollout(starts, dt, math.ceil(horizon / dt))
    assert paths.shape == (math.ceil(horizon / dt) + 1, 60, 2)
    assert np.all(np.linalg.norm(paths[-1] - TARGET, axis=1) <= tol)
    dist = np.linalg.norm(paths - TARGET, axis=2)
    assert np.all(np.diff(dist, axis=0) <= 1e-12)  # the Lyapunov function never rises


def test_reproductions_from_the_demonstrated_starts_follow_the_demonstrations(seds):
    model, positions, velocities = seds
    _, _, extent = box(positions)
    rel = np.sqrt(np.mean([((model.velocity(p) - v) ** 2).sum(1).mean() for p, v in zip(positions, velocities)]))
    # the demonstrations start at rest, which no DS with a single equilibrium at the target can: ~25 % remains
    assert rel < 0.3 * np.sqrt(np.mean([(v**2).sum(1).mean() for v in velocities]))
    for p in positions:
        path = model.rollout(p[0], 0.01, 400)
        gap = np.linalg.norm(path[:, None] - p[None], axis=2).min(1)  # to the demonstrated path
        assert gap.max() < 0.05 * extent
        assert np.linalg.norm(path[-1] - TARGET) < 0.01 * extent


def test_velocity_and_rollout_shapes(seds):
    model, _, _ = seds
    x = np.array([0.1, 0.2])
    assert model.velocity(x).shape == (2,)
    assert np.allclose(model.velocity(np.stack([x, x]))[1], model.velocity(x))
    assert np.allclose(model.velocity(TARGET), 0.0)
    assert model.rollout(x, 0.01, 5).shape == (6, 2)


def test_em_recovers_a_known_mixture():
    rng = np.random.default_rng(0)
    data = np.vstack([rng.normal([0, 0], 0.3, (400, 2)), rng.normal([3, 1], [0.5, 0.2], (600, 2))])
    priors, means, covs = fit_gmm(data, 2, np.random.default_rng(0))
    order = np.argsort(means[:, 0])
    assert np.allclose(priors[order], [0.4, 0.6], atol=0.02)
    assert np.allclose(means[order], [[0, 0], [3, 1]], atol=0.06)
    assert np.allclose(np.sqrt(np.diagonal(covs[order], axis1=1, axis2=2)), [[0.3, 0.3], [0.5, 0.2]], atol=0.04)


@pytest.mark.parametrize("call, word", [
    (lambda: SEDS(0), "n_components"),
    (lambda: SEDS(2, margin=-1.0), "margin"),
    (lambda: SEDS(2).fit([np.zeros((5, 2))], [np.zeros((5, 3))], np.zeros(2)), "velocities[0]"),
    (lambda: SEDS(2).fit([np.zeros((5, 2))], [np.zeros((5, 2))], np.zeros(3)), "target"),
    (lambda: SEDS(2).fit([np.full((5, 2), np.nan)], [np.zeros((5, 2))], np.zeros(2)), "NaN"),
    (lambda: SEDS(9).fit([np.random.default_rng(0).normal(size=(4, 2))], [np.ones((4, 2))], np.zeros(2)),
     "n_components"),
])
def test_bad_input_names_what_is_wrong(call, word):
    with pytest.raises(ValueError, match=word.replace("[", r"\[").replace("]", r"\]")):
        call()


def test_a_model_used_before_fit_says_so():
    with pytest.raises(RuntimeError, match="fit"):
        SEDS(2).velocity(np.zeros(2))


# ---------------------------------------------------------------------------------------------- HittingDS
def test_rotation_between_turns_one_direction_onto_the_other():
    rng = np.random.default_rng(5)
    for d in (2, 3, 7):
        u, w = rng.normal(size=d), rng.normal(size=d)
        R = rotation_between(u, w)
        assert np.allclose(R @ (u / np.linalg.norm(u)), w / np.linalg.norm(w))
        assert np.allclose(R.T @ R, np.eye(d)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(rotation_between(np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])) @ [1, 0, 0], [-1, 0, 0])


def approach_side_starts(model, positions, n, seed):
    """Uniform starts in the demonstrations' box grown 1.5×, turned with the field about the target, behind the
    hitting plane (a target passed in one direction cannot draw in every state ahead of it) and a tenth of the
    box's diagonal or more from the target (closer, there is no room to turn onto the hitting direction)."""
    centre, half, extent = box(positions)
    local = centre + np.random.default_rng(seed).uniform(-1, 1, (4 * n, 2)) * half - TARGET
    keep = (local @ model.demonstrated_direction < 0) & (np.linalg.norm(local, axis=1) >= 0.1 * extent / 1.5)
    local = local[keep][:n]
    return TARGET + local @ rotation_between(model.demonstrated_direction, model.direction).T


def check_hit(result, model, speed_tol=0.02, angle_tol_deg=2.0):
    assert result.hit_step is not None, "the target was not passed"
    assert np.linalg.norm(result.hit_position - TARGET) <= model._radius
    speed = np.linalg.norm(result.hit_velocity)
    assert abs(speed / model.speed - 1) < speed_tol
    angle = math.degrees(math.acos(np.clip(result.hit_velocity @ model.direction / speed, -1, 1)))
    assert angle < angle_tol_deg


@pytest.mark.parametrize("direction, speed", [(None, None), ((math.cos(0.5), math.sin(0.5)), 3.0),
                                              ((-0.3, -1.0), 1.0)])
def test_hitting_ds_passes_the_target_at_the_configured_velocity_from_random_starts(hitting, direction, speed):
    model, _, positions, _ = hitting
    # the demonstrated hitting velocity: +x at 1/0.6 m/s (the demos' own final velocity, ground truth)
    assert np.allclose(model.demonstrated_direction, [1.0, 0.0])
    assert abs(model.demonstrated_speed / (1 / 0.6) - 1) < 0.05
    model.configure(direction=model.demonstrated_direction if direction is None else direction,
                    speed=model.demonstrated_speed if speed is None else speed)
    if speed is not None:
        assert model.speed == pytest.approx(speed)
        assert np.allclose(model.direction, np.asarray(direction) / np.linalg.norm(direction))
    for x0 in approach_side_starts(model, positions, 12, seed=2):
        check_hit(model.rollout(x0, 0.003, 1000), model)


def _peak_curvature(model, x0, dt=0.003, steps=1000):
    """The sharpest bend of a rollout's path before the hit [1/unit of length]."""
    r = model.rollout(x0, dt, steps)
    e = r.velocities[1:r.hit_step] / np.linalg.norm(r.velocities[1:r.hit_step], axis=1, keepdims=True)
    ds = np.linalg.norm(np.diff(r.positions[1:r.hit_step], axis=0), axis=1)
    return float(np.max(np.linalg.norm(np.diff(e, axis=0), axis=1) / ds))


def test_a_gentler_funnel_still_passes_the_target_at_the_velocity_and_bends_the_paths_less(hitting):
    """m = β = 2 instead of 6 and 4: every stroke from the random starts still passes the target at the
    configured velocity, and the sharpest bend over them is smaller (the lateral offset is taken up over more of
    the approach)."""
    model, _, positions, velocities = hitting
    gentle = HittingDS(4, seed=0, subsample=3, max_iter=300, funnel_rate=2.0, funnel_backward=2.0).fit(
        positions, velocities, TARGET)
    bends = {}
    for name, m in (("default", model), ("gentle", gentle)):
        m.configure(direction=(math.cos(0.5), math.sin(0.5)), speed=2.0)
        starts = approach_side_starts(m, positions, 12, seed=2)
        for x0 in starts:
            check_hit(m.rollout(x0, 0.003, 1000), m)
        bends[name] = max(_peak_curvature(m, x0) for x0 in starts)
    assert bends["gentle"] < 0.8 * bends["default"]


def test_a_funnel_that_would_point_outwards_is_refused():
    with pytest.raises(ValueError, match="funnel_backward"):
        HittingDS(2, funnel_rate=1.0, funnel_backward=2.0)   # β² = 4m: the field can point outwards
    with pytest.raises(ValueError, match="funnel_rate"):
        HittingDS(2, funnel_rate=0.0)


def test_after_the_hit_the_motion_slows_along_its_direction_to_rest(hitting):
    model, _, positions, _ = hitting
    model.configure(direction=(1.0, 0.2), speed=2.0)
    r = model.rollout(positions[1][0], 0.002, 1500)
    check_hit(r, model)
    after = r.positions[r.hit_step:]
    rest = r.hit_position + r.hit_velocity / model.rest_gain
    assert np.linalg.norm(r.positions[-1] - rest) < 1e-3 * np.linalg.norm(rest - TARGET)
    assert np.linalg.norm(r.velocities[-1]) < 1e-3 * model.speed
    along = (after - r.hit_position) @ model.direction
    assert np.all(np.diff(along) >= 0)  # it keeps moving forward while it slows
    lateral = after - r.hit_position - along[:, None] * model.direction
    assert np.abs(lateral).max() < 0.02 * np.linalg.norm(rest - r.hit_position)


def tracked_dmp(dmp, t, perturbation, kp=25.0):
    """A point that tracks the time-indexed DMP by velocity feed-forward and position feedback (gain kp 1/s)."""
    Y, Yd, _ = dmp.rollout(t)
    dt = t[1] - t[0]
    x = Y[0].copy()
    xs, vs = [x.copy()], [Yd[0].copy()]
    for i in range(len(t) - 1):
        x, held = perturbation(i, x.copy())
        v = np.zeros(2) if held else Yd[i] + kp * (Y[i] - x)
        x = x + dt * v
        xs.append(x.copy())
        vs.append(v)
    return np.array(xs), np.array(vs)


def push_at(step, offset):
    def perturb(i, x):
        return (x + offset if i == step else x), False
    return perturb


def hold_from(step, n_steps):
    def perturb(i, x):
        return x, step <= i < step + n_steps
    return perturb


@pytest.mark.parametrize("kind", ["push", "hold"])
def test_a_perturbation_mid_motion_still_passes_the_target_at_the_velocity_which_a_dmp_does_not(hitting, kind):
    model, t_demo, positions, velocities = hitting
    dt = 0.001
    hit_velocity = 1.8 * np.array([math.cos(0.3), math.sin(0.3)])
    model.configure(direction=hit_velocity, speed=float(np.linalg.norm(hit_velocity)))
    # The DMP: the acceleration-safe hitting primitive imitating the same stroke, set to the same hitting velocity
    dmp = DMP(2, formulation="kober2010_safe", n_weights=30)
    dmp.imitate(t_demo, positions[2], velocities[2])
    dmp.configure(goal=TARGET, goal_velocity=hit_velocity)
    T = dmp.duration
    t = np.arange(0.0, T + 0.5 * dt, dt)
    step = int(0.4 / dt)  # 0.4 s into the 0.6 s stroke
    perturbation = push_at(step, np.array([0.0, 0.08])) if kind == "push" else hold_from(step, int(0.1 / dt))
    x_dmp, v_dmp = tracked_dmp(dmp, t, perturbation)
    dmp_position_error = np.linalg.norm(x_dmp[-1] - TARGET)
    dmp_velocity_error = np.linalg.norm(v_dmp[-1] - hit_velocity) / np.linalg.norm(hit_velocity)
    unperturbed_x, unperturbed_v = tracked_dmp(dmp, t, lambda i, x: (x, False))
    assert np.linalg.norm(unperturbed_x[-1] - TARGET) < 0.01  # unperturbed, the DMP hits
    assert np.linalg.norm(unperturbed_v[-1] - hit_velocity) < 0.05 * np.linalg.norm(hit_velocity)
    # The hitting DS from the same start under the same perturbation at the same time
    result = model.rollout(positions[2][0], dt, 3000, perturbation=perturbation)
    check_hit(result, model)
    ds_velocity_error = np.linalg.norm(result.hit_velocity - hit_velocity) / np.linalg.norm(hit_velocity)
    assert ds_velocity_error < 0.03
    print(f"{kind}: DMP at T {1e3 * dmp_position_error:.1f} mm from the target, velocity off by "
          f"{100 * dmp_velocity_error:.1f} %; HittingDS velocity off by {100 * ds_velocity_error:.2f} % "
          f"at step {result.hit_step} (DMP's T at step {len(t) - 1})")
    if kind == "hold":
        # Held to its clock, the DMP is at T outside the hit radius, 26 % off the velocity; the DS, 0.1 s late,
        # hits at it. (A push 0.2 s before the hit the tracked DMP absorbs: e^{-25 · 0.2} of it remains.)
        assert dmp_position_error > model._radius and dmp_velocity_error > 0.1


def test_hitting_ds_bad_configuration_names_the_argument(hitting):
    model = hitting[0]
    with pytest.raises(ValueError, match="speed"):
        model.configure(speed=-1.0)
    with pytest.raises(ValueError, match="direction"):
        model.configure(direction=(0.0, 0.0))
    with pytest.raises(ValueError, match="velocities"):
        HittingDS(2).fit([np.ones((5, 2))], [np.zeros((5, 2))], np.ones(2))


# ---------------------------------------------------------------------------------------- bench_lasa's metrics
def bench_module():
    return script("bench_lasa")


def test_swept_error_area_and_dtw_on_curves_with_known_answers():
    bench = bench_module()
    x = np.linspace(0.0, 2.0, 101)
    a = np.column_stack([x, np.zeros_like(x)])
    b = np.column_stack([x, np.full_like(x, 0.5)])
    assert bench.swept_error_area(a, b) == pytest.approx(1.0)  # a 2 × 0.5 strip
    assert bench.dtw_distance(a, a) == 0.0
    warped = np.repeat(a, 2, axis=0)  # the same curve at half speed: DTW aligns it at no cost
    assert bench.dtw_distance(warped, a) == pytest.approx(0.0)
    assert bench.dtw_distance(a, b) == pytest.approx(101 * 0.5)  # every sample pairs with its neighbour at 0.5


def test_bench_lasa_bad_arguments_one_line_exit_2():
    for args in (["--components", "0"], ["--margin", "-1"], ["--bogus"]):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_lasa.py"), *args],
                              capture_output=True, text=True, cwd=ROOT, check=False)
        assert proc.returncode == 2
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
