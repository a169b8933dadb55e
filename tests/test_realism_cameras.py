"""The realistic world's cameras (world.camera_truth, world.cameras) and the brain's lens correction, checked
against geometry and statistics: never against the code's own output."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wam_tt import ballistics, belief, config
from wam_tt.camera_model import Measurement, cameras_from_config, distort, undistort
from wam_tt.perception import Tracker, Triangulator
from wam_tt.world import camera_truth
from wam_tt.world.cameras import BurstyMisses, CameraRig, make_rig

CAMERA_SOURCES = camera_truth.SOURCES
# a ball in the middle of the volume every camera sees, and one near the robot (off-centre in every image)
BALL = np.array([0.1, -0.4, 1.0])
OFF_CENTRE = np.array([0.5, -2.0, 0.6])


def realistic(*sources: str, **realism) -> config.Config:
    """The default config in the realistic world with only `sources` on."""
    return config.from_dict({"realism": {"profile": "realistic", "sources": list(sources), **realism}})


def quiet(cfg: config.Config) -> config.Config:
    """`cfg` without the sensor's own noise, dropouts and outliers: only the truth's effects remain."""
    return dataclasses.replace(cfg, perception=dataclasses.replace(cfg.perception, pixel_noise=0.0,
                                                                     dropout_rate=0.0, outlier_rate=0.0))


def pinhole_pixel(cam, x) -> np.ndarray:
    """Ground truth: the homogeneous projection P X of the pinhole, then the lens by its formula."""
    h = cam.projection @ np.append(x, 1.0)
    cx, cy = cam.centre
    xn, yn = (h[0] / h[2] - cx) / cam.focal, (h[1] / h[2] - cy) / cam.focal
    s = 1.0 + cam.k1 * (xn * xn + yn * yn)
    return np.array([cam.focal * xn * s + cx, cam.focal * yn * s + cy])


# ------------------------------------------------------------------------------------------------ the lens


@pytest.mark.parametrize("k1", [0.05, 0.1, -0.05])
def test_distortion_is_the_radial_formula_and_undistortion_its_exact_inverse(k1):
    f, cx, cy = 400.0, 320.0, 240.0
    us, vs = np.meshgrid(np.linspace(0.0, 640.0, 33), np.linspace(0.0, 480.0, 25))
    for u, v in zip(us.ravel(), vs.ravel()):
        x, y = (u - cx) / f, (v - cy) / f
        xd, yd = distort(x, y, k1)
        # the radius scales by 1 + k1 r^2 and the direction is kept
        r, rd = math.hypot(x, y), math.hypot(xd, yd)
        assert rd == pytest.approx(r * (1 + k1 * r * r), abs=1e-15)
        assert xd * y == pytest.approx(yd * x, abs=1e-15)
        # a detected pixel undistorted and distorted again lands on itself, and a pinhole pixel comes back
        xu, yu = undistort(x, y, k1)
        xr, yr = distort(xu, yu, k1)
        assert math.hypot(f * (xr - x), f * (yr - y)) < 1e-9
        xb, yb = undistort(xd, yd, k1)
        assert math.hypot(f * (xb - x), f * (yb - y)) < 1e-9


def test_a_pinhole_lens_changes_nothing():
    assert undistort(0.3, -0.2, 0.0) == (0.3, -0.2)
    cam = cameras_from_config(dataclasses.replace(config.from_dict({}).perception, distortion=0.0))[0]
    assert cam.undistort_pixel(101.25, 77.5) == (101.25, 77.5)


def test_triangulation_undoes_the_true_lens_and_a_wrong_k1_costs_millimetres():
    p = config.from_dict({}).perception
    true = cameras_from_config(dataclasses.replace(p, distortion=0.05))
    points = [OFF_CENTRE, np.array([-0.5, -1.5, 1.3]), np.array([0.6, 1.2, 0.9])]
    errors = {}
    for k1 in (0.05, 0.055):
        tri = Triangulator(cameras_from_config(dataclasses.replace(p, distortion=k1)))
        errors[k1] = []
        for x in points:
            dets = [Measurement(c.index, *pinhole_pixel(c, x), 0.0) for c in true]
            point = tri.triangulate(dets)
            assert point is not None and point.cameras == (0, 1, 2, 3)
            errors[k1].append(np.linalg.norm(point.position - x))
    assert max(errors[0.05]) < 1e-6
    # 10 % off k1 moves a pixel at r ~ 0.5 (normalised) by ~0.25 px, i.e. a few mm at 3-4 m
    assert 1e-4 < max(errors[0.055]) < 0.02


def test_the_brain_calibrates_with_its_belief_of_the_lens():
    cfg = config.from_dict({"perception": {"distortion": 0.07}})
    tracker = Tracker(belief.of(cfg))
    assert [c.k1 for c in tracker.triangulator.cameras] == [0.07] * 4


def test_the_ideal_world_has_the_calibrated_lens():
    """Without a camera source the world's lenses are the calibrated ones: the brain triangulates exactly."""
    cfg = quiet(realistic("ball"))
    rig = make_rig(cfg, np.random.default_rng(0), camera_truth.draw(cfg, 0))
    assert [c.k1 for c in rig.cameras] == [cfg.perception.distortion] * 4
    point = Tracker(belief.of(cfg)).triangulator.triangulate(rig.capture(OFF_CENTRE, 0.0).detections)
    assert np.linalg.norm(point.position - OFF_CENTRE) < 1e-9


