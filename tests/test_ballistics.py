"""Tests of wam_tt.ballistics against closed forms and conservation laws, not against its own output."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from wam_tt import ballistics as bl
from wam_tt import compiled
from wam_tt import flight_kernels as fk
from wam_tt.ballistics import BallModel

MODEL = BallModel()
VACUUM = BallModel(drag_k=0.0, magnus=0.0)
G = 9.81


def vacuum_state(p0, v0, t, g=G):
    p0, v0 = np.asarray(p0, float), np.asarray(v0, float)
    down = np.array([0.0, 0.0, g])
    return p0 + v0 * t - 0.5 * down * t**2, v0 - down * t


def angular_momentum_about_contact(vel, spin, model):
    """L = I ω + m (r ẑ) × v: the centre sits r above the contact point."""
    arm = np.array([0.0, 0.0, model.radius])
    return model.inertia * np.asarray(spin) + model.mass * np.cross(arm, vel)


# ---------------------------------------------------------------------------------------------------- model


def test_defaults_and_derived_quantities():
    assert MODEL.inertia == pytest.approx(7.2e-7, rel=1e-12)
    assert MODEL.contact_height == pytest.approx(0.78)
    assert MODEL.effective_gravity == G
    floating = BallModel(buoyancy=True)
    volume = 4 / 3 * math.pi * 0.02**3
    assert floating.effective_gravity == pytest.approx(G * (1 - 1.2 * volume / 0.0027), rel=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("radius", 0.0),
        ("radius", -0.02),
        ("mass", 0.0),
        ("drag_k", -0.1),
        ("magnus", -0.001),
        ("gravity", -9.81),
        ("air_density", -1.0),
        ("table_friction", -0.2),
        ("table_cor", 0.0),
        ("table_cor", 1.0),
        ("table_cor", 1.2),
        ("racket_cor", -0.5),
        ("racket_cor", 1.0),
        ("table_length", 0.0),
        ("table_width", -1.0),
        ("radius", float("nan")),
        ("drag_k", float("inf")),
        ("mass", "heavy"),
        ("buoyancy", "yes"),
    ],
)
def test_invalid_parameters_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        BallModel(**{field: value})


def test_model_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        MODEL.radius = 0.03


# ---------------------------------------------------------------------------------------------------- flight


def test_acceleration_vectorised_and_at_rest_is_gravity():
    rng = np.random.default_rng(0)
    vel = rng.normal(size=(4, 5, 3)) * 5
    spin = rng.normal(size=(4, 5, 3)) * 100
    acc = bl.acceleration(vel, spin, MODEL)
    assert acc.shape == (4, 5, 3)
    v, w = vel[2, 3], spin[2, 3]
    expected = np.array([0, 0, -G]) - 0.134 * np.linalg.norm(v) * v + 0.0076 * np.cross(w, v)
    np.testing.assert_allclose(acc[2, 3], expected, rtol=1e-12)
    np.testing.assert_allclose(bl.acceleration([0, 0, 0], [10, 20, 30], MODEL), [0, 0, -G])


def test_vacuum_parabola_all_integrators():
    p0, v0, w = [0.1, -1.0, 1.0], [0.5, 4.0, 2.0], [30.0, -20.0, 10.0]  # spin is inert without Magnus
    t = 0.73
    p_exact, v_exact = vacuum_state(p0, v0, t)
    p, v = bl.fly(p0, v0, w, t, VACUUM, dt=0.05)  # RK4 is exact on a quadratic
    np.testing.assert_allclose(p, p_exact, atol=1e-12)
    np.testing.assert_allclose(v, v_exact, atol=1e-12)
    traj = bl.propagate(p0, v0, w, t, VACUUM, dt=0.05, bounce=False)
    np.testing.assert_allclose(traj.positions[-1], p_exact, atol=1e-12)
    times = np.array([0.0, 0.1, 0.35, 0.35, t])
    ps, vs = bl.flight_trajectory(p0, v0, w, times, VACUUM, dt=0.05)
    for i, ti in enumerate(times):
        pe, ve = vacuum_state(p0, v0, ti)
        np.testing.assert_allclose(ps[i], pe, atol=1e-12)
        np.testing.assert_allclose(vs[i], ve, atol=1e-12)


def test_fly_vectorised_over_a_batch_matches_single_balls():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(6, 3))
    v = rng.normal(size=(6, 3)) * 5
    w = rng.normal(size=(6, 3)) * 100
    pb, _ = bl.fly(p, v, w, 0.4, MODEL, dt=0.01)
    for i in range(6):
        pi, _ = bl.fly(p[i], v[i], w[i], 0.4, MODEL, dt=0.01)
        np.testing.assert_allclose(pb[i], pi, rtol=1e-13, atol=1e-13)
        ps, _, _, _ = bl.propagate_state(p[i], v[i], w[i], 0.4, MODEL, dt=0.01, bounce=False)
        np.testing.assert_allclose(ps, pi, rtol=1e-12, atol=1e-12)  # float path = numpy path
    ps, vs = bl.flight_trajectory(p, v, w, [0.1, 0.4], MODEL, dt=0.01)
    assert ps.shape == vs.shape == (2, 6, 3)


def test_terminal_velocity_and_closed_form_fall():
    model = BallModel(magnus=0.0)
    k = model.drag_k
    vt = math.sqrt(G / k)
    rate = math.sqrt(G * k)
    times = np.array([0.3, 1.0, 2.0, 20.0])
    ps, vs = bl.flight_trajectory([0, 0, 100.0], [0, 0, 0], [0, 0, 0], times, model, dt=0.01)
    np.testing.assert_allclose(vs[:, 2], -vt * np.tanh(rate * times), rtol=1e-8)
    np.testing.assert_allclose(ps[:, 2], 100.0 - np.log(np.cosh(rate * times)) / k, rtol=1e-8)
    assert vs[-1, 2] == pytest.approx(-vt, rel=1e-10)
    np.testing.assert_allclose(vs[:, :2], 0.0, atol=1e-15)


def test_drag_only_horizontal_closed_form():
    model = BallModel(gravity=0.0, magnus=0.0)
    k, v0 = model.drag_k, 12.0
    direction = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])  # norm, not per-axis drag
    times = np.linspace(0.0, 1.5, 7)
    ps, vs = bl.flight_trajectory([0, 0, 0], v0 * direction, [0, 0, 0], times, model, dt=0.005)
    speed = v0 / (1 + k * v0 * times)
    dist = np.log(1 + k * v0 * times) / k
    np.testing.assert_allclose(vs, speed[:, None] * direction, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ps, dist[:, None] * direction, rtol=1e-9, atol=1e-12)


def test_magnus_only_is_a_uniform_circle():
    # a = C_M ω × v with ω ⊥ v turns v at the constant rate C_M |ω|: a circle of radius |v| / (C_M |ω|).
    model = BallModel(gravity=0.0, drag_k=0.0)
    w, speed, t = 200.0, 5.0, 0.9
    rate = model.magnus * w
    p, v = bl.fly([0, 0, 1.0], [speed, 0, 0], [0, 0, w], t, model, dt=0.005)
    theta = rate * t
    np.testing.assert_allclose(v, speed * np.array([np.cos(theta), np.sin(theta), 0]), atol=1e-9)
    radius = speed / rate
    np.testing.assert_allclose(p, [radius * np.sin(theta), radius * (1 - np.cos(theta)), 1.0], atol=1e-9)


@pytest.mark.parametrize("heading", [0.0, 1.0, 2.5, -2.0])
def test_magnus_direction_topspin_dips_backspin_lifts(heading):
    v = 6.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    topspin = 100.0 * np.cross([0, 0, 1.0], v / 6.0)  # the top of the ball moves forward
    a_top = bl.acceleration(v, topspin, MODEL) - bl.acceleration(v, [0, 0, 0], MODEL)
    np.testing.assert_allclose(a_top, [0, 0, -MODEL.magnus * 100 * 6], atol=1e-12)
    a_back = bl.acceleration(v, -topspin, MODEL) - bl.acceleration(v, [0, 0, 0], MODEL)
    assert a_back[2] == pytest.approx(MODEL.magnus * 600)
    z_top = bl.fly([0, 0, 1.0], v, topspin, 0.3, MODEL)[0][2]
    z_flat = bl.fly([0, 0, 1.0], v, [0, 0, 0], 0.3, MODEL)[0][2]
    assert z_top < z_flat - 0.01


def test_sidespin_about_vertical_curves_sideways():
    # ω = +ω ẑ on a ball flying +y: ω × v = -ω v x̂.
    a = bl.acceleration([0, 5.0, 0], [0, 0, 50.0], MODEL) - bl.acceleration([0, 5.0, 0], [0, 0, 0], MODEL)
    np.testing.assert_allclose(a, [-MODEL.magnus * 250, 0, 0], atol=1e-12)


def test_rk4_fourth_order_convergence():
    model = BallModel(magnus=0.02)  # strong Magnus and drag so that the truncation error is visible
    p0, v0, w = [0, 0, 1.0], [3.0, 10.0, 4.0], [-300.0, 100.0, 200.0]
    t = 1.0
    p_ref, v_ref = bl.fly(p0, v0, w, t, model, dt=1 / 320)
    errors = []
    for n in (10, 20, 40):
        p, v = bl.fly(p0, v0, w, t, model, dt=t / n)
        errors.append(np.linalg.norm(np.concatenate([p - p_ref, v - v_ref])))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert errors[-1] > 1e-11  # above round-off, so the ratio measures truncation
    np.testing.assert_allclose(ratios, 16.0, rtol=0.15)


def test_flight_argument_checks():
    with pytest.raises(ValueError, match="dt"):
        bl.fly([0, 0, 1], [1, 0, 0], [0, 0, 0], 0.5, MODEL, dt=0.0)
    with pytest.raises(ValueError, match="duration"):
        bl.fly([0, 0, 1], [1, 0, 0], [0, 0, 0], -0.5, MODEL)
    with pytest.raises(ValueError, match="times"):
        bl.flight_trajectory([0, 0, 1], [1, 0, 0], [0, 0, 0], [0.2, 0.1], MODEL)
    with pytest.raises(ValueError, match="vel"):
        bl.propagate([0, 0, 1], [1, 0], [0, 0, 0], 0.5, MODEL)
    with pytest.raises(ValueError, match="spin"):
        bl.propagate([0, 0, 1], [1, 0, 0], [0, np.nan, 0], 0.5, MODEL)


# ---------------------------------------------------------------------------------------------------- bounce


def test_bounce_normal_cor_and_vertical_drop():
    vel = np.array([[0.0, 0.0, -3.0], [1.0, -4.0, -2.0], [0.3, 5.0, -6.0]])
    spin = np.array([[0.0, 0.0, 0.0], [50.0, 20.0, -30.0], [-100.0, 0.0, 80.0]])
    v_out, w_out = bl.table_bounce(vel, spin, MODEL)
    np.testing.assert_allclose(v_out[:, 2], -0.88 * vel[:, 2])
    np.testing.assert_allclose(w_out[:, 2], spin[:, 2])  # spin about the normal is kept
    np.testing.assert_allclose(v_out[0], [0, 0, 0.88 * 3.0])
    np.testing.assert_allclose(w_out[0], [0, 0, 0])


def test_rolling_bounce_stops_slip_and_conserves_angular_momentum():
    model = BallModel(table_friction=0.5)
    vel, spin = np.array([0.4, 1.5, -4.0]), np.array([-10.0, 20.0, 40.0])
    r = model.radius
    slip = np.hypot(vel[0] - r * spin[1], vel[1] + r * spin[0])
    assert 0.5 * 1.88 * 4.0 > 0.4 * slip  # friction can stop the slip: rolling
    v_out, w_out = bl.table_bounce(vel, spin, model)
    np.testing.assert_allclose([v_out[0] - r * w_out[1], v_out[1] + r * w_out[0]], 0.0, atol=1e-12)
    L0 = angular_momentum_about_contact(vel, spin, model)
    np.testing.assert_allclose(angular_momentum_about_contact(v_out, w_out, model), L0, rtol=1e-12)
    # Rolling + conservation fix the outcome: L_y = I ω_y + m r v_x = (k + 1) m r v_x when v_x = r ω_y.
    k = 2 / 3
    expected_vx = L0[1] / ((1 + k) * model.mass * r)
    expected_vy = -L0[0] / ((1 + k) * model.mass * r)
    np.testing.assert_allclose(v_out[:2], [expected_vx, expected_vy], rtol=1e-12)


def test_sliding_bounce_changes_tangential_velocity_by_coulomb_impulse():
    vel, spin = np.array([1.0, 5.0, -2.0]), np.array([-150.0, 30.0, 10.0])  # strong topspin: fast slip
    r, e, mu = MODEL.radius, MODEL.table_cor, MODEL.table_friction
    slip = np.array([vel[0] - r * spin[1], vel[1] + r * spin[0]])
    assert mu * (1 + e) * 2.0 < 0.4 * np.linalg.norm(slip)  # sliding
    v_out, w_out = bl.table_bounce(vel, spin, MODEL)
    dv = v_out[:2] - vel[:2]
    assert np.linalg.norm(dv) == pytest.approx(mu * (1 + e) * 2.0, rel=1e-12)
    np.testing.assert_allclose(dv / np.linalg.norm(dv), -slip / np.linalg.norm(slip), rtol=1e-12)
    np.testing.assert_allclose(angular_momentum_about_contact(v_out, w_out, MODEL),
                               angular_momentum_about_contact(vel, spin, MODEL), rtol=1e-12)
    slip_out = np.array([v_out[0] - r * w_out[1], v_out[1] + r * w_out[0]])
    assert 0 < slip_out @ slip  # still slipping the same way, less


def test_bounce_threshold_is_continuous():
    vel, spin = np.array([0.5, 3.0, -2.5]), np.array([-40.0, 10.0, 0.0])
    r, e = MODEL.radius, MODEL.table_cor
    slip = math.hypot(vel[0] - r * spin[1], vel[1] + r * spin[0])
    mu_star = 0.4 * slip / ((1 + e) * 2.5)
    below = bl.table_bounce(vel, spin, BallModel(table_friction=mu_star * (1 - 1e-9)))
    above = bl.table_bounce(vel, spin, BallModel(table_friction=mu_star * (1 + 1e-9)))
    np.testing.assert_allclose(below[0], above[0], atol=1e-8)
    np.testing.assert_allclose(below[1], above[1], atol=1e-6)


def test_bounce_never_gains_energy_and_conserves_angular_momentum():
    rng = np.random.default_rng(2)
    vel = rng.normal(size=(200, 3)) * 4
    vel[:, 2] = -np.abs(vel[:, 2]) - 0.1
    spin = rng.normal(size=(200, 3)) * 150
    v_out, w_out = bl.table_bounce(vel, spin, MODEL)
    energy = 0.5 * MODEL.mass * np.sum(vel**2, -1) + 0.5 * MODEL.inertia * np.sum(spin**2, -1)
    energy_out = 0.5 * MODEL.mass * np.sum(v_out**2, -1) + 0.5 * MODEL.inertia * np.sum(w_out**2, -1)
    assert np.all(energy_out < energy)
    L0 = angular_momentum_about_contact(vel, spin, MODEL)
    np.testing.assert_allclose(angular_momentum_about_contact(v_out, w_out, MODEL), L0, rtol=1e-10, atol=1e-14)


def test_frictionless_bounce_keeps_tangential_velocity():
    v_out, w_out = bl.table_bounce([1.0, -3.0, -2.0], [10.0, 20.0, 30.0], BallModel(table_friction=0.0))
    np.testing.assert_allclose(v_out, [1.0, -3.0, 1.76])
    np.testing.assert_allclose(w_out, [10.0, 20.0, 30.0])


# ---------------------------------------------------------------------------------------------------- propagate


def vacuum_contact_time(z0, vz0, model, g=G):
    drop = z0 - model.contact_height
    return (vz0 + math.sqrt(vz0**2 + 2 * g * drop)) / g


def test_propagate_locates_the_bounce_in_vacuum():
    model = BallModel(drag_k=0.0, magnus=0.0, table_friction=0.0)
    p0, v0, w = np.array([0.2, 1.0, 1.1]), np.array([-0.1, -3.0, 0.7]), np.zeros(3)
    t_c = vacuum_contact_time(p0[2], v0[2], model)
    traj = bl.propagate(p0, v0, w, 0.6, model, dt=0.02)  # a coarse step: the contact is inside one
    assert len(traj.bounces) == 1
    event = traj.bounces[0]
    assert abs(event.time - t_c) < 1e-4
    assert event.time == pytest.approx(t_c, abs=1e-9)
    p_c, v_c = vacuum_state(p0, v0, t_c)
    np.testing.assert_allclose(event.position, p_c, atol=1e-9)
    np.testing.assert_allclose(event.velocity_in, v_c, atol=1e-9)
    # Frictionless: afterwards another parabola from the contact with v_z reversed and scaled by e.
    v_after = v_c * [1, 1, -model.table_cor]
    np.testing.assert_allclose(event.velocity_out, v_after, atol=1e-9)
    p_end, v_end = vacuum_state(p_c, v_after, 0.6 - t_c)
    np.testing.assert_allclose(traj.positions[-1], p_end, atol=1e-9)
    np.testing.assert_allclose(traj.velocities[-1], v_end, atol=1e-9)
    assert traj.times.shape == (31,) and traj.positions.shape == traj.spins.shape == (31, 3)
    np.testing.assert_allclose(np.diff(traj.times), 0.02)
    assert np.all(traj.positions[:, 2] >= model.contact_height - 1e-12)


def test_propagate_bounce_applies_the_impact_model_and_changes_spin():
    p0, v0, w0 = [0.0, 1.0, 1.0], [0.0, -4.0, 0.0], [-80.0, 0.0, 20.0]
    traj = bl.propagate(p0, v0, w0, 0.5, MODEL, dt=0.01)
    assert len(traj.bounces) == 1
    event = traj.bounces[0]
    v_out, w_out = bl.table_bounce(event.velocity_in, w0, MODEL)
    np.testing.assert_allclose(event.velocity_out, v_out, rtol=1e-12)
    np.testing.assert_allclose(traj.spins[-1], w_out, rtol=1e-12)
    np.testing.assert_allclose(traj.spins[0], w0)
    p, _, _, bounces = bl.propagate_state(p0, v0, w0, 0.5, MODEL, dt=0.01)
    np.testing.assert_allclose(p, traj.positions[-1], rtol=1e-12)
    assert len(bounces) == 1


def test_ball_off_the_table_does_not_bounce():
    p0 = [1.0, 0.0, 1.0]  # beyond the side edge (|x| > 0.7625)
    traj = bl.propagate(p0, [0.0, 0.0, 0.0], [0, 0, 0], 0.6, VACUUM, dt=0.02)
    assert traj.bounces == []
    assert traj.positions[-1, 2] == pytest.approx(1.0 - 0.5 * G * 0.36)  # keeps falling: no floor
    traj = bl.propagate([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0, 0, 0], 0.6, VACUUM, dt=0.02, bounce=False)
    assert traj.bounces == []


def test_ball_starting_slightly_inside_the_table_moving_down_bounces_at_once():
    model = BallModel(drag_k=0.0, magnus=0.0, table_friction=0.0)
    traj = bl.propagate([0.0, 0.5, 0.779], [0.0, 0.0, -2.0], [0, 0, 0], 0.1, model, dt=0.02)
    assert len(traj.bounces) == 1 and traj.bounces[0].time == 0.0
    np.testing.assert_allclose(traj.velocities[1], [0, 0, 0.88 * 2.0 - G * 0.02], atol=1e-12)
    # Just bounced (on the table, moving up) and centre below the table top (under it): no bounce.
    assert bl.propagate([0.0, 0.5, 0.78], [0.0, 0.0, 0.5], [0, 0, 0], 0.05, model).bounces == []
    assert bl.propagate([0.0, 0.5, 0.70], [0.0, 0.0, -1.0], [0, 0, 0], 0.05, model).bounces == []


def test_propagate_bounce_time_independent_of_step():
    p0, v0, w0 = [0.1, 1.2, 1.0], [0.2, -5.5, 0.5], [-54.0, 10.0, 5.0]
    times = [bl.propagate(p0, v0, w0, 0.5, MODEL, dt=dt).bounces[0].time for dt in (0.001, 0.02, 0.05)]
    np.testing.assert_allclose(times, times[0], atol=1e-7)


# ---------------------------------------------------------------------------------------------------- plane


def test_plane_crossing_vacuum_without_bounce():
    p0, v0 = np.array([0.1, 1.5, 1.2]), np.array([0.3, -6.0, 1.0])
    hit = bl.plane_crossing(p0, v0, [0, 0, 0], VACUUM, plane_y=-0.5, dt=0.02)
    t = 2.0 / 6.0
    p, v = vacuum_state(p0, v0, t)
    assert hit.time == pytest.approx(t, abs=1e-12)
    np.testing.assert_allclose(hit.position, p, atol=1e-10)
    np.testing.assert_allclose(hit.velocity, v, atol=1e-10)
    assert hit.n_bounces == 0 and hit.bounces == []


def test_plane_crossing_vacuum_after_one_bounce():
    model = BallModel(drag_k=0.0, magnus=0.0, table_friction=0.0)
    p0, v0 = np.array([0.0, 1.2, 1.0]), np.array([0.0, -6.0, 0.0])
    plane_y = -1.6
    hit = bl.plane_crossing(p0, v0, [0, 0, 0], model, plane_y, dt=0.02)
    t_c = vacuum_contact_time(1.0, 0.0, model)
    t = (1.2 - plane_y) / 6.0
    p_c, v_c = vacuum_state(p0, v0, t_c)
    p, v = vacuum_state(p_c, v_c * [1, 1, -model.table_cor], t - t_c)
    assert hit.n_bounces == 1
    assert hit.bounces[0].time == pytest.approx(t_c, abs=1e-10)
    assert hit.time == pytest.approx(t, abs=1e-10)
    np.testing.assert_allclose(hit.position, p, atol=1e-9)
    np.testing.assert_allclose(hit.velocity, v, atol=1e-9)
    # Without the table the ball is below the table top by then.
    hit = bl.plane_crossing(p0, v0, [0, 0, 0], model, plane_y, dt=0.02, bounce=False)
    assert hit.n_bounces == 0 and hit.position[2] < 0.76


def test_plane_crossing_direction_and_timeout():
    p0, v0 = [0.0, 0.0, 1.2], [0.0, 3.0, 2.0]
    assert bl.plane_crossing(p0, v0, [0, 0, 0], MODEL, plane_y=1.0, direction=-1) is None  # moving away
    hit = bl.plane_crossing(p0, v0, [0, 0, 0], VACUUM, plane_y=1.0, direction=+1)
    assert hit.time == pytest.approx(1.0 / 3.0, abs=1e-12)
    assert bl.plane_crossing(p0, v0, [0, 0, 0], VACUUM, plane_y=1.0, direction=+1, max_time=0.3) is None
    assert bl.plane_crossing(p0, v0, [0, 0, 0], VACUUM, plane_y=0.0, direction=+1) is None  # starts on it
    with pytest.raises(ValueError, match="direction"):
        bl.plane_crossing(p0, v0, [0, 0, 0], MODEL, plane_y=1.0, direction=0)


def test_plane_crossing_matches_a_fine_step_with_spin():
    p0, v0, w0 = [0.0, 1.0, 0.9], [0.3, -5.0, 1.2], [150.0, -20.0, 100.0]
    coarse = bl.plane_crossing(p0, v0, w0, MODEL, -1.6)
    fine = bl.plane_crossing(p0, v0, w0, MODEL, -1.6, dt=1e-3)
    assert coarse.n_bounces == fine.n_bounces == 2
    assert coarse.time == pytest.approx(fine.time, abs=1e-6)
    np.testing.assert_allclose(coarse.position, fine.position, atol=1e-5)


# ---------------------------------------------------------------------------------------------------- racket


def test_mirror_law_racket_at_rest():
    v = np.array([0.0, -5.0, 0.0])
    out = bl.racket_rebound(v, np.zeros(3), [0.0, 1.0, 0.0], 0.78)
    np.testing.assert_allclose(out, -0.78 * v)
    # Oblique: the tangential part passes, the normal part reverses and shrinks by ε; normal sign is irrelevant.
    out = bl.racket_rebound([2.0, -5.0, 1.0], np.zeros(3), [0.0, -2.0, 0.0], 0.78)
    np.testing.assert_allclose(out, [2.0, 3.9, 1.0])


def test_mirror_law_moving_racket_normal_incidence():
    # Along n: O = (1+ε) V − ε I, the restitution law in the racket frame.
    out = bl.racket_rebound([0, -5.0, 0], [0, 2.0, 0], [0, 1.0, 0], 0.78)
    np.testing.assert_allclose(out, [0, 1.78 * 2.0 + 0.78 * 5.0, 0])


def test_inverse_mirror_law_round_trip():
    rng = np.random.default_rng(3)
    v_in = rng.normal(size=(50, 3)) * 5
    v_out = rng.normal(size=(50, 3)) * 5
    normal, racket_vel = bl.racket_for_outgoing(v_in, v_out, 0.78)
    assert normal.shape == racket_vel.shape == (50, 3)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), 1.0)
    np.testing.assert_allclose(np.cross(normal, racket_vel), 0.0, atol=1e-12)  # racket moves along n
    np.testing.assert_allclose(bl.racket_rebound(v_in, racket_vel, normal, 0.78), v_out, atol=1e-12)
    with pytest.raises(ValueError):
        bl.racket_for_outgoing([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 0.78)


# ---------------------------------------------------------------------------------------------------- fast paths


def test_hypot_is_pythons_bit_for_bit(python_then_compiled):
    """The kernels' hypot, as Python and compiled, against math.hypot, over the magnitudes a bounce's slip takes
    and far beyond, and its edge cases."""
    rng = np.random.default_rng(11)
    a = rng.normal(size=200_000) * 10.0 ** rng.uniform(-12, 6, 200_000)
    b = rng.normal(size=200_000) * 10.0 ** rng.uniform(-12, 6, 200_000)
    pairs = [*zip(a.tolist(), b.tolist()), (0.0, 0.0), (3.0, 4.0), (-5e-324, 0.0), (1e-310, 3e-310),
             (1e308, 1e308), (0.0, -2.0)]
    def hypots():
        return [compiled.hypot(x, y) for x, y in pairs], compiled.hypot(math.inf, math.nan), compiled.hypot(1.0, math.nan)

    for values, inf, nan in python_then_compiled(hypots):
        assert values == [math.hypot(x, y) for x, y in pairs]
        assert inf == math.inf and math.isnan(nan)


def _kernel_cases() -> list:
    rng = np.random.default_rng(12)
    m = bl._model_constants(BallModel(buoyancy=True, table_friction=0.15))
    out = []
    for i in range(150):
        start = (rng.uniform(-0.8, 0.8), rng.uniform(-1.0, 2.0), rng.uniform(0.8, 1.5), rng.uniform(-2, 2),
                 rng.uniform(-12, -2), rng.uniform(-4, 3), *rng.uniform(-300, 300, 3))
        found, t, s, w, rows = fk.crossing(*map(float, start), -2.2 if i % 2 else 0.3, -1 if i % 2 else 1, 1.5,
                                           0.04, True, m)
        many = fk.crossings(*map(float, start), np.array([0.3, -0.6, -1.2, -2.2]), -1, 1.5, 0.04, True, m)
        final, rows2 = fk.propagate_final(*map(float, start), 0.9, 0.02, True, m)
        frames = fk.positions_at(*map(float, start), 0.1, 0.1 + np.cumsum(rng.uniform(0.004, 0.006, 30)), 0.02, m)
        out.append([found, t, list(s), list(w), rows.tolist(), list(final), rows2.tolist(), frames.tolist(),
                    [part.tolist() for part in many]])
    return out


def test_compiled_kernels_equal_the_python_bit_for_bit(python_then_compiled):
    """Crossings and propagations with bounces, compiled against the same kernels run as Python: the same floats,
    not close ones (numba without fast-math contracts no multiply-add into an FMA and reorders nothing)."""
    python, fast = python_then_compiled(_kernel_cases)
    assert fast == python
    assert sum(len(case[6]) > 0 for case in fast) > 30   # bounces among them
    assert sum(case[0] for case in fast) > 30            # and crossings


def _plane_crossing_by_advance(pos, vel, spin, model, plane_y, direction, max_time, dt):
    """plane_crossing as the plain loop of `advance` steps, one Python call a step (what the crossing kernel's
    loop must reproduce exactly): (time, state, spin, bounce rows) or None."""
    m = bl._model_constants(model)
    s, w = (*map(float, pos), *map(float, vel)), tuple(map(float, spin))
    c, t, nb = fk.coefficients(w, m), 0.0, 0
    rows = np.empty((200, fk.BOUNCE_COLUMNS))
    while t < max_time:
        h = min(dt, max_time - t)
        if h <= 1e-12:
            break
        crossed, s, w, c, t, nb = fk.advance(s, w, c, t, h, True, True, plane_y, direction, fk.rk4(s, h, c), m,
                                             rows, nb)
        if crossed:
            return t, s, w, rows[:nb]
    return None


def test_plane_crossing_fast_path_is_bit_identical_to_the_step_loop():
    rng = np.random.default_rng(8)
    model = BallModel(buoyancy=True)
    n_bounced = n_none = 0
    for i in range(400):
        pos = [rng.uniform(-1.0, 1.0), rng.uniform(-1.5, 2.5), rng.uniform(0.7, 1.6)]
        vel = [rng.uniform(-2.0, 2.0), rng.uniform(-12.0, 3.0), rng.uniform(-4.0, 4.0)]
        spin = rng.uniform(-300.0, 300.0, 3)
        plane_y, direction = (-2.22, -1) if i % 3 else (0.5, 1)
        max_time, dt = (2.0, bl.DEFAULT_DT) if i % 2 else (0.77, 0.03)  # a cut last step
        fast = bl.plane_crossing(pos, vel, spin, model, plane_y, direction, max_time=max_time, dt=dt)
        ref = _plane_crossing_by_advance(pos, vel, spin, model, plane_y, direction, max_time, dt)
        assert (fast is None) == (ref is None)
        if fast is None:
            n_none += 1
            continue
        n_bounced += fast.n_bounces > 0
        t, s, w, rows = ref
        assert fast.time == t
        assert fast.position.tolist() == list(s[:3]) and fast.velocity.tolist() == list(s[3:])
        assert fast.spin.tolist() == list(w)
        assert [(b.time, b.position.tolist()) for b in fast.bounces] == [(r[0], r[1:4]) for r in rows.tolist()]
    assert n_bounced > 20 and n_none > 20


def test_the_crossings_of_many_planes_from_one_flight_are_each_planes_own_bit_for_bit():
    """`crossings_floats` (the hitting point's ~18 candidate planes a frame from one integration) against each
    plane's own step loop: the same time, state, spin and bounce rows, or None alike; planes crossed in the same
    step, in a step with a bounce, after a bounce, and never."""
    rng = np.random.default_rng(21)
    model = BallModel(buoyancy=True, table_friction=0.15)
    planes = np.round(-0.6 - 0.1 * np.arange(18), 10)   # the default hitting region, from the net side
    counts = {"found": 0, "none": 0, "after a bounce": 0}
    for i in range(150):
        pos = [rng.uniform(-0.8, 0.8), rng.uniform(-1.2, 1.5), rng.uniform(0.8, 1.4)]
        vel = [rng.uniform(-2.0, 2.0), rng.uniform(-12.0, -2.0), rng.uniform(-4.0, 3.0)]
        spin = rng.uniform(-300.0, 300.0, 3)
        max_time, dt = (1.2, bl.DEFAULT_DT) if i % 3 else (0.53, 0.03)  # a coarse step crosses several planes
        start = bl.start_floats([*pos, *vel, *spin])
        batch = bl.crossings_floats(start, model, planes, -1, max_time=max_time, dt=dt)
        for plane_y, got in zip(planes, batch):
            ref = _plane_crossing_by_advance(pos, vel, spin, model, float(plane_y), -1, max_time, dt)
            assert (got is None) == (ref is None)
            if got is None:
                counts["none"] += 1
                continue
            counts["found"] += 1
            counts["after a bounce"] += len(got[3]) > 0
            t, s_ref, w, rows = ref
            assert got[0] == t and list(got[1]) == list(s_ref) and list(got[2]) == list(w)
            assert got[3].tolist() == rows.tolist()
    assert counts["found"] > 500 and counts["none"] > 100 and counts["after a bounce"] > 100


def test_the_float_crossing_is_the_vacuum_closed_form_and_plane_crossing_itself():
    """`crossing_floats` (the ball filter's path) from the 9 floats of a state: in vacuum the crossing of y = -0.5
    is where the parabola puts it; with drag, spin and a bounce, the very floats of `plane_crossing`."""
    p0, v0 = [0.1, 1.0, 1.2], [0.3, -5.0, 1.0]
    t, s, w, rows = bl.crossing_floats(bl.start_floats([*p0, *v0, 0.0, 0.0, 0.0]), VACUUM, -0.5, bounce=False)
    assert t == pytest.approx(1.5 / 5.0, abs=1e-9)
    pos, vel = vacuum_state(p0, v0, 1.5 / 5.0)
    assert np.allclose(s[:3], pos, atol=1e-9) and np.allclose(s[3:], vel, atol=1e-9)
    assert w == (0.0, 0.0, 0.0) and len(rows) == 0
    spin = [-20.0, 35.0, 5.0]
    ref = bl.plane_crossing(p0, [0.3, -5.0, -1.0], spin, MODEL, -1.6)
    t, s, w, rows = bl.crossing_floats(bl.start_floats([*p0, 0.3, -5.0, -1.0, *spin]), MODEL, -1.6)
    assert ref.n_bounces == len(rows) == 2   # one on each half
    assert (t, list(s), list(w)) == (ref.time, [*ref.position.tolist(), *ref.velocity.tolist()], ref.spin.tolist())
    assert bl.crossing_floats(bl.start_floats([*p0, *v0, 0.0, 0.0, 0.0]), MODEL, 3.0) is None   # behind it


def test_a_non_finite_start_is_refused_naming_the_vector():
    with pytest.raises(ValueError, match="vel must be finite"):
        bl.start_floats([0.0, 1.0, 1.0, 0.0, math.nan, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="spin must be 3 numbers"):
        bl.start_floats([0.0] * 8)


def test_the_landing_function_is_the_vacuum_closed_form_and_propagate_state_itself():
    p0, w0 = [0.0, -1.7, 1.0], [30.0, -10.0, 4.0]
    vacuum = bl.landing_function(p0, [0.0, 0.0, 0.0], 0.45, VACUUM)
    assert np.allclose(vacuum(np.array([0.2, 5.0, 1.5])), vacuum_state(p0, [0.2, 5.0, 1.5], 0.45)[0], atol=1e-12)
    landing = bl.landing_function(p0, w0, 0.45, MODEL)
    rng = np.random.default_rng(3)
    for vel in rng.uniform([-1.0, 3.0, -1.0], [1.0, 8.0, 3.0], (50, 3)):
        assert landing(vel).tolist() == bl.propagate_state(p0, vel, w0, 0.45, MODEL, bounce=False)[0].tolist()
    with pytest.raises(ValueError, match="vel must be finite"):
        landing(np.array([0.0, np.inf, 0.0]))


def test_positions_frame_to_frame_are_the_parabola_and_the_step_by_step_propagation():
    """One kernel call for a filter's frame-to-frame prediction: in vacuum the parabola at every time; with drag,
    spin and a bounce the very floats of `propagate_state` from each time to the next; a gap that runs backwards
    is refused as `propagate_state` refuses it."""
    times = 0.3 + np.cumsum(np.full(40, 0.005) + np.linspace(0.0, 1e-3, 40))   # jittered frames
    p0, v0 = [0.1, 1.0, 1.2], [0.2, -4.0, 0.5]
    vacuum = bl.positions_frame_to_frame(p0, v0, [0.0, 0.0, 0.0], 0.3, times, VACUUM, 0.02)
    assert np.allclose(vacuum, [vacuum_state(p0, v0, t - 0.3)[0] for t in times], atol=1e-9)
    spin = [30.0, -20.0, 5.0]
    got = bl.positions_frame_to_frame(p0, [0.2, -4.0, -2.0], spin, 0.3, times, MODEL, 0.02)
    s, t, expected, bounces = (p0, [0.2, -4.0, -2.0], spin), 0.3, [], 0
    for ti in times:
        p, v, w, b = bl.propagate_state(*s, ti - t, MODEL, dt=min(max(ti - t, 1e-6), 0.02))
        s, t, bounces = (p, v, w), ti, bounces + len(b)
        expected.append(p.tolist())
    assert bounces == 1 and got.tolist() == expected
    with pytest.raises(ValueError, match="duration must be non-negative"):
        bl.positions_frame_to_frame(p0, v0, spin, 0.3, times[::-1], MODEL, 0.02)


def test_off_table_shortcut_agrees_with_locating_the_contact():
    """`_off_table_throughout` only answers "no bounce" when locating the contact would find it beside the table."""
    rng = np.random.default_rng(9)
    model = BallModel(buoyancy=True)
    skipped = 0
    for _ in range(3000):
        s0 = (rng.uniform(-1.5, 1.5), rng.uniform(-2.5, 2.5), model.contact_height + rng.uniform(0.0, 0.05),
              rng.uniform(-5, 5), rng.uniform(-12, 12), rng.uniform(-6, -0.5))
        m = bl._model_constants(model)
        c = fk.coefficients(tuple(rng.uniform(-300, 300, 3).tolist()), m)
        h = 0.04
        s1 = fk.rk4(s0, h, c)
        g0, g1 = s0[2] - model.contact_height, s1[2] - model.contact_height
        if not (g0 > 0 >= g1) or not fk.off_table_throughout(s0, h, c, m):
            continue
        skipped += 1
        _, s = fk.locate(s0, g0, g1, h, 2, model.contact_height, c)
        assert not fk.over_table(s, m)
    assert skipped > 100


# ------------------------------------------------------------------------------------------- the real table
# The brain's belief of the real table (configs/real_table.toml) against DeepMind's identified MuJoCo model of
# it (docs/real_table.md): the same incoming ball bounced in their model, gravity and air off.

REAL_TABLE_ROOT = Path(__file__).resolve().parents[1]


def identified_bounce(model, data, vel, spin, contact_z):
    import mujoco

    mujoco.mj_resetData(model, data)
    data.qpos[:3], data.qvel[:3], data.qvel[3:] = (0.0, -0.5, contact_z + 0.005), vel, spin
    for _ in range(100):
        mujoco.mj_step(model, data)
        if data.ncon == 0 and data.qvel[2] > 0:
            break
    return data.qvel[:3].copy()


def test_real_table_belief_bounces_real_serves_as_the_identified_model():
    import mujoco

    from wam_tt import config, validation
    from wam_tt.world.launcher import load_ball_states

    cfg = config.load(REAL_TABLE_ROOT / "configs" / "identified_table.toml")
    belief = bl.from_config(cfg)
    model = validation.identified_model(cfg)
    data = mujoco.MjData(model)
    serves = load_ball_states(REAL_TABLE_ROOT / "data" / "real_serves.json", cfg)[::225]
    # each serve as it arrives at its first bounce in their model, then bounced there with gravity and air off
    arrivals = [validation.track_events(validation.roll_identified(cfg, model, data, s), cfg).bounces[0].vel_in
                for s in serves]
    model.opt.gravity[:] = 0.0
    model.opt.density = 0.0
    their_cor = []
    for serve, vel in zip(serves, arrivals):
        theirs = identified_bounce(model, data, vel, serve.spin, belief.contact_height)
        ours, _ = bl.table_bounce(vel, serve.spin, belief)
        speed_in = np.linalg.norm(vel[:2])
        ratios = (np.linalg.norm(ours[:2]) / speed_in, np.linalg.norm(theirs[:2]) / speed_in)
        assert abs(ratios[0] - ratios[1]) < 0.02, (vel, serve.spin, ratios)
        their_cor.append(theirs[2] / -vel[2])
    # their spring contact's COR scatters with the arrival phase against the step (0.96-1.01); its median is ours
    assert np.median(their_cor) == pytest.approx(belief.table_cor, abs=0.01)
    assert belief.effective_gravity == 9.81   # no buoyancy, as in their model


def test_the_ittf_default_belief_is_not_the_real_table():
    # the check above has teeth: the default friction 0.2 takes twice as much speed along the table
    model = BallModel(table_cor=0.97)
    vel = 5.5 * np.array([0.0, -math.cos(0.52), -math.sin(0.52)])
    out, _ = bl.table_bounce(vel, np.zeros(3), model)
    assert np.linalg.norm(out[:2]) / np.linalg.norm(vel[:2]) < 0.8   # the identified model keeps 0.86-0.89
