"""Contact-aware extended Kalman filter of the ball: position, velocity and spin, on filterpy 2.0.

Why an EKF and not a UKF: the predict step is one RK4 step of `ballistics.propagate_state` (~5 µs); a UKF
would need 2n+1 = 19 of them per frame, most of the 100 µs budget, while over 5 ms the flight is so nearly
linear that the analytic Jacobian (drag and Magnus linearised, second order in dt) loses nothing measurable.
The one strong nonlinearity, the table bounce, is inside the predict step: when `propagate_state` reports a
bounce between two frames, the Jacobian of that step is taken by finite differences (so it carries the bounce's
sensitivity to the bounce time and spin) and the bounce model's known error (docs/physics.md: ~0.09 m/s
tangential against MuJoCo) is added as process noise.

Why spin is in the state: a 40 rad/s topspin curves the ball by ~2 cm over the last 150 ms and changes the
bounce; the 0.4 s of flight before the bounce observe the Magnus curvature well enough to estimate it.

The table's friction is learned from the bounces the filter tracks (``perception.learn_bounce``): a table's μ is
0.1-0.3 where the brain believes one value, and a serve bounces on the server's half before the robot's. After a
bounce, the points of the next 0.1 s are fitted for μ from the state before it (`fit_friction`; 0.1 s: at 0.05 s the
fit's median error is nearly twice as large, and a serve's second bounce is ≥ 0.3 s after its first); a fit that
identifies μ (the ball slid: a rolling ball's bounce is the same for every μ) is blended with the belief by their
variances, and the bounce is filtered again with it. The learned value stays for the trial (the same table over
tracks); the Brain, and with it the filter, is new each trial.

Measurements are triangulated 3D points (linear H) with the triangulation's covariance. Outliers are gated by
the Mahalanobis distance of the innovation. A track starts from a gravity-and-drag fit of the first points,
restarts after a gap or after several consecutive gated points (a new ball), and is reset when the robot's own
racket, whose pose the brain knows from its kinematics, meets the estimated ball.

Speed (one update with the plane prediction, at 200 Hz): the state and covariance live in filterpy's
KalmanFilter; the predict step is computed here (as before), and the update step is filterpy's own equations with
the products by H = [I 0] written as the row/column picks they are (`_kalman_update`, checked against
`KalmanFilter.update` in the tests), sharing S⁻¹ with the gate; 3 × 3 algebra is plain floats.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from filterpy.kalman import KalmanFilter

from wam_tt import ballistics
from wam_tt.compiled import jit

if TYPE_CHECKING:
    from wam_tt.belief import PerceptionBelief
    from wam_tt.perception.triangulation import Point3

_H = np.hstack([np.eye(3), np.zeros((3, 6))])
_I9 = np.eye(9)
#: the flat indices of the process noise's entries (`_process_noise`): position, position-velocity (both
#: triangles), velocity and spin variances
_Q_ENTRIES = np.array([0, 10, 20, 3, 13, 23, 27, 37, 47, 30, 40, 50, 60, 70, 80])
_SPIN_DRIFT = 1.0  # rad/s per sqrt(s): spin decay is ~0.5 %/s (docs/physics.md); a little slack for the model
_FRAME_STEP = 0.02  # [s] the longest RK4 step of the prediction from one frame to the next
#: a ball farther than this [m] from the racket's centre is not checked against the racket (`racket_beyond`)
RACKET_WATCH = 0.25
#: the bound of how far the estimate moves between frames (`beyond`): its speed plus this [m/s], plus _BEYOND_SLACK
_BEYOND_SPEED, _BEYOND_SLACK = 5.0, 0.01

# Learning the table's friction from a tracked bounce (fit_friction, BallFilter._learn_bounce). A ball's friction on a table top is 0.1-0.3
# (reference ball.md): the believed value is good to about ±0.1, and an estimate outside 0.03-0.6 is not a table.
_FRICTION_BELIEF_STD = 0.1
_FRICTION_RANGE = (0.03, 0.6)
_FRICTION_STEP = 0.01        # finite-difference step of the sensitivity to μ
# The table's normal restitution likewise: tables differ more than the ITTF range says (0.875-0.913 from a 30 cm
# drop; the measured table of the real serves: 0.97), so a believed value is good to about ±0.05.
_COR_BELIEF_STD = 0.05
_COR_RANGE = (0.6, 0.99)   # the finite-difference step above it must stay below 1
_COR_STEP = 0.005
_LEARN_WINDOW = 0.10         # s of fused points after the bounce that the fit uses
_LEARN_MIN_POINTS = 10       # of the window's 20 frames; fewer fused: no estimate
_LEARN_MAX_STD = 0.05        # the fit's μ std must be below this (a rolling bounce has none: infinite std)
_LEARN_MAX_COR_STD = 0.05    # and its restitution's


@dataclass(frozen=True)
class CrossingPrediction:
    """Predicted crossing of a plane y = const: absolute time [s], state there, and its uncertainty."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    time_std: float
    position_cov: np.ndarray  # 3 × 3, the y row/column zero (the plane fixes y)
    n_bounces: int
    bounce_y: tuple[float, ...] = ()  # where along the table the predicted bounces are [m]


