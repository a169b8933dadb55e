"""`Triangulator.triangulate`'s arithmetic as one kernel, used where the kernels run compiled
(`wam_tt.compiled`): the same operations in the same order as the Python methods of `triangulation`, which stay
the reference (tests/test_perception_triangulation.py checks the two agree bit for bit) and the path for the
rare frame the kernel hands back (a singular or non-finite 3 × 3 system, which the Python solves with numpy).

A frame is its detections as arrays (camera index, undistorted pixel u, v) and the rig's calibration as one
array, a row per camera: rotation rows (9), translation (3), focal length, principal point (2).
"""

from __future__ import annotations

import math

import numpy as np

from wam_tt.camera_model import undistort as undistort_point
from wam_tt.compiled import hypot, jit

#: what `triangulate` found: no point; a point; a system the kernel does not solve (the Python path does)
NONE, POINT, FALLBACK = 0, 1, 2


@jit
def undistort(cams, u, v, lens):
    """Each detection's pinhole pixel, as `Camera.undistort_pixel` makes it: lens a row per camera, (focal
    length, principal point u, v, k1). Returns new u, v arrays."""
    n = len(cams)
    out_u, out_v = np.empty(n), np.empty(n)
    for i in range(n):
        focal, cx, cy, k1 = lens[cams[i]]
        if k1 == 0.0:
            out_u[i], out_v[i] = u[i], v[i]
            continue
        x, y = undistort_point((u[i] - cx) / focal, (v[i] - cy) / focal, k1)
        out_u[i], out_v[i] = focal * x + cx, focal * y + cy
    return out_u, out_v


@jit
def _rows(cams, u, v, calib):
    """Each detection's normal-equation block (xx, xy, xz, yy, yz, zz) and right-hand side: an (n, 9) array."""
    n = len(cams)
    rows = np.empty((n, 9))
    for i in range(n):
        k = calib[cams[i]]
        xn = (u[i] - k[13]) / k[12]
        yn = (v[i] - k[14]) / k[12]
        ax, ay, az, ab = xn * k[6] - k[0], xn * k[7] - k[1], xn * k[8] - k[2], k[9] - xn * k[11]
        bx, by, bz, bb = yn * k[6] - k[3], yn * k[7] - k[4], yn * k[8] - k[5], k[10] - yn * k[11]
        rows[i, 0] = ax * ax + bx * bx
        rows[i, 1] = ax * ay + bx * by
        rows[i, 2] = ax * az + bx * bz
        rows[i, 3] = ay * ay + by * by
        rows[i, 4] = ay * az + by * bz
        rows[i, 5] = az * az + bz * bz
        rows[i, 6] = ax * ab + bx * bb
        rows[i, 7] = ay * ab + by * bb
        rows[i, 8] = az * ab + bz * bb
    return rows


@jit
def _solve_sym(a, b, c, d, e, f, g0, g1, g2):
    """(ok, x) with M x = g by Cramer's rule; ok False where the Python would fall back to numpy."""
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or not math.isfinite(det):
        return False, (0.0, 0.0, 0.0)
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    inv = 1.0 / det
    return True, ((c00 * g0 + c01 * g1 + c02 * g2) * inv,
                  (c01 * g0 + c11 * g1 + c12 * g2) * inv,
                  (c02 * g0 + c12 * g1 + c22 * g2) * inv)


@jit
def _solve_rows(rows, members, cams, calib):
    """`Triangulator._solve_rows` over the rows whose index is in ``members``: DLT, then 1/depth-weighted."""
    m0 = m1 = m2 = m3 = m4 = m5 = g0 = g1 = g2 = 0.0
    for i in members:
        r = rows[i]
        m0 += r[0]
        m1 += r[1]
        m2 += r[2]
        m3 += r[3]
        m4 += r[4]
        m5 += r[5]
        g0 += r[6]
        g1 += r[7]
        g2 += r[8]
    ok, x = _solve_sym(m0, m1, m2, m3, m4, m5, g0, g1, g2)
    if not ok:
        return False, x
    m0 = m1 = m2 = m3 = m4 = m5 = g0 = g1 = g2 = 0.0
    for i in members:
        r = rows[i]
        k = calib[cams[i]]
        w = 1.0 / max(k[6] * x[0] + k[7] * x[1] + k[8] * x[2] + k[11], 1e-3)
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
    return _solve_sym(m0, m1, m2, m3, m4, m5, g0, g1, g2)


