"""Make the Ball-Paddling demonstration (models/demos/paddle.npz) from a scripted teacher, and its figure.

The teacher paddles as a person does: the racket face up at the paddle posture (`paddle.racket_position`),
moving up and down, z(t) = z0 + a(t) sin(phi(t)) with phi' = 2 pi f(t). It starts from rest with the ball lying
on the racket, and its first cycles are the start-up: slower and larger than the rhythm (the ball must leave the
racket and stretch the string), then it settles into the rhythm, amplitude `--amplitude` at `--frequency`. Its
arm follows through the racket inverse kinematics (robot/ik.py, face up, the spare joints kept near the rest
posture), sampled at the control rate; the file keeps the joint angles, as a kinesthetic recording would.

Both go under out/ unless told otherwise; to replace the shipped demonstration and its figure:

    python scripts/make_paddle_demo.py --out models/demos/paddle.npz --figure docs/img/paddle_demo.png
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wam_tt import config as config_mod
from wam_tt.robot.ik import RacketIK
from wam_tt.strategy.brain import robot_model

#: the differential IK's correction of the racket's drift and of the spare joints' [1/s]
TRACKING_GAIN, POSTURE_GAIN = 20.0, 2.0
#: starting points of the search for the planar paddle posture
PLANAR_STARTS = 40


@dataclass(frozen=True)
class Teacher:
    amplitude: float = 0.03          # the rhythm's racket amplitude [m]
    frequency: float = 3.0           # the rhythm's frequency [Hz]
    startup_amplitude: float = 4.0   # the start-up's amplitude relative to the rhythm's
    startup_frequency: float = 0.8   # the start-up's frequency relative to the rhythm's
    rise: float = 0.3                # from rest to the start-up's amplitude [s]
    hold: float = 1.0                # the start-up holds its amplitude and frequency until [s]
    blend: float = 1.0               # then turns into the rhythm over [s]
    duration: float = 7.0            # [s]

    def height(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The racket's height above the paddle posture z(t) = a(t) sin(phi(t)) [m] and its velocity [m/s],
        on the evenly spaced times `t` from 0."""
        def smooth(x):   # 0 to 1 with zero slope at both ends, and its slope
            x = np.clip(x, 0.0, 1.0)
            return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)

        blend, blend_slope = smooth((t - self.hold) / self.blend)
        rise, rise_slope = smooth(t / self.rise)
        startup, startup_slope = 1.0 - blend, -blend_slope / self.blend   # 1 in the start-up, 0 in the rhythm
        scale = 1.0 + (self.startup_amplitude - 1.0) * startup
        amplitude = self.amplitude * scale * rise
        amplitude_slope = self.amplitude * ((self.startup_amplitude - 1.0) * startup_slope * rise
                                            + scale * rise_slope / self.rise)
        frequency = self.frequency * (1.0 + (self.startup_frequency - 1.0) * startup)
        phase = 2.0 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (frequency[1:] + frequency[:-1]) * np.diff(t))])
        z = amplitude * np.sin(phase)
        return z, amplitude_slope * np.sin(phase) + amplitude * 2.0 * np.pi * frequency * np.cos(phase)


