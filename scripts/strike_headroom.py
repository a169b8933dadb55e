"""How much choosing among the library's strikes can gain, on the same balls.

    python scripts/strike_headroom.py [--config configs/real_balls.toml] [--trials 500] [--workers 2]
                                      [--k 5 10 20 40 80] [--out DIR] [--json]

Plays the same N launcher balls (trial i of run seed 0, as `wam-tt eval` draws them) with every strike of the
library alone, with the nearest demonstration (`strategy.selection = "nearest"`, the default) and with the initial
mixture of the gating (`"mixture"`), and from those outcomes bounds what a choice of strike per ball can reach:

- the per-ball best: a ball counts if any strike alone returns it. An oracle that knows every outcome before the
  ball comes; no choice of one strike per ball beats it.
- a choice learned from the outcomes themselves: for each ball, the strike that returned the most of its k
  nearest other balls, leaving the ball itself out. The balls are compared by their true initial state (position,
  velocity and spin, standardised): more than the gating sees (the predicted ball at the hit) and learned from
  every strike on every other ball, N x strikes trials, where `wam-tt learn --gating` has a few hundred rollouts.

If the learned choice reaches no more than the nearest demonstration, which strike returns a ball is not
predictable from the ball, and no gating of the ball's state can gain much over the nearest demonstration,
however it is learned. docs/strike_library.md reports a run.

Each play's trials go to DIR/<name>/trials.jsonl (DIR defaults to out/strike_headroom), the figures to
DIR/headroom.json and DIR/headroom.png (the return rates side by side). Run again on the same DIR, each play
continues where it stopped (as `wam-tt eval --resume`): finished plays are read, not played again.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from wam_tt import config as config_mod
from wam_tt import episode, evaluation
from wam_tt.fileio import atomic_write
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.world import truth as world_truth

SEED = 0


def plays(cfg_file: Path) -> dict[str, list[str]]:
    """The overrides of each play: every strike of the library alone, the nearest demonstration, the mixture."""
    library = config_mod.load(cfg_file, []).strategy.library
    if len(library) < 2:
        raise ValueError(f"{cfg_file}: strategy.library holds {len(library)} demonstration(s); a choice needs two")
    out = {Path(path).stem: ["strategy.library=[]", config_mod.override("strategy.demonstration", path)]
           for path in library}
    out["nearest"] = [config_mod.override("strategy.selection", "nearest")]
    out["mixture"] = [config_mod.override("strategy.selection", "mixture")]
    return out


def play(cfg_file: Path, overrides: list[str], trials: int, workers: int, out: Path) -> list[dict]:
    spec = evaluation.make_spec("launcher", trials, SEED, config_file=cfg_file, overrides=overrides)
    outcome = evaluation.evaluate(spec, out, evaluation.LocalBackend(workers, inline=workers == 1), resume=True)
    return sorted(outcome.records, key=lambda r: r["index"])


def ball_states(cfg_file: Path, trials: int) -> np.ndarray:
    """The true initial state (position, velocity, spin) of each trial's ball: (trials, 9)."""
    cfg = episode.scenario_config(config_mod.load(cfg_file, []), "launcher")
    rows = []
    for i in range(trials):
        seed = evaluation.trial_seed(SEED, i)
        ball = episode.initial_ball(cfg, "launcher", seed, None, world_truth.draw(cfg, seed).world_config(cfg))
        rows.append(np.concatenate([ball.pos, ball.vel, ball.spin]))
    return np.array(rows)