@jit
def _errors(x, cams, u, v, calib):
    """`Triangulator._error` of point x against every detection [px]; inf behind a camera."""
    px, py, pz = x
    n = len(cams)
    err = np.empty(n)
    for i in range(n):
        k = calib[cams[i]]
        z = k[6] * px + k[7] * py + k[8] * pz + k[11]
        if not z > 0:
            err[i] = math.inf
            continue
        f = k[12]
        du = f * (k[0] * px + k[1] * py + k[2] * pz + k[9]) / z + k[13] - u[i]
        dv = f * (k[3] * px + k[4] * py + k[5] * pz + k[10]) / z + k[14] - v[i]
        err[i] = hypot(du, dv)
    return err


@jit
def _covariance(x, members, cams, calib, sigma2):
    """`Triangulator._covariance`: (ok, the 6 entries xx, xy, xz, yy, yz, zz of σ² (JᵀJ)⁻¹)."""
    px, py, pz = x
    a = b = c = d = e = f = 0.0
    for i in members:
        k = calib[cams[i]]
        z = k[6] * px + k[7] * py + k[8] * pz + k[11]
        s = k[12] / z
        qu = (k[0] * px + k[1] * py + k[2] * pz + k[9]) / z
        qv = (k[3] * px + k[4] * py + k[5] * pz + k[10]) / z
        ux, uy, uz = s * (k[0] - qu * k[6]), s * (k[1] - qu * k[7]), s * (k[2] - qu * k[8])
        vx, vy, vz = s * (k[3] - qv * k[6]), s * (k[4] - qv * k[7]), s * (k[5] - qv * k[8])
        a += ux * ux + vx * vx
        b += ux * uy + vx * vy
        c += ux * uz + vx * vz
        d += uy * uy + vy * vy
        e += uy * uz + vy * vz
        f += uz * uz + vz * vz
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or not math.isfinite(det):
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    s2 = sigma2 / det
    return True, (s2 * c00, s2 * c01, s2 * c02, s2 * c11, s2 * c12, s2 * c22)


@jit
def triangulate(cams, u, v, calib, threshold, sigma2):
    """The consensus triangulation of one frame (n ≥ 2 detections): (status, position, the detections used as a
    bit mask, their rms reprojection error [px], the covariance's 6 entries)."""
    n = len(cams)
    none = (0.0, 0.0, 0.0)
    cov0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rows = _rows(cams, u, v, calib)
    everyone = np.arange(n)
    ok, x = _solve_rows(rows, everyone, cams, calib)
    if not ok:
        return FALLBACK, none, 0, 0.0, cov0
    err = _errors(x, cams, u, v, calib)
    members = everyone
    if not np.all(err < threshold):
        best_mask, best_n, best_sq = 0, 0, math.inf
        for i in range(n):
            for j in range(i + 1, n):
                ok, xp = _solve_rows(rows, np.array((i, j)), cams, calib)
                if not ok:
                    return FALLBACK, none, 0, 0.0, cov0
                e = _errors(xp, cams, u, v, calib)
                if e[i] >= threshold or e[j] >= threshold:
                    continue
                mask, count, sq = 0, 0, 0.0
                for k in range(n):
                    if e[k] < threshold:
                        mask |= 1 << k
                        count += 1
                        sq += e[k] ** 2
                if count > best_n or (count == best_n and sq < best_sq):
                    best_mask, best_n, best_sq = mask, count, sq
        if best_n == 0:
            return NONE, none, 0, 0.0, cov0
        members = np.array([k for k in range(n) if best_mask >> k & 1])
        ok, x = _solve_rows(rows, members, cams, calib)
        if not ok:
            return FALLBACK, none, 0, 0.0, cov0
        err = _errors(x, cams, u, v, calib)
        for k in members:
            if not err[k] < threshold:
                return NONE, none, 0, 0.0, cov0
    mask, sq = 0, 0.0
    for k in members:
        mask |= 1 << k
        sq += err[k] * err[k]
    ok, cov = _covariance(x, members, cams, calib, sigma2)
    if not ok:
        return FALLBACK, none, 0, 0.0, cov0
    return POINT, x, mask, math.sqrt(sq / len(members)), cov