# ------------------------------------------------------------------------------------------------ calibration


def _rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a @ b.T) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def test_true_poses_intrinsics_and_lenses_lie_in_the_drawn_ranges():
    base = realistic("camera_pose", "intrinsics", "distortion")
    calibrated = cameras_from_config(base.perception)
    r = base.realism
    distances, angles, focal, principal, lens = [], [], [], [], []
    for installation in range(25):
        cfg = dataclasses.replace(base, realism=dataclasses.replace(r, installation=installation))
        for cal, true in zip(calibrated, camera_truth.draw(cfg, 0).cameras):
            distances.append(np.linalg.norm(true.position - cal.position))
            angles.append(_rotation_angle_deg(true.rotation, cal.rotation))
            assert true.rotation @ true.rotation.T == pytest.approx(np.eye(3), abs=1e-12)
            focal.append(true.focal / cal.focal - 1.0)
            principal.append(np.subtract(true.centre, cal.centre))
            lens.append(true.k1 / cal.k1 - 1.0)
    distances, angles = np.array(distances), np.array(angles)
    assert r.camera_position_error[0] <= distances.min() and distances.max() <= r.camera_position_error[1]
    assert r.camera_rotation_error[0] - 1e-9 <= angles.min() and angles.max() <= r.camera_rotation_error[1] + 1e-9
    assert np.abs(focal).max() <= r.focal_error
    assert np.abs(principal).max() <= r.principal_point_error
    assert np.abs(lens).max() <= r.distortion_error
    # and they fill the ranges (100 cameras): not stuck at one end
    assert np.ptp(distances) > 0.5 * np.subtract(*r.camera_position_error[::-1])
    assert np.ptp(angles) > 0.5 * np.subtract(*r.camera_rotation_error[::-1])
    assert np.ptp(focal) > r.focal_error and np.ptp(lens) > r.distortion_error


def test_calibration_errors_are_per_installation_not_per_trial():
    cfg = realistic("camera_pose", "intrinsics", "distortion", "timing", "sync")
    a, b = camera_truth.draw(cfg, 1), camera_truth.draw(cfg, 2)
    assert a.describe()["cameras"] == b.describe()["cameras"]
    assert (a.stamp_jitter, a.clock_offset, a.sync_offsets) == (b.stamp_jitter, b.clock_offset, b.sync_offsets)


# ------------------------------------------------------------------------------------------------ timing


