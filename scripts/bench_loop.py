"""Cost of the closed loop per simulated second, beside bare mj_step of the same scene, and where the time goes.

    python scripts/bench_loop.py [--trials 10] [--duration 3.0] [--profile realistic|ideal] [--kernels compiled|python]
                                 [--json]

The world is the default, realistic one (its truth drawn per trial: docs/realism.md), or with `--profile ideal`
the world of configs/ideal.toml, the robot's belief. The numerical kernels (wam_tt.compiled) run compiled, as in
a batch of trials (numba installed), or with `--kernels python` as in a process's first trials.

1. Whole trials of the launcher scenario (`trial.duration` simulated seconds each, no early stop: the judge's
   verdict is ignored so every trial runs its full length): wall time per simulated second and the real-time
   factor (target: a 3 s launcher trial at >= 10x real time).
2. After each trial, as many physics steps of the same scene (the trial's ball) with nothing but `mj_step`. The
   ratio of 1 to 2 is the figure (target: the loop within 4x bare physics, goal 3x), the median over the pairs,
   from the process's CPU time (what the loop itself costs, whatever else runs on a shared machine) and from wall
   time (the same on a quiet machine).
3. One more pass with timers wrapped around each part: the world's (physics, cameras, judge), the brain's inside
   its tick (perception, plane prediction, racket check, planner, hitting-point cost, strike gating, supervisor
   and primitive, control) and what is left of the tick (the hitting-point choice's rules, the stages, the
   logs), the trial's setup (world, brain, strike library, the drawn truth), and what is left of the trial: the
   loop itself (encoders, motor commands, ground truth, the frames in flight). The share of each; the wrappers
   cost a little themselves, pass 1 is the figure.
"""

from __future__ import annotations

import argparse
import json
import os
import time

# as the `wam-tt` command does: one BLAS thread (tiny matrices), set before numpy loads
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
from collections import defaultdict
from contextlib import contextmanager

import mujoco
import numpy as np
from _machine import describe

from wam_tt import compiled, episode
from wam_tt.config import PROFILES, load
from wam_tt.package_data import CONFIGS_DIR
from wam_tt.perception import Tracker
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.strategy.brain import Brain
from wam_tt.strategy.hitting import HittingPlanner
from wam_tt.strategy.hitting_point import HitCost, StrikeSelector
from wam_tt.strategy.supervisor import Supervisor
from wam_tt.world import truth as world_truth
from wam_tt.world.cameras import CameraRig
from wam_tt.world.judge import Judge
from wam_tt.world.sim import World

# Each part: the (owner, function) pairs timed for it. No part calls another's functions, so their times add up.
WORLD_PARTS = {
    # the trial loop calls mj_step itself (one Python call per physics step, not World.step's two)
    "physics": [(mujoco, "mj_step")],
    "cameras": [(CameraRig, "capture")],
    "judge": [(Judge, "observe")],
}
#: the parts the brain's tick calls (Brain.tick's own time less theirs is "the rest of its tick")
BRAIN_PARTS = {
    "perception: triangulate + filter": [(Tracker, "process")],
    "perception: plane prediction": [(Tracker, "predict_crossing")],
    "perception: racket check": [(Tracker, "racket_contact")],
    "planner (incl. IK)": [(HittingPlanner, "plan")],
    "hitting-point cost": [(HitCost, "__call__")],
    "strike gating": [(StrikeSelector, "weights")],
    "supervisor + primitive": [(Supervisor, "desired")],
    "control (inverse dynamics)": [(InverseDynamicsController, "torque")],
}
SETUP = "trial setup (world, brain, library, truth)"
SETUP_PARTS = {SETUP: [(World, "__init__"), (Brain, "__init__"), (episode, "strike_library"), (world_truth, "draw")]}
TICK = (Brain, "tick")
BRAIN_REST = "brain: rest of its tick (choice rules, stages)"
LOOP_REST = "the loop itself (encoders, ground truth, frames)"


@contextmanager
def full_length():
    """Trials run their whole duration (the judge never declares the outcome decided)."""
    original = Judge.decided
    Judge.decided = property(lambda self: False)
    try:
        yield
    finally:
        Judge.decided = original


@contextmanager
def timed_parts(totals: dict):
    """Every function of every part, and the brain's tick (under the key TICK), wrapped in a timer that adds its
    wall time to `totals[part]`."""
    originals = {}
    parts = {**WORLD_PARTS, **BRAIN_PARTS, **SETUP_PARTS, TICK: [TICK]}
    for name, functions in parts.items():
        for owner, attribute in functions:
            fn = getattr(owner, attribute)
            originals[(owner, attribute)] = fn

            def wrapper(*args, _fn=fn, _name=name, **kwargs):
                t0 = time.perf_counter()
                try:
                    return _fn(*args, **kwargs)
                finally:
                    totals[_name] += time.perf_counter() - t0

            setattr(owner, attribute, wrapper)
    try:
        yield
    finally:
        for (owner, attribute), fn in originals.items():
            setattr(owner, attribute, fn)


