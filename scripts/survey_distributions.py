"""Where the robot fails: ball distributions, and what their lost balls have in common.

    python scripts/survey_distributions.py [--trials 200] [--workers 2] [--only NAME ...] [--json]

For each named distribution (below: launcher boxes, the default first; the fast topspin balls of
configs/fast_topspin.toml; the real serves on both tables; the real-play rally balls) it runs N seeded trials of the
robot of default.toml (or of `--config FILE`, a robot setup under every distribution), as `wam-tt eval` does, and
sorts every trial into one class:

- returned;
- let: the incoming ball touched the net first (`net_before_hit`);
- long: left alone it would not have bounced on the robot's half (`long_ball`): the sender's fault;
- no plan: a playable ball that never got a hitting plan (out of reach, or no feasible stroke);
- bad prediction: struck at a plan whose ball was more than 3 cm from the true ball at the hit (or planned with
  no error known: not blamed on the stroke);
- execution: struck at a plan within 3 cm and still missed, or hit but not returned.

A stroke (shape weights, strike duration, landing target: what `wam-tt learn` changes) can act only on the last
class; the others bound what learning it can gain. docs/learning.md reports this survey.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import NamedTuple

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from wam_tt import evaluation
from wam_tt.package_data import CONFIGS_DIR

CONFIGS = CONFIGS_DIR

class Distribution(NamedTuple):
    what: str
    overrides: list[str]              # on top of the configuration file
    config_file: str | None = None    # of configs/; None: default.toml
    scenario: str = "launcher"


#: velocities [m/s], spins [rad/s] (+x spin on a ball flying -y is topspin)
DISTRIBUTIONS: dict[str, Distribution] = {
    "default": Distribution("the MPI-like ball gun of default.toml", []),
    "wide": Distribution("vx ±0.9: balls to both sides", ["launcher.velocity_min=[-0.9,-5.4,3.2]",
                                                          "launcher.velocity_max=[0.9,-5.0,3.5]"]),
    "topspin": Distribution("topspin 40-80", ["launcher.spin_min=[40,-10,-10]", "launcher.spin_max=[80,10,10]"]),
    "sidespin": Distribution("side spin ±50", ["launcher.spin_min=[10,-10,-50]", "launcher.spin_max=[40,10,50]"]),
    "rally": Distribution("6.0-6.5 m/s with topspin 30-60 (the real rally balls' median spin is 54)",
                          ["launcher.velocity_min=[-0.3,-6.5,2.4]", "launcher.velocity_max=[0.3,-6.0,2.9]",
                           "launcher.spin_min=[30,-10,-10]", "launcher.spin_max=[60,10,10]"]),
    "fast": Distribution("8.2-8.6 m/s, flat", ["launcher.velocity_min=[-0.3,-8.6,1.6]",
                                               "launcher.velocity_max=[0.3,-8.2,1.9]"]),
    "fast-high": Distribution("8.3-8.9 m/s, higher: many fly long", ["launcher.velocity_min=[-0.3,-8.9,2.0]",
                                                                     "launcher.velocity_max=[0.3,-8.3,2.4]"]),
    "high": Distribution("4.6-5.0 m/s, lobbed (vz 3.9-4.3)", ["launcher.velocity_min=[-0.3,-5.0,3.9]",
                                                              "launcher.velocity_max=[0.3,-4.6,4.3]"]),
    "short": Distribution("3.8-4.2 m/s: bounce mid-table and drop before the hitting plane",
                          ["launcher.velocity_min=[-0.3,-4.2,3.0]", "launcher.velocity_max=[0.3,-3.8,3.4]"]),
    "fast-topspin": Distribution("13.0-13.5 m/s, topspin 90-110: configs/fast_topspin.toml", [],
                                 "fast_topspin.toml"),
    "serves": Distribution("the real serves on their table, configs/real_table.toml (e_n 0.955-0.985)", [],
                           "real_table.toml", "replay"),
    "serves-ittf": Distribution("the real serves on the ITTF table of default.toml (e_n 0.875-0.913)", [], None,
                                "replay"),
    "real-balls": Distribution("rally balls like real play, configs/real_balls.toml", [], "real_balls.toml"),
}

CLASSES = ("returned", "let", "long", "no plan", "bad prediction", "execution")


def classify(record: dict) -> str:
    if record["returned"]:
        return "returned"
    if record["net_before_hit"]:
        return "let"
    if record["long_ball"]:
        return "long"
    if record["plans"] == 0:
        return "no plan"
    error = record["prediction_error_m"]
    if error is None or error > 0.03:
        return "bad prediction"
    return "execution"


def survey(name: str, trials: int, workers: int, robot: Path | None = None) -> dict:
    d = DISTRIBUTIONS[name]
    files = [f for f in (robot, CONFIGS / d.config_file if d.config_file else None) if f is not None]
    spec = evaluation.make_spec(d.scenario, trials, 0, config_file=files or None,
                                overrides=d.overrides)
    records = [r for batch in evaluation.LocalBackend(workers, inline=False).run(spec, spec.items(range(trials)))
               for r in batch]
    counts = dict.fromkeys(CLASSES, 0)
    for r in records:
        counts[classify(r)] += 1
    s = evaluation.summarize(records)
    return {"name": name, "trials": trials, "return_rate": s["return_rate"]["value"], "playable": s["playable"],
            "return_rate_of_playable": s["return_rate_of_playable"]["value"], "classes": counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--only", nargs="+", choices=list(DISTRIBUTIONS), help="survey only these")
    parser.add_argument("--json", action="store_true", help="one JSON line per distribution")
    parser.add_argument("--config", type=Path, default=None,
                        help="a robot setup to survey instead of default.toml's (e.g. configs/mpi_plane.toml)")
    args = parser.parse_args()
    if args.trials < 1:
        parser.error(f"--trials must be at least 1, got {args.trials}")
    if not args.json:
        print(f"{'distribution':12s} {'returned':>9s} {'playable':>9s} {'of those':>9s}  "
              + "  ".join(f"{c:>14s}" for c in CLASSES[1:]))
    for name in args.only or DISTRIBUTIONS:
        row = survey(name, args.trials, args.workers, args.config)
        if args.json:
            print(json.dumps(row))
            continue
        rate = row["return_rate_of_playable"]
        print(f"{name:12s} {row['return_rate']:9.1%} {row['playable']:9d} "
              f"{'-' if rate is None else f'{rate:.1%}':>9s}  "
              + "  ".join(f"{row['classes'][c]:14d}" for c in CLASSES[1:]) + f"   {DISTRIBUTIONS[name].what}")


if __name__ == "__main__":
    main()
