"""Why the balls of an eval run that got no plan got none, from the world's truth: out of the arm's reach, or
a rule of where a ball may be hit, or a limit of the stroke.

    python scripts/rally_reach.py RUN_DIR [--workers 2] [--json]

RUN_DIR is a `wam-tt eval --out` directory (its config.toml and trials.jsonl). Every trial in it that made no
plan is played again (the same seed, the same world), and the ball's true path after its bounce on the robot's
half is put, at each candidate plane of the hitting region (`strategy.hitting_region`, every
`strategy.hitting_step`), to the brain of that trial's configuration as it waits at its rest posture
(`Brain.why_not`: the legality rule over the table, the planner's checks of shot, racket speed, reach and joint
speed, the supervisor's and the hitting cost's). A ball is reachable if one candidate would be planned; else its
reason is the one of the candidate that got furthest through the checks. Prints the balls per reason and the
ceiling of the run: its return rate if every reachable ball were returned too (the balls that got a plan
counted as returned). The truth is read here, in a diagnosis; the brain never sees it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from wam_tt import belief, episode, evaluation
from wam_tt.config import Config
from wam_tt.strategy.brain import Brain
from wam_tt.strategy.hitting import WHY_NOT
from wam_tt.world import truth as world_truth
from wam_tt.world.launcher import load_ball_states

#: a candidate's reasons, from the one that stops it earliest to the one that stops it latest
REASONS = ("no crossing", "second bounce", "low over the table", *WHY_NOT, "cannot strike", "swing limits")
#: a table bounce: the ball's centre this close to its contact height, moving down before and up after [m]
BOUNCE_BAND = 0.01
#: two bounces at least this many samples apart (the samples around one bounce all look like one)
BOUNCE_GAP = 20


def table_bounces(times: np.ndarray, ball: np.ndarray, cfg: Config) -> list[int]:
    """The samples of the ball's true path where it bounces on the table on the robot's half (y < 0)."""
    contact = cfg.table.height + cfg.ball.radius
    vz = np.diff(ball[:, 2])
    on_table = (np.abs(ball[:, 0]) <= cfg.table.width / 2) & (ball[:, 1] < 0) & \
        (ball[:, 1] >= -cfg.table.length / 2) & (ball[:, 2] < contact + BOUNCE_BAND)
    found: list[int] = []
    for i in np.flatnonzero(on_table[1:-1]) + 1:
        if vz[i - 1] < 0 <= vz[i] and (not found or i - found[-1] > BOUNCE_GAP):
            found.append(int(i))
    return found


def diagnose(cfg: Config, scenario: str, seed: int, states: list | None) -> dict:
    """One trial's ball: the reason at each candidate plane and the ball's overall reason ("" if reachable)."""
    _, ep = episode.run_trial(cfg, scenario, seed, states, keep_episode=True)
    t, ball = ep.time, ep.ball_pos
    cfg = episode.scenario_config(cfg, scenario)
    brain = Brain(belief.of(cfg), episode.strike_library(cfg), belief.task_of(cfg, scenario))
    trial_truth = world_truth.draw(cfg, seed)
    spin = episode.initial_ball(cfg, scenario, seed, states, trial_truth.world_config(cfg)).spin
    bounces = table_bounces(t, ball, cfg)
    lead = cfg.strategy.strike_time + cfg.strategy.swing_back_time
    planes = {}
    for plane_y in brain.hit_cost.candidates():
        key = round(float(plane_y), 3)
        if not bounces:
            planes[key] = "no crossing"
            continue
        first = bounces[0]
        after = np.flatnonzero((ball[first:-1, 1] > plane_y) & (ball[first + 1:, 1] <= plane_y))
        if not len(after):
            planes[key] = "no crossing"
            continue
        i = first + int(after[0])
        if any(first < b <= i for b in bounces[1:]):
            planes[key] = "second bounce"
            continue
        # the crossing between samples i and i + 1, the velocity of that interval
        u = (ball[i, 1] - plane_y) / (ball[i, 1] - ball[i + 1, 1])
        pos = ball[i] + u * (ball[i + 1] - ball[i])
        vel = (ball[i + 1] - ball[i]) / (t[i + 1] - t[i])
        hit_time = float(t[i] + u * (t[i + 1] - t[i]))
        planes[key] = brain.why_not(hit_time - lead, hit_time, pos, vel, spin, float(ball[first, 1]), brain.rest) \
            or ""
    reasons = list(planes.values())
    overall = "" if "" in reasons else max(reasons, key=REASONS.index)
    return {"seed": seed, "reason": overall, "planes": planes,
            "bounce": None if not bounces else [round(float(v), 3) for v in ball[bounces[0]]]}


_job: tuple | None = None


def _init(cfg: Config, scenario: str, states: list | None) -> None:
    global _job
    _job = (cfg, scenario, states)


def _one(seed: int) -> dict:
    cfg, scenario, states = _job
    return diagnose(cfg, scenario, seed, states)


def run(run_dir: Path, workers: int) -> dict:
    header, cfg = evaluation.read_config_file(run_dir / "config.toml")
    scenario = header["scenario"]
    records = [json.loads(line) for line in (run_dir / "trials.jsonl").read_text().splitlines() if line.strip()]
    seeds = [r["seed"] for r in records if not r.get("plans")]
    states = list(load_ball_states(episode.DEFAULT_BALL_STATES, episode.scenario_config(cfg, scenario))) \
        if scenario == "replay" else None
    from rich.progress import Progress

    out = []
    with Progress(transient=True) as progress, \
            multiprocessing.get_context("fork").Pool(workers, _init, (cfg, scenario, states)) as pool:
        task = progress.add_task("no-plan balls", total=len(seeds))
        for diagnosis in pool.imap_unordered(_one, seeds):
            out.append(diagnosis)
            progress.advance(task)
    counts = {reason: sum(d["reason"] == reason for d in out) for reason in ("", *REASONS)}
    planned = sum(1 for r in records if r.get("plans"))
    returned = sum(1 for r in records if r["returned"])
    return {"run": str(run_dir), "trials": len(records), "returned": returned, "planned": planned,
            "no_plan": len(seeds), "reachable_no_plan": counts.pop(""),
            "reasons": {k: v for k, v in counts.items() if v},
            "ceiling": (planned + sum(d["reason"] == "" for d in out)) / max(len(records), 1),
            "balls": sorted(out, key=lambda d: d["seed"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = parser.parse_args()
    for name in ("config.toml", "trials.jsonl"):
        if not (args.run_dir / name).is_file():
            print(f"error: {args.run_dir} has no {name} (give a `wam-tt eval --out` directory)", file=sys.stderr)
            sys.exit(2)
    if args.workers < 1:
        print(f"error: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        sys.exit(2)
    try:
        summary = run(args.run_dir, args.workers)
    except evaluation.EvalError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    if args.json:
        print(json.dumps(summary))
        return
    n = summary["trials"]
    print(f"{summary['run']}: {n} trials, {summary['returned']} returned ({100 * summary['returned'] / n:.1f} %), "
          f"{summary['no_plan']} with no plan")
    print(f"  reachable on their true flight: {summary['reachable_no_plan']}")
    for reason, count in summary["reasons"].items():
        print(f"  {reason:>20}: {count}")
    print(f"  ceiling (every planned and every reachable ball returned): {100 * summary['ceiling']:.1f} %")


if __name__ == "__main__":
    main()
