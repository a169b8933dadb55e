"""Analytic table-tennis ball model: flight with drag and Magnus, table bounce, racket rebound.

World frame (docs/design.md): origin on the floor under the table centre, x across the table, y along it (+y toward
the opponent), z up; SI units; arrays time-first. Constants and their sources: docs/physics.md.

Flight, with the spin ω constant (its decay is ≈ 0.5 %/s, negligible over one flight)::

    a = -g_eff ẑ - k ‖v‖ v + C_M (ω × v)

Two integrators share the same fixed-step RK4 scheme:

* numpy, vectorised over leading dimensions (``rk4_step``, ``fly``, ``flight_trajectory``): batches, no table;
* plain floats for one ball (``propagate``, ``propagate_state``, ``plane_crossing``): with table bounces
  located inside a step, the kernels of ``wam_tt.flight_kernels`` (compiled by numba where it is installed),
  cheap enough for the ball filter's per-frame predictions (scripts/bench_ballistics.py).

What is left out, on purpose: the net (the judge and planner handle it), the table edges (a bounce needs the
centre over the table top), the floor (a ball that misses the table flies on in free flight below the table
plane, through the floor, until the requested duration ends — trajectories keep their fixed time grid), and
rolling: a step holds at most one bounce, so a ball whose rebound is too weak to clear the rest of the step
(v_z⁺ ≲ g dt / 2, i.e. dropped from a few millimetres) sinks through the table. A backspin ball lifted faster
than g that grazes the table plane and comes back up inside one step (dipping ≲ (a_lift − g) dt²/8, a few mm at
most at the default step) is not seen either; a bounce that grazing would change the ball little.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from wam_tt import flight_kernels as kernels

if TYPE_CHECKING:
    from collections.abc import Callable

    from wam_tt.belief import Belief
    from wam_tt.config import Config

__all__ = [
    "DEFAULT_DT",
    "BallModel",
    "Bounce",
    "PlaneCrossing",
    "Trajectory",
    "acceleration",
    "flight_trajectory",
    "fly",
    "from_config",
    "plane_crossing",
    "propagate",
    "propagate_state",
    "racket_for_outgoing",
    "racket_rebound",
    "rk4_step",
    "table_bounce",
]

# RK4 step of the single-ball paths (scripts/bench_ballistics.py, 0.1 ms RK4 as reference). Error at a hitting
# plane behind the table, over 200 incoming balls (4-14 m/s, spin up to 300 rad/s, 0-2 bounces):
#   dt = 20 ms: ≤ 0.7 µm, ~70 µs per 0.5 s prediction;  40 ms: ≤ 11 µm, ~45 µs;  50 ms: ≤ 26 µm.
# The flight ODE is smooth and the bounces are located inside the step, so the step is set by cost: 40 ms keeps
# the error 100× under 1 mm and leaves most of the filter's ~100 µs per frame to the update.
DEFAULT_DT = 0.04


@dataclass(frozen=True)
class BallModel:
    """Ball, table and racket constants (docs/physics.md). All SI, ω in rad/s."""

    radius: float = 0.02
    mass: float = 0.0027
    drag_k: float = 0.134  # 1/m; a_drag = -k |v| v, k = ρ C_D A / (2 m)
    magnus: float = 0.0076  # C_M; a_M = C_M ω × v
    gravity: float = 9.81
    air_density: float = 1.2
    buoyancy: bool = False  # when True gravity is reduced by ρ_air V / m (as MuJoCo's fluid model does)
    table_height: float = 0.76
    table_length: float = 2.74
    table_width: float = 1.525
    table_cor: float = 0.88
    # Coulomb μ, ball on table. 0.2 keeps 0.66-0.69 of a typical ball's speed along the table, as the MPI SL model
    # (0.68/0.72); the real table of DeepMind's balls keeps 0.86-0.89, which μ 0.1 (its identified friction)
    # reproduces within 0.02 (configs/real_table.toml, docs/real_table.md)
    table_friction: float = 0.2
    racket_cor: float = 0.78

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "buoyancy":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"BallModel.buoyancy must be a bool, got {value!r}")
                continue
            # ValueError, not TypeError: the config layer reports every bad field the same way.
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"BallModel.{f.name} must be a number, got {value!r}")  # noqa: TRY004
            if not math.isfinite(value):
                raise ValueError(f"BallModel.{f.name} must be finite, got {value!r}")
        for name in ("radius", "mass", "table_length", "table_width"):
            if getattr(self, name) <= 0:
                raise ValueError(f"BallModel.{name} must be positive, got {getattr(self, name)!r}")
        # Zero gravity / drag / Magnus are legitimate: they give the closed-form cases the tests check against.
        for name in ("drag_k", "magnus", "gravity", "air_density", "table_friction", "table_height"):
            if getattr(self, name) < 0:
                raise ValueError(f"BallModel.{name} must be non-negative, got {getattr(self, name)!r}")
        for name in ("table_cor", "racket_cor"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"BallModel.{name} must be in (0, 1), got {getattr(self, name)!r}")

    @property
    def volume(self) -> float:
        return 4.0 / 3.0 * math.pi * self.radius**3

    @property
    def inertia(self) -> float:
        """Thin spherical shell, I = 2/3 m r²."""
        return 2.0 / 3.0 * self.mass * self.radius**2

    @property
    def effective_gravity(self) -> float:
        if self.buoyancy:
            return self.gravity * (1.0 - self.air_density * self.volume / self.mass)
        return self.gravity

    @property
    def contact_height(self) -> float:
        """Height of the ball centre when it touches the table top."""
        return self.table_height + self.radius


# ---------------------------------------------------------------------------------------------------------------
# Flight, vectorised


def acceleration(vel, spin, model: BallModel) -> np.ndarray:
    """Acceleration (..., 3) of balls with velocity ``vel`` and spin ``spin`` (both broadcast over (..., 3))."""
    vel = np.asarray(vel, dtype=float)
    spin = np.asarray(spin, dtype=float)
    speed = np.linalg.norm(vel, axis=-1, keepdims=True)
    acc = -model.drag_k * speed * vel + model.magnus * np.cross(spin, vel)
    acc[..., 2] -= model.effective_gravity
    return acc


def rk4_step(pos, vel, spin, h: float, model: BallModel) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of length ``h`` for (pos, vel), vectorised over leading dimensions.

    Position does not enter the right-hand side, so the position stages collapse to
    p⁺ = p + h v + h²/6 (a₁ + a₂ + a₃) — the same RK4, fewer operations.
    """
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    a1 = acceleration(vel, spin, model)
    a2 = acceleration(vel + 0.5 * h * a1, spin, model)
    a3 = acceleration(vel + 0.5 * h * a2, spin, model)
    a4 = acceleration(vel + h * a3, spin, model)
    new_pos = pos + h * vel + (h * h / 6.0) * (a1 + a2 + a3)
    new_vel = vel + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return new_pos, new_vel


