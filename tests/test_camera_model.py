"""The pinhole camera shared by the world and the brain (camera_model), checked against geometry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wam_tt import config
from wam_tt.camera_model import Camera, cameras_from_config


@pytest.fixture(scope="module")
def cfg():
    return config.from_dict({})


def test_point_on_the_optical_axis_lands_on_the_image_centre():
    cam = Camera.look_at(0, [1.0, -2.0, 3.0], [0.0, 0.0, 0.8], 400.0, 640, 480)
    u, v, depth = cam.project([0.0, 0.0, 0.8])
    assert (u, v) == pytest.approx((320.0, 240.0), abs=1e-9)
    assert depth == pytest.approx(np.linalg.norm([1.0, -2.0, 2.2]))
    # a point 1 m higher than the target appears higher in the image (smaller row): image up is world +z
    assert cam.project([0.0, 0.0, 1.8])[1] < 240.0


def test_projection_matrix_agrees_with_project(cfg):
    # P is the pinhole part: it agrees with `project` for a pinhole lens (k1 = 0)
    for cam in cameras_from_config(dataclasses.replace(cfg.perception, distortion=0.0)):
        x = np.array([0.3, -0.5, 1.1])
        h = cam.projection @ np.append(x, 1.0)
        assert h[:2] / h[2] == pytest.approx(cam.project(x)[:2], abs=1e-9)
