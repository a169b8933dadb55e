"""The pinhole camera and the messages a camera sends: what the world's cameras and the brain's tracker share.

Both sides of the honesty line need these, so they live on the low floor beside `ballistics` and import neither
side: the world (`world.cameras`) projects the true ball through a `Camera` and sends `Frame`s of `Measurement`s;
the brain (`perception`) holds the same `Camera` as its calibration and receives the `Frame`s, which carry a pixel
and a time stamp and nothing else.

Camera frame convention (OpenCV): x right, y down (image rows), z forward along the optical axis; image up is
world +z (cameras are levelled).

Lens: radial distortion k1 in normalised image coordinates, x_d = x (1 + k1 r^2), r^2 = x^2 + y^2 (x = X/Z,
y = Y/Z). The world's lenses distort with their true k1 (`distort`); the brain undistorts each detection with its
calibrated k1 (`undistort`, an exact inverse by Newton's method on the radius). k1 = 0 is the plain pinhole, and
the code skips the lens entirely then, so a pinhole rig computes exactly what it did before lenses existed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wam_tt.compiled import hypot, jit

if TYPE_CHECKING:
    from wam_tt.belief import PerceptionBelief
    from wam_tt.config import PerceptionConfig


def distort(x: float, y: float, k1: float) -> tuple[float, float]:
    """The distorted normalised image point of the pinhole one (x, y): x (1 + k1 r^2)."""
    s = 1.0 + k1 * (x * x + y * y)
    return x * s, y * s


@jit
def undistort(xd: float, yd: float, k1: float) -> tuple[float, float]:
    """The pinhole normalised point whose distortion is (xd, yd): the exact inverse of `distort`.

    The distortion is radial, so only the radius needs solving: r + k1 r^3 = r_d, by Newton's method from r = r_d
    (the cubic is monotonic wherever 1 + 3 k1 r^2 > 0, i.e. over any sensible image). It converges to rounding in
    four or five steps over the image; the loop stops when a step no longer changes r. A kernel
    (`wam_tt.compiled`): the triangulation's compiled path undistorts with it."""
    rd = hypot(xd, yd)
    if k1 == 0.0 or rd == 0.0:
        return xd, yd
    r = rd
    for _ in range(30):
        step = (r + k1 * r * r * r - rd) / (1.0 + 3.0 * k1 * r * r)
        r -= step
        if abs(step) <= 1e-15 * rd:
            break
    s = r / rd
    return xd * s, yd * s


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with a radial lens. ``rotation`` rows are the camera axes (right, down, forward) in world.

    ``principal`` is the principal point [px] (None: the image centre); ``k1`` the lens distortion (0: none)."""

    index: int
    position: np.ndarray
    rotation: np.ndarray
    focal: float
    width: int
    height: int
    principal: tuple[float, float] | None = None
    k1: float = 0.0

    @classmethod
    def look_at(cls, index: int, position, target, focal: float, width: int, height: int, k1: float = 0.0
                ) -> Camera:
        pos = np.asarray(position, dtype=float)
        fwd = np.asarray(target, dtype=float) - pos
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        return cls(index, pos, np.array([right, down, fwd]), float(focal), int(width), int(height), k1=float(k1))

    @property
    def centre(self) -> tuple[float, float]:
        """Principal point [px]: the image centre unless the camera says otherwise."""
        if self.principal is not None:
            return self.principal
        return 0.5 * self.width, 0.5 * self.height

    @property
    def intrinsics(self) -> np.ndarray:
        cx, cy = self.centre
        return np.array([[self.focal, 0.0, cx], [0.0, self.focal, cy], [0.0, 0.0, 1.0]])

    @property
    def projection(self) -> np.ndarray:
        """P = K [R | -R c] (3 × 4): the pinhole part (without the lens)."""
        return self.intrinsics @ np.hstack([self.rotation, -(self.rotation @ self.position)[:, None]])

    def project(self, point) -> tuple[float, float, float]:
        """Pixel (u, v) of a world point through the lens, and its depth along the optical axis (≤ 0: behind)."""
        pc = self.rotation @ (np.asarray(point, dtype=float) - self.position)
        cx, cy = self.centre
        z = float(pc[2])
        if z <= 0:
            return math.nan, math.nan, z
        if self.k1 == 0.0:
            return self.focal * pc[0] / z + cx, self.focal * pc[1] / z + cy, z
        x, y = distort(float(pc[0]) / z, float(pc[1]) / z, self.k1)
        return self.focal * x + cx, self.focal * y + cy, z

    def undistort_pixel(self, u: float, v: float) -> tuple[float, float]:
        """The pinhole pixel of a detected (distorted) one, by this camera's k1."""
        if self.k1 == 0.0:
            return u, v
        cx, cy = self.centre
        x, y = undistort((u - cx) / self.focal, (v - cy) / self.focal, self.k1)
        return self.focal * x + cx, self.focal * y + cy


def cameras_from_config(cfg: PerceptionConfig | PerceptionBelief, width: int | None = None,
                        height: int | None = None) -> list[Camera]:
    """The rig's cameras as calibrated, lens k1 = `distortion`. A smaller image (rendered mode) scales the focal
    length (k1 is in normalised coordinates: it does not scale)."""
    w = cfg.width if width is None else width
    h = cfg.height if height is None else height
    focal = cfg.focal_length * w / cfg.width
    return [Camera.look_at(i, c[:3], c[3:], focal, w, h, cfg.distortion) for i, c in enumerate(cfg.cameras)]


@dataclass(frozen=True, slots=True)
class Measurement:
    """One camera's detection of a ball-like blob: its pixel centre and the capture time stamp."""

    camera: int
    u: float
    v: float
    capture_time: float


@dataclass(frozen=True, slots=True)
class Frame:
    """The detections of one synchronised exposure (possibly none), delivered at ``delivery_time``."""

    capture_time: float
    delivery_time: float
    detections: tuple[Measurement, ...]
