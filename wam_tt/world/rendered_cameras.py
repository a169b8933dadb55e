"""Rendered mode: each camera rendered by MuJoCo offscreen and the ball found by colour, as RTblob did.

Like `world.cameras.CameraRig` it looks at the world (here its model and data: the picture is where ground
truth enters) and returns the same `Frame` of pixel detections. Each camera is a MuJoCo free camera placed at its
true optical axis (the calibrated one in the ideal world) with the vertical field of view that matches its focal
length. MuJoCo renders a pinhole image centred on the optical axis, levelled (a free camera cannot roll), so the
camera's roll about its axis, principal point and lens are applied to the blob's centroid (exact for the centre
point; the blob's shape is not rotated nor distorted). Of a `RigTruth`'s faults
it applies the stamps, the misses and the false blob; not the exposure offsets nor the blur, which would need the
scene rendered at another instant or over the exposure (use the projected rig for those).
The ball is the orange blob: pixels with high red, middling green and low blue; the detection is their centroid
(in full-resolution pixel units, so the brain's calibration of the configured image applies unchanged).

Needs an OpenGL context: MUJOCO_GL=egl (or osmesa) before mujoco is imported; set here if unset.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from wam_tt.camera_model import Camera, Frame, Measurement, cameras_from_config, distort

if TYPE_CHECKING:
    from wam_tt.config import PerceptionConfig
    from wam_tt.world.camera_truth import RigTruth
    from wam_tt.world.cameras import LineOfSight

os.environ.setdefault("MUJOCO_GL", "egl")


def ball_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the orange ball (rgba 1, 0.55, 0 in the scene) under the scene's lighting."""
    r, g, b = (rgb[..., i].astype(np.int16) for i in range(3))
    # green 40-85 % of red separates the orange ball from the red and brown parts of the scene (measured)
    return (r > 110) & (g > 0.4 * r) & (g < 0.85 * r) & (b < 0.3 * r)


def largest_blob(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the largest 8-connected blob of the mask (RTblob kept one blob per camera)."""
    labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return np.empty(0, dtype=int), np.empty(0, dtype=int)
    sizes = np.bincount(labels.ravel())[1:]
    return np.nonzero(labels == 1 + int(np.argmax(sizes)))


class RenderedRig:
    """The rig that renders images instead of projecting the true ball centre."""

    #: the rendered picture is the world at the exposure: no velocity needed (nor offsets nor blur applied)
    wants_velocity = False

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator, truth: RigTruth | None = None):
        from wam_tt.world.cameras import Faults  # world.cameras imports this module lazily

        self.cfg, self.rng = cfg, rng
        self.cameras = list(truth.cameras) if truth is not None else cameras_from_config(cfg)
        self.scale = cfg.width / cfg.render_width
        # the rendered image: the same camera at the render resolution (focal scaled, pinhole, centred)
        self.small = [dataclasses.replace(c, focal=c.focal / self.scale, width=cfg.render_width,
                                          height=cfg.render_height, principal=None, k1=0.0) for c in self.cameras]
        self.faults = Faults(truth) if truth is not None else None
        # the true camera's image axes in those of the levelled free camera on the same optical axis (2 × 2)
        self._roll = None if truth is None else [
            c.rotation[:2] @ Camera.look_at(0, c.position, c.position + c.rotation[2], 1.0, 1, 1).rotation[:2].T
            for c in self.cameras]
        self._renderer = None
        self._model = None
        self._kinematics = None

    def _setup(self, model) -> None:
        import copy

        import mujoco

        # a private copy of the model: the free camera's field of view is a model setting
        self._model = copy.deepcopy(model)
        cam0 = self.small[0]
        self._model.vis.global_.fovy = self._fovy(cam0)
        self._kinematics = mujoco.mj_kinematics
        self._renderer = mujoco.Renderer(self._model, self.cfg.render_height, self.cfg.render_width)
        self._views = []
        for cam in self.small:
            v = mujoco.MjvCamera()
            v.type = mujoco.mjtCamera.mjCAMERA_FREE
            fwd = cam.rotation[2]
            v.lookat[:] = cam.position + fwd  # one metre ahead: position = lookat - distance * forward
            v.distance = 1.0
            v.azimuth = math.degrees(math.atan2(fwd[1], fwd[0]))
            v.elevation = math.degrees(math.asin(fwd[2]))
            self._views.append(v)

    @staticmethod
    def _fovy(cam) -> float:
        return math.degrees(2.0 * math.atan(0.5 * cam.height / cam.focal))

    def _through_lens(self, k: int, u: float, v: float) -> tuple[float, float]:
        """The pixel of camera k for the levelled, centred pinhole pixel (u, v) the renderer gives: its roll,
        principal point and lens applied."""
        cam = self.cameras[k]
        if cam.k1 == 0.0 and cam.principal is None and self._roll is None:
            return u, v
        cx, cy = cam.centre
        x, y = (u - 0.5 * cam.width) / cam.focal, (v - 0.5 * cam.height) / cam.focal
        if self._roll is not None:
            (a, b), (c, d) = self._roll[k].tolist()
            x, y = a * x + b * y, c * x + d * y
        x, y = distort(x, y, cam.k1)
        return cam.focal * x + cx, cam.focal * y + cy

    def capture(self, true_ball_pos, time: float, occluders: LineOfSight, true_ball_vel=None) -> Frame:
        """Render every camera from the world's data; ``true_ball_pos`` is not used (the image is the truth)."""
        del true_ball_pos, true_ball_vel
        if self._renderer is None:
            self._setup(occluders.model)
        # after mj_step the geom poses still describe the state before the step (1 ms, 5 mm of ball travel);
        # recompute them from qpos so the picture is taken at ``time``. Kinematics only: the next step redoes it.
        self._kinematics(occluders.model, occluders.data)
        cfg, rng, faults = self.cfg, self.rng, self.faults
        missed, blob, blob_wins, _ = faults.frame(len(self._views)) if faults is not None else (None, None, False,
                                                                                                 None)
        detections = []
        for k, view in enumerate(self._views):
            self._model.vis.global_.fovy = self._fovy(self.small[k])
            self._renderer.update_scene(occluders.data, camera=view)
            mask = ball_mask(self._renderer.render())
            draw = rng.random(3)
            if draw[0] < cfg.outlier_rate:
                detections.append(Measurement(k, float(draw[1] * cfg.width), float(draw[2] * cfg.height), time))
                continue
            pixel = None
            if draw[0] >= cfg.outlier_rate + cfg.dropout_rate and not (missed is not None and missed[k]):
                rows, cols = largest_blob(mask)
                if rows.size:   # else no orange pixel: the ball is out of view or hidden
                    # pixel centres are at +0.5; scale the low-resolution centroid to the calibrated image
                    pixel = self._through_lens(k, (cols.mean() + 0.5) * self.scale,
                                               (rows.mean() + 0.5) * self.scale)
            if blob is not None and blob.camera == k and (pixel is None or blob_wins):
                pixel = (blob.u, blob.v)
            if pixel is not None:
                detections.append(Measurement(k, float(pixel[0]), float(pixel[1]), time))
        delay = cfg.latency + cfg.latency_jitter * float(rng.random())
        frame = Frame(time, time + delay, tuple(detections))
        return frame if faults is None else faults.stamped(frame)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
