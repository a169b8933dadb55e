"""What the simulated world does, printed beside the reference values it must reproduce (docs/physics.md).

Every measurement runs in the real scene through `wam_tt.validation`; the analytic side is `wam_tt.ballistics`
with the same constants. Measured:

* table restitution: straight impacts at 1-8 m/s (gravity and air off, so the velocities around the contact are
  the impact velocities), and drops from rest of 0.1-1 m with gravity and air on, whose rebound height is turned
  into a COR twice: naively (sqrt of the height ratio) and corrected for quadratic drag in closed form;
* oblique bounces with spin against `ballistics.table_bounce` (3-8 m/s, 15-60 deg, spin up to 150 rad/s about x,
  y and z);
* free flight with drag and Magnus against `ballistics` (0.5 s at 6 m/s, 50 rad/s about several axes);
* racket restitution against the arm holding its rest posture under its own controller, 1-8 m/s, and shots at
  29-30 m/s for tunnelling, with speculative contacts off (the default) and on for comparison.

With ``--against-identified`` it measures instead the real table (docs/real_table.md): the same real ball states (the
2,704 shipped serves and ``--rally N`` rally balls drawn from the published statistics of the real rally set,
`validation.rally_states`) rolled out in DeepMind's identified MuJoCo model of the table the balls were measured
on and in the scene of ``--config``, their differences (first and second bounce points and times; position,
height and time at y = -1.2 m; velocity ratios through each bounce), the restitution recipe's properties on that
table, and the identified contact put as it is into our scene, the alternative that was not chosen.

    python scripts/validate_physics.py [--config FILE] [--out DIR] [--json]
    python scripts/validate_physics.py --against-identified [--config configs/identified_table.toml] [--rally 500]
        [--serves N] [--out out/real_table]

Writes DIR/physics_validation.png (or DIR/real_table_trajectories.png and DIR/real_table_errors.png) and prints a
summary table; with --json the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import matplotlib as mpl
import mujoco

mpl.use("Agg")  # headless: the figure only goes to a file
import matplotlib.pyplot as plt
import numpy as np

from wam_tt import ballistics, validation
from wam_tt import config as config_mod
from wam_tt.config import Config
from wam_tt.package_data import DATA_DIR
from wam_tt.world.sim import World

DEFAULT_OUT = Path("out/physics")

# reference values (docs/physics.md)
TABLE_COR_TOL = 0.01
RACKET_COR_REF, RACKET_COR_TOL = 0.78, 0.02
BOUNCE_VEL_RMS_MAX, BOUNCE_SPIN_RMS_MAX = 0.1, 10.0   # m/s, rad/s
FLIGHT_ERR_MAX = 3e-3                                 # m after 0.5 s
ITTF_DROP, ITTF_REBOUND = 0.305, 0.23                 # ITTF rule 2.1.3: "about 23 cm" from 30.5 cm

IMPACT_SPEEDS = np.linspace(1.0, 8.0, 15)
DROP_HEIGHTS = np.array([0.1, 0.2, ITTF_DROP, 0.5, 0.75, 1.0])
BOUNCE_SPEEDS = np.linspace(3.0, 8.0, 6)
BOUNCE_ANGLES = np.linspace(15.0, 60.0, 6)            # deg below the horizontal
FLIGHT_SPEED, FLIGHT_SPIN, FLIGHT_TIME = 6.0, 50.0, 0.5
FLIGHT_ELEVATION = math.radians(10.0)                 # a slightly rising ball, as off the launcher
RACKET_SPEEDS = np.arange(1.0, 9.0)
RACKET_FAST = (15.0, 30.0)
# The shot starts 3 cm from the face, so the first step that touches reaches a depth set by the speed's phase
# against the step: just under 30 m/s it is the deepest (almost v h), so these speeds cover the worst cases.
TUNNEL_SPEEDS = np.round(np.linspace(29.0, 30.0, 11), 2)


def progress(message: str) -> None:
    print(f"... {message}", file=sys.stderr, flush=True)


def with_physics(cfg: Config, **changes) -> Config:
    return cfg.replace(physics=dataclasses.replace(cfg.physics, **changes))


# --------------------------------------------------------------------------------------------------- table

def drag_corrected_cor(drop: float, rebound: float, k: float) -> float:
    """COR from the heights of a drop and its rebound under a = -g - k|v|v (g cancels).

    Falling from rest through h: v^2 = (g/k)(1 - exp(-2kh)); rising to H from v0: v0^2 = (g/k)(exp(2kH) - 1).
    """
    if k == 0:
        return math.sqrt(rebound / drop)
    return math.sqrt(math.expm1(2 * k * rebound) / -math.expm1(-2 * k * drop))


def expected_rebound(drop: float, cor: float, k: float) -> float:
    """Rebound height of a drop from `drop` with restitution `cor` under quadratic drag (inverse of the above)."""
    if k == 0:
        return cor**2 * drop
    return math.log1p(-(cor**2) * math.expm1(-2 * k * drop)) / (2 * k)


def measure_table(cfg: Config) -> dict:
    world = World(validation.contact_only(cfg))
    impact = [validation.table_cor(cfg, float(v), world) for v in IMPACT_SPEEDS]
    k = cfg.ball.drag_k
    rebound = [validation.drop_rebound_height(cfg, float(h)) for h in DROP_HEIGHTS]
    return {
        "impact_speeds": IMPACT_SPEEDS.tolist(), "impact_cor": impact,
        "drop_heights": DROP_HEIGHTS.tolist(), "rebound": rebound,
        "rebound_expected": [expected_rebound(h, cfg.table.cor, k) for h in DROP_HEIGHTS],
        "drop_cor_naive": [math.sqrt(r / h) for h, r in zip(DROP_HEIGHTS, rebound)],
        "drop_cor": [drag_corrected_cor(h, r, k) for h, r in zip(DROP_HEIGHTS, rebound)],
        "ittf_implied_cor": drag_corrected_cor(ITTF_DROP, ITTF_REBOUND, k),
    }


# -------------------------------------------------------------------------------------------------- bounce

def bounce_spins() -> list[np.ndarray]:
    """No spin, +-75 and +-150 rad/s about each axis, and four mixed axes at 150 rad/s."""
    spins = [np.zeros(3)]
    for axis in np.eye(3):
        spins += [s * axis for s in (-150.0, -75.0, 75.0, 150.0)]
    for mixed in ([1, 1, 0], [1, -1, 1], [-1, 0, 1], [0, 1, -1]):
        spins.append(150.0 * np.array(mixed, float) / np.linalg.norm(mixed))
    return spins


def measure_bounces(cfg: Config) -> dict:
    """Every (speed, angle, spin) of the grid, the ball moving toward the robot (-y) and down.

    The worst cases are rolling bounces at high normal speed: MuJoCo puts the contact point in the middle of the
    overlap, r - d/2 from the centre, and the one-step contact first sees the ball up to d = |v_z| h deep, so
    the shorter lever arm takes more tangential velocity than the rigid model (alpha up to ~0.49 instead of
    2/5 at 7 mm). The error depends on where in a step the ball arrives and halves with h.
    """
    world = World(validation.contact_only(cfg))
    model = ballistics.from_config(cfg)
    vin, win, vout, wout = [], [], [], []
    for speed in BOUNCE_SPEEDS:
        for angle in np.radians(BOUNCE_ANGLES):
            vel = speed * np.array([0.0, -math.cos(angle), -math.sin(angle)])
            for spin in bounce_spins():
                v, w = validation.table_impact(cfg, vel, spin, world)
                vin.append(vel)
                win.append(spin)
                vout.append(v)
                wout.append(w)
    vin, win, vout, wout = map(np.array, (vin, win, vout, wout))
    v_ref, w_ref = ballistics.table_bounce(vin, win, model)
    dv = np.linalg.norm(vout - v_ref, axis=1)
    dw = np.linalg.norm(wout - w_ref, axis=1)
    normal_cor = vout[:, 2] / -vin[:, 2]
    return {
        "n": len(vin), "vel_rms": float(np.sqrt(np.mean(dv**2))), "vel_max": float(dv.max()),
        "spin_rms": float(np.sqrt(np.mean(dw**2))), "spin_max": float(dw.max()),
        "normal_cor_min": float(normal_cor.min()), "normal_cor_max": float(normal_cor.max()),
        "_arrays": (vout, v_ref, wout, w_ref),
    }


# -------------------------------------------------------------------------------------------------- flight

def flight_cases() -> dict[str, np.ndarray]:
    """50 rad/s about several axes; the ball moves along -y, so +x is topspin."""
    s = FLIGHT_SPIN
    cases = {"no spin": np.zeros(3), "topspin +x": np.array([s, 0, 0]), "backspin -x": np.array([-s, 0, 0]),
             "sidespin +z": np.array([0, 0, s]), "sidespin -z": np.array([0, 0, -s]),
             "along flight -y": np.array([0, -s, 0])}
    mixed = np.array([1.0, 1.0, 1.0])
    cases["mixed (1,1,1)"] = s * mixed / np.linalg.norm(mixed)
    return cases


def measure_flight(cfg: Config) -> dict:
    model = ballistics.from_config(cfg)
    vel = FLIGHT_SPEED * np.array([0.0, -math.cos(FLIGHT_ELEVATION), math.sin(FLIGHT_ELEVATION)])
    out = {}
    for name, spin in flight_cases().items():
        times, mj = validation.free_flight(cfg, vel, spin, FLIGHT_TIME)
        ref, _ = ballistics.flight_trajectory(validation.FREE_FLIGHT_START, vel, spin, times, model)
        err = np.linalg.norm(mj - ref, axis=1)
        out[name] = {"spin": spin.tolist(), "final_mm": 1e3 * float(err[-1]), "max_mm": 1e3 * float(err.max()),
                     "_curve": (times, 1e3 * err)}
    return out


# -------------------------------------------------------------------------------------------------- racket

def measure_racket(cfg: Config, speeds) -> dict:
    shots = [validation.racket_shot(cfg, float(v)) for v in speeds]
    return {"speeds": [float(v) for v in speeds], "cor": [s.cor for s in shots],
            "returned": [s.returned for s in shots]}


# -------------------------------------------------------------------------------------------------- report

def write_figure(res: dict, cfg: Config, path: Path) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(17, 10.5))
    e_t = cfg.table.cor

    ax = axes[0, 0]
    t = res["table"]
    ax.axhspan(e_t - TABLE_COR_TOL, e_t + TABLE_COR_TOL, color="tab:green", alpha=0.15,
               label=f"reference {e_t:.2f} ± {TABLE_COR_TOL}")
    ax.plot(t["impact_speeds"], t["impact_cor"], "o-", label="straight impact (no gravity, no air)")
    drop_speeds = np.sqrt(2 * cfg.physics.gravity * np.array(t["drop_heights"]))
    ax.plot(drop_speeds, t["drop_cor"], "s", label="drop 0.1-1 m, drag-corrected")
    ax.plot(drop_speeds, t["drop_cor_naive"], "x", color="tab:red", label="drop, naive √(rebound/drop)")
    ax.set(xlabel="impact speed [m/s] (drops: √(2gh))", ylabel="normal COR", title="Table restitution",
           ylim=(0.8, 0.92))
    ax.legend(fontsize=8, loc="lower left")

    ax = axes[0, 1]
    h = np.array(t["drop_heights"])
    ax.plot(h * 100, np.array(t["rebound"]) * 100, "o", ms=7, label="scene (gravity, drag, buoyancy)")
    fine = np.linspace(0.05, 1.05, 50)
    k = cfg.ball.drag_k
    ax.plot(fine * 100, [100 * expected_rebound(x, e_t, k) for x in fine], "-",
            label=f"expected, e = {e_t:.2f} with drag k = {k}")
    ax.plot(fine * 100, 100 * e_t**2 * fine, "--", color="grey", label=f"e = {e_t:.2f} without drag")
    ax.plot([ITTF_DROP * 100], [ITTF_REBOUND * 100], "*", ms=14, color="tab:red",
            label=f"ITTF: 30.5 → about 23 cm (e ≈ {t['ittf_implied_cor']:.3f} with drag)")
    ax.set(xlabel="drop height above contact [cm]", ylabel="rebound height [cm]", title="Drop test")
    ax.legend(fontsize=8, loc="upper left")

    ax = axes[0, 2]
    b = res["bounce"]
    vout, v_ref, wout, w_ref = b["_arrays"]
    dv = vout - v_ref
    dw = wout - w_ref
    for i, label in enumerate("xyz"):
        ax.plot(v_ref[:, i], dv[:, i], ".", ms=4, label=f"v_{label}")
    ax.axhspan(-BOUNCE_VEL_RMS_MAX, BOUNCE_VEL_RMS_MAX, color="tab:green", alpha=0.12,
               label=f"±{BOUNCE_VEL_RMS_MAX} m/s (rms bound)")
    ax.set(xlabel="ballistics.table_bounce: outgoing velocity [m/s]", ylabel="scene − ballistics [m/s]",
           title=f"Bounce velocity, {b['n']} bounces: rms {b['vel_rms']:.3f}, max {b['vel_max']:.3f} m/s",
           ylim=(-0.25, 0.25))
    ax.legend(fontsize=8, loc="lower left", ncol=2)

    ax = axes[1, 0]
    for i, label in enumerate("xyz"):
        ax.plot(w_ref[:, i], dw[:, i], ".", ms=4, label=f"ω_{label}")
    ax.axhspan(-BOUNCE_SPIN_RMS_MAX, BOUNCE_SPIN_RMS_MAX, color="tab:green", alpha=0.12,
               label=f"±{BOUNCE_SPIN_RMS_MAX:g} rad/s (rms bound)")
    ax.set(xlabel="ballistics.table_bounce: outgoing spin [rad/s]", ylabel="scene − ballistics [rad/s]",
           title=f"Bounce spin: rms {b['spin_rms']:.2f}, max {b['spin_max']:.2f} rad/s", ylim=(-25, 25))
    ax.legend(fontsize=8, loc="lower left", ncol=2)

    ax = axes[1, 1]
    for name, case in res["flight"].items():
        times, err = case["_curve"]
        ax.plot(times, err, label=f"{name}: {case['final_mm']:.2f} mm")
    ax.axhline(FLIGHT_ERR_MAX * 1e3, color="tab:red", ls="--", label="reference bound 3 mm")
    ax.set(xlabel="time [s]", ylabel="‖scene − ballistics‖ [mm]", ylim=(0, 3.3),
           title=f"Flight at {FLIGHT_SPEED:g} m/s, {FLIGHT_SPIN:g} rad/s spin")
    ax.legend(fontsize=8, loc="upper left")

    ax = axes[1, 2]
    ax.axhspan(RACKET_COR_REF - RACKET_COR_TOL, RACKET_COR_REF + RACKET_COR_TOL, color="tab:green", alpha=0.15,
               label=f"reference {RACKET_COR_REF} ± {RACKET_COR_TOL}")
    for key, style, label in (("racket", "o-", "speculative off (default)"),
                              ("racket_speculative", "s--", "speculative on")):
        r = res[key]
        ax.plot(r["speeds"], r["cor"], style, label=label)
    for key, marker, label in (("tunnel", "v", "29-30 m/s, spec. off"),
                               ("tunnel_speculative", "^", "29-30 m/s, spec. on")):
        r = res[key]
        ax.plot(r["speeds"], r["cor"], marker, ls="none", ms=6, label=label)
    ax.set_xscale("log")
    ticks = [1, 2, 3, 5, 8, 15, 30]
    ax.set_xticks(ticks, labels=[str(v) for v in ticks])
    # the default contacts differ by hundredths: a zoom shows them against the reference band
    zoom = ax.inset_axes((0.1, 0.38, 0.45, 0.3))
    zoom.axhspan(RACKET_COR_REF - RACKET_COR_TOL, RACKET_COR_REF + RACKET_COR_TOL, color="tab:green", alpha=0.15)
    zoom.plot(res["racket"]["speeds"], res["racket"]["cor"], "o-", ms=4)
    zoom.plot(res["tunnel"]["speeds"], res["tunnel"]["cor"], "v", ms=4, color="tab:green")
    zoom.set_xscale("log")
    zoom.set_xticks(ticks, labels=[str(v) for v in ticks], fontsize=7)
    zoom.tick_params(labelsize=7)
    zoom.set_ylim(0.74, 0.81)
    zoom.set_title("speculative off (zoom)", fontsize=8)
    zoom.grid(alpha=0.3)
    ax.set(xlabel="closing speed [m/s]", ylabel="normal COR against the held arm", ylim=(-0.3, 1.0),
           title="Racket restitution (every shot came back: no tunnelling)"
           if all(res["tunnel"]["returned"]) else "Racket restitution (TUNNELLING at 29-30 m/s)")
    ax.legend(fontsize=8, loc="lower left")

    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.suptitle("wam_tt scene physics against the published values and wam_tt.ballistics", fontsize=14)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary_rows(res: dict, cfg: Config) -> list[tuple[str, str, str, bool | None]]:
    """(quantity, reference, scene, ok); ok is None for rows shown for information only."""
    t, b, e_t = res["table"], res["bounce"], cfg.table.cor
    rows = []
    dev = max(abs(c - e_t) for c in t["impact_cor"])
    rows.append(("table COR, impacts 1-8 m/s", f"{e_t:.2f} ± {TABLE_COR_TOL}",
                 f"{min(t['impact_cor']):.4f}-{max(t['impact_cor']):.4f}", dev <= TABLE_COR_TOL))
    dev = max(abs(c - e_t) for c in t["drop_cor"])
    rows.append(("table COR, drops 0.1-1 m (drag-corrected)", f"{e_t:.2f} ± {TABLE_COR_TOL}",
                 f"{min(t['drop_cor']):.4f}-{max(t['drop_cor']):.4f}", dev <= TABLE_COR_TOL))
    i = int(np.argmin(np.abs(np.array(t["drop_heights"]) - ITTF_DROP)))
    rows.append(("rebound of a 30.5 cm drop", f"ITTF about {ITTF_REBOUND * 100:.0f} cm",
                 f"{t['rebound'][i] * 100:.1f} cm (expected {t['rebound_expected'][i] * 100:.1f})", None))
    rows.append(("bounce vs ballistics: velocity rms (max)", f"< {BOUNCE_VEL_RMS_MAX} m/s",
                 f"{b['vel_rms']:.4f} ({b['vel_max']:.4f}) m/s", b["vel_rms"] < BOUNCE_VEL_RMS_MAX))
    rows.append(("bounce vs ballistics: spin rms (max)", f"< {BOUNCE_SPIN_RMS_MAX:g} rad/s",
                 f"{b['spin_rms']:.2f} ({b['spin_max']:.2f}) rad/s", b["spin_rms"] < BOUNCE_SPIN_RMS_MAX))
    dev = max(abs(b["normal_cor_min"] - e_t), abs(b["normal_cor_max"] - e_t))
    rows.append(("normal COR of the oblique bounces", f"{e_t:.2f} ± {TABLE_COR_TOL}",
                 f"{b['normal_cor_min']:.4f}-{b['normal_cor_max']:.4f}", dev <= TABLE_COR_TOL))
    worst = max(c["final_mm"] for c in res["flight"].values())
    rows.append(("flight vs ballistics after 0.5 s (worst axis)", f"< {FLIGHT_ERR_MAX * 1e3:g} mm",
                 f"{worst:.2f} mm", worst < FLIGHT_ERR_MAX * 1e3))
    r = res["racket"]
    n = len(RACKET_SPEEDS)
    low = r["cor"][:n]
    rows.append(("racket COR, held arm, 1-8 m/s", f"{RACKET_COR_REF} ± {RACKET_COR_TOL}",
                 f"{min(low):.4f}-{max(low):.4f}", max(abs(c - RACKET_COR_REF) for c in low) <= RACKET_COR_TOL))
    for speed, cor in zip(r["speeds"][n:], r["cor"][n:]):
        rows.append((f"racket COR at {speed:g} m/s", "(reference is for 1-8 m/s)", f"{cor:.4f}",
                     None))
    tun = res["tunnel"]
    got = f"{sum(tun['returned'])}/{len(tun['returned'])} returned, COR {min(tun['cor']):.3f}-{max(tun['cor']):.3f}"
    rows.append((f"no tunnelling, 29-30 m/s ({len(TUNNEL_SPEEDS)} phases)", "all returned", got,
                 all(tun["returned"])))
    spec, spec_t = res["racket_speculative"], res["tunnel_speculative"]
    rows.append(("speculative on: racket COR 1-8 m/s", "(off by default)",
                 f"{min(spec['cor'][:n]):.3f}-{max(spec['cor'][:n]):.3f}", None))
    fast = spec["cor"][n:] + spec_t["cor"]
    got = f"{min(fast):.3f}-{max(fast):.3f}, {sum(spec_t['returned'])}/{len(spec_t['returned'])} returned"
    rows.append(("speculative on: COR 15-30 m/s", "(off by default)", got, None))
    return rows


def print_table(rows: list[tuple[str, str, str, bool | None]]) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    header = ("quantity", "reference", "scene")
    widths = [max(w, len(h)) for w, h in zip(widths, header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)) + "  ok")
    print("  ".join("-" * w for w in widths) + "  --")
    for name, ref, got, ok in rows:
        print("  ".join(s.ljust(w) for s, w in zip((name, ref, got), widths)) + {True: "  ok", False: "  FAIL", None: "  info"}[ok])


def public(res):
    """The results without the plotting arrays (keys starting with '_'), for JSON."""
    if isinstance(res, dict):
        return {k: public(v) for k, v in res.items() if not k.startswith("_")}
    return res


# ------------------------------------------------------------------------------------- the real table

# the bounds the real table must meet: the world against the identified model on the real balls
SECOND_BOUNCE_MEDIAN_MAX, SECOND_BOUNCE_P95_MAX = 0.02, 0.05    # m
END_TIME_MEDIAN_MAX = 0.003                                     # s, at y = -1.2 m
TANGENTIAL_RATIO_TOL = 0.02
REAL_SERVES = DATA_DIR / "real_serves.json"
PLOTTED_BALLS = 4


def horizontal_ratio(b: validation.TrackBounce) -> float:
    """Speed along the table top after the bounce over the speed before it."""
    return float(np.linalg.norm(b.vel_out[:2]) / np.linalg.norm(b.vel_in[:2]))


def normal_ratio(b: validation.TrackBounce) -> float:
    return float(-b.vel_out[2] / b.vel_in[2])


def _q(values, pct: float) -> float:
    return float(np.percentile(values, pct)) if len(values) else float("nan")


def _spread(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"n": int(values.size), "median": _q(values, 50), "p95": _q(values, 95)}


def compare_set(pairs: list[validation.Pairing]) -> dict:
    """Differences (ours - theirs) over the balls that met nothing but the table in our scene."""
    clean = [p for p in pairs if not p.touched]
    out: dict = {"n": len(pairs), "touched_net": len(pairs) - len(clean)}
    for k in (0, 1):
        both = [p for p in clean if len(p.theirs.bounces) > k and len(p.ours.bounces) > k]
        only = sum(1 for p in clean if (len(p.theirs.bounces) > k) != (len(p.ours.bounces) > k))
        bt = [p.theirs.bounces[k] for p in both]
        bo = [p.ours.bounces[k] for p in both]
        rt, ro = [horizontal_ratio(b) for b in bt], [horizontal_ratio(b) for b in bo]
        nt, no = [normal_ratio(b) for b in bt], [normal_ratio(b) for b in bo]
        out[f"bounce{k + 1}"] = {
            "n": len(both), "in_one_model_only": only,
            "point_error_m": _spread([np.linalg.norm(o.point - t.point) for o, t in zip(bo, bt)]),
            "time_error_s": _spread([abs(o.time - t.time) for o, t in zip(bo, bt)]),
            "tangential_ratio_theirs": _spread(rt), "tangential_ratio_ours": _spread(ro),
            "tangential_ratio_diff": _spread(np.abs(np.subtract(ro, rt))),
            "normal_ratio_theirs": _spread(nt), "normal_ratio_ours": _spread(no),
            "_point_errors": np.array([o.point - t.point for o, t in zip(bo, bt)]).reshape(-1, 2),
            "_ratio_diffs": np.subtract(ro, rt),
        }
    ends = [p for p in clean if p.theirs.end_time is not None and p.ours.end_time is not None]
    dpos = np.array([p.ours.end_pos - p.theirs.end_pos for p in ends]).reshape(-1, 3)
    dt = np.array([p.ours.end_time - p.theirs.end_time for p in ends])
    out["end"] = {"n": len(ends), "position_error_m": _spread(np.linalg.norm(dpos[:, [0, 2]], axis=1)),
                  "height_error_m": _spread(np.abs(dpos[:, 2])), "time_error_s": _spread(np.abs(dt)),
                  "time_bias_s": float(np.median(dt)) if dt.size else float("nan"), "_dt": dt, "_dz": dpos[:, 2]}
    return out


def measure_recipe(cfg: Config) -> dict:
    """The restitution recipe's properties on this table: COR of straight impacts at 1-8 m/s and 29-30 m/s (no
    tunnelling: the ball comes back up), the racket's COR at 1-8 m/s and its 29-30 m/s shots."""
    world = World(validation.contact_only(cfg))
    return {"impact_cor": [validation.table_cor(cfg, float(v), world) for v in IMPACT_SPEEDS],
            "fast_cor": [validation.table_cor(cfg, float(v), world) for v in TUNNEL_SPEEDS],
            "racket": measure_racket(cfg, RACKET_SPEEDS), "racket_tunnel": measure_racket(cfg, TUNNEL_SPEEDS)}


