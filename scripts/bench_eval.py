"""Scaling of `wam-tt eval`'s process pool: trials per second with 1 and with 2 workers on the same N trials.

    python scripts/bench_eval.py [--trials 40] [--scenario launcher] [--set key=value ...] [--json]

Both runs go through the local backend's pool (`LocalBackend(..., inline=False)`, so 1 worker is a pool of one,
not the in-process shortcut) and include starting the pool and each worker's first trial; the forkserver that
imports wam_tt once for all pools is started by a short warm-up before timing, as it is once per `wam-tt eval`.
The two runs must give identical trials (wall times aside): the bench checks that too. Target: 2 workers at
least 1.8 times as fast as one on a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import time

# as `wam-tt eval` does (wam_tt.cli, evaluation): one BLAS thread per process, set before numpy loads
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from wam_tt import evaluation


def timed_run(spec: evaluation.RunSpec, workers: int) -> tuple[float, list[dict]]:
    backend = evaluation.LocalBackend(workers, inline=False)
    items = spec.items(range(spec.trials))
    t0 = time.perf_counter()
    records = [rec for batch in backend.run(spec, items) for rec in batch]
    return time.perf_counter() - t0, sorted(records, key=lambda r: r["index"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--scenario", default="launcher")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="config override key=value")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args()

    spec = evaluation.make_spec(args.scenario, args.trials, args.seed, overrides=args.overrides)
    warm = evaluation.make_spec(args.scenario, 2, args.seed + 1, overrides=args.overrides)
    timed_run(warm, 2)  # starts the forkserver (imports MuJoCo, Pinocchio, wam_tt) outside the timings

    t1, rec1 = timed_run(spec, 1)
    t2, rec2 = timed_run(spec, 2)
    same = [{k: v for k, v in r.items() if k != "wall_s"} for r in rec1] == \
           [{k: v for k, v in r.items() if k != "wall_s"} for r in rec2]
    # mean time of one trial inside each run: if it grows with 2 workers, the cores (not the pool) are the limit
    result = {"scenario": args.scenario, "trials": args.trials,
              "trial_s_1": sum(r["wall_s"] for r in rec1) / len(rec1),
              "trial_s_2": sum(r["wall_s"] for r in rec2) / len(rec2),
              "workers_1_trials_per_s": args.trials / t1, "workers_2_trials_per_s": args.trials / t2,
              "speedup": t1 / t2, "identical": same}
    if args.json:
        print(json.dumps(result))
        return
    print(f"{args.trials} trials of '{args.scenario}'")
    print(f"{'workers':>8} {'seconds':>9} {'trials/s':>9} {'ms/trial':>9}")
    print(f"{1:>8} {t1:>9.2f} {args.trials / t1:>9.2f} {result['trial_s_1'] * 1e3:>9.0f}")
    print(f"{2:>8} {t2:>9.2f} {args.trials / t2:>9.2f} {result['trial_s_2'] * 1e3:>9.0f}")
    print(f"speed-up {t1 / t2:.2f}x (target >= 1.8x); identical trials: {same}")


if __name__ == "__main__":
    main()
