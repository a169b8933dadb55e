"""The ball filter against ground truth: MuJoCo flights seen through the camera rig, gaps, outliers, new balls."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from run_cli import script

from wam_tt import ballistics, belief, config
from wam_tt.camera_model import Frame
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.perception import BallFilter, Point3, Tracker
from wam_tt.world.launcher import Launcher

ROOT = Path(__file__).resolve().parent.parent
PLANE_Y = -2.22


def _bench_module():
    return script("bench_perception")


@pytest.fixture(scope="module")
def bench():
    return _bench_module()


@pytest.fixture(scope="module")
def cfg():
    # the filter against MuJoCo in the world the brain believes (the realistic one's figures: bench_perception),
    # the arm mounted as the MPI setup has it, behind the plane the flights are predicted to (y = -2.0 m)
    return config.load(CONFIGS_DIR / "mpi_plane.toml", ['realism.profile="ideal"'])


@pytest.fixture(scope="module")
def flights(bench, cfg):
    """World-side recordings of launcher flights (truth at 1 kHz, camera frames at 200 Hz)."""
    b = bench.Bench(cfg)
    launcher = Launcher(cfg.launcher)
    out = [b.record(launcher.sample(seed), seed, PLANE_Y) for seed in range(8)]
    return [f for f in out if f.crossing_time is not None]


def test_hitting_point_150ms_before_the_plane(bench, cfg, flights):
    assert len(flights) >= 6
    results = [bench.replay_brain(cfg, f, PLANE_Y, lead_times=(0.15,)) for f in flights]
    preds = [r["pred"][0.15] for r in results]
    assert all(p is not None for p in preds)
    pos = np.array([p[0] for p in preds])
    timing = np.array([p[1] for p in preds])
    assert np.median(pos) <= 0.015
    assert pos.max() <= 0.04
    assert np.median(timing) <= 0.005


def _bounce_time(flight):
    """Ground truth: when MuJoCo's ball turns upward on the robot's half (its bounce there)."""
    vz = flight.vel[:, 2]
    i = np.flatnonzero((vz[:-1] < 0) & (vz[1:] >= 0) & (flight.pos[1:, 1] < 0))
    return flight.times[i[0] + 1]


def _through_the_bounce(cfg, flight, lead):
    """Replay a flight's frames to the brain: the crossing it predicts once the estimate is `lead` before the true
    bounce, and the filter's velocity error against MuJoCo's at each fused frame after the bounce."""
    t_bounce = _bounce_time(flight)
    tracker = Tracker(belief.of(cfg))
    before, after = None, []
    for f in sorted(flight.frames, key=lambda f: f.delivery_time):
        filt = tracker.filter
        if before is None and filt.tracking and filt.time > t_bounce - lead:
            before = (t_bounce - filt.time, tracker.predict_crossing(PLANE_Y))
        if tracker.process(f) and filt.time > t_bounce:
            k = round((filt.time - flight.times[0]) / cfg.physics.timestep)
            after.append((filt.time - t_bounce, np.linalg.norm(filt.velocity - flight.vel[k])))
    return before, np.array(after)


def test_crossing_predicted_before_the_bounce_matches_mujoco(cfg, flights):
    """Asked 45-50 ms before the ball bounces on the robot's half, the predicted crossing of the hitting plane
    (after that bounce) agrees with MuJoCo's. Measured over the 8 flights: position error 4-39 mm (median 17),
    time 0.5-13 ms (median 8); a prediction that flies through the table instead is 1.3-1.7 m and 65-120 ms off."""
    pos_err, time_err = [], []
    for flight in flights:
        (ahead, pred), _ = _through_the_bounce(cfg, flight, lead=0.05)
        assert 0.04 < ahead <= 0.05   # the bounce is still ahead of the estimate
        assert pred is not None and pred.n_bounces == 1
        pos_err.append(np.linalg.norm(pred.position - flight.crossing_pos))
        time_err.append(abs(pred.time - flight.crossing_time))
    assert np.median(pos_err) < 0.025 and max(pos_err) < 0.06
    assert np.median(time_err) < 0.015 and max(time_err) < 0.025


def test_velocity_right_after_the_bounce_matches_mujoco(cfg, flights):
    """10-30 ms after the bounce (4 frames a flight), the filter's velocity is MuJoCo's within 0.45 m/s of ~5 m/s
    (measured 0.02-0.34 m/s, median 0.13: the bounce model's own error against MuJoCo and the unknown spin); a
    filter whose prediction does not bounce is off by ~6 m/s there."""
    errors = []
    for flight in flights:
        _, after = _through_the_bounce(cfg, flight, lead=0.05)
        window = after[(after[:, 0] >= 0.01) & (after[:, 0] <= 0.03)]
        assert len(window) >= 2
        errors.extend(window[:, 1])
    assert np.median(errors) < 0.2
    assert max(errors) < 0.45


def _replay_errors(cfg, flight, drop):
    """Filter position error against truth at every fused frame, with detections removed by ``drop``."""
    tracker = Tracker(belief.of(cfg))
    errs = []
    for f in sorted(flight.frames, key=lambda f: f.delivery_time):
        kept = tuple(m for m in f.detections if not drop(m))
        if tracker.process(Frame(f.capture_time, f.delivery_time, kept)) or tracker.filter.tracking:
            if tracker.filter.time is None:
                continue
            k = round((f.capture_time - flight.times[0]) / cfg.physics.timestep)
            tracker.filter.predict(f.capture_time)
            errs.append((f.capture_time, np.linalg.norm(tracker.filter.position - flight.pos[k])))
    return np.array(errs)


@pytest.mark.parametrize("cameras", [{0}, {0, 1, 2, 3}], ids=["one camera", "all cameras"])
def test_tracking_survives_100ms_without_cameras(cfg, flights, cameras):
    """A camera (or, harder, the whole rig) lost for 100 ms around the bounce: error < 3 cm, then recovered."""
    for flight in flights[:4]:
        t0 = flight.times[0] + 0.40

        def drop(m, t0=t0):
            return m.camera in cameras and t0 <= m.capture_time < t0 + 0.1

        errs = _replay_errors(cfg, flight, drop)
        tracked = errs[errs[:, 0] > flight.times[0] + 0.15]
        assert tracked[:, 1].max() < 0.03
        after = errs[(errs[:, 0] > t0 + 0.15) & (errs[:, 0] < flight.crossing_time)]
        assert np.median(after[:, 1]) < 0.005


def _points(model, state, t0, duration, sigma, rng):
    traj = ballistics.propagate(state.pos, state.vel, state.spin, duration, model, dt=0.005)
    cov = np.eye(3) * sigma**2
    return traj, [Point3(x + rng.normal(0, sigma, 3), cov, (0, 1, 2, 3), t0 + t, 0.5)
                  for t, x in zip(traj.times, traj.positions)]


def test_outlier_gated_and_new_ball_picked_up(cfg):
    model = ballistics.from_config(cfg)
    rng = np.random.default_rng(5)
    filt = BallFilter(cfg.perception, model, cfg.racket.thickness / 2)
    launcher = Launcher(cfg.launcher)
    traj_a, pts_a = _points(model, launcher.sample(1), 0.0, 0.5, 0.002, rng)
    for p in pts_a[:60]:
        filt.update(p)
    # a false point 15 cm off, reported as precise: gated, estimate untouched
    bad = dataclasses.replace(pts_a[60], position=pts_a[60].position + [0.0, 0.0, 0.15])
    assert not filt.update(bad)
    assert np.linalg.norm(filt.position - traj_a.positions[60]) < 0.01
    # a new ball appears elsewhere while the old track is fresh: after a few inconsistent points, a new track
    traj_b, pts_b = _points(model, launcher.sample(2), pts_a[60].time + 0.005, 0.4, 0.002, rng)
    for p in pts_b:
        p.position[0] += 0.5
        filt.update(p)
    assert filt.n_inits == 2
    truth_b = traj_b.positions[-1] + [0.5, 0.0, 0.0]
    assert np.linalg.norm(filt.position - truth_b) < 0.01


def test_racket_contact_resets_the_velocity_by_the_mirror_law(cfg):
    model = ballistics.from_config(cfg)
    rng = np.random.default_rng(9)
    filt = BallFilter(cfg.perception, model, cfg.racket.thickness / 2)
    ball = Launcher(cfg.launcher).sample(3)
    c = ballistics.plane_crossing(ball.pos, ball.vel, ball.spin, model, PLANE_Y)
    _, pts = _points(model, ball, 0.0, c.time - 0.03, 0.002, rng)
    for p in pts:
        filt.update(p)
    normal = np.array([0.0, 1.0, 0.3]) / np.linalg.norm([0.0, 1.0, 0.3])
    racket_v = np.array([0.0, 2.0, 0.5])
    # the brain's racket, placed (from its own kinematics) where the ball will be at the crossing
    assert not filt.racket_contact(c.time - 0.02, c.position, normal, racket_v, 0.076)
    assert filt.racket_contact(c.time, c.position, normal, racket_v, 0.076)
    expected = ballistics.racket_rebound(c.velocity, racket_v, normal, model.racket_cor)
    assert filt.velocity == pytest.approx(expected, abs=0.1)
    assert filt.velocity[1] > 0  # going back to the opponent


@pytest.mark.parametrize("thickness", [0.024, 0.05])
def test_racket_contact_uses_the_configured_blade_thickness(cfg, thickness):
    """The ball touches the blade when its centre is r + thickness/2 from the blade's mid-plane, with the
    thickness of `racket.thickness` (the brain's belief of its racket), whatever the configured value."""
    cfg = dataclasses.replace(cfg, racket=dataclasses.replace(cfg.racket, thickness=thickness))
    model = ballistics.from_config(cfg)
    ball = Launcher(cfg.launcher).sample(3)
    c = ballistics.plane_crossing(ball.pos, ball.vel, ball.spin, model, PLANE_Y)
    normal = np.array([0.0, 1.0, 0.3]) / np.linalg.norm([0.0, 1.0, 0.3])
    reach = model.radius + thickness / 2   # centre-to-mid-plane distance at first touch
    for gap, touches in ((reach - 0.002, True), (reach + 0.002, False)):
        tracker = Tracker(belief.of(cfg))
        _, pts = _points(model, ball, 0.0, c.time - 0.03, 0.0005, np.random.default_rng(9))
        for p in pts:
            tracker.filter.update(p)
        # the blade placed `gap` behind the ball the filter expects at the crossing
        centre = tracker.filter.position_at(c.time) - gap * normal
        assert tracker.racket_contact(c.time, centre, normal, np.zeros(3), cfg.racket.radius) is touches, gap



@pytest.mark.parametrize("period", [0.002, 0.01])
def test_racket_beyond_skips_only_checks_that_cannot_touch(cfg, period):
    """A blade swung through the ball's path: the checks the brain skips while the ball is far out of the
    racket's reach (`racket_beyond`) change nothing. The skipping filter meets the ball at the same check as
    one that checks every period, and leaves the same estimate; most checks are skipped. At 10 ms a check the
    ball passes through the blade between two checks (it is seen crossing, not touching)."""
    model = ballistics.from_config(cfg)
    ball = Launcher(cfg.launcher).sample(3)
    c = ballistics.plane_crossing(ball.pos, ball.vel, ball.spin, model, PLANE_Y)
    _, pts = _points(model, ball, 0.0, c.time - 0.01, 0.002, np.random.default_rng(9))
    every, skipping = (BallFilter(cfg.perception, model, cfg.racket.thickness / 2) for _ in range(2))
    normal = np.array([0.0, 1.0, 0.3]) / np.linalg.norm([0.0, 1.0, 0.3])
    racket_v = np.array([0.0, 2.0, 0.5])
    # the reach: a sphere about the blade's path, which the blade never leaves
    reach_centre, reach_radius = c.position - np.array([0.0, 0.6, 0.0]), 0.9
    met, skipped, checks = {}, 0, 0
    for k in range(round(0.8 / period)):
        t = c.time - 0.7 + k * period
        while pts and pts[0].time <= t:   # the frames delivered by now
            every.update(pts[0])
            skipping.update(pts.pop(0))
        # held, then swung through the ball's crossing when the ball is there
        centre = c.position + racket_v * max(t - c.time, -0.3)
        assert np.linalg.norm(centre - reach_centre) < reach_radius
        checks += 1
        if every.racket_contact(t, centre, normal, racket_v, 0.076):
            met.setdefault("every", k)
        if skipping.racket_beyond(t, reach_centre, reach_radius):
            skipped += 1
        elif skipping.racket_contact(t, centre, normal, racket_v, 0.076):
            met.setdefault("skipping", k)
    assert "every" in met and met["skipping"] == met["every"]
    assert np.array_equal(skipping.kf.x, every.kf.x) and np.array_equal(skipping.kf.P, every.kf.P)
    assert skipped > checks / 3


def test_beyond_is_a_bound_of_the_predicted_flight(cfg):
    """`beyond` says a ball is farther than a distance only where the filter's own prediction (bounces on the
    table included) puts it farther: random states about the table, up to 40 ms ahead, each against a centre on
    the line of its motion just inside the distance (never to be claimed: a bound too tight by gravity's or a
    bounce's share would claim some) and one beyond it (claimed where the bound allows)."""
    model = ballistics.from_config(cfg)
    filt = BallFilter(cfg.perception, model, cfg.racket.thickness / 2)
    rng = np.random.default_rng(4)
    _, pts = _points(model, Launcher(cfg.launcher).sample(1), 0.0, 0.1, 0.001, rng)
    for p in pts:
        filt.update(p)
    claimed = 0
    for _ in range(2000):
        # just over the table (a bounce within the look-ahead), fast, spinning
        filt.kf.x[:, 0] = np.concatenate([rng.uniform([-0.7, -1.3, 0.78], [0.7, 1.3, 0.85]),
                                          rng.uniform(-12.0, 12.0, 3), rng.uniform(-150.0, 150.0, 3)])
        t = filt.time + rng.uniform(0.0, 0.04)
        ahead = filt.position_at(t)
        moved = ahead - filt.position
        along = moved / max(np.linalg.norm(moved), 1e-12)
        distance = rng.uniform(0.0, 0.3)
        inside = ahead + (distance - rng.uniform(0.0, 0.01)) * along
        assert not filt.beyond(t, inside, distance)
        outside = ahead + (distance + rng.uniform(0.0, 0.5)) * along
        claimed += filt.beyond(t, outside, distance)
    assert claimed > 200


def test_crossing_prediction_covariance_is_consistent(cfg):
    """The predicted time spread is of the size of the actual error (within a factor of a few)."""
    model = ballistics.from_config(cfg)
    rng = np.random.default_rng(2)
    ratios = []
    for seed in range(10):
        ball = Launcher(cfg.launcher).sample(seed)
        truth = ballistics.plane_crossing(ball.pos, ball.vel, ball.spin, model, PLANE_Y)
        filt = BallFilter(cfg.perception, model, cfg.racket.thickness / 2)
        _, pts = _points(model, ball, 0.0, truth.time - 0.2, 0.003, rng)
        for p in pts:
            filt.update(p)
        pred = filt.predict_crossing(PLANE_Y)
        ratios.append(abs(pred.time - truth.time) / pred.time_std)
    assert np.median(ratios) < 3.0
    assert pred.position[1] == pytest.approx(PLANE_Y)


def test_fused_update_is_filterpys_update():
    """BallFilter's update step (`_kalman_update`) leaves the filterpy object as `KalmanFilter.update` would."""
    from filterpy.kalman import KalmanFilter

    from wam_tt.perception.ball_filter import _H, _kalman_update

    rng = np.random.default_rng(4)
    for _ in range(50):
        a = rng.normal(size=(9, 9))
        p = a @ a.T + 0.1 * np.eye(9)
        b = rng.normal(size=(3, 3)) * 1e-3
        r = b @ b.T + 1e-6 * np.eye(3)
        x = rng.normal(size=(9, 1))
        z = rng.normal(size=3)
        ref, ours = KalmanFilter(dim_x=9, dim_z=3), KalmanFilter(dim_x=9, dim_z=3)
        for kf in (ref, ours):
            kf.H, kf.x, kf.P = _H, x.copy(), p.copy()
        ref.update(z[:, None], R=r)
        _kalman_update(ours, z, r)
        for name in ("x", "P", "y", "S", "SI", "K", "z", "x_post", "P_post"):
            np.testing.assert_allclose(getattr(ours, name), getattr(ref, name), rtol=1e-9, atol=1e-12, err_msg=name)
        assert ours.log_likelihood == pytest.approx(ref.log_likelihood, rel=1e-9)


def test_a_crossing_asked_for_until_a_time_is_the_full_horizons_crossing(cfg):
    """`predict_crossing(until=...)` integrates a shorter horizon: a crossing up to `until` must be the full
    2 s prediction's crossing bit for bit (bounces before it included); a later one may be missing, never early."""
    model = ballistics.from_config(cfg)
    rng = np.random.default_rng(11)
    filt = BallFilter(cfg.perception, model, cfg.racket.thickness / 2)
    filt.tracking, filt.time = True, 0.37
    compared = later = 0
    for _ in range(300):
        # balls coming in (some bouncing on the robot's half first) and balls flying away
        pos = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-1.5, 1.5), rng.uniform(0.8, 1.3)])
        vel = np.array([rng.uniform(-1, 1), rng.choice([-1, 1]) * rng.uniform(2, 7), rng.uniform(-3, 2)])
        filt.kf.x = np.concatenate([pos, vel, rng.normal(0, 60, 3)])[:, None]
        a = rng.normal(size=(9, 9)) * 1e-2
        filt.kf.P = a @ a.T
        full = filt.predict_crossing(PLANE_Y)
        # half of the horizons end just after the crossing, in the integration step that holds it
        near = full is not None and rng.random() < 0.5
        until = full.time + rng.uniform(0.0, 0.04) if near else filt.time + rng.uniform(0.0, 1.5)
        short = filt.predict_crossing(PLANE_Y, until=until)
        if full is not None and full.time <= until:
            compared += 1
            assert short is not None and short.time == full.time and short.n_bounces == full.n_bounces
            for name in ("position", "velocity", "position_cov"):
                np.testing.assert_array_equal(getattr(short, name), getattr(full, name))
            assert short.bounce_y == full.bounce_y and short.time_std == full.time_std
        else:
            later += 1
            assert short is None or short.time > until
    assert compared > 50 and later > 50