def measure_identified_contact(cfg: Config) -> dict:
    """The alternative: the identified ball-table contact as it is, in our scene (table COR 1-8 and 29-30 m/s)."""
    world = World(validation.contact_only(cfg))
    validation.use_identified_table_contact(world)
    return {"impact_cor": [validation.table_cor(cfg, float(v), world) for v in IMPACT_SPEEDS],
            "fast_cor": [validation.table_cor(cfg, float(v), world) for v in TUNNEL_SPEEDS]}


def _cm(s: dict) -> str:
    return f"{100 * s['median']:.2f} / {100 * s['p95']:.2f} cm"


def _ms(s: dict) -> str:
    return f"{1e3 * s['median']:.2f} / {1e3 * s['p95']:.2f} ms"


def real_table_rows(res: dict, cfg: Config) -> list[tuple[str, str, str, bool | None]]:
    rows = []
    for name in ("serves", "rally"):
        c = res[name]
        tag = f"{name} ({c['n']}, {c['touched_net']} touched the net in ours)"
        for k in (1, 2):
            b = c[f"bounce{k}"]
            if not b["n"]:
                rows.append((f"{tag}: bounce {k}", "", f"none on the table in both ({b['in_one_model_only']} in one)",
                             None))
                continue
            ok = None
            if name == "serves" and k == 2:
                ok = (b["point_error_m"]["median"] <= SECOND_BOUNCE_MEDIAN_MAX
                      and b["point_error_m"]["p95"] <= SECOND_BOUNCE_P95_MAX)
            ref = (f"<= {100 * SECOND_BOUNCE_MEDIAN_MAX:g} / {100 * SECOND_BOUNCE_P95_MAX:g} cm" if ok is not None
                   else "")
            rows.append((f"{tag}: bounce {k} point, median / p95 ({b['n']}; {b['in_one_model_only']} in one only)",
                         ref, _cm(b["point_error_m"]), ok))
            rows.append((f"{tag}: bounce {k} time, median / p95", "", _ms(b["time_error_s"]), None))
            diff = b["tangential_ratio_diff"]["median"]
            got = (f"{b['tangential_ratio_theirs']['median']:.3f} / {b['tangential_ratio_ours']['median']:.3f}"
                   f" ({diff:.4f}, p95 {b['tangential_ratio_diff']['p95']:.4f})")
            rows.append((f"{tag}: bounce {k} tangential speed ratio theirs / ours (median |diff|)",
                         f"|diff| <= {TANGENTIAL_RATIO_TOL}", got, diff <= TANGENTIAL_RATIO_TOL))
            rows.append((f"{tag}: bounce {k} normal speed ratio theirs / ours (median)", "",
                         f"{b['normal_ratio_theirs']['median']:.3f} / {b['normal_ratio_ours']['median']:.3f}", None))
        e = c["end"]
        rows.append((f"{tag}: at y = {validation.ROBOT_END_Y} m, (x, z) position, median / p95 ({e['n']})", "",
                     _cm(e["position_error_m"]), None))
        rows.append((f"{tag}: at y = {validation.ROBOT_END_Y} m, height, median / p95", "", _cm(e["height_error_m"]),
                     None))
        rows.append((f"{tag}: at y = {validation.ROBOT_END_Y} m, time, median / p95 (bias)",
                     f"<= {1e3 * END_TIME_MEDIAN_MAX:g} ms", _ms(e["time_error_s"]) +
                     f" ({1e3 * e['time_bias_s']:+.2f})", e["time_error_s"]["median"] <= END_TIME_MEDIAN_MAX))
    r, e_t = res["recipe"], cfg.table.cor
    dev = max(abs(c - e_t) for c in r["impact_cor"])
    rows.append(("recipe: table COR, impacts 1-8 m/s", f"{e_t:g} ± {TABLE_COR_TOL}",
                 f"{min(r['impact_cor']):.4f}-{max(r['impact_cor']):.4f}", dev <= TABLE_COR_TOL))
    fast = r["fast_cor"]
    rows.append((f"recipe: table at 29-30 m/s ({len(fast)} phases)", "all bounce back, COR as above",
                 f"COR {min(fast):.4f}-{max(fast):.4f}", all(abs(c - e_t) <= TABLE_COR_TOL for c in fast)))
    low = r["racket"]["cor"]
    rows.append(("recipe: racket COR, held arm, 1-8 m/s", f"{RACKET_COR_REF} ± {RACKET_COR_TOL}",
                 f"{min(low):.4f}-{max(low):.4f}", max(abs(c - RACKET_COR_REF) for c in low) <= RACKET_COR_TOL))
    tun = r["racket_tunnel"]
    got = f"{sum(tun['returned'])}/{len(tun['returned'])} returned, COR {min(tun['cor']):.3f}-{max(tun['cor']):.3f}"
    rows.append((f"recipe: racket at 29-30 m/s ({len(tun['cor'])} phases)", "all returned", got,
                 all(tun["returned"])))
    alt = res["identified_contact"]
    rows.append(("not chosen: identified contact in our scene, table COR 1-8 m/s", "(speed-independent?)",
                 f"{min(alt['impact_cor']):.4f}-{max(alt['impact_cor']):.4f}", None))
    rows.append(("not chosen: identified contact in our scene, table COR 29-30 m/s", "",
                 f"{min(alt['fast_cor']):.4f}-{max(alt['fast_cor']):.4f}", None))
    return rows


