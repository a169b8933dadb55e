"""Benchmark of perception: triangulation, filter and hitting-plane prediction against ground truth.

Usage: python scripts/bench_perception.py [--flights N] [--serves N] [--plane-y Y] [--png OUT.png] [--json]
       [--profile ideal|realistic] [--config FILE] [--set key=value ...]

Balls from the launcher (seeds 0..N-1) and from the real serves (data/real_serves.json, CC-BY 4.0, Google LLC;
see data/README.md) fly in the MuJoCo world with the arm holding its rest posture, out of the ball's way. The world
side records the true flight and the camera frames (occlusion by the arm, racket and net by ray casting); the brain
side then replays the frames in delivery order, exactly as it would receive them, and is asked for the crossing of
the virtual hitting plane at fixed times before the true crossing. `--json` prints the figures as one JSON object
on the last line. Bad configuration: one line on stderr, exit status 2.
`--profile` picks the world (`realism.profile`): `ideal`, where the world is what the brain believes, or
`realistic`, where each flight's world is drawn from `realism` (world.truth: the ball's physics, the cameras' true
poses, lenses, timing and faults; docs/realism.md) while the brain keeps its calibration. Without it both run and
every figure is printed side by side (ideal | realistic), the JSON then holding one object per profile.
The figure goes to out/perception_prediction.png unless `--png` says otherwise (docs/perception.md's is
`--png docs/img/perception_prediction.png`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from wam_tt import belief
from wam_tt import config as config_mod
from wam_tt.camera_model import Frame, cameras_from_config
from wam_tt.package_data import DATA_DIR
from wam_tt.perception import Tracker, Triangulator
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.robot.velocity import JointVelocityEstimator
from wam_tt.world import camera_truth
from wam_tt.world import scene as scene_mod
from wam_tt.world import truth as world_truth
from wam_tt.world.cameras import CameraRig
from wam_tt.world.launcher import BallState, Launcher, load_ball_states
from wam_tt.world.occlusion import Occluders
from wam_tt.world.sim import World

ROOT = Path(__file__).resolve().parent.parent
REAL_SERVES = DATA_DIR / "real_serves.json"
LEAD_TIMES = (0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1, 0.05)
OUTLIER_PERCENTS = (1, 10, 25)
FAILURE_M = 0.02  # a triangulated point further than a ball radius from the truth counts as a failure
PROFILES = ("ideal", "realistic")


@dataclass
class Flight:
    """World-side record of one flight: truth at every physics step, the frames (and their true capture times: a
    realistic frame's stamp is off), the true plane crossing."""

    seed: int
    times: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    frames: list[Frame]
    frame_times: list[float]
    frame_us: list[float]
    crossing_time: float | None
    crossing_pos: np.ndarray | None
    bounced_near_half: bool


class Bench:
    """The world (with the arm held at rest) and the camera rig, reused over flights."""

    def __init__(self, cfg: config_mod.Config):
        self.cfg = cfg
        self.world = World(cfg, scene_mod.build(cfg))
        robot = RobotModel.from_config(cfg.robot, cfg.racket)
        self.controller = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))
        self.rest = np.array(cfg.robot.rest_posture)
        self.substeps = round(1.0 / (cfg.robot.control_rate * cfg.physics.timestep))
        self.camera_every = round(1.0 / (cfg.perception.rate * cfg.physics.timestep))

    def record(self, ball: BallState, seed: int, plane_y: float, max_time: float = 2.0) -> Flight:
        w, cfg = self.world, self.cfg
        truth = world_truth.draw(cfg, seed)   # nothing but the configured world unless realistic
        w.set_truth(truth)
        w.reset(ball, self.rest)
        rig = CameraRig(cfg.perception, np.random.default_rng([seed, 4]), truth.cameras)
        occ = Occluders(w.model, w.data, w.scene.ball_body)
        zeros = np.zeros_like(self.rest)
        times, pos, vel, frames, frame_times, frame_us = [], [], [], [], [], []
        n_steps = round(max_time / cfg.physics.timestep)
        tau = zeros
        # encoders that give angles only (realism's "encoders"): velocities as the brain makes them
        joint_velocity = JointVelocityEstimator(len(self.rest), self.substeps * cfg.physics.timestep)
        for i in range(n_steps + 1):
            ball_now = w.ball_truth()
            t = w.time
            times.append(t)
            pos.append(ball_now.pos)
            vel.append(ball_now.vel)
            if i % self.camera_every == 0:
                t0 = time.perf_counter()
                frames.append(rig.capture(ball_now.pos, t, occ, ball_now.vel))
                frame_us.append((time.perf_counter() - t0) * 1e6)
                frame_times.append(t)
            if ball_now.pos[1] < plane_y - 0.2 or ball_now.pos[2] < 0.1:
                break
            if i % self.substeps == 0:
                q, qd = w.encoders()
                if qd is None:
                    qd = joint_velocity.update(q)
                tau = self.controller.torque(q, qd, self.rest, zeros, zeros)
            w.step(tau)
        times, pos, vel = np.array(times), np.array(pos), np.array(vel)
        ct, cp = _crossing(times, pos, plane_y)
        return Flight(seed, times, pos, vel, frames, frame_times, frame_us, ct, cp,
                      _bounced_on_robot_half(pos, vel, cfg))