def _inv3(s: np.ndarray) -> tuple[np.ndarray, tuple[float, ...]]:
    """S⁻¹ of a 3 × 3 matrix by its adjugate, in plain floats (np.linalg.inv costs ~4 µs on 3 × 3), as an array
    and as the 9 floats row by row. A singular S raises numpy's LinAlgError, as np.linalg.inv does."""
    (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = s.tolist()
    c00, c01, c02 = s11 * s22 - s12 * s21, s12 * s20 - s10 * s22, s10 * s21 - s11 * s20
    det = s00 * c00 + s01 * c01 + s02 * c02
    if det == 0.0 or not math.isfinite(det):
        inv = np.linalg.inv(s)
        return inv, tuple(inv.ravel().tolist())
    d = 1.0 / det
    # inverse[i][j] = cofactor(j, i) / det
    f = (c00 * d, (s02 * s21 - s01 * s22) * d, (s01 * s12 - s02 * s11) * d,
         c01 * d, (s00 * s22 - s02 * s20) * d, (s02 * s10 - s00 * s12) * d,
         c02 * d, (s01 * s20 - s00 * s21) * d, (s00 * s11 - s01 * s10) * d)
    return np.array(f).reshape(3, 3), f


def _kalman_update(kf: KalmanFilter, z: np.ndarray, r: np.ndarray, s: np.ndarray | None = None,
                  s_inv: np.ndarray | None = None) -> None:
    """filterpy 2.0's ``KalmanFilter.update(z, R=r)`` for the position measurement H = [I₃ 0]; the state, the
    covariance and filterpy's bookkeeping (y, S, SI, K, z, x_post, P_post, the lazy likelihoods) are left in ``kf``
    exactly as filterpy leaves them.

    Same equations (innovation y = z - Hx, S = H P Hᵀ + R, K = P Hᵀ S⁻¹, x += K y, Joseph form
    P = (I - KH) P (I - KH)ᵀ + K R Kᵀ), with the products by H, which only pick rows and columns, written as those
    picks: they were half of filterpy's cost (with its reshape, deepcopy and 3 × 3 numpy inverse) and give the same
    numbers (a product by 0 or 1 adds nothing). S and S⁻¹ may be passed in when the caller (the gate) has them.
    """
    x, p = kf.x, kf.P
    z = z.reshape(3, 1) if type(z) is np.ndarray else np.asarray(z, dtype=float).reshape(3, 1)
    y = z - x[:3]
    if s is None:
        s = p[:3, :3] + r
    if s_inv is None:
        s_inv = _inv3(s)[0]
    k = p[:, :3] @ s_inv
    kf.x = x + k @ y
    i_kh = _I9.copy()
    i_kh[:, :3] -= k
    kf.P = i_kh @ p @ i_kh.T + k @ r @ k.T
    kf.y, kf.S, kf.SI, kf.K, kf.z = y, s, s_inv, k, z.copy()
    kf.x_post = kf.x.copy()
    kf.P_post = kf.P.copy()
    kf._log_likelihood = kf._likelihood = kf._mahalanobis = None


def _propagate_frame(xl: list[float], dt: float, model: ballistics.BallModel) -> tuple[tuple[float, ...], list]:
    """The filter's prediction over dt (one frame, normally) from the 9 floats (p, v, ω): one RK4 step up to 20 ms,
    table bounces included; the state as 9 floats and the bounces."""
    return ballistics._propagate_floats(xl[:3], xl[3:6], xl[6:], dt, model, dt=min(max(dt, 1e-6), _FRAME_STEP))


@jit
def flight_jacobian(vx, vy, vz, wx, wy, wz, k, cm, dt):
    """The moving part of Φ ≈ I + M dt + M² dt²/2, M the flight ODE linearised at velocity v and spin ω (drag k,
    Magnus C_M): M = [[0, I, 0], [0, A_v, A_ω], [0, 0, 0]], so Φ is the identity but for rows 0-5 of columns
    3-8, returned row by row (36 floats).

    Written out block by block (M² = [[0, A_v, A_ω], [0, A_v², A_v A_ω], 0]) on plain floats: the 3 × 3 blocks
    are too small for numpy to pay, and this runs at 200 Hz (a kernel: `wam_tt.compiled`). A_v = -k (‖v‖ I
    + v vᵀ/‖v‖) + C_M [ω]×, A_ω = -C_M [v]×.
    """
    speed = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-9)
    # A_v, row-major
    a00 = -k * (speed + vx * vx / speed)
    a01 = -k * (vx * vy / speed) - cm * wz
    a02 = -k * (vx * vz / speed) + cm * wy
    a10 = -k * (vy * vx / speed) + cm * wz
    a11 = -k * (speed + vy * vy / speed)
    a12 = -k * (vy * vz / speed) - cm * wx
    a20 = -k * (vz * vx / speed) - cm * wy
    a21 = -k * (vz * vy / speed) + cm * wx
    a22 = -k * (speed + vz * vz / speed)
    # A_ω = -C_M [v]×
    b01, b02, b12 = cm * vz, -cm * vy, cm * vx
    b10, b20, b21 = -b01, -b02, -b12
    h2 = 0.5 * dt * dt
    # A_v², A_v A_ω
    q00 = a00 * a00 + a01 * a10 + a02 * a20
    q01 = a00 * a01 + a01 * a11 + a02 * a21
    q02 = a00 * a02 + a01 * a12 + a02 * a22
    q10 = a10 * a00 + a11 * a10 + a12 * a20
    q11 = a10 * a01 + a11 * a11 + a12 * a21
    q12 = a10 * a02 + a11 * a12 + a12 * a22
    q20 = a20 * a00 + a21 * a10 + a22 * a20
    q21 = a20 * a01 + a21 * a11 + a22 * a21
    q22 = a20 * a02 + a21 * a12 + a22 * a22
    r00, r01, r02 = a01 * b10 + a02 * b20, a00 * b01 + a02 * b21, a00 * b02 + a01 * b12
    r10, r11, r12 = a11 * b10 + a12 * b20, a10 * b01 + a12 * b21, a10 * b02 + a11 * b12
    r20, r21, r22 = a21 * b10 + a22 * b20, a20 * b01 + a22 * b21, a20 * b02 + a21 * b12
    return (
        dt + h2 * a00, h2 * a01, h2 * a02, 0.0, h2 * b01, h2 * b02,
        h2 * a10, dt + h2 * a11, h2 * a12, h2 * b10, 0.0, h2 * b12,
        h2 * a20, h2 * a21, dt + h2 * a22, h2 * b20, h2 * b21, 0.0,
        1.0 + (dt * a00 + h2 * q00), dt * a01 + h2 * q01, dt * a02 + h2 * q02,
        h2 * r00, dt * b01 + h2 * r01, dt * b02 + h2 * r02,
        dt * a10 + h2 * q10, 1.0 + (dt * a11 + h2 * q11), dt * a12 + h2 * q12,
        dt * b10 + h2 * r10, h2 * r11, dt * b12 + h2 * r12,
        dt * a20 + h2 * q20, dt * a21 + h2 * q21, 1.0 + (dt * a22 + h2 * q22),
        dt * b20 + h2 * r20, dt * b21 + h2 * r21, h2 * r22,
    )


