"""How to model the Ball-in-a-Cup string: a tendon with a length limit against a chain of small bodies.

Both strings hang the toy's ball (the [cup] section) from a fixed point, on MuJoCo with the scene's step. Three
measurements, printed and drawn (`--out`; docs/img/cup_string.png is the shipped one):

- the pendulum: released at 0.1 rad, the period against 2 pi sqrt(L/g) (1 + theta^2/16);
- slack, then taut (the tendon; a chain of rigid links cannot be put down slack without folding it link by link):
  the ball released 0.1 m below and 0.3 m beside the point falls until the string snaps taut; how far the string
  stretches, and how much of the ball's velocity along the string is left after the jerk (an inextensible string
  keeps none: it takes the radial velocity and leaves the tangential);
- the cost: wall time per physics step.

The tendon is what world/cup_scene.py builds (cup_scene.string_solref); the chain is N capsules on ball joints
carrying 5 % of the ball's mass, the last one holding the ball.

    python scripts/make_cup_string_figure.py [--out out/cup_string.png] [--links 10]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import mujoco
import numpy as np

from wam_tt.config import Config
from wam_tt.world.cup_scene import string_solref

ANCHOR = np.array([0.0, 0.0, 1.0])
CHAIN_MASS_SHARE = 0.05


def _spec(cfg: Config) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.timestep = cfg.physics.timestep
    spec.option.gravity = [0.0, 0.0, -cfg.physics.gravity]
    return spec


def _ball(parent: mujoco.MjsBody, cfg: Config, pos) -> mujoco.MjsBody:
    body = parent.add_body(name="ball", pos=list(pos))
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.cup.ball_radius, 0, 0], mass=cfg.cup.ball_mass,
                  contype=0, conaffinity=0)
    body.add_site(name="ball_centre")
    return body


def tendon_string(cfg: Config) -> mujoco.MjModel:
    spec = _spec(cfg)
    spec.worldbody.add_site(name="anchor", pos=list(ANCHOR))
    _ball(spec.worldbody, cfg, ANCHOR - [0, 0, cfg.cup.string_length]).add_freejoint()
    tendon = spec.add_tendon(name="string", limited=True, range=[0.0, cfg.cup.string_length])
    tendon.solref_limit = list(string_solref(cfg.physics.timestep))
    tendon.wrap_site("anchor")
    tendon.wrap_site("ball_centre")
    return spec.compile()


def chain_string(cfg: Config, links: int) -> mujoco.MjModel:
    spec = _spec(cfg)
    segment = cfg.cup.string_length / links
    parent, pos = spec.worldbody, ANCHOR
    for i in range(links):
        parent = parent.add_body(name=f"link{i}", pos=list(pos))
        parent.add_joint(type=mujoco.mjtJoint.mjJNT_BALL)
        parent.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, -segment], size=[0.001, 0, 0],
                        mass=CHAIN_MASS_SHARE * cfg.cup.ball_mass / links, contype=0, conaffinity=0)
        pos = [0.0, 0.0, -segment]
    _ball(parent, cfg, pos)
    return spec.compile()


def _place(model: mujoco.MjModel, data: mujoco.MjData, target: np.ndarray) -> None:
    """Put the ball at `target`: the tendon's ball directly, the chain turned straight toward it."""
    if model.njnt == 1:   # the tendon's free ball
        data.qpos[:3] = target
        return
    d = (target - ANCHOR) / np.linalg.norm(target - ANCHOR)
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, -d)
    data.qpos[:4] = quat
    for i in range(1, model.njnt):
        data.qpos[4 * i:4 * i + 4] = (1, 0, 0, 0)


def period(model: mujoco.MjModel, length: float, amplitude: float = 0.1, seconds: float = 6.0) -> float:
    data = mujoco.MjData(model)
    _place(model, data, ANCHOR + length * np.array([math.sin(amplitude), 0.0, -math.cos(amplitude)]))
    ball = model.body("ball").id
    x, t = [], []
    while data.time < seconds:
        mujoco.mj_step(model, data)
        x.append(data.xpos[ball, 0])
        t.append(data.time)
    x, t = np.array(x), np.array(t)
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    crossings = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    return float(np.diff(crossings).mean())


def slack_then_taut(model: mujoco.MjModel, length: float, seconds: float = 0.6):
    """(time, string length) of the drop and (max stretch, share of the radial velocity kept by the jerk)."""
    data = mujoco.MjData(model)
    _place(model, data, ANCHOR + [0.3, 0.0, -0.1])
    ball = model.body("ball").id
    times, lengths, radial = [], [], []
    vel = np.zeros(6)
    while data.time < seconds:
        mujoco.mj_step(model, data)
        r = data.xpos[ball] - ANCHOR
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, ball, vel, 0)
        times.append(data.time)
        lengths.append(float(np.linalg.norm(r)))
        radial.append(float(vel[3:] @ r / np.linalg.norm(r)))
    lengths, radial = np.array(lengths), np.array(radial)
    taut = int(np.argmax(lengths >= length - 1e-4))
    before = radial[max(taut - 2, 0)]
    after = radial[min(taut + 10, len(radial) - 1)]
    return np.array(times), lengths, float(lengths.max() - length), float(after / before) if before else math.nan


def step_cost(model: mujoco.MjModel, steps: int = 20000) -> float:
    data = mujoco.MjData(model)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/cup_string.png"))
    parser.add_argument("--links", type=int, default=10)
    args = parser.parse_args()
    cfg = Config()
    length, g = cfg.cup.string_length, cfg.physics.gravity
    expected = 2 * math.pi * math.sqrt(length / g) * (1 + 0.1**2 / 16)
    models = {"tendon with a length limit": tendon_string(cfg), f"chain of {args.links} bodies": chain_string(cfg, args.links)}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    print(f"pendulum period expected {expected:.4f} s (L = {length} m, 0.1 rad)")
    for name, model in models.items():
        p = period(model, length)
        print(f"{name:28s} period {p:.4f} s ({100 * (p / expected - 1):+.2f} %), "
              f"{1e6 * step_cost(model):.1f} us per step")
    t, lengths, stretch, kept = slack_then_taut(models["tendon with a length limit"], length)
    print(f"tendon, dropped slack: stretch at the jerk {1000 * stretch:.2f} mm, radial velocity kept {kept:+.2f}")
    ax.plot(t, 100 * lengths, label="tendon with a length limit")
    ax.axhline(100 * length, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance ball - knot [cm]")
    ax.set_title("a ball dropped on a slack string")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