def _n_steps(duration: float, dt: float) -> int:
    # The 1e-9 keeps a duration that is a multiple of dt (up to rounding) from gaining an extra tiny step.
    return max(1, math.ceil(duration / dt - 1e-9))


def _check_step(dt: float) -> None:
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")


def fly(pos, vel, spin, duration: float, model: BallModel, dt: float = DEFAULT_DT):
    """Free flight (no table) over ``duration`` in equal RK4 steps of at most ``dt``; vectorised.

    Returns (pos, vel) at ``duration``.
    """
    _check_step(dt)
    if duration < 0:
        raise ValueError(f"duration must be non-negative, got {duration!r}")
    pos = np.array(pos, dtype=float)
    vel = np.array(vel, dtype=float)
    if duration == 0:
        return pos, vel
    n = _n_steps(duration, dt)
    h = duration / n
    for _ in range(n):
        pos, vel = rk4_step(pos, vel, spin, h, model)
    return pos, vel


def flight_trajectory(pos, vel, spin, times, model: BallModel, dt: float = DEFAULT_DT):
    """Free flight (no table) sampled at ``times`` (1-D, non-decreasing, ≥ 0; t = 0 is the given state).

    Each interval between samples is split into equal RK4 steps of at most ``dt``. Returns positions and
    velocities of shape (T, ..., 3), time first.
    """
    _check_step(dt)
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise ValueError("times must be a non-empty 1-D array")
    if times[0] < 0 or np.any(np.diff(times) < 0):
        raise ValueError("times must be non-negative and non-decreasing")
    p = np.array(pos, dtype=float)
    v = np.array(vel, dtype=float)
    shape = np.broadcast_shapes(p.shape, v.shape)
    positions = np.empty((times.size, *shape))
    velocities = np.empty((times.size, *shape))
    t = 0.0
    for i, t_next in enumerate(times):
        if t_next > t:
            p, v = fly(p, v, spin, t_next - t, model, dt)
            t = t_next
        positions[i], velocities[i] = p, v
    return positions, velocities


