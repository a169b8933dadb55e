"""What recording a trial costs: a recorded trial beside the same trial unrecorded.

    python scripts/bench_recording.py [--trials 20] [--scenario launcher] [--out DIR] [--json]

For each seed, interleaved so that the machine's drift hits all three alike: the trial unrecorded
(`run_trial`), the trial keeping its episode (`keep_episode=True`, what a recording needs), and
`record_episode` writing it to an `.rrd`. Medians over the seeds; the overhead of a recorded trial is
(kept trial + recording) / unrecorded trial - 1, and its target is under 20 %. One-off costs per process
(importing rerun, the first recording of a configuration, which builds the static scene and the blueprint)
are paid in a warm-up trial before timing, as a `wam-tt eval --rrd-first K` pays them once.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

# as `wam-tt` does (wam_tt.cli): one BLAS thread, set before numpy loads
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from wam_tt import recording
from wam_tt.config import load
from wam_tt.episode import run_trial

TARGET = 0.20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--scenario", default="launcher", choices=("launcher", "hanging"))
    parser.add_argument("--out", type=Path, default=None, help="where the .rrd files go (default: a temp dir)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cfg = load()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        result, episode = run_trial(cfg, args.scenario, 0, keep_episode=True)
        recording.record_episode(cfg, result, episode, out / "warmup.rrd")
        plain, kept, record, sizes = [], [], [], []
        for seed in range(1, args.trials + 1):
            t0 = time.perf_counter()
            run_trial(cfg, args.scenario, seed)
            t1 = time.perf_counter()
            result, episode = run_trial(cfg, args.scenario, seed, keep_episode=True)
            t2 = time.perf_counter()
            path = recording.record_episode(cfg, result, episode, out / f"seed{seed}.rrd")
            t3 = time.perf_counter()
            plain.append(t1 - t0)
            kept.append(t2 - t1)
            record.append(t3 - t2)
            sizes.append(path.stat().st_size)
    med = statistics.median
    figures = {
        "trials": args.trials, "scenario": args.scenario,
        "unrecorded_trial_ms": 1e3 * med(plain),
        "kept_episode_trial_ms": 1e3 * med(kept),
        "record_episode_ms": 1e3 * med(record),
        "record_episode_ms_min_max": [1e3 * min(record), 1e3 * max(record)],
        "file_mb": med(sizes) / 1e6,
        "overhead": (med(kept) + med(record)) / med(plain) - 1.0,
        "target_overhead": TARGET,
    }
    if args.json:
        print(json.dumps(figures))
        return
    print(f"{args.trials} {args.scenario} trials, medians:")
    print(f"  unrecorded trial       {figures['unrecorded_trial_ms']:7.1f} ms")
    print(f"  trial keeping episode  {figures['kept_episode_trial_ms']:7.1f} ms")
    lo, hi = figures["record_episode_ms_min_max"]
    print(f"  record_episode         {figures['record_episode_ms']:7.1f} ms  (min {lo:.1f}, max {hi:.1f}),"
          f" {figures['file_mb']:.2f} MB a file")
    print(f"  a recorded trial costs {figures['overhead']:+.1%} against an unrecorded one (target < +{TARGET:.0%})")


if __name__ == "__main__":
    main()
