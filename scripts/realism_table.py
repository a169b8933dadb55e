"""What the realistic world costs: every figure for the ideal world, the realistic one, and each error source alone.

    python scripts/realism_table.py [--out out/realism] [--workers 2] [--only ROW ...] [--quick]

Runs `wam-tt eval` for each row (each in its own directory under --out, so an interrupted table resumes where it
stopped) and prints one Markdown table: hit and return rates with their 95 % intervals, the median racket speed and
direction errors at the hit, and the median error of the hitting-point prediction the strike was aimed at (made at
least `strategy.min_time_to_hit` = 150 ms before the hit). The rows:

- launcher (500 trials), hanging ball (50) and the real serves (all 2,704, configs/serves.toml), each in the ideal
  world (configs/ideal.toml: the world is what the robot believes, pinhole lenses) and the realistic one (the
  default);
- one row per error source alone (launcher, 200 trials: the ideal world with only that source switched on; the
  first 200 launcher trials of the ideal row are the same balls, and their return rate is the reference, as the
  ideal row is the realistic row's: "vs ideal" is the difference in points on the same balls).

`--quick` runs a tenth of every row, to check the table end to end. The table goes to stdout and to
OUT/table.md; the summaries to OUT/table.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from wam_tt import evaluation
from wam_tt.config import REALISM_SOURCES, override
from wam_tt.package_data import CONFIGS_DIR

IDEAL = CONFIGS_DIR / "ideal.toml"
SERVES = CONFIGS_DIR / "serves.toml"
SERVE_TRIALS = 2704   # every serve of data/real_serves.json once (replay walks the states in order)
#: the realistic world's calibrated lens distortion (ideal.toml sets 0, pinhole lenses)
_REALISTIC_LENS = override("perception.distortion", 0.05)


@dataclass(frozen=True)
class Row:
    name: str
    scenario: str
    trials: int
    configs: tuple[Path, ...] = ()
    overrides: tuple[str, ...] = ()
    reference: str | None = None   # the row whose first `trials` trials are the same balls


def rows() -> list[Row]:
    table = [
        Row("launcher, ideal", "launcher", 500, (IDEAL,)),
        Row("launcher, realistic", "launcher", 500, reference="launcher, ideal"),
        Row("hanging, ideal", "hanging", 50, (IDEAL,)),
        Row("hanging, realistic", "hanging", 50),
        Row("real serves, ideal", "replay", SERVE_TRIALS, (SERVES, IDEAL)),
        Row("real serves, realistic", "replay", SERVE_TRIALS, (SERVES,), reference="real serves, ideal"),
    ]
    for source in REALISM_SOURCES:
        extra = (_REALISTIC_LENS,) if source == "distortion" else ()
        table.append(Row(f"only {source}", "launcher", 200, (IDEAL,),
                         (override("realism.profile", "realistic"), override("realism.sources", [source]), *extra),
                         reference="launcher, ideal"))
    return table


def directory(out: Path, row: Row) -> Path:
    return out / row.name.replace(", ", "_").replace(" ", "_")


def run(row: Row, out: Path, workers: int, trials: int) -> dict:
    spec = evaluation.make_spec(row.scenario, trials, 0, list(row.configs) or None, list(row.overrides))
    backend = evaluation.make_backend("local", workers, None, tasks=trials)
    result = evaluation.evaluate(spec, directory(out, row), backend, resume=True)
    if result.interrupted:
        raise KeyboardInterrupt
    return result.summary


def reference_rate(out: Path, row: Row, trials: int) -> float | None:
    """The return rate of the reference row over the same balls (its first `trials` trials)."""
    path = directory(out, next(r for r in rows() if r.name == row.reference)) / evaluation.TRIALS_FILE
    if not path.exists():
        return None
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    same = [r for r in records if r["index"] < trials]
    return sum(bool(r["returned"]) for r in same) / len(same) if len(same) == trials else None


def _pct(rate: dict) -> str:
    if rate["value"] is None:
        return "-"
    lo, hi = rate["ci95"]
    return f"{100 * rate['value']:.1f} ({100 * lo:.1f}-{100 * hi:.1f})"


def _median(summary: dict, key: str, scale: float, fmt: str) -> str:
    figure = summary["strike"].get(key)
    return "-" if figure is None else format(scale * figure["median"], fmt)


def markdown(results: list[tuple[Row, dict, float | None]]) -> str:
    lines = [("| world | trials | hit % (95 % CI) | returned % (95 % CI) | vs ideal [points] | racket speed error "
              "median % | racket direction error median ° | prediction error median cm |"),
             "|---|---|---|---|---|---|---|---|"]
    for row, s, ref in results:
        returns = s["return_rate"] if row.scenario != "hanging" else None
        delta = "-" if ref is None else f"{100 * (s['return_rate']['value'] - ref):+.1f}"
        lines.append(f"| {row.name} | {s['trials']} | {_pct(s['hit_rate'])} | "
                     f"{_pct(returns) if returns else '- (not returned)'} | {delta} | "
                     f"{_median(s, 'racket_speed_error', 100, '.1f')} | "
                     f"{_median(s, 'racket_angle_error_deg', 1, '.1f')} | "
                     f"{_median(s, 'prediction_error_m', 100, '.2f')} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/realism"))
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--only", action="append", default=[], metavar="ROW",
                        help="run only the rows whose name contains this (repeatable)")
    parser.add_argument("--quick", action="store_true", help="a tenth of every row")
    args = parser.parse_args()
    chosen = [r for r in rows() if not args.only or any(o in r.name for o in args.only)]
    if not chosen:
        sys.exit(f"realism_table: no row matches {args.only}")
    results = []
    try:
        for row in chosen:
            trials = max(1, row.trials // 10) if args.quick else row.trials
            print(f"{row.name}: {trials} trials ...", file=sys.stderr, flush=True)
            summary = run(row, args.out, args.workers, trials)
            ref = reference_rate(args.out, row, trials) if row.reference else None
            results.append((row, summary, ref))
    except evaluation.EvalError as exc:
        sys.exit(f"realism_table: {exc}")
    except KeyboardInterrupt:
        sys.exit("realism_table: interrupted; run it again to resume")
    text = markdown(results)
    print(text)
    (args.out / "table.md").write_text(text)
    (args.out / "table.json").write_text(json.dumps({row.name: s for row, s, _ in results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
