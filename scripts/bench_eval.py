"""Scaling of `wam-tt eval`'s process pool: trials per second with 1 and with 2 workers on the same N trials.

    python scripts/bench_eval.py [--trials 40] [--workers 1,2] [--scenario launcher] [--set key=value ...] [--json]

Each run goes through the local backend's pool (`LocalBackend(..., inline=False)`, so 1 worker is a pool of one,
not the in-process shortcut) and includes starting the pool and each worker's first trial (its scene and robot
model are built once per worker); the forkserver that imports wam_tt once for all pools is started by a short
warm-up before timing, as it is once per `wam-tt eval`. The runs must give identical trials (wall times aside):
the bench checks that too. Targets: 2 workers at least 1.9 times as fast as one on a 2-core machine, and 10,000
launcher trials in under 10 minutes with 2 workers (the figure printed is the time the measured rate implies).
`--workers 2 --trials 1000` measures that rate alone. On a machine whose cores other jobs share, two workers
measure the load as much as the pool: `--workers 1 --trials 1000` measures the rate of one core, and the time
10,000 trials would take on two such cores is printed with it (the 1-to-2 scaling the pool reaches on a quiet
machine is what it assumes).
"""

from __future__ import annotations

import argparse
import json
import os
import time

# as `wam-tt eval` does (wam_tt.cli, evaluation): one BLAS thread per process, set before numpy loads
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from _machine import describe

from wam_tt import evaluation

TARGET_SPEEDUP, TARGET_TRIALS, TARGET_MINUTES = 1.9, 10_000, 10.0


def timed_run(spec: evaluation.RunSpec, workers: int) -> tuple[float, list[dict]]:
    backend = evaluation.LocalBackend(workers, inline=False)
    items = spec.items(range(spec.trials))
    t0 = time.perf_counter()
    records = [rec for batch in backend.run(spec, items) for rec in batch]
    return time.perf_counter() - t0, sorted(records, key=lambda r: r["index"])


def _worker_counts(text: str) -> list[int]:
    try:
        counts = [int(w) for w in text.split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"--workers wants worker counts like 1,2; got {text!r}")
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--workers", type=_worker_counts, default=[1, 2], help="worker counts to time, e.g. 1,2")
    parser.add_argument("--scenario", default="launcher")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="config override key=value")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args()

    spec = evaluation.make_spec(args.scenario, args.trials, args.seed, overrides=args.overrides)
    warm = evaluation.make_spec(args.scenario, 2, args.seed + 1, overrides=args.overrides)
    timed_run(warm, 2)  # starts the forkserver (imports MuJoCo, Pinocchio, wam_tt) outside the timings

    runs = {w: timed_run(spec, w) for w in args.workers}
    stripped = [[{k: v for k, v in r.items() if k != "wall_s"} for r in recs] for _, recs in runs.values()]
    same = all(s == stripped[0] for s in stripped)
    result = {"scenario": args.scenario, "trials": args.trials, "identical": same, "runs": {
        # mean time of one trial inside each run: if it grows with more workers, the cores (not the pool) limit
        str(w): {"seconds": t, "trials_per_s": args.trials / t,
                 "trial_s": sum(r["wall_s"] for r in recs) / len(recs)} for w, (t, recs) in runs.items()}}
    if 1 in runs and len(runs) > 1:
        result["speedup"] = runs[1][0] / runs[max(runs)][0]
    if 2 in runs:
        result["minutes_for_10000"] = TARGET_TRIALS / (args.trials / runs[2][0]) / 60
    if 1 in runs:
        # the rate of one worker on one core, as if each of 2 cores ran one
        result["minutes_for_10000_at_the_1_worker_rate_on_2_cores"] = TARGET_TRIALS / (2 * args.trials / runs[1][0]) / 60
    if args.json:
        print(json.dumps(result))
        return
    print(describe())
    print(f"{args.trials} trials of '{args.scenario}'")
    print(f"{'workers':>8} {'seconds':>9} {'trials/s':>9} {'ms/trial':>9}")
    for w, (t, recs) in runs.items():
        print(f"{w:>8} {t:>9.2f} {args.trials / t:>9.2f} {result['runs'][str(w)]['trial_s'] * 1e3:>9.0f}")
    if "speedup" in result:
        print(f"speed-up {result['speedup']:.2f}x with {max(runs)} workers (target >= {TARGET_SPEEDUP}x)")
    if "minutes_for_10000" in result:
        print(f"{TARGET_TRIALS:,} trials at the 2-worker rate: {result['minutes_for_10000']:.1f} min "
              f"(target < {TARGET_MINUTES:.0f} min)")
    if 1 in runs:
        print(f"{TARGET_TRIALS:,} trials on 2 cores at the 1-worker rate per core: "
              f"{result['minutes_for_10000_at_the_1_worker_rate_on_2_cores']:.1f} min (target < {TARGET_MINUTES:.0f} min)")
    if len(runs) > 1:
        print(f"identical trials: {same}")


if __name__ == "__main__":
    main()