def where_the_time_goes(totals: dict, wall: float) -> list[tuple[str, float]]:
    """(part, seconds) of the timed pass, largest first: the timed parts, the rest of the brain's tick and the
    rest of the trial (`wall` less everything timed)."""
    brain = {name: totals[name] for name in BRAIN_PARTS}
    rows = {**{name: totals[name] for name in WORLD_PARTS}, **brain, SETUP: totals[SETUP],
            BRAIN_REST: totals[TICK] - sum(brain.values())}
    rows[LOOP_REST] = wall - totals[TICK] - sum(totals[name] for name in (*WORLD_PARTS, SETUP))
    return sorted(rows.items(), key=lambda kv: -kv[1])


def run_trials(cfg, n: int) -> tuple[float, float]:
    wall = sim = 0.0
    for seed in range(n):
        t0 = time.perf_counter()
        result, _ = episode.run_trial(cfg, "launcher", seed)
        wall += time.perf_counter() - t0
        sim += result.sim_s
    return wall, sim


def bare_steps(cfg, seconds: float, seed: int) -> tuple[float, float]:
    """(wall, CPU) seconds of `seconds` of simulated time of the same scene, with nothing but mj_step: the world
    of trial `seed`, its drawn truth included (the realistic arm's friction constraints cost MuJoCo time too)."""
    world = World(cfg, truth=world_truth.draw(cfg, seed))
    world.reset(episode.initial_ball(cfg, "launcher", seed, None), np.array(cfg.robot.rest_posture))
    m, d = world.model, world.data
    n = round(seconds / m.opt.timestep)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0, time.process_time() - c0


def paired_trials(cfg, n: int) -> list[dict]:
    """Each trial, then bare mj_step for as long a simulated time: one pair per seed, so that a change of load
    on a shared machine moves both sides of a pair alike. Wall and process CPU time of each side."""
    pairs = []
    for seed in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        result, _ = episode.run_trial(cfg, "launcher", seed)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        bare_wall, bare_cpu = bare_steps(cfg, result.sim_s, seed)
        pairs.append({"sim": result.sim_s, "wall": wall, "cpu": cpu, "bare_wall": bare_wall, "bare_cpu": bare_cpu})
    return pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--profile", choices=PROFILES, default="realistic",
                        help="the world: realistic (the default) or ideal (configs/ideal.toml)")
    parser.add_argument("--kernels", choices=("compiled", "python"), default="compiled",
                        help="the numerical kernels compiled (a batch's trials) or as Python (a process's first)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.kernels == "python":
        episode.COMPILE_FROM_TRIAL = None   # not from the 20th trial either
    kernels = "compiled" if args.kernels == "compiled" and compiled.enable() else "python"
    cfg = load(CONFIGS_DIR / "ideal.toml" if args.profile == "ideal" else None, [f"trial.duration={args.duration}"])
    episode.run_trial(cfg, "launcher", 0)   # warm up: scene compilation, caches
    with full_length():
        pairs = paired_trials(cfg, args.trials)
        totals: dict = defaultdict(float)
        with timed_parts(totals):
            wall_timed, sim_timed = run_trials(cfg, args.trials)
    sim = sum(p["sim"] for p in pairs)
    total = {k: sum(p[k] for p in pairs) for k in ("wall", "cpu", "bare_wall", "bare_cpu")}
    ratio = {clock: sorted(p[clock] / p["bare_" + clock] for p in pairs) for clock in ("cpu", "wall")}
    median = {clock: float(np.median(r)) for clock, r in ratio.items()}
    print(describe())
    print(f"closed loop, launcher, {args.profile} world, {args.trials} trials of {args.duration:.1f} s (run to the "
          f"end), each paired with bare mj_step of the same scene for as long; kernels {kernels}")
    print(f"  {'':34s} {'CPU':>10s} {'wall':>10s}")
    print(f"  {'closed loop, ms per simulated s':34s} {total['cpu'] / sim * 1e3:10.1f} {total['wall'] / sim * 1e3:10.1f}")
    print(f"  {'bare mj_step, ms per simulated s':34s} {total['bare_cpu'] / sim * 1e3:10.1f} "
          f"{total['bare_wall'] / sim * 1e3:10.1f}")
    print(f"  {'real-time factor (target >= 10x)':34s} {sim / total['cpu']:9.1f}x {sim / total['wall']:9.1f}x")
    print(f"  the loop costs {median['cpu']:.2f}x bare physics (median of the pairs, process CPU time; "
          f"{ratio['cpu'][0]:.2f}-{ratio['cpu'][-1]:.2f}; wall {median['wall']:.2f}x)   (target <= 4x, goal 3x)")
    print("where the time goes (timed pass, wall; shares of its wall time):")
    rows = where_the_time_goes(totals, wall_timed)
    for name, seconds in rows:
        print(f"  {name:48s} {seconds / sim_timed * 1e3:7.1f} ms/s  {100 * seconds / wall_timed:5.1f} %")
    if args.json:
        print(json.dumps({"kernels": kernels, "cpu_ms_per_sim_s": total["cpu"] / sim * 1e3, "ms_per_sim_s": total["wall"] / sim * 1e3,
                          "bare_cpu_ms_per_sim_s": total["bare_cpu"] / sim * 1e3,
                          "bare_ms_per_sim_s": total["bare_wall"] / sim * 1e3,
                          "loop_over_bare_cpu": median["cpu"], "loop_over_bare_wall": median["wall"],
                          "parts_ms_per_sim_s": {k: v / sim_timed * 1e3 for k, v in rows}}))


if __name__ == "__main__":
    main()
