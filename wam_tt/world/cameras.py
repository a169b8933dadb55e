"""The world's cameras: the true ball in, noisy pixel frames out, delivered late.

`CameraRig.capture(true_ball_pos, time, occluders)` is where ground truth becomes camera data. It projects the
true ball centre through each camera (`camera_model.Camera`), adds pixel noise, drops frames, invents false
blobs, checks occlusion by ray casting in the world's MuJoCo model (`world.occlusion.Occluders`), and stamps the
frame with its capture and delivery times. `DelayLine` holds frames until their delivery time, so the brain sees
them late, as RTblob did. `make_rig` picks this projected rig or the rendered one (`world.rendered_cameras`).
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Protocol

import numpy as np

from wam_tt.camera_model import Frame, Measurement, cameras_from_config

if TYPE_CHECKING:
    from wam_tt.config import Config, PerceptionConfig
    from wam_tt.world.camera_truth import RigTruth


class LineOfSight(Protocol):
    """What the rig needs to know of the world to model occlusion (world.occlusion.Occluders provides it)."""

    def blocked(self, origin: np.ndarray, target: np.ndarray) -> bool: ...


class CameraRig:
    """The projected rig: true ball centre in, noisy delayed pixel detections out."""

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.cameras = cameras_from_config(cfg)
        self.rng = rng
        self.period = 1.0 / cfg.rate
        self._origins = [c.position.copy() for c in self.cameras]
        # per camera as plain floats (rotation rows, position): four 3-vector projections are cheaper in floats
        # than as numpy calls on tiny arrays
        self._calib = [(*c.rotation.ravel().tolist(), *c.position.tolist()) for c in self.cameras]

    def capture(self, true_ball_pos, time: float, occluders: LineOfSight | None = None) -> Frame:
        """One exposure at ``time`` of the ball whose true centre is ``true_ball_pos``."""
        cfg, rng = self.cfg, self.rng
        n = len(self.cameras)
        pos = np.asarray(true_ball_pos, dtype=float)
        bx, by, bz = pos.tolist()
        draws = rng.random((n, 3)).tolist()
        noise = (rng.standard_normal((n, 2)) * cfg.pixel_noise).tolist()
        w, h, f = self.cameras[0].width, self.cameras[0].height, self.cameras[0].focal
        outlier, lost = cfg.outlier_rate, cfg.outlier_rate + cfg.dropout_rate
        detections = []
        for k in range(n):
            d0, d1, d2 = draws[k]
            if d0 < outlier:
                # a false blob (a reflection, a shirt): anywhere in the image, and it replaces the ball
                detections.append(Measurement(k, d1 * w, d2 * h, time))
                continue
            if d0 < lost:
                continue
            r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z, cx, cy, cz = self._calib[k]
            dx, dy, dz = bx - cx, by - cy, bz - cz
            z = r2x * dx + r2y * dy + r2z * dz
            if z <= 0:
                continue
            u = f * (r0x * dx + r0y * dy + r0z * dz) / z + 0.5 * w + noise[k][0]
            v = f * (r1x * dx + r1y * dy + r1z * dz) / z + 0.5 * h + noise[k][1]
            if not (0.0 <= u < w and 0.0 <= v < h):
                continue
            if occluders is not None and occluders.blocked(self._origins[k], pos):
                continue
            detections.append(Measurement(k, u, v, time))
        delay = cfg.latency + cfg.latency_jitter * float(rng.random())
        return Frame(time, time + delay, tuple(detections))


class DelayLine:
    """Frames in flight between the cameras and the brain, released in delivery order."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Frame]] = []
        self._count = 0

    def push(self, frame: Frame) -> None:
        heapq.heappush(self._heap, (frame.delivery_time, self._count, frame))
        self._count += 1

    def pop_ready(self, now: float) -> list[Frame]:
        out = []
        while self._heap and self._heap[0][0] <= now + 1e-12:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)


def make_rig(cfg: Config, rng: np.random.Generator, truth: RigTruth | None = None):
    """The rig the configuration asks for: projected (fast) or rendered (`perception.rendered`); with `truth`
    (world.camera_truth) the cameras are the true ones, with their timing and detection faults."""
    if cfg.perception.rendered:
        from wam_tt.world.rendered_cameras import RenderedRig  # lazily: it needs an OpenGL context

        return RenderedRig(cfg.perception, rng)
    return CameraRig(cfg.perception, rng)
