"""Ball-Paddling robustness: the imitated rhythm with its start-up over N seeds, with its amplitude and its
frequency each changed by +-10 %, and without the start-up; prints one row per case.

A seed varies the world as the realistic profile does (the ball, table and racket physics of the trial, the arm of
an installation of its own, where the ball rests at the start), so every row is over the same N worlds.

    python scripts/paddle_robustness.py [--seeds 20] [--duration 60] [--workers 2] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wam_tt import config as config_mod

CASES = (
    ("imitated rhythm with start-up", []),
    ("amplitude +10 %", ["paddle.amplitude_scale=1.1"]),
    ("amplitude -10 %", ["paddle.amplitude_scale=0.9"]),
    ("frequency +10 %", ["paddle.frequency_scale=1.1"]),
    ("frequency -10 %", ["paddle.frequency_scale=0.9"]),
    ("rhythm alone (no start-up)", ["paddle.startup=false"]),
)


def one_trial(job: tuple[list[str], int]) -> dict:
    from wam_tt.tasks import paddle

    overrides, seed = job
    result, _ = paddle.run_trial(config_mod.load(overrides=overrides), seed)
    return result.to_json()


def row(name: str, records: list[dict]) -> str:
    kept = sum(r["outcome"] == "kept" for r in records)
    apex = [r["apex_mean_m"] for r in records if r["apex_mean_m"] is not None]
    spread = [r["apex_std_m"] for r in records if r["apex_std_m"] is not None]
    reasons = sorted({r["drop_reason"] for r in records if r["drop_reason"]})
    apex_text = f"{100 * np.mean(apex):6.1f} {100 * np.mean(spread):5.2f}" if apex else f"{'-':>6} {'-':>5}"
    return (f"{name:30s} {kept:3d}/{len(records):<3d} {np.mean([r['kept_s'] for r in records]):7.1f} "
            f"{np.mean([r['bounces'] for r in records]):8.1f} {apex_text} "
            f"{100 * np.mean([r['max_stretch_m'] for r in records]):7.1f}  {', '.join(reasons) or '-'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="trial seeds 0 .. N-1")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time of a trial [s]")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--json", type=Path, default=None, help="also write every trial record here")
    args = parser.parse_args()
    if args.seeds < 1 or args.workers < 1:
        parser.exit(2, f"{parser.prog}: error: --seeds and --workers must be at least 1\n")
    base = [f"paddle.duration={args.duration!r}"]
    try:
        for _, overrides in CASES:
            config_mod.load(overrides=base + overrides)
    except config_mod.ConfigError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    jobs = [(base + overrides, seed) for _, overrides in CASES for seed in range(args.seeds)]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        records = pool.map(one_trial, jobs, chunksize=1)
    print(f"Ball-Paddling over seeds 0-{args.seeds - 1}, {args.duration:g} s each")
    print(f"{'case':30s} {'kept':>7s} {'kept_s':>7s} {'bounces':>8s} {'apex cm':>6s} {'+-':>5s} "
          f"{'stretch':>7s}  dropped because")
    by_case = {}
    for i, (name, _) in enumerate(CASES):
        by_case[name] = records[i * args.seeds:(i + 1) * args.seeds]
        print(row(name, by_case[name]))
    print("apex: mean height of the ball centre above the paddle posture's racket centre after the start-up, and "
          "its spread within a trial (std), averaged over the seeds; stretch: the longest the string got past "
          "its rest length, averaged over the seeds")
    if args.json is not None:
        args.json.write_text(json.dumps(by_case, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
