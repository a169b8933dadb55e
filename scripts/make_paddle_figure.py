"""The Ball-Paddling figure (docs/img/paddle_heights.png): the racket's and the ball's heights over time, with the
start-up and without it.

Top: a paddle trial (seed 0) from rest: the start-up, slower and larger than the rhythm, throws the ball up into
the string, and the rhythm keeps it bouncing, stretching the string at every apex. Bottom: the same world with the
rhythm alone from rest. Heights are of the racket centre and the ball centre (ground truth), the racket's from the
arm's measured joint angles through its kinematics.

    python scripts/make_paddle_figure.py [--seconds 8] [--seed 0] [--out out/paddle_heights.png]

It writes under out/ unless told otherwise; the figure of docs/paddle.md is `--out docs/img/paddle_heights.png`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wam_tt import config as config_mod
from wam_tt.strategy.brain import robot_model
from wam_tt.tasks import paddle


def heights(cfg: config_mod.Config, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    result, episode = paddle.run_trial(cfg, seed, keep_episode=True)
    model = robot_model(cfg.robot, cfg.racket)
    racket = np.array([model.racket_pose(q)[0][2] for q in episode.q])
    return episode.time, racket, episode.ball_pos[:, 2], result.to_json()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "paddle_heights.png")
    parser.add_argument("--seconds", type=float, default=8.0, help="simulated time shown [s]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = [f"paddle.duration={args.seconds!r}"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for ax, (title, overrides) in zip(axes, (("with the start-up", []),
                                             ("the rhythm alone, from rest", ["paddle.startup=false"]))):
        cfg = config_mod.load(overrides=base + overrides)
        t, racket, ball, record = heights(cfg, args.seed)
        z0 = cfg.paddle.racket_position[2]
        ax.plot(t, 100 * (racket - z0), color="#c0392b", lw=1.2, label="racket centre")
        ax.plot(t, 100 * (ball - z0), color="#e67e22", lw=1.2, label="ball centre")
        ax.axhline(100 * cfg.paddle.rest_length, color="0.5", ls="--", lw=0.8,
                   label="string's rest length above the posture")
        if not overrides:
            startup = paddle.primitive(cfg).startup_duration
            ax.axvspan(0.0, startup, color="0.92", zorder=0, label="start-up")
        outcome = record["outcome"] + (f", {record['drop_reason']} at {record['sim_s']:.2f} s"
                                       if record["drop_reason"] else "")
        ax.set_title(f"{title}: {outcome}; {record['bounces']} bounces", fontsize=10)
        ax.set_ylabel("height above the paddle posture [cm]")
        ax.set_ylim(-15, 70)
        ax.legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(0, args.seconds)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