def planar_posture(model, centre: np.ndarray) -> np.ndarray:
    """The paddle posture: the racket centre at `centre`, face up, with J3 = J5 = 0, so that J2, J4 and J6 turn
    about parallel horizontal axes and the arm from the shoulder to the racket is a planar three-link chain whose
    last link (the wrist to the racket centre) is horizontal.

    In such a posture the racket's orientation depends on q2 + q4 + q6 alone, linearly: a vertical oscillation
    keeps that sum, and so does the same joint pattern at any amplitude. The start-up primitive scales the
    rhythm's joint excursions; in a general posture the face would tilt as they grow (2 degrees at four times
    the rhythm's amplitude, measured), here it stays level. Of the solutions found from a fixed set of starts,
    the one with the least gravity load (relative to the torque limits)."""
    from scipy.optimize import least_squares

    free = [0, 1, 3, 5, 6]
    lo, hi = model.q_min[free] + 0.05, model.q_max[free] - 0.05

    def posture(x):
        q = np.zeros(model.nq)
        q[free] = x
        return q

    def residual(x):
        p, rot = model.racket_pose(posture(x))
        normal = rot[:, 2] * np.sign(rot[2, 2])
        return np.concatenate([p - centre, normal[:2]])

    best, best_load = None, np.inf
    for x0 in np.random.default_rng(0).uniform(lo, hi, (PLANAR_STARTS, len(free))):
        found = least_squares(residual, x0, bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        if np.abs(found.fun).max() < 1e-6:
            q = posture(found.x)
            load = float(np.max(np.abs(model.gravity(q)) / model.torque_limits))
            if load < best_load:
                best, best_load = q, load
    if best is None:
        raise SystemExit(f"paddle.racket_position: no planar posture puts the racket at {centre.tolist()} face up")
    return best


def demonstrate(cfg: config_mod.Config, teacher: Teacher) -> dict[str, np.ndarray]:
    """The teacher's motion in joint space at the control rate.

    The arm follows the racket by differential inverse kinematics, integrated with the midpoint rule: the joint
    velocity that gives the racket its vertical velocity without turning its face (plus a stiff correction of
    what integration drifts), the spare joints pulled back toward the start posture, so that every cycle is the
    same in joint space. Solving the position IK afresh at every sample instead leaves its tolerance (mrad) as
    noise, which differentiates into hundreds of rad/s^2.
    """
    model = robot_model(cfg.robot, cfg.racket)
    ik = RacketIK(model)
    dt = 1.0 / cfg.robot.control_rate
    t = np.arange(round(teacher.duration / dt) + 1) * dt
    centre = np.array(cfg.paddle.racket_position)
    up = np.array([0.0, 0.0, 1.0])
    start = planar_posture(model, centre)

    # the teacher's racket on a grid twice as fine as the samples: the midpoint rule reads it halfway
    fine = np.arange(2 * t.size - 1) * (dt / 2)
    height, speed = teacher.height(fine)

    def joint_velocity(q: np.ndarray, k: int) -> np.ndarray:
        """At the fine grid's sample k."""
        p, rot = model.racket_pose(q)
        target = centre + np.array([0.0, 0.0, height[k]])
        ik.preferred_velocity = POSTURE_GAIN * (start - q)
        normal = rot[:, 2] * np.sign(rot[2, 2])   # the face that looks up (a blade has two)
        return ik.joint_velocity(q, np.array([0.0, 0.0, speed[k]]) + TRACKING_GAIN * (target - p),
                                 TRACKING_GAIN * np.cross(normal, up))

    q = np.empty((t.size, model.nq))
    q[0] = start
    for i in range(t.size - 1):
        mid = q[i] + 0.5 * dt * joint_velocity(q[i], 2 * i)
        q[i + 1] = q[i] + dt * joint_velocity(mid, 2 * i + 1)
    racket_height = np.array([model.racket_pose(x)[0][2] for x in q])
    return {"time": t, "q": q, "racket_position": centre, "racket_height": racket_height}


def figure(demo: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    top.plot(demo["time"], 100 * (demo["racket_height"] - demo["racket_position"][2]), color="#c0392b")
    top.set_ylabel("racket height [cm]")
    top.set_title("the teacher's paddling: start-up, then the rhythm")
    q = demo["q"]
    for j in range(q.shape[1]):
        bottom.plot(demo["time"], q[:, j] - q[0, j], label=f"J{j + 1}")
    bottom.set_ylabel("joint angle - start [rad]")
    bottom.set_xlabel("time [s]")
    bottom.legend(ncol=7, fontsize=7, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "demos" / "paddle.npz")
    parser.add_argument("--figure", type=Path, default=ROOT / "out" / "paddle_demo.png")
    parser.add_argument("--config", type=Path, default=None, help="TOML configuration (the paddle posture)")
    parser.add_argument("--amplitude", type=float, default=Teacher.amplitude, help="the rhythm's amplitude [m]")
    parser.add_argument("--frequency", type=float, default=Teacher.frequency, help="the rhythm's frequency [Hz]")
    parser.add_argument("--startup-amplitude", type=float, default=Teacher.startup_amplitude,
                        help="the start-up's amplitude relative to the rhythm's")
    parser.add_argument("--startup-frequency", type=float, default=Teacher.startup_frequency,
                        help="the start-up's frequency relative to the rhythm's")
    parser.add_argument("--hold", type=float, default=Teacher.hold, help="the start-up lasts until [s]")
    args = parser.parse_args()
    try:
        cfg = config_mod.load(args.config)
    except config_mod.ConfigError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    demo = demonstrate(cfg, Teacher(amplitude=args.amplitude, frequency=args.frequency,
                                    startup_amplitude=args.startup_amplitude,
                                    startup_frequency=args.startup_frequency, hold=args.hold))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.out, time=demo["time"], q=demo["q"], racket_position=demo["racket_position"])
    print(f"wrote {args.out}")
    figure(demo, args.figure)


if __name__ == "__main__":
    main()