def learned_choice(states: np.ndarray, returned: np.ndarray, k: int) -> float:
    """Leave-one-out: each ball played with the strike that returned the most of its k nearest other balls
    (standardised state, Euclidean); the share of balls that strike returns. `returned`: (balls, strikes)."""
    z = (states - states.mean(0)) / np.where(states.std(0) > 0, states.std(0), 1.0)
    d = ((z[:, None, :] - z[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    nearest = np.argsort(d, axis=1)[:, :k]
    choice = returned[nearest].mean(1).argmax(1)
    return float(returned[np.arange(len(states)), choice].mean())


def draw(figures: dict, singles: list[str], path: Path) -> None:
    """The return rates as bars: each strike alone, the mixture, the nearest demonstration, the learned choices
    and the per-ball best, the nearest demonstration's rate and the +5 points over it as lines."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rate = figures["return_rate"]
    rows = ([(f"{name} alone", rate[name], "#8c8c8c") for name in sorted(singles, key=lambda n: rate[n])]
            + [("initial mixture", rate["mixture"], "#4c72b0"), ("nearest demonstration", rate["nearest"], "#4c72b0")]
            + [(f"learned choice, k = {k}", v, "#dd8452") for k, v in figures["learned_choice"].items()]
            + [("per-ball best (oracle)", figures["per_ball_best"], "#55a868")])
    fig = Figure(figsize=(7.0, 0.32 * len(rows) + 1.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    y = np.arange(len(rows))
    bars = ax.barh(y, [100 * r for _, r, _ in rows], color=[c for _, _, c in rows])
    ax.bar_label(bars, fmt="%.1f", padding=2, fontsize=8)
    ax.set_yticks(y, [name for name, _, _ in rows], fontsize=8)
    nearest = 100 * rate["nearest"]
    ax.axvline(nearest, color="#4c72b0", lw=0.8, ls=":")
    ax.axvline(nearest + 5, color="#c44e52", lw=0.8, ls="--", label="nearest + 5 points")
    low = 100 * min(r for _, r, _ in rows)
    ax.set_xlim(max(0.0, low - 10), min(100.0, 100 * figures["per_ball_best"] + 8))
    ax.set_xlabel(f"returned [% of {figures['trials']} balls]")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("what choosing among the strikes can gain, on the same balls", fontsize=9)
    fig.tight_layout()
    evaluation.save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIGS_DIR / "real_balls.toml")
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--k", type=int, nargs="+", default=[5, 10, 20, 40, 80])
    parser.add_argument("--out", type=Path, default=Path("out/strike_headroom"))
    parser.add_argument("--json", action="store_true", help="the figures as one JSON object")
    args = parser.parse_args()
    if args.trials < 2:
        parser.exit(2, f"strike_headroom.py: --trials must be at least 2, got {args.trials}\n")
    if any(k < 1 or k >= args.trials for k in args.k):
        parser.exit(2, f"strike_headroom.py: --k must be between 1 and --trials - 1, got {args.k}\n")
    try:
        named = plays(args.config)
    except (ValueError, config_mod.ConfigError) as exc:
        parser.exit(2, f"strike_headroom.py: {exc}\n")
    records = {}
    for name, overrides in named.items():
        t0 = time.perf_counter()
        try:
            records[name] = play(args.config, overrides, args.trials, args.workers, args.out / name)
        except evaluation.EvalError as exc:
            parser.exit(2, f"strike_headroom.py: {exc}\n")
        if not args.json:
            rate = np.mean([r["returned"] for r in records[name]])
            print(f"  {name:12s} {rate:6.1%}  ({args.trials} trials, {time.perf_counter() - t0:.0f} s)", flush=True)
    singles = [name for name in named if name not in ("nearest", "mixture")]
    returned = np.array([[r["returned"] for r in records[name]] for name in singles], float).T
    rate = {name: float(np.mean([r["returned"] for r in recs])) for name, recs in records.items()}
    best = max(singles, key=lambda name: rate[name])
    states = ball_states(args.config, args.trials)
    near, alone = records["nearest"], records[best]
    figures = {
        "config": str(args.config), "trials": args.trials, "return_rate": rate, "best_single": best,
        "per_ball_best": float(returned.max(1).mean()),
        # leave one out, by the k nearest other balls
        "learned_choice": {str(k): learned_choice(states, returned, k) for k in args.k},
        # balls returned by how many strikes alone (0 .. strikes)
        "returned_by_strikes": np.bincount(returned.sum(1).astype(int), minlength=len(singles) + 1).tolist(),
        "nearest_vs_best_single": [sum(a["returned"] and not b["returned"] for a, b in zip(near, alone)),
                                   sum(b["returned"] and not a["returned"] for a, b in zip(near, alone))],
    }
    atomic_write(args.out / "headroom.json", json.dumps(figures, indent=2) + "\n")
    draw(figures, singles, args.out / "headroom.png")
    if args.json:
        print(json.dumps(figures))
        return
    print(f"best single strike: {best} {rate[best]:.1%}; nearest demonstration {rate['nearest']:.1%} "
          f"({figures['nearest_vs_best_single'][0]} returned only by it, {figures['nearest_vs_best_single'][1]} "
          f"only by {best}); mixture {rate['mixture']:.1%}")
    print(f"per-ball best (any strike alone returns it): {figures['per_ball_best']:.1%}")
    print("learned choice (the strike that returned most of the k nearest other balls, leave one out): "
          + ", ".join(f"k={k} {v:.1%}" for k, v in figures["learned_choice"].items()))
    print(f"balls returned by 0, 1, ... {len(singles)} strikes alone: {figures['returned_by_strikes']}")


if __name__ == "__main__":
    main()