def _crossing(times, pos, plane_y):
    """First downward (−y) crossing of the plane, linearly interpolated between 1 ms samples."""
    g = pos[:, 1] - plane_y
    idx = np.flatnonzero((g[:-1] > 0) & (g[1:] <= 0))
    if idx.size == 0:
        return None, None
    i = idx[0]
    a = g[i] / (g[i] - g[i + 1])
    return times[i] + a * (times[i + 1] - times[i]), pos[i] + a * (pos[i + 1] - pos[i])


def _bounced_on_robot_half(pos, vel, cfg) -> bool:
    """Ground truth: the ball's vertical velocity turned upward near the table top on the robot's half."""
    turn = (vel[:-1, 2] < 0) & (vel[1:, 2] >= 0)
    low = pos[1:, 2] < cfg.table.height + cfg.ball.radius + 0.02
    half = (pos[1:, 1] < 0) & (pos[1:, 1] > -cfg.table.length / 2)
    return bool(np.any(turn & low & half))


def replay_brain(cfg: config_mod.Config, flight: Flight, plane_y: float, lead_times=LEAD_TIMES) -> dict:
    """The brain side: frames in delivery order; predictions asked at crossing time − lead."""
    tracker = Tracker(belief.of(cfg))
    frames = sorted(flight.frames, key=lambda f: f.delivery_time)
    queries = sorted(((flight.crossing_time - lead, lead) for lead in lead_times), reverse=True)
    pred: dict[float, tuple[float, float] | None] = {}
    state_err, update_us, tri_us = [], [], []

    def ask(lead):
        c = tracker.predict_crossing(plane_y)
        pred[lead] = None if c is None else (float(np.linalg.norm(c.position - flight.crossing_pos)),
                                             abs(c.time - flight.crossing_time))

    for f in frames:
        while queries and queries[-1][0] < f.delivery_time:
            ask(queries.pop()[1])
        t0 = time.perf_counter()
        point = tracker.triangulator.triangulate(f.detections)
        tri_us.append((time.perf_counter() - t0) * 1e6)
        if point is None:
            continue
        t0 = time.perf_counter()
        used = tracker.filter.update(point)
        tracker.filter.predict_crossing(plane_y)
        dt_us = (time.perf_counter() - t0) * 1e6
        if used:
            update_us.append(dt_us)
            k = round((tracker.filter.time - flight.times[0]) / cfg.physics.timestep)
            if k < len(flight.times):
                state_err.append((np.linalg.norm(tracker.filter.position - flight.pos[k]),
                                  np.linalg.norm(tracker.filter.velocity - flight.vel[k])))
    while queries:
        ask(queries.pop()[1])
    return {"pred": pred, "state_err": state_err, "update_us": update_us, "triangulate_us": tri_us}


