"""Contact-aware extended Kalman filter of the ball: position, velocity and spin, on filterpy 2.0.

Why an EKF and not a UKF: the predict step is one RK4 step of `ballistics.propagate_state` (~5 µs); a UKF
would need 2n+1 = 19 of them per frame, most of the 100 µs budget, while over 5 ms the flight is so nearly
linear that the analytic Jacobian (drag and Magnus linearised, second order in dt) loses nothing measurable.
The one strong nonlinearity, the table bounce, is inside the predict step: when `propagate_state` reports a
bounce between two frames, the Jacobian of that step is taken by finite differences (so it carries the bounce's
sensitivity to the bounce time and spin) and the bounce model's known error (reference/ball.md: ~0.09 m/s
tangential against MuJoCo) is added as process noise.

Why spin is in the state: a 40 rad/s topspin curves the ball by ~2 cm over the last 150 ms and changes the
bounce; the 0.4 s of flight before the bounce observe the Magnus curvature well enough to estimate it.

Measurements are triangulated 3D points (linear H) with the triangulation's covariance. Outliers are gated by
the Mahalanobis distance of the innovation. A track starts from a gravity-and-drag fit of the first points,
restarts after a gap or after several consecutive gated points (a new ball), and is reset when the robot's own
racket, whose pose the brain knows from its kinematics, meets the estimated ball.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from filterpy.kalman import KalmanFilter

from wam_tt import ballistics

if TYPE_CHECKING:
    from wam_tt.config import PerceptionConfig
    from wam_tt.perception.triangulation import Point3

_H = np.hstack([np.eye(3), np.zeros((3, 6))])
_I3 = np.eye(3)
_SPIN_DRIFT = 1.0  # rad/s per sqrt(s): spin decay is ~0.5 %/s (reference/ball.md); a little slack for the model
_RACKET_HALF_THICKNESS = 0.012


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


def _skew(a) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class BallFilter:
    """The robot's estimate of the ball, fed with triangulated points in capture-time order."""

    def __init__(self, cfg: PerceptionConfig, model: ballistics.BallModel):
        self.cfg, self.model = cfg, model
        self.kf = KalmanFilter(dim_x=9, dim_z=3)
        self.kf.H = _H
        self.time: float | None = None  # time of the estimate (capture time of the last point used)
        self.tracking = False
        self._buffer: list[Point3] = []  # points waiting to start a track
        self._rejects: list[Point3] = []  # consecutive gated points: maybe a new ball
        self._last_racket_side: float | None = None
        self.n_updates = self.n_gated = self.n_inits = 0
        self._q_cache: dict[float, np.ndarray] = {}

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

    # ------------------------------------------------------------------------------------------- predict

    def _propagate(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        p, v, w, bounces = ballistics.propagate_state(x[:3], x[3:6], x[6:], dt, self.model,
                                                        dt=min(max(dt, 1e-6), 0.02))
        return np.concatenate([p, v, w]), bool(bounces)

    def _flight_jacobian(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Φ ≈ I + M dt + M² dt²/2, M the flight ODE linearised at x: M = [[0, I, 0], [0, A_v, A_ω], [0, 0, 0]].

        Written out block by block (M² = [[0, A_v, A_ω], [0, A_v², A_v A_ω], 0]): a third of the cost of 9 × 9
        products, which matters at 200 Hz.
        """
        v, w = x[3:6], x[6:]
        speed = max(math.sqrt(float(v @ v)), 1e-9)
        m = self.model
        a_v = -m.drag_k * (speed * _I3 + np.outer(v, v) / speed) + m.magnus * _skew(w)
        a_w = -m.magnus * _skew(v)
        h2 = 0.5 * dt * dt
        phi = np.eye(9)
        phi[0:3, 3:6] += dt * _I3 + h2 * a_v
        phi[0:3, 6:9] = h2 * a_w
        phi[3:6, 3:6] += dt * a_v + h2 * (a_v @ a_v)
        phi[3:6, 6:9] = dt * a_w + h2 * (a_v @ a_w)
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
        key = round(dt, 9)
        cached = self._q_cache.get(key)
        if cached is not None:
            return cached
        q = self.cfg.process_noise**2
        out = np.zeros((9, 9))
        for i in range(3):
            out[i, i], out[i + 3, i + 3] = q * dt**3 / 3, q * dt
            out[i, i + 3] = out[i + 3, i] = q * dt**2 / 2
        spin_q = _SPIN_DRIFT**2 * dt if self.cfg.spin_prior > 0 else 0.0
        out[6:, 6:] = np.eye(3) * spin_q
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
        innovation = point.position - self.kf.x[:3, 0]
        s = self.kf.P[:3, :3] + point.covariance
        d2 = float(innovation @ np.linalg.solve(s, innovation))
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
        self.kf.update(point.position[:, None], R=point.covariance)
        self.n_updates += 1
        return True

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
        self._rejects.clear()
        self.n_inits += 1

    # ------------------------------------------------------------------------------------------- racket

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
        touching = abs(side) < self.model.radius + _RACKET_HALF_THICKNESS or crossed
        if not (touching and lateral < radius + self.model.radius):
            return False
        self.predict(t)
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

    def predict_crossing(self, plane_y: float, direction: int = -1, max_time: float = 2.0
                         ) -> CrossingPrediction | None:
        """Where and when the estimated ball crosses y = plane_y, table bounces on the way included.

        The covariance is the state covariance carried by a constant-velocity transition over the time to go and
        projected onto the plane (the crossing moves along the ball's velocity): a first-order figure, cheap
        enough for every frame; it ignores the bounce's effect on the spread.
        """
        if not self.tracking:
            return None
        x = self.kf.x[:, 0]
        c = ballistics.plane_crossing(x[:3], x[3:6], x[6:], self.model, plane_y, direction, max_time=max_time)
        if c is None:
            return None
        tt = c.time
        phi = np.hstack([np.eye(3), tt * np.eye(3)])
        cov = phi @ self.kf.P[:6, :6] @ phi.T
        v = c.velocity
        # a position error δ moves the crossing by δy / v_y in time and by -v δy / v_y in place
        proj = np.eye(3) - np.outer(v, [0.0, 1.0, 0.0]) / v[1]
        time_row = np.array([0.0, -1.0 / v[1], 0.0])
        return CrossingPrediction(self.time + tt, c.position, c.velocity,
                                  math.sqrt(max(float(time_row @ cov @ time_row), 0.0)),
                                  proj @ cov @ proj.T, c.n_bounces,
                                  tuple(float(b.position[1]) for b in c.bounces))