@dataclass(frozen=True)
class BounceEstimate:
    """What one tracked table bounce told of the table's friction: the fit, its std, and the belief after it."""

    time: float           # capture time of the last point before the bounce [s]
    friction: float       # the fit alone (clipped to the plausible range)
    friction_std: float   # its std, the bounce model's error included (the fit's alone is inf when the ball rolled)
    accepted: bool        # identifiable, so blended into the belief
    belief: float         # the friction the filter predicts with afterwards
    belief_std: float


class _BounceWatch:
    """A table bounce the filter's own estimate went through: the state before it and the points fused after it."""

    __slots__ = ("p", "points", "t", "x")

    def __init__(self, t: float, x: np.ndarray, p: np.ndarray):
        self.t, self.x, self.p = t, x, p
        self.points: list[Point3] = []


def _predicted_positions(x: np.ndarray, t0: float, times: list[float], model: ballistics.BallModel) -> np.ndarray:
    """Positions at `times` of the ball that has state x (p, v, ω) at t0, frame to frame as the filter predicts
    (`_propagate_frame` from each frame to the next)."""
    xl = x.tolist()
    return ballistics.positions_frame_to_frame(xl[:3], xl[3:6], xl[6:], t0, times, model, _FRAME_STEP)


def fit_friction(watch: _BounceWatch, model: ballistics.BallModel) -> tuple[float, float]:
    """The table friction μ that best explains the points fused after a bounce, from the state before it.

    The sensitivity to μ is taken one-sided both ways and the smaller kept: a ball that rolls off the table at μ̂
    or just above it has none on that side, so its std is then large (infinite if it rolls both ways) and the
    estimate refused. Returns (μ̂ clipped to the plausible range, its std from the points alone).
    """
    return _fit_table(watch, model, "table_friction", _FRICTION_STEP, _FRICTION_RANGE, one_sided=True)