def test_stamps_are_off_by_the_clock_offset_and_jitter_by_the_drawn_std():
    cfg = quiet(realistic("timing"))
    truth = camera_truth.draw(cfg, 3)
    rig, plain = make_rig(cfg, np.random.default_rng(1), truth), make_rig(cfg, np.random.default_rng(1), None)
    errors = []
    for i in range(4000):
        t = 0.005 * i
        frame, reference = rig.capture(BALL, t), plain.capture(BALL, t)
        assert frame.delivery_time == reference.delivery_time   # the stamp lies, the arrival does not
        assert all(m.capture_time == frame.capture_time for m in frame.detections)
        errors.append(frame.capture_time - t)
    errors = np.array(errors)
    sigma = truth.stamp_jitter
    assert abs(errors.mean() - truth.clock_offset) < 4 * sigma / math.sqrt(len(errors))
    assert errors.std() == pytest.approx(sigma, rel=0.05)
    assert cfg.realism.timestamp_jitter[0] <= sigma <= cfg.realism.timestamp_jitter[1]
    assert abs(truth.clock_offset) <= cfg.realism.clock_offset


def test_an_unsynchronised_camera_sees_the_ball_where_it_is_at_its_own_exposure():
    cfg = quiet(realistic("sync"))
    truth = camera_truth.draw(cfg, 0)
    offsets = np.array(truth.sync_offsets)
    lo, hi = cfg.realism.sync_offset
    assert np.all((lo <= np.abs(offsets)) & (np.abs(offsets) <= hi))
    rig = make_rig(cfg, np.random.default_rng(0), truth)
    model = ballistics.from_config(cfg)
    pos, vel, spin = np.array([0.2, 1.0, 1.1]), np.array([-0.3, -5.0, 1.0]), np.zeros(3)
    t = 0.1   # the true flight (the analytic model) at the frame's time and at each camera's exposure
    x, v, _, _ = ballistics.propagate_state(pos, vel, spin, t, model, dt=1e-4)
    frame = rig.capture(x, t, None, v)
    assert frame.capture_time == t
    assert len(frame.detections) == 4
    for m in frame.detections:
        seen = ballistics.propagate_state(pos, vel, spin, t + offsets[m.camera], model, dt=1e-4)[0]
        cam = rig.cameras[m.camera]
        # linear extrapolation over <= 1 ms is exact to g d^2 / 2 = 5 um, 5e-4 px here
        assert np.hypot(*(np.array([m.u, m.v]) - pinhole_pixel(cam, seen))) < 2e-3
        assert np.hypot(*(np.array([m.u, m.v]) - pinhole_pixel(cam, x))) > 0.1   # the offset does show


def test_a_rig_that_needs_the_velocity_refuses_to_guess_it():
    cfg = realistic("blur")
    rig = make_rig(cfg, np.random.default_rng(0), camera_truth.draw(cfg, 0))
    assert rig.wants_velocity
    with pytest.raises(ValueError, match="velocity"):
        rig.capture(BALL, 0.0)


# ------------------------------------------------------------------------------------------------ detection


