"""Discrete dynamical movement primitives in the formulations of docs/primitives.md.

All formulations share one structure, which is what makes them fast:

    ÿ = -c(t) (k ỹ + d ẏ)  +  u(t),      k = α_y β_y / τ²,  d = α_y / τ,  c = 1 (or 1 - s, acceleration-safe)

where the input u(t) = Σ_j φ_j(t) C_jd is a sum of a few scalar time functions φ_j shared by every DoF (goal
terms, the moving target of the hitting primitive, the quintic of Mülling 2013, the normalised basis functions)
weighted by per-DoF coefficients C (goal, hitting velocity, start, amplitude × weights). The homogeneous part is
the same for every DoF, so the trajectory is linear in C: the responses of the shared system to each channel are
integrated once per (time grid, duration) and cached, and a rollout, for one weight vector or a batch, is a matrix
product. Integration is exact for the homogeneous part (its matrices at different times commute, so the
time-varying acceleration-safe factor integrates in closed form) with a first-order hold on the input.
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np
import scipy.linalg

from . import learning

FORMULATIONS = ("ijspeert2002", "pastor2009", "kober2010", "kober2010_safe", "muelling2013")
AMPLITUDES = ("goal_minus_start", "unit")
_WITH_GOAL_VELOCITY = ("kober2010", "kober2010_safe", "muelling2013")
# Terms of the power series of the per-step matrices; exact to rounding while |λ| h <= 1 (1 / 20! ≈ 4e-19).
_SERIES_TERMS = 20
_SERIES_RADIUS = 1.0
_COEFS = [(1.0 / math.factorial(n), 1.0 / (math.factorial(n) * (n + 1)), 1.0 / (math.factorial(n) * (n + 2)))
          for n in range(_SERIES_TERMS)]
# the same, each term's three as a (3, 1, 1) column (DMP._build_step_table)
_COEF_COLUMNS = [np.array(c).reshape(3, 1, 1) for c in _COEFS]


def _series_matrices(a, b, h):
    """Transition and first-order-hold input matrices of ÿ = -a y - b ẏ + u over a step h (a, b frozen).

    With M = hA, Cayley-Hamilton gives M^n = u_n I + w_n M, so e^M = Σ M^n/n! and the input integrals
    ∫_0^h e^{Aρ} ρ^j dρ = h^{j+1} Σ M^n / (n! (n+j+1)) are two scalar series each. They need no eigenvalues, stay
    exact at critical damping and as a -> 0 (the start of the acceleration-safe primitive), and take floats or
    arrays alike, so `step` and `rollout` use literally the same arithmetic.
    Returns (p00, p01, p10, p11, g0y, g0v, g1y, g1v) with x' = P x + Γ0 u + Γ1 u'.
    """
    tr, det = -b * h, a * h * h
    u, w = 1.0, 0.0
    e0 = e1 = j0 = j1 = k0 = k1 = 0.0
    for ce, cj, ck in _COEFS:
        e0, e1 = e0 + ce * u, e1 + ce * w
        j0, j1 = j0 + cj * u, j1 + cj * w
        k0, k1 = k0 + ck * u, k1 + ck * w
        u, w = -det * w, u + tr * w
    hh = h * h
    return (
        e0, e1 * h, -e1 * a * h, e0 - e1 * b * h,
        k1 * hh, h * (k0 - k1 * b * h),
        (j1 - k1) * hh, h * ((j0 - k0) - (j1 - k1) * b * h),
    )


def _general_matrices(a, b, h):
    """The same matrices from the exponential of the augmented (y, ẏ, u, u̇) system, for steps too long for the
    series."""
    a, b, h = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, dtype=float)) for x in (a, b, h)))
    m = np.zeros(h.shape + (4, 4))
    m[:, 0, 1] = h
    m[:, 1, 0] = -a * h
    m[:, 1, 1] = -b * h
    m[:, 1, 2] = h
    m[:, 2, 3] = h
    e = scipy.linalg.expm(m)
    g1 = e[:, :2, 3] / h[:, None]
    g0 = e[:, :2, 2] - g1
    return (e[:, 0, 0], e[:, 0, 1], e[:, 1, 0], e[:, 1, 1], g0[:, 0], g0[:, 1], g1[:, 0], g1[:, 1])


def _affine_scan(p, b0, b1):
    """All prefixes x_{k+1} = P_k x_k + b_k at once (Hillis-Steele doubling over affine maps).

    p: four arrays (N,) of the 2×2 transitions; b0, b1: (N, C) input terms of position and velocity. Returns the
    composed transitions from x_0 and the zero-initial-state responses, in place of the inputs.
    """
    p00, p01, p10, p11 = (x.copy() for x in p)
    n = p00.shape[0]
    d = 1
    while d < n:
        q00, q01, q10, q11 = p00[d:, None], p01[d:, None], p10[d:, None], p11[d:, None]
        nb0 = q00 * b0[:-d] + q01 * b1[:-d]
        nb1 = q10 * b0[:-d] + q11 * b1[:-d]
        b0[d:] += nb0
        b1[d:] += nb1
        a00, a01, a10, a11 = p00[:-d], p01[:-d], p10[:-d], p11[:-d]
        r00 = p00[d:] * a00 + p01[d:] * a10
        r01 = p00[d:] * a01 + p01[d:] * a11
        r10 = p10[d:] * a00 + p11[d:] * a10
        r11 = p10[d:] * a01 + p11[d:] * a11
        p00[d:], p01[d:], p10[d:], p11[d:] = r00, r01, r10, r11
        d *= 2
    return (p00, p01, p10, p11), b0, b1


def _vector(value, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    if not np.isfinite(arr).all():   # the method: np.all costs a Python-level dispatch more
        raise ValueError(f"{name} must be finite")
    return arr.copy()


def _positive(value, name: str) -> float:
    if not isinstance(value, Real) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _trajectory(value, shape: tuple[int, int], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1 and shape[1] == 1:
        arr = arr[:, None]
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (time first, then DoF), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _time_grid(t, name: str = "t", min_len: int = 1) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < min_len:
        raise ValueError(f"{name} must be a 1-D array of at least {min_len} sample times, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError(f"{name} must be strictly increasing")
    return t


class DMP:
    """A discrete movement primitive over n_dofs DoFs sharing one phase.

    Parameters
    ----------
    n_dofs: number of degrees of freedom.
    formulation: one of FORMULATIONS (see docs/primitives.md).
    n_weights: basis functions per DoF.
    alpha_y, beta_y: spring-damper gains; beta_y defaults to alpha_y / 4 (critical damping).
    alpha_s: canonical system gain; defaults to -ln(0.01), so that s(T) = 0.01.
    amplitude: scaling a of the forcing term: "goal_minus_start" (a = g - y0), "unit" (a = 1) or a number
        (or per-DoF array) `offset` (a = g - y0 + offset). Defaults to "unit" for pastor2009, whose forcing term
        is scaled by the stiffness instead, and to "goal_minus_start" otherwise.
    overlap: activation of a basis at its neighbour's centre.
    """

    def __init__(
        self,
        n_dofs: int,
        formulation: str = "kober2010_safe",
        n_weights: int = 30,
        alpha_y: float = 25.0,
        beta_y: float | None = None,
        alpha_s: float | None = None,
        amplitude: str | float | np.ndarray | None = None,
        overlap: float = 0.5,
    ):
        if not isinstance(n_dofs, int | np.integer) or n_dofs < 1:
            raise ValueError(f"n_dofs must be a positive integer, got {n_dofs!r}")
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        if not isinstance(n_weights, int | np.integer) or n_weights < 1:
            raise ValueError(f"n_weights must be a positive integer, got {n_weights!r}")
        if not 0.0 < overlap < 1.0:
            raise ValueError(f"overlap must lie in (0, 1), got {overlap!r}")
        self.n_dofs = int(n_dofs)
        self.formulation = formulation
        self.n_weights = int(n_weights)
        self.alpha_y = _positive(alpha_y, "alpha_y")
        self.beta_y = self.alpha_y / 4.0 if beta_y is None else _positive(beta_y, "beta_y")
        self.alpha_s = -math.log(0.01) if alpha_s is None else _positive(alpha_s, "alpha_s")
        self._amplitude_mode, self._amplitude_offset = self._parse_amplitude(amplitude)
        self.centres, self.widths = learning.discrete_basis(self.n_weights, self.alpha_s, overlap)
        self._neg_widths = -self.widths
        n = self.n_dofs
        self._W = np.zeros((n, self.n_weights))
        self._y0 = np.zeros(n)
        self._yd0 = np.zeros(n)
        self._g = np.ones(n)
        self._gd = np.zeros(n)
        self._tau = 1.0
        self._cache_key = None
        self._cache = None
        self._state = None
        self._step_table = None
        self._refresh()

    # ----------------------------------------------------------------------------------------- configuration
    def _parse_amplitude(self, amplitude):
        if amplitude is None:
            amplitude = "unit" if self.formulation == "pastor2009" else "goal_minus_start"
        if isinstance(amplitude, str):
            if amplitude not in AMPLITUDES:
                raise ValueError(f"amplitude must be one of {AMPLITUDES} or a number, got {amplitude!r}")
            return amplitude, np.zeros(self.n_dofs)
        return "offset", _vector(amplitude, self.n_dofs, "amplitude")

    @property
    def amplitude(self) -> np.ndarray:
        """The forcing-term scaling a per DoF under the current configuration."""
        if self._amplitude_mode == "unit":
            return np.ones(self.n_dofs)
        return self._g - self._y0 + self._amplitude_offset

    def configure(self, start=None, start_velocity=None, goal=None, goal_velocity=None, duration=None):
        """Set any of the meta-parameters; may be called between `step`s without a jump in y or ẏ.

        `start` and `start_velocity` are the initial state used by `rollout` and `reset` (and, for the
        formulations that use them, y0 in a = g - y0 and in the start-up terms); `duration` is the movement time
        T (the hitting time, measured from the start of the movement).
        """
        n = self.n_dofs
        if start is not None:
            self._y0 = _vector(start, n, "start")
        if start_velocity is not None:
            self._yd0 = _vector(start_velocity, n, "start_velocity")
        if goal is not None:
            self._g = _vector(goal, n, "goal")
        if goal_velocity is not None:
            gd = _vector(goal_velocity, n, "goal_velocity")
            if self.formulation not in _WITH_GOAL_VELOCITY and np.any(gd != 0):
                raise ValueError(
                    f"goal_velocity: formulation {self.formulation!r} has no goal velocity; "
                    f"use one of {_WITH_GOAL_VELOCITY}"
                )
            self._gd = gd
        if duration is not None:
            self._tau = _positive(duration, "duration")
        # the forcing term's scaling a = g - y0 (+ offset) follows start and goal, unless it is the unit one
        self._refresh(forcing=duration is not None
                      or (self._amplitude_mode != "unit" and (start is not None or goal is not None)))

    @property
    def start(self) -> np.ndarray:
        return self._y0.copy()

    @property
    def start_velocity(self) -> np.ndarray:
        return self._yd0.copy()

    @property
    def goal(self) -> np.ndarray:
        return self._g.copy()

    @property
    def goal_velocity(self) -> np.ndarray:
        return self._gd.copy()

    @property
    def duration(self) -> float:
        return self._tau

    @property
    def weights(self) -> np.ndarray:
        """Flat weight vector, DoF-major: weights[d * n_weights + i]."""
        return self._W.ravel().copy()

    @weights.setter
    def weights(self, value) -> None:
        w = np.asarray(value, dtype=float)
        size = self.n_dofs * self.n_weights
        if w.shape not in ((size,), (self.n_dofs, self.n_weights)):
            raise ValueError(f"weights must have shape ({size},), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights contain NaN or infinite values")
        self._W = w.reshape(self.n_dofs, self.n_weights).copy()
        self._refresh()

    # ------------------------------------------------------------------------------------------ the system
    @property
    def _k(self) -> float:
        return self.alpha_y * self.beta_y / self._tau**2

    @property
    def _d(self) -> float:
        return self.alpha_y / self._tau

    @property
    def _kappa(self) -> float:
        # Pastor 2009 scales the forcing term by the stiffness K; the others by 1/τ² (f has units of τ²ÿ).
        return self._k if self.formulation == "pastor2009" else 1.0 / self._tau**2

    def _spring_columns(self, t, s):
        """The shared input channels other than the forcing term, as a list of columns (floats or arrays)."""
        k, d, tau = self._k, self._d, self._tau
        form = self.formulation
        if form == "ijspeert2002":
            return [k + 0.0 * t]
        if form == "pastor2009":
            return [k + 0.0 * t, k * s]
        if form in ("kober2010", "kober2010_safe"):
            c = 1.0 - s if form == "kober2010_safe" else 1.0
            return [c * k + 0.0 * t, c * (k * (t - tau) + d)]
        # Mülling 2013: quintic from (y0, ẏ0, 0) to (g, ġ, 0) over [0, τ], fed forward as ω²g_p + 2ωġ_p + g̈_p.
        x = np.minimum(t / tau, 1.0)
        moving = t <= tau
        x2, x3 = x * x, x * x * x
        x4, x5 = x3 * x, x3 * x2
        h0, h0d, h0dd = 1 - 10 * x3 + 15 * x4 - 6 * x5, -30 * x2 + 60 * x3 - 30 * x4, -60 * x + 180 * x2 - 120 * x3
        h1 = tau * (x - 6 * x3 + 8 * x4 - 3 * x5)
        h1d, h1dd = 1 - 18 * x2 + 32 * x3 - 15 * x4, (-36 * x + 96 * x2 - 60 * x3) / tau
        h4 = tau * (-4 * x3 + 7 * x4 - 3 * x5)
        h4d, h4dd = (-12 * x2 + 28 * x3 - 15 * x4) * moving, (-24 * x + 84 * x2 - 60 * x3) / tau
        inv = 1.0 / tau
        return [
            k * h0 + d * h0d * inv + h0dd * inv * inv,
            k * h1 + d * h1d + h1dd,
            k * (1.0 - h0) - d * h0d * inv - h0dd * inv * inv,
            k * h4 + d * h4d + h4dd,
        ]

    def _spring_coefficients(self) -> np.ndarray:
        form = self.formulation
        if form == "ijspeert2002":
            return self._g[None]
        if form == "pastor2009":
            return np.stack([self._g, -(self._g - self._y0)])
        if form in ("kober2010", "kober2010_safe"):
            return np.stack([self._g, self._gd])
        return np.stack([self._y0, self._yd0, self._g, self._gd])

    def _coefficients(self, W: np.ndarray) -> np.ndarray:
        """Per-DoF coefficients C (n_channels, n_dofs) of the cached channel responses."""
        return np.vstack([self._y0, self._yd0, self._spring_coefficients(), (W * self.amplitude[:, None]).T])

    def _phase(self, t):
        return np.exp(-self.alpha_s * t / self._tau)

    def _spring_factor(self, s):
        return 1.0 - s if self.formulation == "kober2010_safe" else np.ones_like(s)

    def _step_matrices(self, cbar, h):
        """Per-step matrices with the spring-damper gains frozen at their step mean cbar (k, d)."""
        a, b = cbar * self._k, cbar * self._d
        radius = (b + np.sqrt(a)) * h
        if np.all(radius <= _SERIES_RADIUS):
            return _series_matrices(a, b, h)
        mats = _general_matrices(a, b, h)
        return mats if isinstance(h, np.ndarray) else tuple(float(m[0]) for m in mats)

    def _mean_spring_factor(self, h, s0, s1):
        """Mean of c over steps of length h with phases s0 → s1 (closed form for c = 1 - s).

        Freezing c at its step mean keeps the frozen-coefficient discretisation second-order accurate.
        """
        if self.formulation == "kober2010_safe":
            return 1.0 - self._tau / (self.alpha_s * h) * (s0 - s1)
        return 1.0 + 0.0 * h

    def _responses(self, t: np.ndarray):
        """Position, velocity and acceleration responses (T, n_channels) of the shared system, cached."""
        key = (self._tau, t.size)
        if self._cache_key is not None and self._cache_key[0] == key and np.array_equal(self._cache_key[1], t):
            return self._cache
        s = self._phase(t)
        c = self._spring_factor(s)
        U = np.column_stack(self._spring_columns(t, s) + [self._kappa * learning.discrete_features(
            s, self.centres, self.widths)])
        n_t, n_u = U.shape
        R = np.zeros((3, n_t, n_u + 2))
        R[0, 0, 0] = R[1, 0, 1] = 1.0
        if n_t > 1:
            h = np.diff(t)
            p00, p01, p10, p11, g0y, g0v, g1y, g1v = self._step_matrices(self._mean_spring_factor(h, s[:-1], s[1:]), h)
            b0 = g0y[:, None] * U[:-1] + g1y[:, None] * U[1:]
            b1 = g0v[:, None] * U[:-1] + g1v[:, None] * U[1:]
            (q00, q01, q10, q11), b0, b1 = _affine_scan((p00, p01, p10, p11), b0, b1)
            R[0, 1:, 0], R[0, 1:, 1], R[1, 1:, 0], R[1, 1:, 1] = q00, q01, q10, q11
            R[0, 1:, 2:], R[1, 1:, 2:] = b0, b1
        R[2] = -c[:, None] * (self._k * R[0] + self._d * R[1])
        R[2, :, 2:] += U
        self._cache_key = (key, t.copy())
        self._cache = R
        return R

    # ---------------------------------------------------------------------------------------------- rollout
    def rollout(self, t, weights=None):
        """Integrate from the configured start at t = 0 and sample at the times t.

        weights: None (the primitive's own), a flat vector, or a batch (B, n_dofs * n_weights).
        Returns (Y, Yd, Ydd), each (len(t), n_dofs), or (B, len(t), n_dofs) for a batch.
        """
        t = _time_grid(t)
        if t[0] < 0:
            raise ValueError("t must start at or after 0, the start of the movement")
        prepend = 0
        if t[0] > 0:
            # Integrate the lead-in from the start on a grid as fine as the request (at most 1 ms steps).
            spacing = min(float(np.median(np.diff(t))) if t.size > 1 else t[0], 1e-3)
            lead = np.linspace(0.0, t[0], math.ceil(t[0] / spacing) + 1)[:-1]
            prepend = lead.size
            t = np.concatenate([lead, t])
        R = self._responses(t)
        if prepend:
            R = R[:, prepend:]
        size = self.n_dofs * self.n_weights
        w = self._W if weights is None else np.asarray(weights, dtype=float)
        if weights is not None and w.shape == (size,):
            w = w.reshape(self.n_dofs, self.n_weights)
        if w.shape == (self.n_dofs, self.n_weights):
            C = self._coefficients(w)
            return R[0] @ C, R[1] @ C, R[2] @ C
        if w.ndim != 2 or w.shape[1] != size:
            raise ValueError(f"weights must have shape ({size},) or (B, {size}), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights contain NaN or infinite values")
        return self._batch_rollout(R, w.reshape(len(w), self.n_dofs, self.n_weights))

    def _batch_rollout(self, R, W):
        n_b, n, n_w = W.shape
        n_free = R.shape[2] - n_w
        C_free = self._coefficients(np.zeros((n, n_w)))[:n_free]
        C_w = (W * self.amplitude[None, :, None]).transpose(2, 0, 1).reshape(n_w, n_b * n)
        out = []
        for r in R:
            forced = (r[:, n_free:] @ C_w).reshape(len(r), n_b, n)
            forced += (r[:, :n_free] @ C_free)[:, None, :]
            out.append(forced.transpose(1, 0, 2))
        return tuple(out)

    # ------------------------------------------------------------------------------------------- online use
    def _refresh(self, forcing: bool = True) -> None:
        """Fold the configuration into the matrices `step` uses (the forcing term's only if `forcing`: a caller
        that changed neither the weights, the duration nor the forcing's scaling may keep it); marks the cached
        input stale."""
        if forcing:
            n = self.n_dofs
            self._step_forcing = np.empty((self.n_weights, n + 1))
            self._step_forcing[:, :n] = (self._W * (self._kappa * self.amplitude)[:, None]).T
            self._step_forcing[:, n] = 1.0
        self._step_spring = self._spring_coefficients()
        # the step table depends on (dt, duration) only and is keyed by them: a new goal keeps it
        if self._state is not None:
            self._state["valid"] = False

    def _input(self, t: float, s: float, out: np.ndarray) -> None:
        psi = np.exp(self._neg_widths * (s - self.centres) ** 2)
        q = psi @ self._step_forcing
        n = self.n_dofs
        np.multiply(q[:n], s / q[n], out=out)
        out += np.array(self._spring_columns(t, s), dtype=float) @ self._step_spring

    def _build_step_table(self, dt: float):
        """The step matrix G (3 × 4) as polynomials in the mean spring factor c̄ over the step.

        G maps (y, ẏ, u, u') to (y', ẏ', ÿ'). Its entries are power series in (c̄ k dt², c̄ d dt), so for a fixed
        (dt, τ) they are polynomials in c̄ alone: the acceleration-safe primitive, whose c̄ changes every step,
        then costs one polynomial evaluation per step instead of a matrix exponential.
        """
        k, d, h = self._k, self._d, dt
        if (d + math.sqrt(k)) * h > _SERIES_RADIUS:
            return None
        size = _SERIES_TERMS + 2

        def shift(poly):
            return np.concatenate([[0.0], poly[:-1]])

        # the series of `_series_matrices` on polynomials: (u, w) one (2, size) array, the six sums one (3, 2, size)
        # (e, j, k times u and w), each term one product (the same products as term by term)
        uw = np.zeros((2, size))
        uw[0, 0] = 1.0
        acc = np.zeros((3, 2, size))
        sw = np.zeros(size)
        for coefs in _COEF_COLUMNS:
            acc += coefs * uw
            sw[1:] = uw[1, :-1]   # shift(w)
            uw = np.stack([-k * h * h * sw, uw[0] - d * h * sw])
        e0, e1, j0, j1, k0, k1 = acc.reshape(6, size)
        rows = np.stack([
            e0, h * e1, h * h * k1, h * h * (j1 - k1),
            -h * k * shift(e1), e0 - h * d * shift(e1), h * (k0 - h * d * shift(k1)),
            h * ((j0 - k0) - h * d * shift(j1 - k1)),
        ])
        if self.formulation == "kober2010_safe":
            # c at the end of the step is affine in c̄: both are affine in the phase at its start.
            rho = math.exp(-self.alpha_s * h / self._tau)
            kappa1 = self._tau * (1.0 - rho) / (self.alpha_s * h)
            c1 = (1.0 - rho / kappa1, rho / kappa1)
        else:
            c1 = (1.0, 0.0)
        spring = -k * rows[:4] - d * rows[4:]
        acc_row = c1[0] * spring + c1[1] * np.stack([shift(r) for r in spring])
        acc_row[3, 0] += 1.0
        return np.vstack([rows, acc_row]), np.arange(size, dtype=float)

    def _step_matrix(self, dt: float, cbar: float) -> np.ndarray:
        table = self._step_table
        if table is None or table[0] != (dt, self._tau):
            table = self._step_table = ((dt, self._tau), self._build_step_table(dt), None)
        if table[1] is None:
            mats = self._step_matrices(cbar, dt)
            G = np.array(mats, dtype=float).reshape(2, 4)
            c1 = 1.0 - (1.0 - cbar) * math.exp(-self.alpha_s * dt / self._tau) / (
                self._tau * (1.0 - math.exp(-self.alpha_s * dt / self._tau)) / (self.alpha_s * dt)
            ) if self.formulation == "kober2010_safe" else 1.0
            acc = -c1 * (self._k * G[0] + self._d * G[1])
            acc[3] += 1.0
            return np.vstack([G, acc])
        if table[2] is not None and table[2][0] == cbar:
            return table[2][1]
        poly, powers = table[1]
        G = (poly @ cbar**powers).reshape(3, 4)
        self._step_table = (table[0], table[1], (cbar, G))
        return G

    def reset(self) -> None:
        """Start the online movement at t = 0 from the configured start state."""
        z = np.zeros((4, self.n_dofs))
        z[0], z[1] = self._y0, self._yd0
        self._state = {"t": 0.0, "s": 1.0, "z": z, "valid": False}

    @property
    def time(self) -> float:
        """Time since the start of the online movement."""
        return 0.0 if self._state is None else self._state["t"]

    @property
    def phase(self) -> float:
        return 1.0 if self._state is None else self._state["s"]

    def step(self, dt: float):
        """Advance the online movement by dt; returns (y, ẏ, ÿ) at the new time, each (n_dofs,).

        The phase is integrated (τ ṡ = -α_s s) rather than recomputed from t / T, so a new duration changes its
        rate but not its value; position and velocity are states and never jump when `configure` is called.
        """
        if not isinstance(dt, Real) or not 0.0 < dt < math.inf:
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        if self._state is None:
            self.reset()
        st = self._state
        z = st["z"]
        t0, s0 = st["t"], st["s"]
        if not st["valid"]:
            self._input(t0, s0, z[2])
            st["valid"] = True
        t1 = t0 + dt
        s1 = s0 * math.exp(-self.alpha_s * dt / self._tau)
        cbar = self._mean_spring_factor(dt, s0, s1)
        G = self._step_matrix(dt, cbar)
        self._input(t1, s1, z[3])
        out = G @ z
        z[:2] = out[:2]
        z[2] = z[3]
        st["t"], st["s"] = t1, s1
        return out[0], out[1], out[2]

    # -------------------------------------------------------------------------------------------- imitation
    def imitate(self, t, Y, Yd=None, Ydd=None, regularization: float = 1e-10, method: str = "ridge"):
        """Learn the weights from one demonstration (t (T,), Y (T, n_dofs)); one solve for all DoFs.

        Sets start, start velocity, goal (y_d(T)), goal velocity (ẏ_d(T), for the formulations that have one)
        and duration (t[-1] - t[0]) from the demonstration. Missing derivatives are taken by finite differences.
        """
        t = _time_grid(t, "t", min_len=3)
        shape = (t.size, self.n_dofs)
        Y = _trajectory(Y, shape, "Y")
        Yd = np.gradient(Y, t, axis=0, edge_order=2) if Yd is None else _trajectory(Yd, shape, "Yd")
        Ydd = np.gradient(Yd, t, axis=0, edge_order=2) if Ydd is None else _trajectory(Ydd, shape, "Ydd")
        if not isinstance(regularization, Real) or not math.isfinite(regularization) or regularization < 0:
            raise ValueError(f"regularization must be a finite number >= 0, got {regularization!r}")
        t = t - t[0]
        gd = Yd[-1] if self.formulation in _WITH_GOAL_VELOCITY else np.zeros(self.n_dofs)
        self.configure(start=Y[0], start_velocity=Yd[0], goal=Y[-1], goal_velocity=gd, duration=float(t[-1]))
        a = self.amplitude
        if np.any(np.abs(a) < 1e-10):
            raise ValueError(
                "amplitude: a = g - y0 vanishes for DoF(s) "
                f"{np.flatnonzero(np.abs(a) < 1e-10).tolist()}; use amplitude='unit' or an offset"
            )
        s = self._phase(t)
        c = self._spring_factor(s)
        spring = np.column_stack(self._spring_columns(t, s)) @ self._spring_coefficients()
        F = (Ydd + c[:, None] * (self._k * Y + self._d * Yd) - spring) / (self._kappa * a)
        X = learning.discrete_features(s, self.centres, self.widths)
        psi = np.exp(-self.widths * (s[:, None] - self.centres) ** 2) if method == "lwr" else None
        self._W = learning.fit_weights(X, F, regularization, method, psi).T.copy()
        self._refresh()
        return self