def fit_restitution(watch: _BounceWatch, model: ballistics.BallModel) -> tuple[float, float]:
    """The table's normal restitution e that best explains the points fused after a bounce: the height the ball
    rises to after it, which a real table gives 0.87-0.97 of (ITTF; a measured competition table). Returns
    (ê clipped to the plausible range, its std from the points alone)."""
    return _fit_table(watch, model, "table_cor", _COR_STEP, _COR_RANGE, one_sided=False)


def _fit_table(watch: _BounceWatch, model: ballistics.BallModel, field: str, step_size: float,
               bounds: tuple[float, float], one_sided: bool) -> tuple[float, float]:
    """Gauss-Newton on one table parameter of the model: the points' residuals against the model's flight from
    the pre-bounce state, weighted by the points' covariance plus the pre-bounce state's (its covariance carried
    to every point: the residuals are correlated through it)."""
    times = [q.time for q in watch.points]
    z = np.concatenate([q.position for q in watch.points])
    n = len(times)
    r_meas = np.zeros((3 * n, 3 * n))
    for i, q in enumerate(watch.points):
        r_meas[3 * i:3 * i + 3, 3 * i:3 * i + 3] = q.covariance
    base = _predicted_positions(watch.x, watch.t, times, model).ravel()
    eps = np.array([1e-5] * 6 + [1e-3] * 3)
    jx = np.empty((3 * n, 9))
    for i in range(9):
        xp = watch.x.copy()
        xp[i] += eps[i]
        jx[:, i] = (_predicted_positions(xp, watch.t, times, model).ravel() - base) / eps[i]
    c_inv = np.linalg.inv(r_meas + jx @ watch.p @ jx.T)
    value = getattr(model, field)
    info = 0.0
    for _ in range(4):
        m = dataclasses.replace(model, **{field: value})
        pred = _predicted_positions(watch.x, watch.t, times, m).ravel()
        up = (_predicted_positions(watch.x, watch.t, times,
                                   dataclasses.replace(m, **{field: value + step_size})).ravel() - pred)
        down = (pred - _predicted_positions(watch.x, watch.t, times,
                                            dataclasses.replace(m, **{field: max(value - step_size, 1e-6)})
                                            ).ravel())
        if one_sided:
            j = (up if up @ c_inv @ up < down @ c_inv @ down else down) / step_size
        else:
            j = (up + down) / (2 * step_size)
        info = float(j @ c_inv @ j)
        if info <= 0.0:
            return value, math.inf
        step = float(j @ c_inv @ (z - pred)) / info
        value = float(np.clip(value + step, *bounds))
        if abs(step) < 1e-4:
            break
    return value, math.sqrt(1.0 / info)


def friction_model_error(watch: _BounceWatch, model: ballistics.BallModel, velocity_error: float) -> float:
    """The std of μ that the bounce model's own tangential velocity error [m/s] leaves in any fit: a sliding ball's
    tangential change is μ (1 + e) |v_z| (ballistics.table_bounce)."""
    vz = abs(float(watch.x[5]))
    return velocity_error / ((1.0 + model.table_cor) * max(vz, 0.1))


