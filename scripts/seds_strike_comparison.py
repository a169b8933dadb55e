"""The SEDS hitting strike against the hitting DMP, on the same balls, undisturbed and under the world's
perturbations of the arm (a torque pulse on the shoulder, a 50 ms actuation stall).

    python scripts/seds_strike_comparison.py [--balls 100] [--serves 100] [--workers 2] [--json]
                                             [--generators dmp,seds] [--perturbations none,pulse,stall]
                                             [--out RECORDS.jsonl]
                                             [--summarize RECORDS.jsonl]
                                             [--figure docs/img/seds_strike_stall.png] [--figure-seed 1]

Every cell plays the same trials: launcher balls (the default configuration, seeds 0..balls-1) and real serves
(scenario replay on configs/real_table.toml, seeds 0..serves-1), with `strategy.generator` dmp or seds and
`perturbation.kind` none, pulse or stall (the perturbation section's defaults otherwise), seed by seed across
the cells. Prints the return rates side by side with their 95 % intervals and the paired counts (trials returned
by one generator and not by the other), over the seeds every cell of a distribution has played; `--json` prints
one object instead. `--out` appends every trial's record as it comes, and a run into a file that already holds some
plays only the trials missing from it (a run cut short goes on); `--summarize` prints the table of such a file
(of a run cut short, too). `--figure` draws one launcher ball struck by both generators
with and without the stall: joints 1 and 2, desired and measured, the stall's window and the hit.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from wam_tt import config as config_mod
from wam_tt import episode, evaluation, learning
from wam_tt.package_data import PACKAGE_DIR
from wam_tt.world.launcher import load_ball_states

GENERATORS = ("dmp", "seds")
PERTURBATIONS = ("none", "pulse", "stall")
DISTRIBUTIONS = {"launcher": ("launcher", None), "serves": ("replay", PACKAGE_DIR / "configs" / "real_table.toml")}


def cell_config(distribution: str, generator: str, perturbation: str) -> config_mod.Config:
    scenario, path = DISTRIBUTIONS[distribution]
    cfg = config_mod.load(path, [f"strategy.generator={generator}", f"perturbation.kind={perturbation}"])
    return episode.scenario_config(cfg, scenario)


_states: dict[str, tuple] = {}


def _trial(task: tuple[str, str, str, int]) -> dict:
    """One trial of one cell (in a worker: the configurations and the serves are built once per process, and
    the hitting systems are fitted once per process, on first use)."""
    distribution, generator, perturbation, seed = task
    cfg = cell_config(distribution, generator, perturbation)
    scenario = DISTRIBUTIONS[distribution][0]
    if scenario == "replay" and distribution not in _states:
        _states[distribution] = tuple(load_ball_states(episode.DEFAULT_BALL_STATES, cfg))
    record = evaluation.run_one(cfg, scenario, _states.get(distribution), seed, seed)
    return {"distribution": distribution, "generator": generator, "perturbation": perturbation, **record}


def run(balls: int, serves: int, workers: int, out: Path | None, generators: tuple[str, ...] = GENERATORS,
        perturbations: tuple[str, ...] = PERTURBATIONS) -> list[dict]:
    """Every cell's trials of these generators and perturbations, seed by seed across the cells (so that a run
    cut short leaves matched cells), each record appended to `out` as it comes."""
    from rich.progress import Progress

    tasks = [(d, g, p, seed) for seed in range(max(balls, serves)) for d, n in (("launcher", balls),
                                                                               ("serves", serves))
             if seed < n for g in generators for p in perturbations]
    if out is not None and out.is_file():   # a run cut short goes on where it stopped
        done = {(r["distribution"], r["generator"], r["perturbation"], r["seed"]) for r in _read(out)}
        tasks = [task for task in tasks if task not in done]
    records = []
    with contextlib.ExitStack() as stack:
        sink = stack.enter_context(open(out, "a")) if out is not None else None
        progress = stack.enter_context(Progress(transient=True, disable=not sys.stderr.isatty()))
        pool = stack.enter_context(multiprocessing.get_context("spawn").Pool(max(1, workers)))
        bar = progress.add_task("trials", total=len(tasks))
        for record in pool.imap_unordered(_trial, tasks):
            records.append(record)
            if sink is not None:
                sink.write(json.dumps(record, default=str) + "\n")
                sink.flush()
            progress.advance(bar)
    return records


def _read(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line]


def _stroke(records: list[dict]) -> dict:
    """What the strokes asked of the arm and how well it met the plan: the median peak desired joint
    acceleration [rad/s²], the mean share of control steps with a motor at its torque limit, and the median
    relative racket speed error at the hit (of the trials that hit)."""
    def median(key):
        values = [r[key] for r in records if r.get(key) is not None]
        return float(np.median(values)) if values else None

    saturation = [r["torque_saturation"] for r in records if r.get("torque_saturation") is not None]
    return {"peak_acceleration_median": median("peak_desired_joint_acceleration"),
            "saturation_mean": float(np.mean(saturation)) if saturation else None,
            "racket_speed_error_median": median("racket_speed_error")}


def summarize(records: list[dict]) -> dict:
    """Per distribution and perturbation: each generator's return rate over the seeds played in every cell of
    that distribution (a run cut short compares the same balls only; a perturbation left out of the run, or
    played by one generator only, is left out)."""
    out = {}
    for d in DISTRIBUTIONS:
        of_d = [r for r in records if r["distribution"] == d]
        played = [p for p in PERTURBATIONS
                  if all(any((r["generator"], r["perturbation"]) == (g, p) for r in of_d) for g in GENERATORS)]
        seeds = set.intersection(*[{r["seed"] for r in of_d if (r["generator"], r["perturbation"]) == (g, p)}
                                   for g in GENERATORS for p in played]) if played else set()
        for p in played:
            cells = {g: sorted((r for r in of_d if (r["generator"], r["perturbation"]) == (g, p)
                                and r["seed"] in seeds), key=lambda r: r["seed"]) for g in GENERATORS}
            if not cells["dmp"]:
                continue
            row = {}
            for g, recs in cells.items():
                k, n = sum(r["returned"] for r in recs), len(recs)
                lo, hi = evaluation.wilson_interval(k, n)
                fired = [r for r in recs if r.get("perturbation_s") is not None and r.get("hit_time_s") is not None]
                row[g] = {"trials": n, "returned": k, "return_rate": k / n, "interval": [lo, hi],
                          "hit_rate": sum(r["hit"] for r in recs) / n,
                          # how long before the racket met the ball the perturbation fired (median) [s]
                          "fired_before_hit_s": float(np.median([r["hit_time_s"] - r["perturbation_s"]
                                                                 for r in fired])) if fired else None,
                          **_stroke(recs)}
            only_seds, only_dmp = learning.paired(cells["dmp"], cells["seds"])
            row["seds_minus_dmp_points"] = 100 * (row["seds"]["return_rate"] - row["dmp"]["return_rate"])
            row["only_seds"], row["only_dmp"] = only_seds, only_dmp
            out[f"{d}/{p}"] = row
    return out


def figure(path: Path, seed: int) -> None:
    """Joints 1 and 2 of one launcher ball, both generators, undisturbed and stalled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for col, generator in enumerate(GENERATORS):
        window = None
        for perturbation, style in (("none", "-"), ("stall", "--")):
            cfg = cell_config("launcher", generator, perturbation)
            result, ep = episode.run_trial(cfg, "launcher", seed, keep_episode=True)
            if window is None:   # the last 0.45 s before the undisturbed hit, and 0.25 s after it
                hit = result.hit_time_s if result.hit_time_s is not None else ep.time[-1]
                window = (hit - 0.45, hit + 0.25)
            keep = (ep.time >= window[0]) & (ep.time <= window[1])
            for row, joint in enumerate((0, 1)):
                ax = axes[row, col]
                label = f"{perturbation}: {result.outcome}"
                ax.plot(ep.time[keep], ep.q[keep, joint], style, color="C0" if perturbation == "none" else "C3",
                        label=f"measured, {label}")
                ax.plot(ep.time[keep], ep.q_des[keep, joint], style, color="0.6", lw=0.8)
                if result.hit_time_s is not None:
                    ax.axvline(result.hit_time_s, ls=style, color="C0" if perturbation == "none" else "C3", lw=0.8)
                fired = result.extra.get("perturbation_s")
                if fired is not None:
                    ax.axvspan(fired, fired + cfg.perturbation.duration, color="C3", alpha=0.15)
        for row in (0, 1):
            axes[row, col].set_ylabel(f"J{row + 1} [rad]")
        axes[0, col].set_title(f"{generator}: joints 1 and 2 (grey: desired; vertical lines: hits)")
        axes[1, col].set_xlabel("time [s]")
        axes[0, col].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--balls", type=int, default=100, help="launcher balls (seeds 0..N-1)")
    parser.add_argument("--serves", type=int, default=100, help="real serves on the real table (seeds 0..N-1)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--generators", default=",".join(GENERATORS),
                        help="play only these generators' cells (comma-separated; the others' records can come "
                             "from another run into the same --out)")
    parser.add_argument("--perturbations", default=",".join(PERTURBATIONS),
                        help="play only these perturbations' cells (comma-separated)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--figure-seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="append every trial's record here (JSON lines)")
    parser.add_argument("--summarize", type=Path, default=None,
                        help="play nothing: the table of the records in this file (a run's --out)")
    args = parser.parse_args()
    for name in ("balls", "serves"):
        if getattr(args, name) < 0:
            parser.exit(2, f"seds_strike_comparison.py: --{name} must be >= 0, got {getattr(args, name)}\n")
    generators = tuple(g for g in args.generators.split(",") if g)
    if not generators or any(g not in GENERATORS for g in generators):
        parser.exit(2, f"seds_strike_comparison.py: --generators must name {' or '.join(GENERATORS)}, "
                       f"got '{args.generators}'\n")
    perturbations = tuple(p for p in args.perturbations.split(",") if p)
    if not perturbations or any(p not in PERTURBATIONS for p in perturbations):
        parser.exit(2, f"seds_strike_comparison.py: --perturbations must name {', '.join(PERTURBATIONS)}, "
                       f"got '{args.perturbations}'\n")
    if args.workers < 1:
        parser.exit(2, f"seds_strike_comparison.py: --workers must be >= 1, got {args.workers}\n")
    if args.summarize is not None:
        if not args.summarize.is_file():
            parser.exit(2, f"seds_strike_comparison.py: --summarize: '{args.summarize}' does not exist\n")
        records = _read(args.summarize)
    else:
        records = run(args.balls, args.serves, args.workers, args.out, generators, perturbations) if args.balls + args.serves else []
        if args.out is not None:   # the table of every trial in the file, those of an earlier run included
            records = _read(args.out)
    table = summarize(records)
    if args.figure is not None:
        figure(args.figure, args.figure_seed)
    if args.json:
        print(json.dumps(table))
        return
    print(f"{'balls / perturbation':22s} {'dmp':>22s} {'seds':>22s} {'seds-dmp':>9s} {'only seds/dmp':>14s}")
    for key, row in table.items():
        cells = [f"{row[g]['return_rate']:6.1%} [{row[g]['interval'][0]:.0%}, {row[g]['interval'][1]:.0%}]"
                 for g in GENERATORS]
        print(f"{key:22s} {cells[0]:>22s} {cells[1]:>22s} {row['seds_minus_dmp_points']:+8.1f} "
              f"{row['only_seds']:>6d}/{row['only_dmp']:<6d}")
    print(f"\n{'balls / perturbation':22s} {'peak accel. [rad/s2]':>22s} {'saturated steps':>22s} "
          f"{'racket speed error':>22s}   (median, mean, median; dmp / seds)")
    def pair(row, name, fmt):
        return " / ".join("-" if row[g][name] is None else format(row[g][name], fmt) for g in GENERATORS)

    for key, row in table.items():
        print(f"{key:22s} {pair(row, 'peak_acceleration_median', '.0f'):>22s} "
              f"{pair(row, 'saturation_mean', '.1%'):>22s} {pair(row, 'racket_speed_error_median', '.1%'):>22s}")


if __name__ == "__main__":
    main()