# ---------------------------------------------------------------------------------------------------------------
# Table bounce


def table_bounce(vel, spin, model: BallModel) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and spin just after a bounce on the horizontal table top; vectorised over (..., 3).

    Rigid-body impact of a thin shell (I = k m r², k = 2/3) with Coulomb friction μ and normal COR e.
    The contact point sits at -r ẑ from the centre. An impulse P there changes
        v⁺ = v⁻ + P/m,      ω⁺ = ω⁻ + (-r ẑ) × P / I  →  Δω_x = r P_y / I,  Δω_y = -r P_x / I,  Δω_z = 0.
    Normal: P_z = m (1+e) |v_z⁻|, so v_z⁺ = -e v_z⁻.
    Tangential slip of the contact point, v_T = v_t + ω × (-r ẑ) = (v_x - r ω_y, v_y + r ω_x), changes by
        Δv_T = P_t/m + r² P_t / I = (P_t/m) (1 + k)/k.
    Stopping the slip (rolling) needs P_t/m = -k/(1+k) v_T = -(2/5) v_T; Coulomb allows at most
    ‖P_t‖ ≤ μ P_z, so if μ (1+e) |v_z⁻| < (2/5) ‖v_T‖ the ball slides with P_t/m = -μ (1+e) |v_z⁻| v_T/‖v_T‖.
    Both cases are Δv_t = -α v_T with α = min(2/5, μ (1+e) |v_z⁻| / ‖v_T‖) (continuous at the threshold), and
        Δω_x = -α v_Ty / (k r),   Δω_y = α v_Tx / (k r).
    Spin about the normal is untouched (no torsional friction, as condim 3 in MuJoCo). Every impulse acts at
    the contact point, so angular momentum about it, I ω + m (r ẑ) × v, is conserved.

    The input is taken as the incoming state; the sign of v_z is not checked (|v_z| is used).
    """
    vel = np.asarray(vel, dtype=float)
    spin = np.asarray(spin, dtype=float)
    vel, spin = np.broadcast_arrays(vel, spin)
    r, e, mu, k = model.radius, model.table_cor, model.table_friction, 2.0 / 3.0
    vz_abs = np.abs(vel[..., 2])
    slip_x = vel[..., 0] - r * spin[..., 1]
    slip_y = vel[..., 1] + r * spin[..., 0]
    slip = np.hypot(slip_x, slip_y)
    roll = k / (1.0 + k)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(slip > 0, np.minimum(roll, mu * (1.0 + e) * vz_abs / slip), 0.0)
    vel_out = np.empty_like(vel)
    vel_out[..., 0] = vel[..., 0] - alpha * slip_x
    vel_out[..., 1] = vel[..., 1] - alpha * slip_y
    vel_out[..., 2] = e * vz_abs
    spin_out = spin.copy()
    spin_out[..., 0] -= alpha * slip_y / (k * r)
    spin_out[..., 1] += alpha * slip_x / (k * r)
    return vel_out, spin_out


# ---------------------------------------------------------------------------------------------------------------
# Racket: mirror law


def racket_rebound(ball_vel, racket_vel, normal, cor: float) -> np.ndarray:
    """Ball velocity after a racket hit: O = I + (1+ε) n nᵀ (V − I); vectorised over (..., 3).

    Tangential friction with the rubber is ignored (the mirror law). ``normal`` is normalised here; its sign
    does not matter.
    """
    ball_vel = np.asarray(ball_vel, dtype=float)
    racket_vel = np.asarray(racket_vel, dtype=float)
    n = _unit(np.asarray(normal, dtype=float), "normal")
    cor = np.asarray(cor, dtype=float)[..., None]
    closing = np.sum(n * (racket_vel - ball_vel), axis=-1, keepdims=True)
    return ball_vel + (1.0 + cor) * closing * n


def racket_for_outgoing(ball_vel_in, ball_vel_out, cor: float) -> tuple[np.ndarray, np.ndarray]:
    """Racket normal and velocity that turn ``ball_vel_in`` into ``ball_vel_out`` under the mirror law.

    The mirror law only changes the velocity along n, so n ∥ (v_out − v_in); the normal racket speed then
    follows from n·O = n·I + (1+ε)(n·V − n·I):  n·V = (n·v_out + ε n·v_in)/(1+ε). The racket velocity
    returned is that normal component alone (any tangential racket motion is free). Vectorised over (..., 3).
    """
    v_in = np.asarray(ball_vel_in, dtype=float)
    v_out = np.asarray(ball_vel_out, dtype=float)
    n = _unit(v_out - v_in, "ball_vel_out - ball_vel_in")
    cor = np.asarray(cor, dtype=float)[..., None]
    speed = np.sum((v_out + cor * v_in) * n, axis=-1, keepdims=True) / (1.0 + cor)
    return n, speed * n


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError(f"{name} has zero length")
    return v / norm


# ---------------------------------------------------------------------------------------------------------------
# Single ball, plain floats: the hot path of the ball filter and the planner


class Bounce(NamedTuple):
    """A table bounce: time from the start of the prediction, ball centre position, velocities around it."""

    time: float
    position: np.ndarray
    velocity_in: np.ndarray
    velocity_out: np.ndarray


class Trajectory(NamedTuple):
    """States on the time grid (T,) / (T, 3), plus the table bounces in between."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    spins: np.ndarray
    bounces: list[Bounce]


