"""Cost and accuracy of the single-ball ball predictions in wam_tt.ballistics.

Prints the cost (µs per call) of a ~0.5 s plane-crossing prediction with a table bounce, for the default RK4 step
and a few others, and its error against a 0.1 ms RK4 reference; then the error spread over random incoming balls
at the default step, and the cost of the ball filter's 5 ms predict step.

    python scripts/bench_ballistics.py [--balls N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wam_tt.ballistics import DEFAULT_DT, BallModel, fly, plane_crossing, propagate_state

REFERENCE_DT = 1e-4
PLANE_Y = -1.6  # a hitting plane 23 cm behind the robot's table end


def per_call_us(fn, repeats: int = 5, number: int = 500) -> float:
    """Best of ``repeats`` runs of ``number`` calls: the least disturbed by the other processes."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best * 1e6


def errors(hit, ref) -> tuple[float, float, float]:
    """Position (mm), time (ms) and velocity (m/s) error of a crossing against the reference."""
    return (1e3 * float(np.linalg.norm(hit.position - ref.position)), 1e3 * abs(hit.time - ref.time),
            float(np.linalg.norm(hit.velocity - ref.velocity)))


def typical_ball():
    """An incoming ball 0.5 s from the plane: 6.6 m/s, 54 rad/s topspin (median rally values, ball.md)."""
    return np.array([0.1, 0.95, 0.9]), np.array([-0.3, -6.5, 1.3]), np.array([54.0, 0.0, 0.0])


def random_balls(n: int, rng: np.random.Generator):
    """Balls leaving the opponent's end toward the robot, past the range of the real rally set (ball.md)."""
    balls = []
    while len(balls) < n:
        pos = np.array([rng.uniform(-0.5, 0.5), rng.uniform(1.2, 1.6), rng.uniform(0.85, 1.1)])
        speed = rng.uniform(4.0, 14.0)
        elevation = rng.uniform(-0.1, 0.35)
        heading = rng.uniform(-0.15, 0.15)
        vel = speed * np.array([np.sin(heading) * np.cos(elevation), -np.cos(heading) * np.cos(elevation),
                                np.sin(elevation)])
        axis = rng.normal(size=3)
        spin = rng.uniform(0.0, 300.0) * axis / np.linalg.norm(axis)
        balls.append((pos, vel, spin))
    return balls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--balls", type=int, default=200, help="random incoming balls for the error spread")
    args = parser.parse_args()
    model = BallModel()

    pos, vel, spin = typical_ball()
    ref = plane_crossing(pos, vel, spin, model, PLANE_Y, dt=REFERENCE_DT)
    print(f"typical ball: crossing y = {PLANE_Y} after {ref.time:.3f} s, {ref.n_bounces} bounce(s); "
          f"reference RK4 dt = {REFERENCE_DT * 1e3:.1f} ms")
    print(f"{'dt (ms)':>8} {'cost (us)':>10} {'pos err (mm)':>13} {'time err (ms)':>14} {'vel err (m/s)':>14}")
    for dt in sorted({0.005, 0.01, 0.02, 0.04, DEFAULT_DT}):
        hit = plane_crossing(pos, vel, spin, model, PLANE_Y, dt=dt)
        cost = per_call_us(lambda dt=dt: plane_crossing(pos, vel, spin, model, PLANE_Y, dt=dt))
        e_pos, e_time, e_vel = errors(hit, ref)
        mark = "  <- default" if dt == DEFAULT_DT else ""
        print(f"{dt * 1e3:8.1f} {cost:10.1f} {e_pos:13.2e} {e_time:14.2e} {e_vel:14.2e}{mark}")

    rng = np.random.default_rng(0)
    worst = np.zeros(3)
    pos_errors, times, costs, missed = [], [], [], 0
    for p, v, w in random_balls(args.balls, rng):
        ref = plane_crossing(p, v, w, model, PLANE_Y, dt=REFERENCE_DT)
        hit = plane_crossing(p, v, w, model, PLANE_Y)
        if ref is None or hit is None:
            missed += (ref is None) != (hit is None)
            continue
        if hit.n_bounces != ref.n_bounces:
            missed += 1
            continue
        e = np.array(errors(hit, ref))
        worst = np.maximum(worst, e)
        pos_errors.append(e[0])
        times.append(ref.time)
    for p, v, w in random_balls(20, rng):
        costs.append(per_call_us(lambda p=p, v=v, w=w: plane_crossing(p, v, w, model, PLANE_Y), 3, 100))
    print(f"\n{args.balls} random incoming balls (4-14 m/s, spin 0-300 rad/s), default dt = {DEFAULT_DT * 1e3:.0f} ms:")
    print(f"  flight to the plane {np.min(times):.2f}-{np.max(times):.2f} s; position error median "
          f"{np.median(pos_errors):.2e} mm, max {worst[0]:.2e} mm; time error max {worst[1]:.2e} ms; "
          f"velocity error max {worst[2]:.2e} m/s; disagreements (crossing or bounce count) {missed}")
    print(f"  cost per prediction: median {np.median(costs):.1f} us, max {np.max(costs):.1f} us (20 balls)")

    predict = per_call_us(lambda: propagate_state(pos, vel, spin, 0.005, model), 5, 2000)
    print(f"\nfilter predict step (propagate_state over 5 ms): {predict:.1f} us")
    batch = (np.tile(pos, (1000, 1)), np.tile(vel, (1000, 1)), np.tile(spin, (1000, 1)))
    cost = per_call_us(lambda: fly(*batch, 0.5, model), 3, 5)
    print(f"vectorised fly, 1000 balls over 0.5 s at dt = {DEFAULT_DT * 1e3:.0f} ms: {cost / 1e3:.2f} ms")


if __name__ == "__main__":
    main()
