"""Triangulation against ground truth: exactness, robustness to a wrong camera, accuracy with pixel noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wam_tt import ballistics, config
from wam_tt.camera_model import Measurement, cameras_from_config
from wam_tt.perception import Triangulator
from wam_tt.world.cameras import CameraRig
from wam_tt.world.launcher import Launcher


@pytest.fixture(scope="module")
def cfg():
    return config.from_dict({})


def _exact(cams, x, t=0.0):
    return [Measurement(c.index, *c.project(x)[:2], t) for c in cams]


def test_noise_free_pixels_give_the_point_back(cfg):
    cams = cameras_from_config(cfg.perception)
    tri = Triangulator(cams)
    for x in ([0.0, 0.0, 1.0], [0.5, -2.2, 0.6], [-0.6, 1.3, 1.2]):
        point = tri.triangulate(_exact(cams, np.array(x)))
        assert point.position == pytest.approx(x, abs=1e-9)
        assert point.cameras == (0, 1, 2, 3)


def test_one_wrong_camera_is_voted_out(cfg):
    cams = cameras_from_config(cfg.perception)
    tri = Triangulator(cams, threshold_px=3.0)
    x = np.array([0.2, -1.0, 1.0])
    for bad in range(4):
        meas = _exact(cams, x)
        meas[bad] = Measurement(bad, meas[bad].u + 40.0, meas[bad].v - 25.0, 0.0)
        point = tri.triangulate(meas)
        assert bad not in point.cameras
        assert point.position == pytest.approx(x, abs=1e-9)


def test_inconsistent_pair_gives_no_point(cfg):
    cams = cameras_from_config(cfg.perception)
    meas = _exact(cams[:2], np.array([0.0, -0.5, 1.0]))
    meas[1] = Measurement(1, meas[1].u, meas[1].v + 60.0, 0.0)
    assert Triangulator(cams).triangulate(meas) is None
    assert Triangulator(cams).triangulate(meas[:1]) is None


def test_accuracy_on_launcher_flights_at_one_percent_outliers(cfg):
    """Anchor: median 3D error ≤ 5 mm with four cameras, σ = 0.5 px, 1 % outliers."""
    p = dataclasses.replace(cfg.perception, outlier_rate=0.01, dropout_rate=0.01)
    rig = CameraRig(p, np.random.default_rng(11))
    tri = Triangulator(cameras_from_config(p), p.reprojection_threshold, p.pixel_noise)
    model = ballistics.from_config(cfg)
    errors, nees, failures, n = [], [], 0, 0
    for seed in range(4):
        b = Launcher(cfg.launcher).sample(seed)
        traj = ballistics.propagate(b.pos, b.vel, b.spin, 1.1, model, dt=0.005)
        for t, x in zip(traj.times, traj.positions):
            n += 1
            point = tri.triangulate(rig.capture(x, t).detections)
            if point is None or np.linalg.norm(point.position - x) > 0.02:
                failures += 1
            else:
                e = point.position - x
                errors.append(np.linalg.norm(e))
                nees.append(float(e @ np.linalg.solve(point.covariance, e)))
    assert np.median(errors) <= 0.005
    assert failures / n <= 0.01
    # the reported covariance is consistent with the true error (NEES against ground truth): the normalised
    # squared errors are chi2 with 3 dof, mean 3 (measured 3.05 over 884 points; the mean's own spread is
    # sqrt(6/884) = 0.08, so +-0.3 is ~4 of it) and 1 % beyond the 99 % quantile 11.34 (measured 1.0 %)
    nees = np.array(nees)
    assert len(nees) > 800
    assert 2.7 < nees.mean() < 3.3
    assert np.mean(nees > 11.34) < 0.02


def _reference_triangulate(tri, detections):
    """The numpy formulation (depth-reweighted DLT, pairwise consensus) the float implementation writes out."""
    import itertools

    def solve(idx, xn):
        rot, t = tri._rot[idx], tri._t[idx]
        a = np.concatenate([xn[:, :1] * rot[:, 2] - rot[:, 0], xn[:, 1:] * rot[:, 2] - rot[:, 1]])
        b = np.concatenate([t[:, 0] - xn[:, 0] * t[:, 2], t[:, 1] - xn[:, 1] * t[:, 2]])
        x = np.linalg.solve(a.T @ a, a.T @ b)
        w = np.tile(1.0 / np.maximum(np.einsum("kj,j->k", rot[:, 2], x) + t[:, 2], 1e-3), 2)
        return np.linalg.solve((a * w[:, None]).T @ (a * w[:, None]), (a * w[:, None]).T @ (b * w))

    def reproject(x, idx, uv):
        pc = np.einsum("kij,j->ki", tri._rot[idx], x) + tri._t[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            err = np.hypot(*(tri._f[idx, None] * pc[:, :2] / pc[:, 2:] + tri._c[idx] - uv).T)
        return np.where(pc[:, 2] > 0, err, np.inf)

    if len(detections) < 2:
        return None
    idx = np.array([d.camera for d in detections])
    uv = np.array([(d.u, d.v) for d in detections])
    xn = (uv - tri._c[idx]) / tri._f[idx, None]
    x = solve(idx, xn)
    if np.all(reproject(x, idx, uv) < tri.threshold):
        return x, idx
    best, best_key = None, (0, np.inf)
    for i, j in itertools.combinations(range(len(idx)), 2):
        e = reproject(solve(idx[[i, j]], xn[[i, j]]), idx, uv)
        if e[i] >= tri.threshold or e[j] >= tri.threshold:
            continue
        key = (int((e < tri.threshold).sum()), float(np.sum(e[e < tri.threshold] ** 2)))
        if key[0] > best_key[0] or (key[0] == best_key[0] and key[1] < best_key[1]):
            best, best_key = e < tri.threshold, key
    if best is None:
        return None
    sel = np.flatnonzero(best)
    x = solve(idx[sel], xn[sel])
    return (x, idx[sel]) if np.all(reproject(x, idx[sel], uv[sel]) < tri.threshold) else None


def test_float_triangulation_matches_the_numpy_formulation(cfg):
    """The plain-float DLT, consensus and covariance give the numpy formulation's answers (25 % outliers).
    Pinhole lenses: the reference has no undistortion step (tests/test_realism_cameras.py tests the lens)."""
    p = dataclasses.replace(cfg.perception, outlier_rate=0.25, dropout_rate=0.05, distortion=0.0)
    rig = CameraRig(p, np.random.default_rng(3))
    tri = Triangulator(cameras_from_config(p), p.reprojection_threshold, p.pixel_noise)
    b = Launcher(cfg.launcher).sample(5)
    traj = ballistics.propagate(b.pos, b.vel, b.spin, 1.0, ballistics.from_config(cfg), dt=0.005)
    n_robust = 0
    for t, x in zip(traj.times, traj.positions):
        dets = rig.capture(x, t).detections
        ref, point = _reference_triangulate(tri, dets), tri.triangulate(dets)
        assert (ref is None) == (point is None)
        if ref is None:
            continue
        n_robust += len(ref[1]) < len(dets)
        assert point.cameras == tuple(int(i) for i in ref[1])
        np.testing.assert_allclose(point.position, ref[0], rtol=1e-10, atol=1e-12)
        rot = tri._rot[ref[1]]
        pc = np.einsum("kij,j->ki", rot, ref[0]) + tri._t[ref[1]]
        z, f = pc[:, 2:3], tri._f[ref[1], None]
        j = np.concatenate([f / z * (rot[:, 0] - pc[:, 0:1] / z * rot[:, 2]),
                            f / z * (rot[:, 1] - pc[:, 1:2] / z * rot[:, 2])])
        np.testing.assert_allclose(point.covariance, tri.sigma**2 * np.linalg.inv(j.T @ j), rtol=1e-8, atol=1e-18)
    assert n_robust > 10  # the consensus path was exercised


@pytest.mark.parametrize("distortion", [0.0, 0.05])
def test_compiled_triangulation_is_the_python_bit_for_bit(cfg, distortion, python_then_compiled):
    """The compiled kernel against the Python methods it writes out, on frames with false blobs and dropouts, a
    pinhole rig and a lensed one: the same point, covariance, cameras and error, float for float."""
    p = dataclasses.replace(cfg.perception, outlier_rate=0.3, dropout_rate=0.1, distortion=distortion)
    rig = CameraRig(p, np.random.default_rng(4))
    tri = Triangulator(cameras_from_config(p), p.reprojection_threshold, p.pixel_noise)
    b = Launcher(cfg.launcher).sample(7)
    traj = ballistics.propagate(b.pos, b.vel, b.spin, 1.0, ballistics.from_config(cfg), dt=0.005)
    frames = [rig.capture(x, t).detections for t, x in zip(traj.times, traj.positions)]
    frames = [dets for dets in frames if len(dets) >= 2]

    def points():
        return [tri.triangulate(dets) for dets in frames]

    python, fast = python_then_compiled(points)
    assert [p is None for p in fast] == [p is None for p in python]
    pairs = [(f, p) for f, p in zip(fast, python) if p is not None]
    for f, p in pairs:
        assert f.position.tolist() == p.position.tolist()
        assert f.covariance.tolist() == p.covariance.tolist()
        assert (f.cameras, f.time, f.rms_px) == (p.cameras, p.time, p.rms_px)
    assert len(pairs) > 100
    assert sum(len(p.cameras) < len(dets) for dets, p in zip(frames, python) if p is not None) > 20   # consensus