class PlaneCrossing(NamedTuple):
    """First crossing of a plane y = const: time from now, state there, and the bounces before it."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    spin: np.ndarray
    n_bounces: int
    bounces: list[Bounce]


def _bounces(rows: np.ndarray) -> list[Bounce]:
    """The kernels' bounce rows (time, position, velocity before, velocity after) as `Bounce`s."""
    return [Bounce(r[0], np.array(r[1:4]), np.array(r[4:7]), np.array(r[7:10])) for r in rows.tolist()]


# Per-model constants of the kernels (flight_kernels.model_constants), keyed by id with the model kept alongside
# (so the id cannot be reused while the entry lives): BallModel is frozen.
_MODEL_CONSTANTS: dict[int, tuple[BallModel, tuple[float, ...]]] = {}


def _model_constants(model: BallModel) -> tuple[float, ...]:
    entry = _MODEL_CONSTANTS.get(id(model))
    if entry is not None and entry[0] is model:
        return entry[1]
    consts = kernels.model_constants(model)
    if len(_MODEL_CONSTANTS) >= 64:
        _MODEL_CONSTANTS.clear()
    _MODEL_CONSTANTS[id(model)] = (model, consts)
    return consts


def _floats3(a, name: str) -> tuple[float, float, float]:
    if isinstance(a, np.ndarray):
        a = a.tolist()
    try:
        x, y, z = a
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, got {a!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    return x, y, z


def _start(pos, vel, spin) -> tuple[float, ...]:
    """The 9 floats (p, v, ω) the kernels start from, checked."""
    return (*_floats3(pos, "pos"), *_floats3(vel, "vel"), *_floats3(spin, "spin"))


def propagate(pos, vel, spin, duration: float, model: BallModel, dt: float = DEFAULT_DT,
              bounce: bool = True) -> Trajectory:
    """Trajectory of one ball over ``duration`` with table bounces.

    The grid is ``duration`` split into equal steps of at most ``dt`` (a duration that is a multiple of dt gives
    exactly dt). A bounce happens when the ball's bottom reaches the table top moving down with its centre over
    the table (|x| ≤ width/2, |y| ≤ length/2); its time is located inside the step, the bounce applied there, and
    the step finished from the bounced state. Off the table the ball keeps flying (no floor; module docstring).
    """
    _check_step(dt)
    if not duration >= 0:
        raise ValueError(f"duration must be non-negative, got {duration!r}")
    start = _start(pos, vel, spin)
    states, spins, rows = kernels.propagate_grid(*start, float(duration), float(dt), bool(bounce),
                                                 _model_constants(model))
    n = len(states) - 1
    return Trajectory(np.linspace(0.0, duration, n + 1), states[:, :3].copy(), states[:, 3:].copy(), spins,
                      _bounces(rows))


def propagate_state(pos, vel, spin, duration: float, model: BallModel, dt: float = DEFAULT_DT,
                    bounce: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Bounce]]:
    """Like ``propagate`` but only the final (pos, vel, spin) and the bounces: the filter's predict step."""
    s, bounces = _propagate_floats(pos, vel, spin, duration, model, dt, bounce)
    return np.array(s[:3]), np.array(s[3:6]), np.array(s[6:]), bounces


