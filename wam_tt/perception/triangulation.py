"""Multi-view triangulation of the ball centre: linear DLT plus a consensus step against wrong cameras.

Robust step (after Gomez-Gonzalez et al. 2019): every pair of detections proposes a point; a proposal counts the
detections it reprojects to within the threshold; the largest consistent set wins (ties: smallest reprojection
error) and is triangulated again from all its members. With four cameras one false blob, or two, cannot spoil
the point as long as two true detections agree. When every detection already agrees (the usual case) the pair
search is skipped.

Lenses: each detection is first undistorted with its camera's calibrated k1 (`camera_model.undistort`), so all
the geometry below is the pinhole's; the reprojection threshold is in undistorted pixels (the same to a few
per cent at k1 = 0.05). A rig of pinhole cameras (k1 = 0) skips this step entirely.

Speed (200 frames per simulated second): everything is plain-float arithmetic on the cached calibration. Each
detection's two DLT rows enter only through their 3 × 3 normal-equation block and right-hand side, computed once
per frame; a subset's (depth-weighted) solve sums those blocks and solves the symmetric 3 × 3 system in closed
form, so the pair search costs a few additions per candidate instead of numpy calls on tiny arrays. Where the
kernels run compiled (`wam_tt.compiled`), `triangulate` runs the same arithmetic as one compiled kernel
(`triangulation_kernels`), and these methods are the reference it is checked against, and the path for the rare
frame the kernel hands back.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from wam_tt import compiled
from wam_tt.perception import triangulation_kernels as kernels

if TYPE_CHECKING:
    from collections.abc import Sequence

    from wam_tt.camera_model import Camera, Measurement

# A detection's contribution to the DLT normal equations: the 6 entries of the symmetric 3 × 3 block
# (xx, xy, xz, yy, yz, zz), then the 3 of the right-hand side, then its camera's calibration tuple.
_Rows = tuple[float, float, float, float, float, float, float, float, float, tuple[float, ...]]


@dataclass(frozen=True)
class Point3:
    """A triangulated ball centre with its covariance, the cameras that agreed, and the capture time."""

    position: np.ndarray
    covariance: np.ndarray
    cameras: tuple[int, ...]
    time: float
    rms_px: float


def _solve_sym(m: tuple[float, ...], g: tuple[float, float, float]) -> tuple[float, float, float]:
    """x with M x = g, M symmetric 3 × 3 given as (xx, xy, xz, yy, yz, zz): Cramer's rule (adjugate / det)."""
    a, b, c, d, e, f = m
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or not math.isfinite(det):
        full = np.array([[a, b, c], [b, d, e], [c, e, f]])
        return tuple(np.linalg.solve(full, np.array(g)).tolist())  # raises on a singular system, as before
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    g0, g1, g2 = g
    inv = 1.0 / det
    return ((c00 * g0 + c01 * g1 + c02 * g2) * inv,
            (c01 * g0 + c11 * g1 + c12 * g2) * inv,
            (c02 * g0 + c12 * g1 + c22 * g2) * inv)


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
        # per camera, as floats: rotation rows (right, down, forward), translation, focal length, principal point
        self._calib = [(*r.ravel().tolist(), *t.tolist(), float(f), float(c[0]), float(c[1]))
                       for r, t, f, c in zip(self._rot, self._t, self._f, self._c, strict=True)]
        self._lensed = any(c.k1 != 0.0 for c in self.cameras)
        self._calib_rows = np.array(self._calib)   # the same, a row per camera, for the compiled kernel
        # each camera's lens as the kernel undistorts with it: focal length, principal point, k1
        self._lens_rows = np.array([(c.focal, *c.centre, c.k1) for c in self.cameras], dtype=float)

    # ---------------------------------------------------------------------------------------------- core

    def _rows(self, det: Measurement) -> _Rows:
        """The normal-equation block of one detection's two DLT rows (x_n r3 - r1) · X = t1 - x_n t3, etc."""
        k = self._calib[det.camera]
        r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z, tx, ty, tz, f, cx, cy = k
        xn = (det.u - cx) / f
        yn = (det.v - cy) / f
        ax, ay, az, ab = xn * r2x - r0x, xn * r2y - r0y, xn * r2z - r0z, tx - xn * tz
        bx, by, bz, bb = yn * r2x - r1x, yn * r2y - r1y, yn * r2z - r1z, ty - yn * tz
        return (ax * ax + bx * bx, ax * ay + bx * by, ax * az + bx * bz, ay * ay + by * by, ay * az + by * bz,
                az * az + bz * bz, ax * ab + bx * bb, ay * ab + by * bb, az * ab + bz * bb, k)

    @staticmethod
    def _solve_rows(rows: Sequence[_Rows]) -> tuple[float, float, float]:
        """DLT on normalised image coordinates, then once more with rows weighted by 1/depth.

        Each detection gives two linear rows whose residual is the image error times the depth; dividing by the
        depth of the first solution turns the linear solve into (nearly) the least-squares reprojection fit, at
        the cost of a second 3 × 3 solve. Rows weighted by w add w² times their normal-equation block.
        """
        m0 = m1 = m2 = m3 = m4 = m5 = g0 = g1 = g2 = 0.0
        for r in rows:
            m0 += r[0]
            m1 += r[1]
            m2 += r[2]
            m3 += r[3]
            m4 += r[4]
            m5 += r[5]
            g0 += r[6]
            g1 += r[7]
            g2 += r[8]
        x, y, z = _solve_sym((m0, m1, m2, m3, m4, m5), (g0, g1, g2))
        m0 = m1 = m2 = m3 = m4 = m5 = g0 = g1 = g2 = 0.0
        for r in rows:
            k = r[9]
            w = 1.0 / max(k[6] * x + k[7] * y + k[8] * z + k[11], 1e-3)
            w *= w
            m0 += w * r[0]
            m1 += w * r[1]
            m2 += w * r[2]
            m3 += w * r[3]
            m4 += w * r[4]
            m5 += w * r[5]
            g0 += w * r[6]
            g1 += w * r[7]
            g2 += w * r[8]
        return _solve_sym((m0, m1, m2, m3, m4, m5), (g0, g1, g2))

    @staticmethod
    def _error(x: tuple[float, float, float], det: Measurement, k: tuple[float, ...]) -> float:
        """Reprojection error [px] of point x in camera k against the detection; inf behind the camera."""
        px, py, pz = x
        z = k[6] * px + k[7] * py + k[8] * pz + k[11]
        if not z > 0:
            return math.inf
        f = k[12]
        du = f * (k[0] * px + k[1] * py + k[2] * pz + k[9]) / z + k[13] - det.u
        dv = f * (k[3] * px + k[4] * py + k[5] * pz + k[10]) / z + k[14] - det.v
        return math.hypot(du, dv)

    def covariance(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """σ² (JᵀJ)⁻¹, J the pixel Jacobian of the projections at x: the triangulated point's uncertainty."""
        return self._covariance(tuple(np.asarray(x, dtype=float).tolist()), [int(i) for i in np.ravel(idx)])

    def _covariance(self, x: tuple[float, float, float], cams: Sequence[int]) -> np.ndarray:
        px, py, pz = x
        m = [0.0] * 6
        for c in cams:
            r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z, tx, ty, tz, f, _, _ = self._calib[c]
            z = r2x * px + r2y * py + r2z * pz + tz
            s = f / z
            qu = (r0x * px + r0y * py + r0z * pz + tx) / z
            qv = (r1x * px + r1y * py + r1z * pz + ty) / z
            ux, uy, uz = s * (r0x - qu * r2x), s * (r0y - qu * r2y), s * (r0z - qu * r2z)
            vx, vy, vz = s * (r1x - qv * r2x), s * (r1y - qv * r2y), s * (r1z - qv * r2z)
            m[0] += ux * ux + vx * vx
            m[1] += ux * uy + vx * vy
            m[2] += ux * uz + vx * vz
            m[3] += uy * uy + vy * vy
            m[4] += uy * uz + vy * vz
            m[5] += uz * uz + vz * vz
        a, b, c, d, e, f = m
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        det = a * c00 + b * c01 + c * c02
        if det == 0.0 or not math.isfinite(det):
            return self.sigma**2 * np.linalg.inv(np.array([[a, b, c], [b, d, e], [c, e, f]]))
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        s2 = self.sigma**2 / det
        return np.array([[s2 * c00, s2 * c01, s2 * c02], [s2 * c01, s2 * c11, s2 * c12],
                         [s2 * c02, s2 * c12, s2 * c22]])

    # ---------------------------------------------------------------------------------------------- public

    def triangulate(self, detections: Sequence[Measurement]) -> Point3 | None:
        """The ball centre from one frame's detections, or None without two consistent cameras."""
        n = len(detections)
        if n < 2:
            return None
        if compiled.active():
            status, point = self._triangulate_compiled(detections)
            if status != kernels.FALLBACK:
                return point
        return self._triangulate_python(detections)

    def _triangulate_compiled(self, detections: Sequence[Measurement]) -> tuple[int, Point3 | None]:
        """`triangulate` by the compiled kernel: (its status, the point or None)."""
        cams = [d.camera for d in detections]
        cam_index = np.array(cams)
        u, v = np.array([d.u for d in detections]), np.array([d.v for d in detections])
        if self._lensed:
            u, v = kernels.undistort(cam_index, u, v, self._lens_rows)
        status, x, mask, rms, (c00, c01, c02, c11, c12, c22) = kernels.triangulate(
            cam_index, u, v, self._calib_rows, self.threshold, self.sigma**2)
        if status != kernels.POINT:
            return status, None
        used = tuple(int(c) for k, c in enumerate(cams) if mask >> k & 1)
        cov = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
        return status, Point3(np.array(x), cov, used, float(detections[0].capture_time), rms)

    def _triangulate_python(self, detections: Sequence[Measurement]) -> Point3 | None:
        """`triangulate` in Python: the reference of the compiled kernel."""
        n = len(detections)
        if self._lensed:
            detections = [self._undistorted(d) for d in detections]
        thr = self.threshold
        rows = [self._rows(d) for d in detections]
        error = self._error
        x = self._solve_rows(rows)
        err = [error(x, d, r[9]) for d, r in zip(detections, rows, strict=True)]
        if all(e < thr for e in err):
            return self._point(x, detections, err, detections[0].capture_time)

        best, best_n, best_sq = None, 0, math.inf
        for i, j in itertools.combinations(range(n), 2):
            xp = self._solve_rows((rows[i], rows[j]))
            e = [error(xp, d, r[9]) for d, r in zip(detections, rows, strict=True)]
            if e[i] >= thr or e[j] >= thr:
                continue
            inliers = [k for k in range(n) if e[k] < thr]
            count = len(inliers)
            sq = sum(e[k] ** 2 for k in inliers)
            if count > best_n or (count == best_n and sq < best_sq):
                best, best_n, best_sq = inliers, count, sq
        if best is None:
            return None
        sel = [detections[k] for k in best]
        sel_rows = [rows[k] for k in best]
        x = self._solve_rows(sel_rows)
        err = [error(x, d, r[9]) for d, r in zip(sel, sel_rows, strict=True)]
        if not all(e < thr for e in err):
            return None
        return self._point(x, sel, err, detections[0].capture_time)

    def _undistorted(self, det: Measurement) -> Measurement:
        """The detection moved to where the calibrated camera's pinhole would have put it."""
        u, v = self.cameras[det.camera].undistort_pixel(det.u, det.v)
        return replace(det, u=u, v=v)

    def _point(self, x: tuple[float, float, float], dets: Sequence[Measurement], err: list[float], time: float
               ) -> Point3:
        cams = tuple(int(d.camera) for d in dets)
        return Point3(np.array(x), self._covariance(x, cams), cams, float(time),
                      math.sqrt(sum(e * e for e in err) / len(err)))
