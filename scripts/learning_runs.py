"""Several `wam-tt learn` runs of one setting with different seeds, and their learning curve averaged.

    python scripts/learning_runs.py --out out/learn/serves --runs 3 -- --scenario replay \\
        --config configs/serves.toml --set table.cor=0.88 --meta --rollouts 200 --heldout 300

Everything after `--` is passed to `wam-tt learn` (all but --out, --seed and --resume); run k learns with
seed k into OUT/run<k> (an existing complete run is reused, an interrupted one resumed). Prints each run's
held-out return rates before and after learning and their mean gain, and writes OUT/learning_curves.png:
the per-iteration return and return rate of the explored rollouts, mean and range over the runs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from wam_tt import learning


def main() -> int:
    argv = sys.argv[1:]
    learn_args = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(own)
    summaries, curves = [], []
    for k in range(args.runs):
        out = args.out / f"run{k}"
        if not (out / "summary.json").exists():
            resume = ["--resume"] if (out / "checkpoint.npz").exists() else []
            command = ["wam-tt", "learn", "--out", str(out), "--seed", str(k), *resume, *learn_args]
            print("$", " ".join(command), flush=True)
            if subprocess.run(command, check=False).returncode != 0:
                return 1
        summary = json.loads((out / "summary.json").read_text())
        rows = [json.loads(line) for line in (out / "rollouts.jsonl").read_text().splitlines()]
        summaries.append(summary)
        curves.append(learning.iteration_curve(rows))
    print(f"\n{'run':>4} {'held-out trials':>16} {'before':>8} {'after':>8} {'gain [points]':>14}")
    for k, s in enumerate(summaries):
        print(f"{k:>4} {s['heldout_trials']:>16} {s['heldout_return_rate_before']:>8.1%} "
              f"{s['heldout_return_rate_after']:>8.1%} {s['heldout_gain_points']:>+14.1f}")
    gains = [s["heldout_gain_points"] for s in summaries]
    if all(s.get("gating") for s in summaries):
        # the gating's target is over the nearest demonstration (and the best single strike:
        # scripts/gating_comparison.py), not over its own initial soft choice
        over = [s["heldout_gain_over_nearest_points"] for s in summaries]
        for k, s in enumerate(summaries):
            print(f"run {k}: nearest demonstration {s['heldout_return_rate_nearest']:.1%}, learned "
                  f"{s['heldout_gain_over_nearest_points']:+.1f} points over it "
                  f"({s['heldout_returned_only_learned_not_nearest']} returned only by the learned gating, "
                  f"{s['heldout_returned_only_nearest_not_learned']} only by the nearest)")
        print(f"mean gain over the nearest demonstration {np.mean(over):+.1f} points (min {min(over):+.1f}, "
              f"max {max(over):+.1f}); target: at least +5")
    else:
        print(f"mean gain {np.mean(gains):+.1f} points (min {min(gains):+.1f}, max {max(gains):+.1f}); "
              f"target: at least +10")
    _plot(args.out / "learning_curves.png", curves, summaries)
    print("wrote", args.out / "learning_curves.png")
    return 0


def _plot(path: Path, curves, summaries) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(len(c[0]) for c in curves)
    x = curves[0][0][:n]
    fig, ax = plt.subplots(figsize=(7, 4))
    for idx, name, marker in ((1, "return", "o"), (2, "return rate", "s")):
        values = np.array([c[idx][:n] for c in curves])
        line, = ax.plot(x, values.mean(axis=0), marker + "-",
                        label=f"{name} of the rollouts, mean of {len(curves)} runs")
        ax.fill_between(x, values.min(axis=0), values.max(axis=0), color=line.get_color(), alpha=0.15)
    gating = all(s.get("gating") for s in summaries)
    before = np.mean([s["heldout_return_rate_before"] for s in summaries])
    after = np.mean([s["heldout_return_rate_after"] for s in summaries])
    ax.plot([x[-1]], [before], "v", markersize=11,
            label=f"held out, {'initial gating' if gating else 'imitation only'}: {before:.1%} (mean)")
    if gating:
        nearest = np.mean([s["heldout_return_rate_nearest"] for s in summaries])
        ax.plot([x[-1]], [nearest], "D", markersize=8, label=f"held out, nearest demonstration: {nearest:.1%} (mean)")
    ax.plot([x[-1]], [after], "^", markersize=11, label=f"held out, learned: {after:.1%} (mean)")
    ax.set_xlabel("rollouts")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    what = "episodic NAC on the strike library's gating" if gating else "PoWER on the strike primitive"
    ax.set_title(f"{what}: runs averaged (band: min to max)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
