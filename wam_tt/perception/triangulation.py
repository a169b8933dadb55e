"""Multi-view triangulation of the ball centre: linear DLT plus a consensus step against wrong cameras.

Robust step (after Gomez-Gonzalez et al. 2019): every pair of detections proposes a point; a proposal counts the
detections it reprojects to within the threshold; the largest consistent set wins (ties: smallest reprojection
error) and is triangulated again from all its members. With four cameras one false blob, or two, cannot spoil
the point as long as two true detections agree. When every detection already agrees (the usual case) the pair
search is skipped.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from wam_tt.perception.cameras import Camera, Measurement


@dataclass(frozen=True)
class Point3:
    """A triangulated ball centre with its covariance, the cameras that agreed, and the capture time."""

    position: np.ndarray
    covariance: np.ndarray
    cameras: tuple[int, ...]
    time: float
    rms_px: float


class Triangulator:
    def __init__(self, cameras: Sequence[Camera], threshold_px: float = 3.0, pixel_sigma: float = 0.5):
        self.cameras = list(cameras)
        self.threshold = float(threshold_px)
        # the covariance assumes at least a fraction of a pixel: centroids are never perfect
        self.sigma = max(float(pixel_sigma), 0.2)
        self._rot = np.array([c.rotation for c in self.cameras])
        self._pos = np.array([c.position for c in self.cameras])
        self._t = -np.einsum("kij,kj->ki", self._rot, self._pos)  # world → camera translation
        self._f = np.array([c.focal for c in self.cameras])
        self._c = np.array([c.centre for c in self.cameras])

    # ---------------------------------------------------------------------------------------------- core

    def _solve(self, idx: np.ndarray, xn: np.ndarray) -> np.ndarray:
        """DLT on normalised image coordinates, then once more with rows weighted by 1/depth.

        Each detection gives two linear rows (x_n r3 - r1) · X = ..., whose residual is the image error times the
        depth; dividing by the depth of the first solution turns the linear solve into (nearly) the least-squares
        reprojection fit, at the cost of a second 3 × 3 solve.
        """
        rot, t = self._rot[idx], self._t[idx]
        a = np.concatenate([xn[:, :1] * rot[:, 2] - rot[:, 0], xn[:, 1:] * rot[:, 2] - rot[:, 1]])
        b = np.concatenate([t[:, 0] - xn[:, 0] * t[:, 2], t[:, 1] - xn[:, 1] * t[:, 2]])
        x = np.linalg.solve(a.T @ a, a.T @ b)
        depth = np.einsum("kj,j->k", rot[:, 2], x) + t[:, 2]
        w = np.tile(1.0 / np.maximum(depth, 1e-3), 2)
        aw = a * w[:, None]
        return np.linalg.solve(aw.T @ aw, aw.T @ (b * w))

    def _reproject(self, x: np.ndarray, idx: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Reprojection error [px] of point x in cameras idx against pixels uv; inf behind a camera."""
        pc = np.einsum("kij,j->ki", self._rot[idx], x) + self._t[idx]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            proj = self._f[idx, None] * pc[:, :2] / z[:, None] + self._c[idx]
        err = np.hypot(*(proj - uv).T)
        return np.where(z > 0, err, np.inf)

    def covariance(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """σ² (JᵀJ)⁻¹, J the pixel Jacobian of the projections at x: the triangulated point's uncertainty."""
        rot = self._rot[idx]
        pc = np.einsum("kij,j->ki", rot, x) + self._t[idx]
        z = pc[:, 2:3]
        f = self._f[idx, None]
        ju = f / z * (rot[:, 0] - pc[:, 0:1] / z * rot[:, 2])
        jv = f / z * (rot[:, 1] - pc[:, 1:2] / z * rot[:, 2])
        j = np.concatenate([ju, jv])
        return self.sigma**2 * np.linalg.inv(j.T @ j)

    # ---------------------------------------------------------------------------------------------- public

    def triangulate(self, detections: Sequence[Measurement]) -> Point3 | None:
        """The ball centre from one frame's detections, or None without two consistent cameras."""
        if len(detections) < 2:
            return None
        idx = np.array([d.camera for d in detections])
        uv = np.array([(d.u, d.v) for d in detections])
        xn = (uv - self._c[idx]) / self._f[idx, None]
        time = detections[0].capture_time

        x = self._solve(idx, xn)
        err = self._reproject(x, idx, uv)
        if np.all(err < self.threshold):
            return self._point(x, idx, err, time)

        best, best_key = None, (0, np.inf)
        for i, j in itertools.combinations(range(len(idx)), 2):
            pair = np.array([i, j])
            xp = self._solve(idx[pair], xn[pair])
            e = self._reproject(xp, idx, uv)
            if e[i] >= self.threshold or e[j] >= self.threshold:
                continue
            inliers = e < self.threshold
            key = (int(inliers.sum()), float(np.sum(e[inliers] ** 2)))
            if key[0] > best_key[0] or (key[0] == best_key[0] and key[1] < best_key[1]):
                best, best_key = inliers, key
        if best is None:
            return None
        sel = np.flatnonzero(best)
        x = self._solve(idx[sel], xn[sel])
        err = self._reproject(x, idx[sel], uv[sel])
        if not np.all(err < self.threshold):
            return None
        return self._point(x, idx[sel], err, time)

    def _point(self, x, idx, err, time) -> Point3:
        return Point3(x, self.covariance(x, idx), tuple(int(i) for i in idx), float(time),
                      float(np.sqrt(np.mean(err**2))))