def landing_function(pos, spin, duration: float, model: BallModel, dt: float = DEFAULT_DT
                     ) -> Callable[[np.ndarray], np.ndarray]:
    """v ↦ the position after ``duration`` of flight without bounces from ``pos`` at velocity v with spin ``spin``
    (``propagate_state(pos, v, spin, duration, model, dt, bounce=False)[0]``, the same floats), with pos, spin,
    the model and the step checked and converted once: a shooting method lands dozens of velocities from them."""
    _check_step(dt)
    if not duration >= 0:
        raise ValueError(f"duration must be non-negative, got {duration!r}")
    p, w = _floats3(pos, "pos"), _floats3(spin, "spin")
    duration, dt, consts = float(duration), float(dt), _model_constants(model)
    final = kernels.propagate_final

    def position(vel) -> np.ndarray:
        return np.array(final(*p, *_floats3(vel, "vel"), *w, duration, dt, False, consts)[0][:3])

    return position


def _propagate_floats(pos, vel, spin, duration: float, model: BallModel, dt: float = DEFAULT_DT,
                      bounce: bool = True) -> tuple[tuple[float, ...], list[Bounce]]:
    """``propagate_state`` with the final state as 9 plain floats (pos, vel, spin): the ball filter's predict step
    makes one 9-vector of them, without three arrays in between (it runs at the camera rate)."""
    _check_step(dt)
    if not duration >= 0:
        raise ValueError(f"duration must be non-negative, got {duration!r}")
    s, rows = kernels.propagate_final(*_start(pos, vel, spin), float(duration), float(dt), bool(bounce),
                                      _model_constants(model))
    return s, (_bounces(rows) if len(rows) else [])


def positions_frame_to_frame(pos, vel, spin, t0: float, times, model: BallModel, max_step: float) -> np.ndarray:
    """Positions (len(times), 3) at the increasing ``times`` of the ball with state (pos, vel, spin) at ``t0``, each
    from the state at the time before by ``propagate_state`` over the gap in steps of at most ``max_step`` (and at
    least 1 µs), bounces included: what a filter predicting frame to frame predicts, in one kernel call. The same
    floats as those propagations one by one, which run instead where a gap is negative or a state is not finite
    (and refuse them as ``propagate_state`` does)."""
    times = np.asarray(times, dtype=float)
    if len(times) and np.isfinite(times).all() and times[0] >= t0 and np.all(times[1:] >= times[:-1]):
        out = kernels.positions_at(*_start(pos, vel, spin), float(t0), times, float(max_step),
                                   _model_constants(model))
        if np.isfinite(out).all():
            return out
    out = np.empty((len(times), 3))
    s, t = (*pos, *vel, *spin), t0
    for i, ti in enumerate(times.tolist()):
        s, _ = _propagate_floats(s[:3], s[3:6], s[6:], ti - t, model, dt=min(max(ti - t, 1e-6), max_step))
        out[i] = s[:3]
        t = ti
    return out


