"""Make models/demos/forehand.npz: the forehand demonstration the strike primitive is learned from.

A scripted teacher stands in for kinesthetic teach-in (see wam_tt/strategy/demonstration.py): it plans the hit
of the nominal ball (centre of the launcher's distribution) with the project's own planner and IK, and joins
rest, swing back, hit, follow through and return with quintic segments. Prints the key figures and writes a PNG
of the joint trajectories. Both go under out/ unless told otherwise; to replace the shipped demonstration:

    python scripts/make_demonstration.py --out models/demos/forehand.npz \
        --figure docs/img/forehand_demonstration.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from wam_tt import ballistics
from wam_tt.config import Config, load
from wam_tt.episode import DEFAULT_BALL_STATES
from wam_tt.robot.ik import RacketIK
from wam_tt.robot.model import RobotModel
from wam_tt.strategy.demonstration import PHASES, Demonstration, scripted_forehand
from wam_tt.strategy.hitting import HittingParams, HittingPlanner
from wam_tt.world.launcher import load_ball_states

ROOT = Path(__file__).resolve().parent.parent
DURATIONS = (0.5, 0.45, 0.25, 1.0)       # swing back, strike, follow through, return [s] (MPI: 1 s return)
BACKSWING = np.array([0.05, -0.30, -0.05])  # racket offset of the swing-back posture from the hitting point [m]


def nominal_ball(cfg: Config, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ball the teacher demonstrates on: the centre of the launcher box, or the median real serve."""
    if source == "serves":
        states = load_ball_states(DEFAULT_BALL_STATES, cfg)
        return tuple(np.median(np.array([getattr(s, k) for s in states]), axis=0) for k in ("pos", "vel", "spin"))
    launcher = cfg.launcher
    return tuple((np.array(lo) + np.array(hi)) / 2 for lo, hi in (
        (launcher.position_min, launcher.position_max), (launcher.velocity_min, launcher.velocity_max),
        (launcher.spin_min, launcher.spin_max)))


def make(cfg: Config, source: str = "launcher", backswing: np.ndarray = BACKSWING,
         preferred: np.ndarray | None = None, back_at_rest: bool = False) -> Demonstration:
    """`preferred`: the posture the teacher's IK starts from and leans to (default: rest); another arm
    configuration (a backhand: the elbow on the other side) comes from another preferred posture.
    `back_at_rest`: the strike starts from the rest posture (no swing back), as every strike of a library
    whose robot waits in a ready posture, and must strike from it when a ball leaves no time to swing back."""
    model = ballistics.from_config(cfg)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    rest = np.array(cfg.robot.rest_posture)
    lean = rest if preferred is None else np.asarray(preferred, float)
    ik = RacketIK(robot, preferred=lean)
    params = HittingParams.from_config(cfg.strategy)
    crossing = ballistics.plane_crossing(*nominal_ball(cfg, source), model, plane_y=params.plane_y)
    if crossing is None:
        raise SystemExit("the nominal launcher ball does not reach the hitting plane")
    planner = HittingPlanner(params, model, ik, cfg.table.net_height,
                             racket_half_thickness=cfg.racket.thickness / 2)
    plan = planner.plan(0.0, crossing.time, crossing.position, crossing.velocity, crossing.spin, lean)
    if plan is None:
        raise SystemExit("no feasible hit for the nominal ball")
    if back_at_rest:
        q_back = rest
    else:
        back = ik.solve(plan.ball_pos + backswing, plan.normal, plan.q)
        if not back.converged:
            raise SystemExit("swing-back posture unreachable")
        q_back = back.q
    follow = plan.q + plan.qd * DURATIONS[2] / 2   # decelerating to rest: half the distance at constant speed
    rate = cfg.robot.control_rate
    t, q, qd, qdd, bounds = scripted_forehand(rest, q_back, plan.q, plan.qd, follow, DURATIONS, rate)
    robot_side = [b for b in crossing.bounces if b.position[1] < 0]
    return Demonstration(t=t, q=q, qd=qd, qdd=qdd, phase_times=bounds, hit_time=float(bounds[2]),
                         hit_racket_pos=plan.ball_pos, hit_racket_normal=plan.normal, hit_racket_vel=plan.racket_vel,
                         hit_ball_vel=crossing.velocity,
                         hit_after_bounce=float(crossing.time - robot_side[-1].time) if robot_side else 0.0)


def plot(demo: Demonstration, path: Path, title: str = "Scripted forehand demonstration") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, data, label in zip(axes, (demo.q, demo.qd, demo.qdd), ("q [rad]", "q̇ [rad/s]", "q̈ [rad/s²]")):
        ax.plot(demo.t, data)
        ax.set_ylabel(label)
        for t0, name in zip(demo.phase_times, PHASES):
            ax.axvline(t0, color="0.7", lw=0.8)
            if ax is axes[0]:
                ax.text(t0 + 0.01, ax.get_ylim()[1], name, va="top", fontsize=8)
        ax.axvline(demo.hit_time, color="r", lw=1)
    axes[0].legend([f"j{i + 1}" for i in range(demo.q.shape[1])], ncol=7, fontsize=7, loc="lower right")
    axes[-1].set_xlabel("t [s] (red: the hit)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "demos" / "forehand.npz")
    parser.add_argument("--figure", type=Path, default=ROOT / "out" / "forehand_demonstration.png")
    parser.add_argument("--config", type=Path, default=None, help="configuration (mount, hitting plane)")
    parser.add_argument("--nominal", choices=("launcher", "serves"), default="launcher",
                        help="the ball demonstrated on: launcher box centre or median real serve")
    parser.add_argument("--backswing", type=float, nargs=3, default=tuple(BACKSWING),
                        help="racket offset of the swing-back posture from the hitting point [m]")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a configuration key, as for wam-tt (the launcher box's centre is the nominal ball, "
                             "strategy.plane_y where it is hit)")
    parser.add_argument("--preferred", type=float, nargs=7, default=None, metavar="Q",
                        help="joint posture the teacher's IK starts from and leans to [rad] (default: the rest "
                             "posture; a backhand needs the elbow on the other side)")
    parser.add_argument("--back-at-rest", action="store_true",
                        help="the strike starts from the rest posture: no swing back (a strike library's "
                             "ready posture)")
    parser.add_argument("--title", default="Scripted forehand demonstration", help="the figure's title")
    args = parser.parse_args()
    demo = make(load(args.config, args.overrides), args.nominal, np.array(args.backswing), args.preferred,
                args.back_at_rest)
    demo.save(args.out)
    plot(demo, args.figure, args.title)
    i = demo.hit_index
    print(f"wrote {args.out} ({len(demo.t)} samples at {1 / (demo.t[1] - demo.t[0]):.0f} Hz, {demo.t[-1]:.2f} s)")
    print(f"hit at t = {demo.hit_time:.3f} s, ball at {np.round(demo.hit_racket_pos, 3)} m, racket "
          f"velocity {np.round(demo.hit_racket_vel, 3)} m/s, normal {np.round(demo.hit_racket_normal, 3)}")
    print(f"joint hitting velocity {np.round(demo.qd[i], 2)} rad/s")
    print(f"peak |q̇| {np.abs(demo.qd).max():.2f} rad/s (limit 10), peak |q̈| {np.abs(demo.qdd).max():.1f} rad/s² "
          f"(limit 200)")


if __name__ == "__main__":
    main()