def triangulation_figures(cfg: config_mod.Config, flights: list[Flight], percent: int, seed: int) -> dict:
    """Triangulation error over the true flight positions at 200 Hz, at a given outlier rate (no occlusion).

    The world's cameras of each flight are its truth's (realistic: off the calibration, with their faults); the
    triangulator has the calibration. The sensor's own draws run on one stream over all flights."""
    p = replace(cfg.perception, outlier_rate=percent / 100)
    rng = np.random.default_rng([seed, percent])
    tri = Triangulator(cameras_from_config(p), p.reprojection_threshold, p.pixel_noise)
    clean = replace(p, outlier_rate=0.0, dropout_rate=0.0, pixel_noise=0.0)
    view = CameraRig(clean, np.random.default_rng(0))
    errors, failures, n = [], 0, 0
    for fl in flights:
        rig = CameraRig(p, rng, camera_truth.draw(cfg, fl.seed))
        for t in fl.frame_times:
            k = round((t - fl.times[0]) / cfg.physics.timestep)
            truth = fl.pos[k]
            if len(view.capture(truth, t).detections) < 2:
                continue  # fewer than two cameras could see it at all
            n += 1
            point = tri.triangulate(rig.capture(truth, t, None, fl.vel[k]).detections)
            err = np.inf if point is None else float(np.linalg.norm(point.position - truth))
            failures += err > FAILURE_M
            if np.isfinite(err):
                errors.append(err)
    errors = np.array(errors)
    return {"median_mm": float(np.median(errors) * 1e3), "p95_mm": float(np.percentile(errors, 95) * 1e3),
            "failure_rate": failures / max(n, 1), "points": n}


def prediction_figures(results: list[dict], lead_times=LEAD_TIMES) -> dict:
    out = {}
    for lead in lead_times:
        vals = [r["pred"].get(lead) for r in results]
        ok = [v for v in vals if v is not None]
        if not ok:
            out[f"{lead:.2f}"] = {"n": 0, "missing": len(vals)}
            continue
        pos = np.array([v[0] for v in ok])
        tim = np.array([v[1] for v in ok])
        out[f"{lead:.2f}"] = {"median_m": float(np.median(pos)), "p95_m": float(np.percentile(pos, 95)),
                              "timing_median_s": float(np.median(tim)), "timing_p95_s": float(np.percentile(tim, 95)),
                              "n": len(ok), "missing": len(vals) - len(ok)}
    return out


def state_figures(results: list[dict]) -> dict:
    err = np.array([e for r in results for e in r["state_err"]])
    return {"position_median_mm": float(np.median(err[:, 0]) * 1e3),
            "position_p95_mm": float(np.percentile(err[:, 0], 95) * 1e3),
            "velocity_median_m_s": float(np.median(err[:, 1])), "velocity_p95_m_s": float(np.percentile(err[:, 1], 95))}


def run_set(bench: Bench, balls: list[tuple[int, BallState]], plane_y: float, real: bool) -> tuple[list, list]:
    flights, results = [], []
    for seed, ball in balls:
        fl = bench.record(ball, seed, plane_y)
        if fl.crossing_time is None or (real and not fl.bounced_near_half):
            continue  # no hitting point: the ball never reaches the plane after bouncing on the robot's half
        flights.append(fl)
        results.append(replay_brain(bench.cfg, fl, plane_y))
    return flights, results