def test_flight_jacobian_matches_finite_differences_and_its_python(python_then_compiled):
    """Φ of a 5 ms flight step against central differences of the propagation (drag, Magnus, no bounce), and the
    compiled kernel against its Python, float for float."""
    from wam_tt.perception import ball_filter

    model = ballistics.BallModel()
    filt = BallFilter(belief.of(config.from_dict({})).perception, model, 0.01)
    rng = np.random.default_rng(5)
    dt = 0.005
    for _ in range(20):
        x = np.concatenate([[0.1, 1.0, 1.2], rng.uniform(-6, 6, 3), rng.uniform(-200, 200, 3)])
        phi = filt._flight_jacobian(x, dt)
        numeric = np.empty((9, 9))
        for i, eps in enumerate([1e-6] * 6 + [1e-3] * 3):
            up, down = x.copy(), x.copy()
            up[i] += eps
            down[i] -= eps
            numeric[:, i] = (filt._propagate(up, dt)[0] - filt._propagate(down, dt)[0]) / (2 * eps)
        # Φ is second order in dt: the velocity block leaves out (dt A)³/6 and beyond, up to 6e-5 for a 10 m/s ball
        # spinning at 300 rad/s; a wrong term of A (drag k |v| dt ~ 7e-3, Magnus C_M |ω| dt ~ 1e-2) is far above
        np.testing.assert_allclose(phi, numeric, atol=1e-4)
        args = (*x[3:].tolist(), model.drag_k, model.magnus, dt)
        python, fast = python_then_compiled(lambda: ball_filter.flight_jacobian(*args))   # noqa: B023
        assert fast == python
