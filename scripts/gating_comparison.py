"""The learned gating against each strike alone and the nearest demonstration, on the same held-out balls.

    python scripts/gating_comparison.py RUN [RUN ...] [--workers 2] [--json]

RUN is a `wam-tt learn --gating` directory. Its heldout.jsonl holds the held-out trials of the initial gating,
the learned one and the nearest demonstration; this script plays the same seeds once more with every strike of
the library alone (the library cut to that one demonstration) and prints, per run, the return rate of each, the
best single strike, and the paired counts: trials returned by the learned gating and not by the other, and the
other way round. Results go to RUN/comparison.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from wam_tt import evaluation, learning
from wam_tt.fileio import atomic_write


def compare(run: Path, workers: int) -> dict:
    _, cfg = evaluation.read_config_file(run / "config.toml")
    settings = json.loads((run / "learn.json").read_text())
    rows = [json.loads(line) for line in (run / "heldout.jsonl").read_text().splitlines() if line]
    by = {name: [r for r in rows if r["gating"] == name] for name in ("before", "after", "nearest")}
    seeds = [r["seed"] for r in by["after"]]
    singles = {}
    for path in cfg.strategy.library:
        alone = cfg.replace(strategy=dataclasses.replace(cfg.strategy, library=(), demonstration=path,
                                                          selection="nearest"))
        spec = evaluation.RunSpec(cfg=alone, scenario=settings["scenario"], seed=settings["seed"], trials=len(seeds))
        records = [r for batch in evaluation.LocalBackend(workers, inline=workers == 1).run(
            spec, [(i, s) for i, s in enumerate(seeds)]) for r in batch]
        singles[Path(path).stem] = sorted(records, key=lambda r: r["index"])
    rate = {name: sum(r["returned"] for r in recs) / len(recs) for name, recs in {**by, **singles}.items()}
    best = max(singles, key=lambda k: rate[k])
    out = {"run": str(run), "heldout": len(seeds), "return_rate": rate, "best_single": best,
           "learned_over_best_single_points": 100 * (rate["after"] - rate[best]),
           "learned_over_nearest_points": 100 * (rate["after"] - rate["nearest"]),
           "paired_vs_best_single": learning.paired(singles[best], by["after"]),
           "paired_vs_nearest": learning.paired(by["nearest"], by["after"])}
    atomic_write(run / "comparison.json", json.dumps(out, indent=2) + "\n")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    for run in args.runs:
        if not (run / "heldout.jsonl").exists() or not (run / "learn.json").exists():
            parser.exit(2, f"gating_comparison.py: '{run}' holds no finished learning run (heldout.jsonl)\n")
        if not json.loads((run / "learn.json").read_text()).get("gating"):
            parser.exit(2, f"gating_comparison.py: '{run}' is not a --gating learning run\n")
    for run in args.runs:
        row = compare(run, args.workers)
        if args.json:
            print(json.dumps(row))
            continue
        r = row["return_rate"]
        print(f"{run}: {row['heldout']} held-out trials")
        for name in sorted(r, key=lambda k: -r[k]):
            print(f"  {name:12s} {r[name]:6.1%}")
        a, b = row["paired_vs_best_single"]
        c, d = row["paired_vs_nearest"]
        print(f"  learned - best single ({row['best_single']}): {row['learned_over_best_single_points']:+.1f} points "
              f"({a} returned only by the learned gating, {b} only by {row['best_single']})")
        print(f"  learned - nearest: {row['learned_over_nearest_points']:+.1f} points ({c} only learned, {d} only "
              "nearest)")


if __name__ == "__main__":
    main()