def plane_crossing(pos, vel, spin, model: BallModel, plane_y: float, direction: int = -1,
                   max_time: float = 2.0, dt: float = DEFAULT_DT, bounce: bool = True) -> PlaneCrossing | None:
    """First crossing of the plane y = ``plane_y`` moving in ``direction`` (−1: toward the robot, +1: away).

    Table bounces on the way are applied (``bounce``) and counted. Steps of ``dt`` from t = 0 (the last one cut
    at ``max_time``); the crossing is located inside its step by Newton on the RK4 sub-step. A ball that starts
    exactly on the plane is not counted as crossing it. Returns None if there is no crossing within ``max_time``.
    """
    found = crossing_floats(_start(pos, vel, spin), model, plane_y, direction, max_time, dt, bounce)
    if found is None:
        return None
    t, s, w, rows = found
    bounces = _bounces(rows)
    return PlaneCrossing(t, np.array(s[:3]), np.array(s[3:]), np.array(w), len(bounces), bounces)


def start_floats(state: list[float]) -> tuple[float, ...]:
    """The 9 floats (p, v, ω) of a state given as 9 Python floats (`ndarray.tolist()`), checked as `_start`
    checks them (the same error for a non-finite one) without its conversions."""
    if len(state) == 9 and all(map(math.isfinite, state)):
        return tuple(state)
    return _start(state[:3], state[3:6], state[6:])


def _check_crossing(direction: int, max_time: float, dt: float) -> None:
    _check_step(dt)
    if direction not in (-1, 1):
        raise ValueError(f"direction must be -1 or +1, got {direction!r}")
    if not max_time >= 0:
        raise ValueError(f"max_time must be non-negative, got {max_time!r}")


def crossing_floats(start: tuple[float, ...], model: BallModel, plane_y: float, direction: int = -1,
                    max_time: float = 2.0, dt: float = DEFAULT_DT, bounce: bool = True
                    ) -> tuple[float, tuple[float, ...], tuple[float, ...], np.ndarray] | None:
    """`plane_crossing` from the 9 checked floats of a start state (`_start`, `start_floats`), as the kernel
    gives it: (time, state (6 floats), spin (3 floats), bounce rows (time, position, velocity before, velocity
    after)), or None; no arrays or `Bounce`s made (the ball filter predicts the crossings of many planes a frame)."""
    _check_crossing(direction, max_time, dt)
    found, t, s, w, rows = kernels.crossing(*start, float(plane_y), int(direction), float(max_time), float(dt),
                                            bool(bounce), _model_constants(model))
    return (t, s, w, rows) if found else None


def crossings_floats(start: tuple[float, ...], model: BallModel, planes: np.ndarray, direction: int = -1,
                     max_time: float = 2.0, dt: float = DEFAULT_DT, bounce: bool = True
                     ) -> list[tuple[float, tuple[float, ...], tuple[float, ...], np.ndarray] | None]:
    """`crossing_floats` for several planes y = planes[k] from one integration of the flight, each plane's answer
    the same bit for bit as its own (the ball filter's choice of a hitting point asks for ~18 planes a frame)."""
    _check_crossing(direction, max_time, dt)
    found, times, states, spins, counts, rows = kernels.crossings(
        *start, np.asarray(planes, dtype=float), int(direction), float(max_time), float(dt), bool(bounce),
        _model_constants(model))
    states, spins = states.tolist(), spins.tolist()
    return [(float(times[k]), tuple(states[k]), tuple(spins[k]), rows[:counts[k]]) if found[k] else None
            for k in range(len(found))]


def from_config(cfg: Config | Belief) -> BallModel:
    """The analytic model with the constants of a configuration (the scene's nominal ones, buoyancy as the
    scene has it) or of the robot's belief (its model of the ball)."""
    return BallModel(
        radius=cfg.ball.radius, mass=cfg.ball.mass, drag_k=cfg.ball.drag_k, magnus=cfg.ball.magnus,
        gravity=cfg.physics.gravity, air_density=cfg.physics.air_density, buoyancy=cfg.ball.buoyancy,
        table_height=cfg.table.height, table_length=cfg.table.length, table_width=cfg.table.width,
        table_cor=cfg.table.cor, table_friction=cfg.table.friction, racket_cor=cfg.racket.cor)