def plot_real_table(cfg: Config, states: list, labels: list[str], res: dict, out: Path) -> list[Path]:
    model = validation.identified_model(cfg)
    data = mujoco.MjData(model)
    world = World(cfg)
    fig, axes = plt.subplots(2, 1, figsize=(12, 8), sharex=True)
    for i, (state, label) in enumerate(zip(states, labels)):
        colour = f"C{i}"
        theirs = validation.roll_identified(cfg, model, data, state)
        ours = validation.roll_world(world, state)
        for ax, axis in zip(axes, (2, 0)):
            ax.plot(theirs.pos[:, 1], theirs.pos[:, axis], "-", color=colour, lw=2.5, alpha=0.45,
                    label=f"{label}: identified model" if axis == 2 else None)
            ax.plot(ours.pos[:, 1], ours.pos[:, axis], "--", color=colour, lw=1.2,
                    label=f"{label}: our scene" if axis == 2 else None)
    t = cfg.table
    axes[0].plot([-t.length / 2, t.length / 2], [t.height, t.height], "k-", lw=3)
    axes[0].plot([0, 0], [t.height, t.height + t.net_height], "k-", lw=2)
    for ax in axes:
        ax.axvline(validation.ROBOT_END_Y, color="grey", ls=":", lw=1)
    axes[0].set(ylabel="z [m]", title="Real balls in the identified model (thick) and our scene (dashed)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].set(xlabel="y [m] (robot at -y)", ylabel="x [m]")
    traj = out / "real_table_trajectories.png"
    fig.tight_layout()
    fig.savefig(traj, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(17, 5))
    ax = axes[0]
    err = res["serves"]["bounce2"]["_point_errors"] * 100
    ax.scatter(err[:, 1], err[:, 0], s=4, alpha=0.5)
    ax.add_patch(plt.Circle((0, 0), 100 * SECOND_BOUNCE_MEDIAN_MAX, fill=False, color="tab:green"))
    ax.add_patch(plt.Circle((0, 0), 100 * SECOND_BOUNCE_P95_MAX, fill=False, color="tab:green", ls="--"))
    med = res["serves"]["bounce2"]["point_error_m"]
    ax.set(xlabel="Δy [cm]", ylabel="Δx [cm]", aspect="equal", xlim=(-8, 8), ylim=(-8, 8),
           title=f"Serves' second bounce, ours - theirs\nmedian {100 * med['median']:.2f} cm, "
                 f"p95 {100 * med['p95']:.2f} cm (circles: 2 and 5 cm)")
    ax = axes[1]
    for name in ("serves", "rally"):
        dt = res[name]["end"]["_dt"] * 1e3
        ax.hist(dt, bins=np.linspace(-15, 15, 61), alpha=0.55, label=f"{name} ({dt.size})")
    ax.axvspan(-1e3 * END_TIME_MEDIAN_MAX, 1e3 * END_TIME_MEDIAN_MAX, color="tab:green", alpha=0.12)
    ax.set(xlabel="time at y = -1.2 m, ours - theirs [ms]", ylabel="balls",
           title="Arrival at the robot's end")
    ax.legend(fontsize=8)
    ax = axes[2]
    for name in ("serves", "rally"):
        for k in (1, 2):
            d = res[name][f"bounce{k}"]["_ratio_diffs"]
            if d.size:
                ax.hist(d, bins=np.linspace(-0.06, 0.06, 61), alpha=0.5, label=f"{name}, bounce {k} ({d.size})")
    ax.axvspan(-TANGENTIAL_RATIO_TOL, TANGENTIAL_RATIO_TOL, color="tab:green", alpha=0.12)
    ax.set(xlabel="tangential speed ratio through the bounce, ours - theirs", ylabel="bounces",
           title="Tangential response")
    ax.legend(fontsize=8)
    errs = out / "real_table_errors.png"
    fig.tight_layout()
    fig.savefig(errs, dpi=110)
    plt.close(fig)
    return [traj, errs]


def against_identified(args, cfg: Config) -> int:
    from wam_tt.world.launcher import load_ball_states

    start = time.perf_counter()
    serves = load_ball_states(REAL_SERVES, cfg)
    if args.serves:
        serves = serves[:: max(1, len(serves) // args.serves)][: args.serves]
    rally = validation.rally_states(args.rally, cfg, seed=0)
    res: dict = {"config": str(args.config)}
    progress(f"{len(serves)} real serves and {len(rally)} rally balls in both models")
    res["serves"] = compare_set(validation.against_identified(cfg, serves))
    res["rally"] = compare_set(validation.against_identified(cfg, rally))
    progress("the restitution recipe on this table; the identified contact in our scene")
    res["recipe"] = measure_recipe(cfg)
    res["identified_contact"] = measure_identified_contact(cfg)
    speeds = np.linalg.norm([s.vel for s in rally], axis=1)
    spins = np.linalg.norm([s.spin for s in rally], axis=1)
    res["rally_sample"] = {"speed_p5_p50_p95": np.percentile(speeds, [5, 50, 95]).tolist(),
                           "spin_p50_p95": np.percentile(spins, [50, 95]).tolist(),
                           "topspin_share": float(np.mean([s.spin[0] > 0 for s in rally]))}
    args.out.mkdir(parents=True, exist_ok=True)
    chosen = [0, 1, len(serves) // 2]
    pngs = plot_real_table(cfg, [serves[i] for i in chosen] + [rally[0]],
                           [f"serve {i}" for i in chosen] + ["rally 0"], res, args.out)
    rows = real_table_rows(res, cfg)
    res["checks"] = {name: ok for name, _, _, ok in rows if ok is not None}
    res["all_ok"] = all(res["checks"].values())
    res["seconds"] = time.perf_counter() - start
    rs = res["rally_sample"]
    print(f"config {args.config}: table cor {cfg.table.cor:g}, friction {cfg.table.friction:g}")
    print(f"rally sample: speed p5/p50/p95 {rs['speed_p5_p50_p95'][0]:.2f}/{rs['speed_p5_p50_p95'][1]:.2f}/"
          f"{rs['speed_p5_p50_p95'][2]:.2f} m/s, spin p50/p95 {rs['spin_p50_p95'][0]:.0f}/{rs['spin_p50_p95'][1]:.0f}"
          f" rad/s, topspin {100 * rs['topspin_share']:.0f} %")
    print_table(rows)
    print(f"\nfigures: {', '.join(str(p) for p in pngs)}   ({res['seconds']:.1f} s)")
    if args.json:
        print(json.dumps(public(res)))
    return 0 if res["all_ok"] else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="directory for the PNGs")
    parser.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    parser.add_argument("--config", type=Path, help="TOML configuration of the world to measure (default: defaults)")
    parser.add_argument("--against-identified", action="store_true",
                        help="the real table: the scene against DeepMind's identified model on real balls")
    parser.add_argument("--serves", type=int, default=0, help="with --against-identified: every k-th serve, this "
                        "many (0: all 2,704)")
    parser.add_argument("--rally", type=int, default=500, help="with --against-identified: rally balls")
    args = parser.parse_args()
    if args.serves < 0 or args.rally < 1:
        print(f"error: --serves must be >= 0 and --rally >= 1, got {args.serves} and {args.rally}", file=sys.stderr)
        return 2
    try:
        cfg = config_mod.load(args.config)
    except config_mod.ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.against_identified:
        if args.out == DEFAULT_OUT:
            args.out = Path("out/real_table")
        return against_identified(args, cfg)
    start = time.perf_counter()
    spec_cfg = with_physics(cfg, speculative=True)
    res = {}
    progress("table: straight impacts and drops")
    res["table"] = measure_table(cfg)
    progress(f"bounces: {len(BOUNCE_SPEEDS) * len(BOUNCE_ANGLES) * len(bounce_spins())} oblique impacts")
    res["bounce"] = measure_bounces(cfg)
    progress("free flight")
    res["flight"] = measure_flight(cfg)
    progress("racket against the held arm, speculative off and on")
    speeds = [*RACKET_SPEEDS, *RACKET_FAST]
    res["racket"] = measure_racket(cfg, speeds)
    res["racket_speculative"] = measure_racket(spec_cfg, speeds)
    progress("tunnelling at 29-30 m/s")
    res["tunnel"] = measure_racket(cfg, TUNNEL_SPEEDS)
    res["tunnel_speculative"] = measure_racket(spec_cfg, TUNNEL_SPEEDS)

    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "physics_validation.png"
    write_figure(res, cfg, png)
    rows = summary_rows(res, cfg)
    res["checks"] = {name: ok for name, _, _, ok in rows if ok is not None}
    res["all_ok"] = all(res["checks"].values())
    res["seconds"] = time.perf_counter() - start
    print_table(rows)
    print(f"\nfigure: {png}   ({res['seconds']:.1f} s)")
    if args.json:
        print(json.dumps(public(res)))
    return 0 if res["all_ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
