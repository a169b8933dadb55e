"""The forehand demonstration the strike primitive is learned from, and the scripted teacher that makes it.

There is no human teacher here, so a scripted one stands in for kinesthetic teach-in: it plans the hit of a
nominal ball (the centre of the launcher's distribution) with the real planner, finds the joint hitting posture
and velocity, a swing-back posture behind it and a follow-through past it, and joins rest, swing back, hit,
follow through and return to rest with quintic segments (zero acceleration at every key posture, the hitting
velocity at the hit): the phases of Kober et al. 2010, fig. 1, with the bell-shaped speed profiles of a human
stroke.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wam_tt.compiled import jit
from wam_tt.strategy import npz

PHASES = ("swing_back", "strike", "follow_through", "return")
_FIELDS = ("t", "q", "qd", "qdd", "phase_times", "hit_time", "hit_racket_pos", "hit_racket_normal", "hit_racket_vel")


class DemonstrationError(ValueError):
    """A demonstration that cannot be used, in one line (the configuration turns it into a ConfigError)."""


@dataclass
class Demonstration:
    t: np.ndarray              # (T,) [s]
    q: np.ndarray              # (T, n) joint positions
    qd: np.ndarray             # (T, n)
    qdd: np.ndarray            # (T, n)
    phase_times: np.ndarray    # start of each of PHASES, and the end: (5,) [s]
    hit_time: float            # [s]
    hit_racket_pos: np.ndarray  # the ball centre the racket meets at the hit (3,)
    hit_racket_normal: np.ndarray
    hit_racket_vel: np.ndarray  # racket velocity at the hit (3,)
    # the demonstrated ball (optional: a strike library's gating compares the ball it meets with these)
    hit_ball_vel: np.ndarray | None = None   # the ball's velocity just before the hit (3,)
    hit_after_bounce: float | None = None    # time from the ball's bounce on the robot's half to the hit [s]

    def __post_init__(self) -> None:
        """The arrays must describe one trajectory: the primitive learned from it would be garbage otherwise."""
        n_samples = len(self.t)
        if n_samples < 2 or not np.all(np.diff(self.t) > 0):
            raise DemonstrationError(f"'t' must be at least 2 increasing times, got {n_samples} samples "
                                     "not all increasing")
        for key in ("q", "qd", "qdd"):
            shape = np.shape(getattr(self, key))
            if len(shape) != 2 or shape[0] != n_samples or shape != np.shape(self.q):
                raise DemonstrationError(f"'{key}' must be (samples, joints) = ({n_samples}, n) like 'q', "
                                         f"got {shape}")
        t0, t1 = self.t[0] - 1e-9, self.t[-1] + 1e-9
        if np.shape(self.phase_times) != (len(PHASES) + 1,) or np.any(np.diff(self.phase_times) < 0) \
                or self.phase_times[0] < t0 or self.phase_times[-1] > t1:
            raise DemonstrationError(f"'phase_times' must be {len(PHASES) + 1} ordered times within 't' (the "
                                     f"starts of {', '.join(PHASES)} and the end), got {self.phase_times}")
        if not t0 <= self.hit_time <= t1:
            raise DemonstrationError(f"'hit_time' {self.hit_time:g} s lies outside 't' [{self.t[0]:g}, "
                                     f"{self.t[-1]:g}] s")

    def check_joints(self, joints: tuple[tuple[str, float, float], ...]) -> None:
        if self.q.shape[1] != len(joints):
            raise DemonstrationError(f"'q' moves {self.q.shape[1]} joints, the arm has {len(joints)}")
        for i, (name, lower, upper) in enumerate(joints):
            if self.q[:, i].min() < lower or self.q[:, i].max() > upper:
                raise DemonstrationError(f"'q' leaves the range of joint {name} [{lower:g}, {upper:g}]: "
                                         f"{self.q[:, i].min():g} to {self.q[:, i].max():g}")

    @property
    def hit_index(self) -> int:
        return int(np.argmin(np.abs(self.t - self.hit_time)))

    def segment(self, phase: str) -> slice:
        i = PHASES.index(phase)
        t0, t1 = self.phase_times[i], self.phase_times[i + 1]
        return slice(int(np.searchsorted(self.t, t0 - 1e-9)), int(np.searchsorted(self.t, t1 + 1e-9)))

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, t=self.t, q=self.q, qd=self.qd, qdd=self.qdd, phase_times=self.phase_times,
                 hit_time=self.hit_time, hit_racket_pos=self.hit_racket_pos,
                 hit_racket_normal=self.hit_racket_normal, hit_racket_vel=self.hit_racket_vel,
                 **({} if self.hit_ball_vel is None else {"hit_ball_vel": self.hit_ball_vel}),
                 **({} if self.hit_after_bounce is None else {"hit_after_bounce": self.hit_after_bounce}))


def load(path: str | Path, joints: tuple[tuple[str, float, float], ...] | None = None) -> Demonstration:
    """Read a demonstration file; a missing, unreadable or malformed one raises DemonstrationError in one line.

    With `joints` ((name, lower, upper) per joint of the arm, `config.arm_joints`) the demonstration must move
    exactly those joints and stay inside their ranges: a stroke recorded on another arm is refused here, not by
    the planner in the middle of a trial.
    """
    path = Path(path)
    where = f"demonstration file '{path}'"
    try:
        fields = npz.read(path, "demonstration")
        npz.require(fields, _FIELDS, where)
        arrays = {key: npz.shaped(fields, key, where, shape) for key, shape in (
            ("t", (None,)), ("q", (None, None)), ("qd", (None, None)), ("qdd", (None, None)),
            ("phase_times", (len(PHASES) + 1,)), ("hit_racket_pos", (3,)), ("hit_racket_normal", (3,)),
            ("hit_racket_vel", (3,)))}
        if "hit_ball_vel" in fields:
            arrays["hit_ball_vel"] = npz.shaped(fields, "hit_ball_vel", where, (3,))
        if "hit_after_bounce" in fields:
            arrays["hit_after_bounce"] = npz.number(fields, "hit_after_bounce", where)
        demo = Demonstration(**arrays, hit_time=npz.number(fields, "hit_time", where))
        if joints is not None:
            demo.check_joints(joints)
        return demo
    except npz.NpzError as exc:
        raise DemonstrationError(str(exc)) from None
    except DemonstrationError as exc:
        raise DemonstrationError(f"{where}: {exc}") from None


def quintic_coefficients(duration: float, start, end) -> np.ndarray:
    """(6, n) coefficients c_k of p(t) = sum c_k t^k from (q, q̇, q̈) `start` to `end` over `duration`."""
    (p0, v0, a0), (p1, v1, a1) = (np.asarray(x, float) for x in start), (np.asarray(x, float) for x in end)
    T = duration
    c0, c1, c2 = p0, v0, a0 / 2
    d = p1 - (c0 + c1 * T + c2 * T**2)
    e = v1 - (c1 + 2 * c2 * T)
    f = a1 - 2 * c2
    lhs = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    c3, c4, c5 = np.linalg.solve(lhs, np.stack([d, e, f]))
    return np.stack([c0, c1, c2, c3, c4, c5])


class Quintic:
    """A quintic of `quintic_coefficients`, with position, velocity and acceleration evaluated together.

    The three Horner recursions run as one over a stacked (3, n) array (the supervisor evaluates a quintic at
    every control step, where seven numpy calls on 3-row arrays cost a third of twenty-odd on single rows). Each
    row does the very operations, in the very order, of its polynomial written out alone:
    pos = c0 + s(c1 + s(c2 + s(c3 + s(c4 + s c5)))), vel = c1 + s(2c2 + s(3c3 + s(4c4 + (5s) c5))),
    acc = 2c2 + s(6c3 + s(12c4 + (20s) c5)). At one time (`at`, the control step's case) the recursion is a kernel
    (`wam_tt.compiled`): the same operations on the same arrays.
    """

    def __init__(self, coef: np.ndarray):
        c0, c1, c2, c3, c4, c5 = np.asarray(coef, float)
        self._c0, self._c1, self._c5 = c0, c1, c5
        self._innermost = np.array([[1.0], [5.0], [20.0]])   # s c5, (5s) c5, (20s) c5
        self._a4 = np.stack([c4, 4 * c4, 12 * c4])
        self._a3 = np.stack([c3, 3 * c3, 6 * c3])
        self._a2 = np.stack([c2, 2 * c2, 2 * c2])

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at times t: (T, n) each (or (n,) for scalar t)."""
        s = np.asarray(t, float)[..., None]
        if s.ndim == 1:
            return self.at(float(t))
        rows = (3,) + (1,) * (s.ndim - 1) + self._c5.shape   # the stacked coefficients broadcast over T
        x = (self._innermost.reshape(rows[:-1] + (1,)) * s) * self._c5
        x = s * (self._a4.reshape(rows) + x)
        x = s * (self._a3.reshape(rows) + x)
        x = self._a2.reshape(rows) + x
        acc = x[2]
        vel = self._c1 + s * x[1]
        pos = self._c0 + s * (self._c1 + s * x[0])
        return pos, vel, acc

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at the one time s: (n,) each."""
        return _quintic_at(s, self._c0, self._c1, self._a2, self._a3, self._a4, self._c5, self._innermost)


@jit
def _quintic_at(s, c0, c1, a2, a3, a4, c5, innermost):
    """`Quintic.__call__` at one time s, on its stacked coefficients (a kernel: `wam_tt.compiled`)."""
    x = (innermost * s) * c5
    x = s * (a4 + x)
    x = s * (a3 + x)
    x = a2 + x
    return c0 + s * (c1 + s * x[0]), c1 + s * x[1], x[2]


def eval_quintic(coef: np.ndarray, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of `quintic_coefficients` at times t: (T, n) each (or (n,) for scalar t)."""
    return Quintic(coef)(t)


def quintic(t: np.ndarray, duration: float, start, end) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic from (q, q̇, q̈) `start` to `end` over `duration`, sampled at `t` in [0, duration]; (T, n) each."""
    return eval_quintic(quintic_coefficients(duration, start, end), t)


def scripted_forehand(rest: np.ndarray, q_back: np.ndarray, q_hit: np.ndarray, qd_hit: np.ndarray,
                      q_follow: np.ndarray, durations: tuple[float, float, float, float], rate: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Join rest -> swing back -> hit -> follow through -> rest; returns t, q, qd, qdd, phase start times."""
    zero = np.zeros_like(rest)
    keys = [(rest, zero), (q_back, zero), (q_hit, qd_hit), (q_follow, zero), (rest, zero)]
    ts, qs, vs, accs = [], [], [], []
    t0 = 0.0
    bounds = [0.0]
    for (pa, va), (pb, vb), dur in zip(keys[:-1], keys[1:], durations):
        n = round(dur * rate)
        local = np.arange(n) / rate
        p, v, a = quintic(local, dur, (pa, va, zero), (pb, vb, zero))
        ts.append(t0 + local)
        qs.append(p)
        vs.append(v)
        accs.append(a)
        t0 += n / rate
        bounds.append(t0)
    # close with the final sample of the last segment
    ts.append(np.array([t0]))
    qs.append(rest[None])
    vs.append(zero[None])
    accs.append(zero[None])
    return np.concatenate(ts), np.concatenate(qs), np.concatenate(vs), np.concatenate(accs), np.array(bounds)