def plot(curves: dict[str, dict], path: Path) -> None:
    import matplotlib as mpl  # Agg before pyplot

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for label, curve in curves.items():
        leads = [float(k) for k, v in curve.items() if v.get("n")]
        ax1.plot([1e3 * x for x in leads], [100 * curve[f"{x:.2f}"]["median_m"] for x in leads], "o-",
                 label=f"{label} median")
        ax1.plot([1e3 * x for x in leads], [100 * curve[f"{x:.2f}"]["p95_m"] for x in leads], "s--",
                 label=f"{label} p95")
        ax2.plot([1e3 * x for x in leads], [1e3 * curve[f"{x:.2f}"]["timing_median_s"] for x in leads], "o-",
                 label=f"{label} median")
    ax1.set(xlabel="time before the plane [ms]", ylabel="hitting point error [cm]", title="position")
    ax2.set(xlabel="time before the plane [ms]", ylabel="hitting time error [ms]", title="timing")
    for ax in (ax1, ax2):
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=200, help="launcher flights (seeds 0..N-1)")
    ap.add_argument("--serves", type=int, default=300, help="real serves (a seeded sample)")
    ap.add_argument("--plane-y", type=float, default=-2.22, help="virtual hitting plane y [m]")
    ap.add_argument("--png", type=Path, default=ROOT / "out" / "perception_prediction.png")
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--profile", choices=PROFILES, default=None,
                    help="the world: ideal or realistic (realism.profile); default: both, side by side")
    args = ap.parse_args(argv)
    try:
        cfg = config_mod.load(args.config, args.set)
        serves = load_ball_states(REAL_SERVES, cfg) if args.serves else []
    except (config_mod.ConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    profiles = PROFILES if args.profile is None else (args.profile,)
    runs = {name: bench_profile(replace(cfg, realism=replace(cfg.realism, profile=name)), serves, args)
            for name in profiles}
    if args.png and str(args.png) not in ("", "."):  # --png "" turns the figure off
        args.png.parent.mkdir(parents=True, exist_ok=True)
        curves = {}
        for name, (figures, launcher_curve, serve_curve) in runs.items():
            tag = "" if len(runs) == 1 else f" ({name})"
            curves[f"launcher{tag}"] = launcher_curve
            if figures["real_serves"]["flights"]:
                curves[f"real serves{tag}"] = serve_curve
        plot(curves, args.png)
    figures = {name: run[0] for name, run in runs.items()}
    _print_table(figures)
    if args.json:
        print(json.dumps(figures[profiles[0]] if len(profiles) == 1 else figures))
    return 0


def bench_profile(cfg: config_mod.Config, serves: list[BallState], args: argparse.Namespace
                  ) -> tuple[dict, dict, dict]:
    """Every figure of one world: the figures, the launcher's and the serves' prediction curves."""
    wall0 = time.perf_counter()
    bench = Bench(cfg)
    launcher = Launcher(cfg.launcher)
    flights, results = run_set(bench, [(s, launcher.sample(s)) for s in range(args.flights)], args.plane_y, False)
    pick = np.random.default_rng(2026).choice(len(serves), size=min(args.serves, len(serves)), replace=False)
    serve_balls = [(10_000 + int(i), serves[int(i)]) for i in pick]
    _, serve_results = run_set(bench, serve_balls, args.plane_y, True)

    tri = {str(p): triangulation_figures(cfg, flights, p, 7) for p in OUTLIER_PERCENTS}
    launcher_curve = prediction_figures(results)
    serve_curve = prediction_figures(serve_results)
    frame_us = [u for fl in flights for u in fl.frame_us]
    update_us = [u for r in results for u in r["update_us"]]
    tri_us = [u for r in results for u in r["triangulate_us"]]
    figures = {
        "profile": cfg.realism.profile,
        "plane_y": args.plane_y,
        "flights": len(results),
        "triangulation_median_mm": {k: v["median_mm"] for k, v in tri.items()},
        "triangulation_p95_mm": {k: v["p95_mm"] for k, v in tri.items()},
        "triangulation_failure_rate": {k: v["failure_rate"] for k, v in tri.items()},
        "filter_state": state_figures(results),
        "prediction_150ms": _pick(launcher_curve["0.15"]),
        "prediction_curve": launcher_curve,
        "filter_update_us": float(np.median(update_us)),
        "filter_update_p99_us": float(np.percentile(update_us, 99)),
        "camera_frame_us": float(np.median(frame_us)),
        "triangulation_frame_us": float(np.median(tri_us)),  # per delivered frame, with occlusion and outliers
        "triangulation_frame_mean_us": float(np.mean(tri_us)),
        "real_serves": {"flights": len(serve_results), "sampled": len(serve_balls),
                        "prediction_150ms": _pick(serve_curve["0.15"]), "prediction_curve": serve_curve,
                        "filter_state": state_figures(serve_results) if serve_results else None},
        "wall_s": time.perf_counter() - wall0,
    }
    return figures, launcher_curve, serve_curve


def _pick(entry: dict) -> dict:
    return {k: entry.get(k) for k in ("median_m", "p95_m", "timing_median_s", "n", "missing")}


def _print_table(by_profile: dict[str, dict]) -> None:
    """The figures of each profile; with two, each number as `ideal | realistic` in the same line."""
    runs = list(by_profile.values())
    f = runs[0]

    def each(fmt, get) -> str:
        return " | ".join(format(get(r), fmt) for r in runs)

    if len(runs) > 1:
        print(f"profile: {' | '.join(by_profile)}")
    print(f"plane y = {f['plane_y']} m, {each('d', lambda r: r['flights'])} launcher flights, "
          f"{each('d', lambda r: r['real_serves']['flights'])}/{f['real_serves']['sampled']} real serves reaching "
          f"it after a bounce")
    for k in f["triangulation_median_mm"]:
        print(f"triangulation at {k:>2} % outliers: median {each('.2f', lambda r, k=k: r['triangulation_median_mm'][k])} "
              f"mm, p95 {each('.2f', lambda r, k=k: r['triangulation_p95_mm'][k])} mm, "
              f"failures {each('.2f', lambda r, k=k: 100 * r['triangulation_failure_rate'][k])} %")
    print(f"filter state: position median {each('.2f', lambda r: r['filter_state']['position_median_mm'])} mm, "
          f"p95 {each('.2f', lambda r: r['filter_state']['position_p95_mm'])} mm; "
          f"velocity median {each('.3f', lambda r: r['filter_state']['velocity_median_m_s'])} m/s, "
          f"p95 {each('.3f', lambda r: r['filter_state']['velocity_p95_m_s'])} m/s")
    for name, curve_of in (("launcher", lambda r: r["prediction_curve"]),
                           ("real serves", lambda r: r["real_serves"]["prediction_curve"])):
        print(f"hitting point, {name}: lead [ms] -> median / p95 [cm], timing median [ms]")
        for lead in curve_of(f):
            entries = [curve_of(r).get(lead, {}) for r in runs]
            if not all(v.get("n") for v in entries):
                continue

            def cell(fmt, key, scale, entries=entries) -> str:
                return " | ".join(format(scale * v[key], fmt) for v in entries)

            print(f"  {1e3 * float(lead):5.0f}  {cell('6.2f', 'median_m', 100)} / {cell('6.2f', 'p95_m', 100)}"
                  f"   {cell('6.2f', 'timing_median_s', 1e3)}   (n = {cell('d', 'n', 1)}, "
                  f"no prediction: {cell('d', 'missing', 1)})")
    print(f"speed: filter update + plane prediction {each('.1f', lambda r: r['filter_update_us'])} us (median), "
          f"p99 {each('.1f', lambda r: r['filter_update_p99_us'])} us; "
          f"camera frame {each('.1f', lambda r: r['camera_frame_us'])} us; "
          f"triangulation {each('.1f', lambda r: r['triangulation_frame_us'])} us per frame (median), "
          f"mean {each('.1f', lambda r: r['triangulation_frame_mean_us'])} us")


if __name__ == "__main__":
    sys.exit(main())