class BallFilter:
    """The robot's estimate of the ball, fed with triangulated points in capture-time order.

    ``racket_half_thickness`` is half the blade's thickness as the brain believes it (``racket.thickness / 2``):
    the ball touches the racket when its centre is a ball radius plus that from the blade's mid-plane.
    """

    def __init__(self, cfg: PerceptionBelief, model: ballistics.BallModel, racket_half_thickness: float):
        self.cfg, self.model = cfg, model
        self.racket_half_thickness = float(racket_half_thickness)
        self.kf = KalmanFilter(dim_x=9, dim_z=3)
        self.kf.H = _H
        self.time: float | None = None  # time of the estimate (capture time of the last point used)
        self.tracking = False
        self._buffer: list[Point3] = []  # points waiting to start a track
        self._rejects: list[Point3] = []  # consecutive gated points: maybe a new ball
        self._last_racket_side: float | None = None
        self.n_updates = self.n_gated = self.n_inits = 0
        self._q_cache: dict[float, np.ndarray] = {}
        self._q_last: tuple[float, np.ndarray | None] = (math.nan, None)  # the last dt asked (almost always 1/rate)
        # the table's friction as the filter knows it: the belief, then what the bounces it tracked told of it
        # (kept across tracks: it is the same table all trial)
        self.friction_std = _FRICTION_BELIEF_STD
        self.cor_std = _COR_BELIEF_STD
        # (time, y) of each table bounce the current track's estimate went through (after the bounce: its end)
        self.table_bounces: list[tuple[float, float]] = []
        self.bounce_estimates: list[BounceEstimate] = []
        self._watch: _BounceWatch | None = None
        self._refiltering = False

    # ------------------------------------------------------------------------------------------- state

    @property
    def position(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.kf.x[3:6, 0].copy()

    @property
    def spin(self) -> np.ndarray:
        return self.kf.x[6:, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        return self.kf.P.copy()

    def position_at(self, t: float) -> np.ndarray | None:
        """The estimated ball position at time t (predicted from the last frame), the estimate untouched."""
        if not self.tracking:
            return None
        x = self.kf.x[:, 0]
        return self._propagate(x, t - self.time)[0][:3] if t > self.time else x[:3].copy()

    def reset(self) -> None:
        self.tracking = False
        self.time = None
        self._buffer.clear()
        self._rejects.clear()
        self._last_racket_side = None
        self._watch = None

    # ------------------------------------------------------------------------------------------- predict

    def _propagate(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        # ballistics.propagate_state on plain floats in and out: the float path converts its inputs anyway
        s, bounces = _propagate_frame(x.tolist(), dt, self.model)
        return np.array(s), bool(bounces)

    def _flight_jacobian(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Φ ≈ I + M dt + M² dt²/2, M the flight ODE linearised at x (`flight_jacobian`)."""
        phi = _I9.copy()
        phi[0:6, 3:].flat = flight_jacobian(*x[3:].tolist(), self.model.drag_k, self.model.magnus, dt)
        return phi

    def _numeric_jacobian(self, x: np.ndarray, dt: float) -> np.ndarray:
        eps = np.array([1e-5] * 6 + [1e-3] * 3)
        base, _ = self._propagate(x, dt)
        jac = np.empty((9, 9))
        for i in range(9):
            xp = x.copy()
            xp[i] += eps[i]
            jac[:, i] = (self._propagate(xp, dt)[0] - base) / eps[i]
        return jac

    def _process_noise(self, dt: float) -> np.ndarray:
        """White-acceleration noise on (p, v), a slow random walk on spin; cached (dt is almost always 1/rate)."""
        if dt == self._q_last[0]:
            return self._q_last[1]
        key = round(dt, 9)
        cached = self._q_cache.get(key)
        if cached is not None:
            self._q_last = (dt, cached)
            return cached
        q = self.cfg.process_noise**2
        # its 15 non-zero entries written into zeros (the stamps' jitter makes almost every dt new, so this runs
        # most frames)
        pp, pv, vv = q * dt**3 / 3, q * dt**2 / 2, q * dt
        ww = _SPIN_DRIFT**2 * dt if self.cfg.spin_prior > 0 else 0.0
        out = np.zeros(81)
        out[_Q_ENTRIES] = (pp, pp, pp, pv, pv, pv, pv, pv, pv, vv, vv, vv, ww, ww, ww)
        out = out.reshape(9, 9)
        if len(self._q_cache) < 64:
            self._q_cache[key] = out
        return out

    def predict(self, t: float) -> None:
        """Advance the estimate to time t, bouncing on the table on the way if the model says so."""
        dt = t - self.time
        if dt <= 0:
            return
        x = self.kf.x[:, 0]
        x_new, bounced = self._propagate(x, dt)
        if bounced:
            if not self._refiltering:
                # where the estimate went through a table bounce: the planner must know a bounce is behind it
                self.table_bounces.append((t, float(x_new[1])))
            if self.cfg.learn_bounce and self._watch is None and not self._refiltering:
                self._watch = _BounceWatch(self.time, x.copy(), self.kf.P.copy())
            phi = self._numeric_jacobian(x, dt)
        else:
            phi = self._flight_jacobian(x, dt)
        p = phi @ self.kf.P @ phi.T + self._process_noise(dt)
        if bounced:
            p[3:6, 3:6] += np.eye(3) * self.cfg.bounce_velocity_noise**2
            if self.cfg.spin_prior > 0:
                p[6:, 6:] += np.eye(3) * self.cfg.bounce_spin_noise**2
        self.kf.x = x_new[:, None]
        self.kf.P = p
        self.time = t

    # ------------------------------------------------------------------------------------------- update

    def update(self, point: Point3) -> bool:
        """Fuse one triangulated point (capture-time order). True if it entered the estimate."""
        t = point.time
        if self.time is not None and t <= self.time:
            return False  # stale: delivered out of order
        if self.tracking and t - self.time > self.cfg.reinit_gap:
            self.reset()
        if not self.tracking:
            return self._collect(point)
        self.predict(t)
        # the gate: Mahalanobis distance of the innovation, with the S and S⁻¹ the update then uses
        s = self.kf.P[:3, :3] + point.covariance
        s_inv, (i00, i01, i02, i10, i11, i12, i20, i21, i22) = _inv3(s)
        y0, y1, y2 = (point.position - self.kf.x[:3, 0]).tolist()
        d2 = (y0 * (i00 * y0 + i01 * y1 + i02 * y2) + y1 * (i10 * y0 + i11 * y1 + i12 * y2)
              + y2 * (i20 * y0 + i21 * y1 + i22 * y2))
        if d2 > self.cfg.gate:
            self.n_gated += 1
            self._rejects.append(point)
            if len(self._rejects) >= self.cfg.max_rejects:
                # the points agree with each other but not with the track: a new ball
                pending = self._rejects[:]
                self.reset()
                for q in pending:
                    self._collect(q)
            return False
        self._rejects.clear()
        _kalman_update(self.kf, point.position, point.covariance, s, s_inv)
        self.n_updates += 1
        if self._watch is not None:
            self._watch.points.append(point)
            if t - self._watch.t >= _LEARN_WINDOW:
                self._learn_bounce()
        return True

    def _learn_bounce(self) -> None:
        """Fit the table's restitution and friction to the bounce just watched and, where it identifies them,
        blend the fits into the filter's belief by their variances; the filter's model (its predictions, later
        bounces) then uses them."""
        watch, self._watch = self._watch, None
        if len(watch.points) < _LEARN_MIN_POINTS:
            return
        # the restitution first: the rise after the bounce tells it apart from the friction's change of speed
        e, e_std = fit_restitution(watch, self.model)
        learned_cor = e_std < _LEARN_MAX_COR_STD
        if learned_cor:
            w = self.cor_std**2 / (self.cor_std**2 + e_std**2)
            self.model = dataclasses.replace(self.model, table_cor=self.model.table_cor + w * (e - self.model.table_cor))
            self.cor_std = math.sqrt(self.cor_std**2 * e_std**2 / (self.cor_std**2 + e_std**2))
        mu, fit_std = fit_friction(watch, self.model)
        accepted = fit_std < _LEARN_MAX_STD
        # blended by its whole uncertainty: the points' and the bounce model's own error
        std = math.hypot(fit_std, friction_model_error(watch, self.model, self.cfg.bounce_velocity_noise))
        belief, belief_std = self.model.table_friction, self.friction_std
        if accepted:
            w = belief_std**2 / (belief_std**2 + std**2)
            belief = belief + w * (mu - belief)
            belief_std = math.sqrt(belief_std**2 * std**2 / (belief_std**2 + std**2))
            self.model = dataclasses.replace(self.model, table_friction=belief)
            self.friction_std = belief_std
        if accepted or learned_cor:
            self._refilter(watch)
        self.bounce_estimates.append(BounceEstimate(watch.t, mu, std, accepted, belief, belief_std))

    def _refilter(self, watch: _BounceWatch) -> None:
        """Fuse the watched points again from the state before the bounce, through the bounce as the learned
        table makes it: the velocity and, above all, the spin the filter had carried out of the bounce came from
        the old friction, and the spin is what the next bounce turns on (the flight after it observes it weakly)."""
        self.kf.x, self.kf.P, self.time = watch.x[:, None].copy(), watch.p.copy(), watch.t
        self._refiltering = True  # the bounce is gone through again, not seen anew
        for q in watch.points:
            self.predict(q.time)
            _kalman_update(self.kf, q.position, q.covariance)
        self._refiltering = False

    def _collect(self, point: Point3) -> bool:
        """Buffer points until a ballistic fit through them is consistent, then start the track."""
        buf = self._buffer
        if buf and point.time - buf[-1].time > self.cfg.reinit_gap:
            buf.clear()
        buf.append(point)
        while len(buf) >= self.cfg.init_points:
            fit = self._fit(buf[-self.cfg.init_points:])
            if fit is not None:
                self._start(*fit, buf[-1].time)
                buf.clear()
                return True
            buf.pop(0)  # an outlier, a bounce or another ball in the window: slide on
        return False

    def _fit(self, pts: list[Point3]):
        """Least-squares p0, v0 at the last point with known acceleration (gravity and drag at the fitted v)."""
        t = np.array([q.time for q in pts]) - pts[-1].time
        y = np.array([q.position for q in pts])
        a = np.stack([np.ones_like(t), t], axis=1)
        ata_inv = np.linalg.inv(a.T @ a)
        g = np.array([0.0, 0.0, -self.model.effective_gravity])
        acc = g
        for _ in range(2):
            coef = ata_inv @ a.T @ (y - 0.5 * t[:, None] ** 2 * acc)
            v0 = coef[1]
            acc = g - self.model.drag_k * np.linalg.norm(v0) * v0
        resid = y - (a @ coef + 0.5 * t[:, None] ** 2 * acc)
        sigma2 = float(np.mean([np.trace(q.covariance) / 3 for q in pts]))
        # consistent if the residuals look like measurement noise (generous: 4σ rms, at least 1 cm)
        if math.sqrt(float(np.mean(np.sum(resid**2, axis=1)))) > max(4 * math.sqrt(3 * sigma2), 0.01):
            return None
        return coef[0], coef[1], ata_inv * sigma2

    def _start(self, p0, v0, cov_pv, t) -> None:
        x = np.zeros(9)
        x[:3], x[3:6] = p0, v0
        p = np.zeros((9, 9))
        # inflate the fit's covariance: the few points and the neglected Magnus term make it optimistic
        for i in range(3):
            p[np.ix_([i, i + 3], [i, i + 3])] = cov_pv * 4.0
        p[6:, 6:] = np.eye(3) * self.cfg.spin_prior**2
        self.kf.x = x[:, None]
        self.kf.P = p
        self.time = t
        self.tracking = True
        self.table_bounces = []
        self._rejects.clear()
        self.n_inits += 1

    # ------------------------------------------------------------------------------------------- racket

    def beyond(self, t: float, centre, distance: float) -> bool:
        """Whether the estimate is surely farther than `distance` from `centre` at time t, without predicting
        it: its last position less the farthest it can have moved since, at its speed plus _BEYOND_SPEED (a bounce's
        spin turned into speed, gravity) and _BEYOND_SLACK. False while not tracking, or for a t before the
        estimate."""
        if not self.tracking or t < self.time:
            return False
        x0, x1, x2, v0, v1, v2 = self.kf.x[:6, 0].tolist()
        c0, c1, c2 = centre
        reach = (math.sqrt(v0 * v0 + v1 * v1 + v2 * v2) + _BEYOND_SPEED) * (t - self.time) + _BEYOND_SLACK
        gap = math.sqrt((x0 - c0) ** 2 + (x1 - c1) ** 2 + (x2 - c2) ** 2) - reach
        return gap > distance

    def racket_beyond(self, t: float, centre, slack: float) -> bool:
        """Whether no racket check is needed at t: there is no estimate to check (`racket_contact` would answer
        False at once, changing nothing), or it is surely more than RACKET_WATCH from the racket, whose centre is
        within `slack` of `centre`. In the second case the blade side the last check saw is forgotten, which
        changes no check's answer: from that far, the ball cannot be inside the blade's radius at the next check
        (a control period later) and on its other side, so the next check sees a crossing only where it would see
        a touch anyway (from 0.25 m, the side changes by at most 0.09 m a period at 30 m/s relative speed and
        50 rad/s of the blade; it would have to change by 0.16 m)."""
        if not self.tracking or t < self.time:
            return True
        if not self.beyond(t, centre, slack + RACKET_WATCH):
            return False
        self._last_racket_side = None
        return True

    def racket_contact(self, t: float, centre, normal, velocity, radius: float) -> bool:
        """Check the brain's own racket (pose from its kinematics) against the estimate at time t.

        Call at the control rate. Contact: the estimated ball centre is within a ball radius of the blade plane,
        or has passed through it since the last call, inside the blade's radius. Then the mirror law gives the
        new velocity, and the velocity and spin uncertainty are reset (spin from a hit is unknown).
        """
        if not self.tracking or t < self.time:
            return False
        # look ahead on a copy: the estimate itself stays at its last frame's capture time, so frames still in
        # flight (captured before t, delivered after it) are not refused as stale
        ahead, _ = self._propagate(self.kf.x[:, 0], t - self.time) if t > self.time else (self.kf.x[:, 0], False)
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        rel = ahead[:3] - np.asarray(centre, dtype=float)
        side = float(rel @ n)
        lateral = float(np.linalg.norm(rel - side * n))
        crossed = self._last_racket_side is not None and side * self._last_racket_side < 0
        self._last_racket_side = side
        touching = abs(side) < self.model.radius + self.racket_half_thickness or crossed
        if not (touching and lateral < radius + self.model.radius):
            return False
        self.predict(t)
        self._watch = None  # the racket, not the table, changed the flight
        v_out = ballistics.racket_rebound(self.kf.x[3:6, 0], velocity, n, self.model.racket_cor)
        self.kf.x[3:6, 0] = v_out
        self.kf.x[6:, 0] = 0.0
        p = self.kf.P
        p[3:, :] = 0.0
        p[:, 3:] = 0.0
        p[3:6, 3:6] = np.eye(3) * 0.5**2
        p[6:, 6:] = np.eye(3) * self.cfg.spin_prior**2
        self._last_racket_side = None
        return True

    # ------------------------------------------------------------------------------------------- prediction

    def predict_crossing(self, plane_y: float, direction: int = -1, max_time: float = 2.0,
                         until: float | None = None) -> CrossingPrediction | None:
        """Where and when the estimated ball crosses y = plane_y, table bounces on the way included.

        The covariance is the state covariance carried by a constant-velocity transition over the time to go and
        projected onto the plane (the crossing moves along the ball's velocity): a first-order figure, cheap
        enough for every frame; it ignores the bounce's effect on the spread.

        `until` (absolute time): the caller uses no crossing later than this. The flight is then integrated only
        two whole steps past it (a ball flying away costs a 2 s integration otherwise). Every step that can hold
        a crossing up to `until` is the same step as over `max_time`, so such a crossing is the same bit for bit;
        a later one may come out as None.
        """
        if not self.tracking:
            return None
        # the kernel's floats as they come: the planner asks for a dozen planes a frame
        found = ballistics.crossing_floats(ballistics.start_floats(self.kf.x.ravel().tolist()), self.model, plane_y,
                                           direction, max_time=self._horizon(max_time, until))
        return None if found is None else self._crossing(*found)

    def predict_crossings(self, planes, direction: int = -1, max_time: float = 2.0, until: float | None = None
                          ) -> list[CrossingPrediction | None]:
        """`predict_crossing` of each plane y = planes[k], from one integration of the flight (each the same bit
        for bit as its own)."""
        if not self.tracking:
            return [None] * len(planes)
        found = ballistics.crossings_floats(ballistics.start_floats(self.kf.x.ravel().tolist()), self.model,
                                            np.asarray(planes, dtype=float), direction,
                                            max_time=self._horizon(max_time, until))
        return [None if f is None else self._crossing(*f) for f in found]

    def _horizon(self, max_time: float, until: float | None) -> float:
        """How far ahead to integrate: `max_time`, or two whole steps past `until` (absolute time)."""
        if until is None:
            return max_time
        steps = math.ceil(max(until - self.time, 0.0) / ballistics.DEFAULT_DT) + 2
        return min(max_time, steps * ballistics.DEFAULT_DT)

    def _crossing(self, tt: float, state: tuple[float, ...], _spin, rows: np.ndarray) -> CrossingPrediction:
        """The prediction of a crossing the kernel found after tt (its state and bounce rows), with its spread."""
        position, velocity = np.array(state[:3]), np.array(state[3:])
        vx, vy, vz = state[3:]
        bounce_y = tuple(row[2] for row in rows.tolist())   # each bounce row: time, position, ...
        if vy == 0.0:  # not a real crossing; numpy gives the inf/nan figures that plain floats cannot
            return self._crossing_numpy(tt, position, velocity, bounce_y)
        # cov = Φ P Φᵀ, Φ = [I, tt I]: the position covariance after tt of constant velocity
        (p0, p1, p2, p3, p4, p5) = self.kf.P[:6, :6].tolist()
        c00 = (p0[0] + tt * p3[0]) + tt * (p0[3] + tt * p3[3])
        c01 = (p0[1] + tt * p3[1]) + tt * (p0[4] + tt * p3[4])
        c02 = (p0[2] + tt * p3[2]) + tt * (p0[5] + tt * p3[5])
        c10 = (p1[0] + tt * p4[0]) + tt * (p1[3] + tt * p4[3])
        c11 = (p1[1] + tt * p4[1]) + tt * (p1[4] + tt * p4[4])
        c12 = (p1[2] + tt * p4[2]) + tt * (p1[5] + tt * p4[5])
        c20 = (p2[0] + tt * p5[0]) + tt * (p2[3] + tt * p5[3])
        c21 = (p2[1] + tt * p5[1]) + tt * (p2[4] + tt * p5[4])
        c22 = (p2[2] + tt * p5[2]) + tt * (p2[5] + tt * p5[5])
        # a position error δ moves the crossing by δy / v_y in time and by -v δy / v_y in place: proj = I - v e_yᵀ/v_y,
        # whose y row is zero; proj cov projᵀ written out for the x and z rows
        rx, rz = vx / vy, vz / vy
        t00, t01, t02 = c00 - rx * c10, c01 - rx * c11, c02 - rx * c12
        t20, t21, t22 = c20 - rz * c10, c21 - rz * c11, c22 - rz * c12
        pos_cov = np.array(((t00 - rx * t01, 0.0, t02 - rz * t01), (0.0, 0.0, 0.0), (t20 - rx * t21, 0.0, t22 - rz * t21)))
        q = -1.0 / vy
        return CrossingPrediction(self.time + tt, position, velocity, math.sqrt(max(q * c11 * q, 0.0)),
                                  pos_cov, len(bounce_y), bounce_y)

    def _crossing_numpy(self, tt: float, position: np.ndarray, velocity: np.ndarray, bounce_y: tuple[float, ...]
                        ) -> CrossingPrediction:
        """The same figures in numpy (inf/nan for a crossing with v_y = 0, which the float path cannot divide)."""
        phi = np.hstack([np.eye(3), tt * np.eye(3)])
        cov = phi @ self.kf.P[:6, :6] @ phi.T
        v = velocity
        proj = np.eye(3) - np.outer(v, [0.0, 1.0, 0.0]) / v[1]
        time_row = np.array([0.0, -1.0 / v[1], 0.0])
        return CrossingPrediction(self.time + tt, position, velocity,
                                  math.sqrt(max(float(time_row @ cov @ time_row), 0.0)),
                                  proj @ cov @ proj.T, len(bounce_y), bounce_y)
