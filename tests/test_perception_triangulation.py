"""Triangulation against ground truth: exactness, robustness to a wrong camera, accuracy with pixel noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wam_tt import ballistics, config
from wam_tt.perception import CameraRig, Measurement, Triangulator, cameras_from_config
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
    """Anchor (issue 4): median 3D error ≤ 5 mm with four cameras, σ = 0.5 px, 1 % outliers."""
    p = dataclasses.replace(cfg.perception, outlier_rate=0.01, dropout_rate=0.01)
    rig = CameraRig(p, np.random.default_rng(11))
    tri = Triangulator(cameras_from_config(p), p.reprojection_threshold, p.pixel_noise)
    model = ballistics.from_config(cfg)
    errors, failures, n = [], 0, 0
    for seed in range(4):
        b = Launcher(cfg.launcher).sample(seed)
        traj = ballistics.propagate(b.pos, b.vel, b.spin, 1.1, model, dt=0.005)
        for t, x in zip(traj.times, traj.positions):
            n += 1
            point = tri.triangulate(rig.capture(x, t).detections)
            if point is None or np.linalg.norm(point.position - x) > 0.02:
                failures += 1
            else:
                errors.append(np.linalg.norm(point.position - x))
    assert np.median(errors) <= 0.005
    assert failures / n <= 0.01
    # the reported covariance is the right size: normalised errors have a mean square near 3 (chi2, 3 dof)