def _bursts(missing: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True."""
    edges = np.diff(np.concatenate([[0], missing.astype(int), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def test_misses_come_in_bursts_at_the_drawn_rate_and_length():
    cfg = quiet(realistic("misses"))
    truth = camera_truth.draw(cfg, 5)
    lo, hi = cfg.realism.miss_rate
    assert all(lo <= rate <= hi for rate in truth.miss_rates)
    lo, hi = cfg.realism.miss_burst
    assert all(lo <= burst <= hi for burst in truth.miss_bursts)
    rig = make_rig(cfg, np.random.default_rng(0), truth)
    n = 100_000
    missing = np.zeros((n, 4), dtype=bool)
    for i in range(n):
        seen = {m.camera for m in rig.capture(BALL, 0.005 * i).detections}
        missing[i] = [k not in seen for k in range(4)]
    for k in range(4):
        rate, burst = truth.miss_rates[k], truth.miss_bursts[k]
        # a Markov chain's mean has the variance of independent frames times (1 + l) / (1 - l), l = 1 - the two
        # transition probabilities; the mean burst length is geometric with std sqrt(burst (burst - 1))
        leave, enter = 1 / burst, rate / (burst * (1 - rate))
        lam = 1 - leave - enter
        sigma_rate = math.sqrt(rate * (1 - rate) / n * (1 + lam) / (1 - lam))
        assert abs(missing[:, k].mean() - rate) < 4 * sigma_rate, k
        runs = _bursts(missing[:, k])
        assert abs(runs.mean() - burst) < 4 * math.sqrt(burst * (burst - 1) / len(runs)), k
    # bursts: far more consecutive misses than independent frames at the same rate would give
    both = (missing[1:] & missing[:-1]).mean(axis=0)
    assert np.all(both > 5 * missing.mean(axis=0) ** 2)


def test_bursty_misses_chain_alone():
    chain = BurstyMisses([0.2], [4.0], np.random.default_rng(9))
    missing = np.array([chain.step()[0] for _ in range(100_000)])
    assert missing.mean() == pytest.approx(0.2, abs=0.01)
    assert _bursts(missing).mean() == pytest.approx(4.0, abs=0.15)


def test_a_false_blob_sits_at_one_pixel_in_one_camera_for_the_whole_trial():
    cfg = quiet(realistic("false_blob", false_blob_rate=1.0))
    cfg = dataclasses.replace(cfg, perception=dataclasses.replace(cfg.perception, dropout_rate=0.2))
    truth = camera_truth.draw(cfg, 4)
    blob = truth.false_blob
    assert blob is not None and 0 <= blob.u < cfg.perception.width and 0 <= blob.v < cfg.perception.height
    rig = make_rig(cfg, np.random.default_rng(2), truth)
    plain = make_rig(cfg, np.random.default_rng(2), None)   # same dropouts: which frames see the ball
    ball_px = pinhole_pixel(rig.cameras[blob.camera], BALL)
    won = visible = 0
    for i in range(3000):
        frame, reference = rig.capture(BALL, 0.005 * i), plain.capture(BALL, 0.005 * i)
        by_camera = {m.camera: (m.u, m.v) for m in frame.detections}
        others = {m.camera: (m.u, m.v) for m in reference.detections if m.camera != blob.camera}
        assert {k: v for k, v in by_camera.items() if k != blob.camera} == others   # the other cameras as ever
        got = by_camera[blob.camera]   # the blob camera always reports something: the ball or the blob
        sees_ball = any(m.camera == blob.camera for m in reference.detections)
        if got != (blob.u, blob.v):
            assert sees_ball and np.hypot(*(np.array(got) - ball_px)) < 1e-9
        visible += sees_ball
        won += sees_ball and got == (blob.u, blob.v)
    assert won / visible == pytest.approx(blob.win, abs=4 * math.sqrt(0.25 / visible))


def test_false_blobs_appear_in_the_configured_share_of_trials():
    cfg = realistic("false_blob")
    present = np.array([camera_truth.draw(cfg, s).false_blob is not None for s in range(1000)])
    assert present.mean() == pytest.approx(cfg.realism.false_blob_rate, abs=4 * math.sqrt(0.21 / 1000))
    cameras = {camera_truth.draw(cfg, s).false_blob.camera for s in np.flatnonzero(present)}
    assert cameras == {0, 1, 2, 3}


def test_blur_moves_the_blob_along_the_image_velocity_by_at_most_half_the_streak():
    cfg = quiet(realistic("blur"))
    truth = camera_truth.draw(cfg, 0)
    rig = make_rig(cfg, np.random.default_rng(0), truth)
    vel = np.array([1.0, -12.0, 3.0])   # a fast smash: a few pixels of streak
    eps = 1e-6
    fractions, streaks = [], []
    for i in range(500):
        for m in rig.capture(OFF_CENTRE, 0.005 * i, None, vel).detections:
            cam = rig.cameras[m.camera]
            still = pinhole_pixel(cam, OFF_CENTRE)
            # the image velocity by central differences of the lensed projection: ground truth
            image_vel = (pinhole_pixel(cam, OFF_CENTRE + eps * vel) - pinhole_pixel(cam, OFF_CENTRE - eps * vel)) / (
                2 * eps)
            half_streak = 0.5 * np.linalg.norm(image_vel) * cfg.realism.exposure
            shift = np.array([m.u, m.v]) - still
            assert np.linalg.norm(shift) <= half_streak * (1 + 1e-6)
            cross = shift[0] * image_vel[1] - shift[1] * image_vel[0]
            assert abs(cross) <= 1e-6 * np.linalg.norm(image_vel) * half_streak
            assert shift @ image_vel >= 0
            fractions.append(np.linalg.norm(shift) / half_streak)
            streaks.append(half_streak)
    assert min(streaks) > 1.0   # pixels of streak in every camera: the test can see the shift
    assert min(fractions) < 0.05 and max(fractions) > 0.95
    assert np.mean(fractions) == pytest.approx(0.5, abs=0.05)


# ------------------------------------------------------------------------------------------------ switches


def test_the_ideal_world_draws_nothing_and_captures_as_before():
    ideal = config.from_dict({"realism": {"profile": "ideal"}})
    assert camera_truth.draw(ideal, 0) is None
    assert camera_truth.draw(realistic("ball", "table", "racket"), 0) is None
    # the capture of the calibrated rig, written out: pinhole pixels plus the rig's own noise, in the rig's
    # order of draws (3 uniforms and 2 normals per camera, then the delivery jitter)
    p = dataclasses.replace(ideal.perception, distortion=0.0, outlier_rate=0.2, dropout_rate=0.1)
    rig = CameraRig(p, np.random.default_rng(11))
    rng = np.random.default_rng(11)
    cams = cameras_from_config(p)
    for i in range(200):
        t = 0.005 * i
        frame = rig.capture(BALL, t)
        draws, noise = rng.random((4, 3)), rng.standard_normal((4, 2)) * p.pixel_noise
        expected = []
        for k, cam in enumerate(cams):
            if draws[k, 0] < p.outlier_rate:
                expected.append((k, draws[k, 1] * p.width, draws[k, 2] * p.height))
            elif draws[k, 0] >= p.outlier_rate + p.dropout_rate:
                expected.append((k, *(pinhole_pixel(cam, BALL) + noise[k])))
        got = [(m.camera, m.u, m.v) for m in frame.detections]
        assert len(got) == len(expected)
        for g, e in zip(got, expected):
            assert g[0] == e[0] and g[1:] == pytest.approx(e[1:], abs=1e-9)
        assert frame.capture_time == t
        assert frame.delivery_time == pytest.approx(t + p.latency + p.latency_jitter * rng.random(), abs=1e-15)


def _drawn(truth: camera_truth.RigTruth) -> dict:
    d = truth.describe()
    d["seeds"] = (truth.timing_seed, truth.misses_seed, truth.false_blob_seed, truth.blur_seed)
    return d


@pytest.mark.parametrize("off", CAMERA_SOURCES)
def test_switching_one_source_off_leaves_the_others_draws(off):
    every = realistic(*CAMERA_SOURCES, false_blob_rate=1.0)
    rest = realistic(*(s for s in CAMERA_SOURCES if s != off), false_blob_rate=1.0)
    for seed in (0, 7):
        a, b = _drawn(camera_truth.draw(every, seed)), _drawn(camera_truth.draw(rest, seed))
        cams_a, cams_b = a.pop("cameras"), b.pop("cameras")
        for field, source in (("position", "camera_pose"), ("rotation", "camera_pose"), ("focal", "intrinsics"),
                              ("principal", "intrinsics"), ("k1", "distortion")):
            if source != off:
                assert [c[field] for c in cams_a] == [c[field] for c in cams_b], field
        seeds_a, seeds_b = a.pop("seeds"), b.pop("seeds")
        for i, source in enumerate(("timing", "misses", "false_blob", "blur")):
            if source != off:
                assert seeds_a[i] == seeds_b[i], source
        owner = {"stamp_jitter": "timing", "clock_offset": "timing", "sync_offsets": "sync",
                 "miss_rates": "misses", "miss_bursts": "misses", "false_blob": "false_blob", "exposure": "blur"}
        for key, value in a.items():
            if owner[key] != off:
                assert b[key] == value, key


def test_switching_a_fault_off_leaves_the_others_frames():
    """Per frame too: the misses and the sensor's own draws are the same with or without timing and blur."""
    every = quiet(realistic("misses", "timing", "blur"))
    some = quiet(realistic("misses"))
    rig_a = make_rig(every, np.random.default_rng(5), camera_truth.draw(every, 2))
    rig_b = make_rig(some, np.random.default_rng(5), camera_truth.draw(some, 2))
    for i in range(2000):
        a = rig_a.capture(BALL, 0.005 * i, None, np.zeros(3))
        b = rig_b.capture(BALL, 0.005 * i)
        assert [m.camera for m in a.detections] == [m.camera for m in b.detections]
        assert a.delivery_time == b.delivery_time


# ------------------------------------------------------------------------------------------------ rendered rig

RENDERED = r"""
import json
import numpy as np
from wam_tt import config
from wam_tt.camera_model import cameras_from_config
from wam_tt.world import camera_truth
from wam_tt.world.cameras import make_rig
from wam_tt.world.occlusion import Occluders
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World

# calibration errors far larger than realism.md's, so that the true and the calibrated cameras differ by pixels
cfg = config.from_dict({"perception": {"rendered": True, "outlier_rate": 0.0, "dropout_rate": 0.0,
                                       "render_width": 320, "render_height": 240, "distortion": 0.1},
                        "realism": {"profile": "realistic", "sources": ["camera_pose", "intrinsics", "distortion"],
                                    "camera_rotation_error": [1.0, 1.5], "principal_point_error": 10.0,
                                    "focal_error": 0.03, "distortion_error": 0.5}})
truth = camera_truth.draw(cfg, 0)
world = World(cfg)
rest = np.array(cfg.robot.rest_posture)
rig = make_rig(cfg, np.random.default_rng(0), truth)
occ = Occluders(world.model, world.data, world.scene.ball_body)
calibrated = cameras_from_config(cfg.perception)
to_true, to_calibrated = [], []
for x in ([0.1, -0.4, 1.0], [0.5, -1.5, 0.6], [-0.5, 0.8, 1.2], [0.3, 0.2, 1.4]):
    world.reset(BallState(np.array(x), np.zeros(3), np.zeros(3)), rest)
    for m in rig.capture(None, world.time, occ).detections:
        uv = np.array([m.u, m.v])
        to_true.append(float(np.hypot(*(uv - truth.cameras[m.camera].project(x)[:2]))))
        to_calibrated.append(float(np.hypot(*(uv - calibrated[m.camera].project(x)[:2]))))
rig.close()
print("RESULT " + json.dumps([to_true, to_calibrated]))
"""


def test_the_rendered_rig_sees_through_the_true_cameras():
    import json
    import os
    import subprocess
    import sys

    failures = []
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        out = subprocess.run([sys.executable, "-c", RENDERED], capture_output=True, text=True, env=env, timeout=120,
                             check=False)
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
        if out.returncode == 0 and lines:
            break
        failures.append(f"{backend}: {(out.stderr.strip().splitlines() or ['no output'])[-1]}")
    else:
        if all("GL" in f for f in failures):
            pytest.skip("no offscreen OpenGL context: " + "; ".join(failures))
        pytest.fail("rendered capture failed: " + "; ".join(failures))
    to_true, to_calibrated = json.loads(lines[0][len("RESULT "):])
    assert len(to_true) >= 12
    # the centroid of a small blob is good to about a pixel; the calibrated cameras are pixels off
    assert np.median(to_true) < 1.5 and max(to_true) < 3.0
    assert np.median(to_calibrated) > 5.0


def test_a_rendered_rig_draws_no_exposure_offsets_or_blur_it_cannot_show():
    from wam_tt.config import load
    from wam_tt.world import camera_truth

    projected = camera_truth.draw(load(), 1).describe()
    rendered = camera_truth.draw(load(overrides=["perception.rendered=true"]), 1).describe()
    assert projected["sync_offsets"] is not None and projected["exposure"]
    assert rendered["sync_offsets"] is None and not rendered["exposure"]
    assert rendered["cameras"] == projected["cameras"]   # the rest of the installation is the same
