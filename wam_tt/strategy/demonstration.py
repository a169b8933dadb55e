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

PHASES = ("swing_back", "strike", "follow_through", "return")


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
                 hit_racket_normal=self.hit_racket_normal, hit_racket_vel=self.hit_racket_vel)


def load(path: str | Path) -> Demonstration:
    path = Path(path)
    try:
        with np.load(path) as f:
            data = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise ValueError(f"demonstration file '{path}' does not exist") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"demonstration file '{path}' cannot be read: {exc}") from None
    missing = {"t", "q", "qd", "qdd", "phase_times", "hit_time"} - set(data)
    if missing:
        raise ValueError(f"demonstration file '{path}' lacks {', '.join(sorted(missing))}")
    return Demonstration(t=data["t"], q=data["q"], qd=data["qd"], qdd=data["qdd"],
                         phase_times=data["phase_times"], hit_time=float(data["hit_time"]),
                         hit_racket_pos=data["hit_racket_pos"], hit_racket_normal=data["hit_racket_normal"],
                         hit_racket_vel=data["hit_racket_vel"])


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


def eval_quintic(coef: np.ndarray, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of `quintic_coefficients` at times t: (T, n) each (or (n,) for scalar t)."""
    s = np.asarray(t, float)[..., None]
    c0, c1, c2, c3, c4, c5 = coef
    pos = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    vel = c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
    acc = 2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
    return pos, vel, acc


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
