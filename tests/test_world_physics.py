"""The simulated ball physics against the reference numbers (docs/physics.md).

The expected values are the reference constants themselves (0.88, 0.78, ITTF ball), never outputs of the
scene; the analytic side of the comparisons is `wam_tt.ballistics`, which has its own tests.
"""

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wam_tt import ballistics, validation
from wam_tt import config as config_mod
from wam_tt.config import Config
from wam_tt.world import scene as scene_mod
from wam_tt.world.launcher import load_ball_states
from wam_tt.world.sim import World

CFG = Config()
TABLE_COR, RACKET_COR = 0.88, 0.78


def with_section(cfg: Config, section: str, **changes) -> Config:
    return cfg.replace(**{section: dataclasses.replace(getattr(cfg, section), **changes)})


@pytest.fixture(scope="module")
def contact_world() -> World:
    """One scene without gravity and air, reused: building it costs more than a bounce."""
    return World(validation.contact_only(CFG))


def pair_index(model: mujoco.MjModel, a: str, b: str) -> int:
    ga, gb = model.geom(a).id, model.geom(b).id
    for i in range(model.npair):
        if {int(model.pair_geom1[i]), int(model.pair_geom2[i])} == {ga, gb}:
            return i
    raise AssertionError(f"no contact pair {a}-{b}")


# ------------------------------------------------------------------------------------------------- the ball

def test_ball_is_an_ittf_ball_with_thin_shell_inertia():
    model = scene_mod.build(CFG).model
    geom, body = model.geom("ball"), model.body("ball")
    assert geom.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert geom.size[0] == pytest.approx(0.020, abs=1e-12)
    assert body.mass[0] == pytest.approx(0.0027, abs=1e-12)
    np.testing.assert_allclose(body.inertia, [7.2e-7] * 3, rtol=1e-9)
    assert model.jnt_type[body.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE


def test_buoyancy_without_drag_reduces_gravity_by_the_displaced_air():
    cfg = with_section(CFG, "ball", drag_k=0.0, magnus=0.0)
    duration = 0.3
    times, pos = validation.free_flight(cfg, np.zeros(3), np.zeros(3), duration)
    volume = 4.0 / 3.0 * math.pi * 0.02**3
    expected = 9.81 * (1.0 - 1.2 * volume / 0.0027)
    # from rest under constant acceleration z = z0 - a t^2 / 2; the half-step start makes the steps exact for it
    measured = 2.0 * (pos[0, 2] - pos[-1, 2]) / times[-1] ** 2
    assert measured == pytest.approx(expected, rel=1e-6)
    assert measured < 9.81 * (1 - 0.01)   # the 1.5 % lift is really there
    assert np.abs(pos[:, :2] - pos[0, :2]).max() < 1e-12   # straight down: nothing pushes it sideways


# ------------------------------------------------------------------------------------------------- table

@pytest.mark.parametrize("speed", [1.0, 4.0, 8.0])
def test_table_cor_is_the_ittf_value(contact_world, speed):
    assert validation.table_cor(CFG, speed, contact_world) == pytest.approx(TABLE_COR, abs=0.01)


@pytest.mark.parametrize("timestep", [0.0005, 0.002])
def test_contact_damping_follows_the_timestep(timestep):
    cfg = with_section(CFG, "physics", timestep=timestep)
    model = scene_mod.build(cfg).model
    stiffness = cfg.physics.contact_stiffness
    for other, cor in (("table", cfg.table.cor), ("racket", cfg.racket.cor)):
        solref = model.pair_solref[pair_index(model, "ball", other)]
        np.testing.assert_allclose(solref, [-stiffness, -(1.0 + cor) / timestep], rtol=1e-12)
    world = World(validation.contact_only(cfg))
    for speed in (1.0, 8.0):
        assert validation.table_cor(cfg, speed, world) == pytest.approx(TABLE_COR, abs=0.01)


def test_configured_table_cor_is_what_the_ball_does():
    cfg = with_section(CFG, "table", cor=0.7)
    world = World(validation.contact_only(cfg))
    for speed in (1.0, 4.0, 8.0):
        assert validation.table_cor(cfg, speed, world) == pytest.approx(0.70, abs=0.01)


def bounce_grid():
    """Corners and middle of 3-8 m/s, 15-60 deg below the horizontal, spin +-150 rad/s about each axis."""
    spins = [np.zeros(3)] + [s * axis for axis in np.eye(3) for s in (-150.0, 150.0)]
    spins.append(150.0 * np.array([1.0, -1.0, 1.0]) / math.sqrt(3))
    for speed in (3.0, 5.5, 8.0):
        for angle in np.radians([15.0, 35.0, 60.0]):
            vel = speed * np.array([0.0, -math.cos(angle), -math.sin(angle)])
            for spin in spins:
                yield vel, spin


def test_bounce_with_spin_matches_the_analytic_model(contact_world):
    model = ballistics.from_config(CFG)
    vin, win, vout, wout = [], [], [], []
    for vel, spin in bounce_grid():
        v, w = validation.table_impact(CFG, vel, spin, contact_world)
        vin.append(vel)
        win.append(spin)
        vout.append(v)
        wout.append(w)
    v_ref, w_ref = ballistics.table_bounce(np.array(vin), np.array(win), model)
    dv = np.linalg.norm(np.array(vout) - v_ref, axis=1)
    dw = np.linalg.norm(np.array(wout) - w_ref, axis=1)
    assert np.sqrt(np.mean(dv**2)) < 0.1, f"velocity rms {np.sqrt(np.mean(dv**2)):.3f} m/s (max {dv.max():.3f})"
    assert np.sqrt(np.mean(dw**2)) < 10.0, f"spin rms {np.sqrt(np.mean(dw**2)):.2f} rad/s (max {dw.max():.2f})"
    # the normal restitution holds whatever the spin and angle (friction is out of the normal solve)
    np.testing.assert_allclose(np.array(vout)[:, 2], -TABLE_COR * np.array(vin)[:, 2], rtol=0.01)


# ------------------------------------------------------------------------------------------------- flight

@pytest.mark.parametrize("spin", [[50.0, 0.0, 0.0], [0.0, 0.0, -50.0], [-50.0, 0.0, 0.0]],
                         ids=["topspin", "sidespin", "backspin"])
def test_flight_with_drag_and_magnus_matches_ballistics(spin):
    vel = 6.0 * np.array([0.0, -math.cos(0.17), math.sin(0.17)])
    spin = np.array(spin)
    times, pos = validation.free_flight(CFG, vel, spin, 0.5)
    ref, _ = ballistics.flight_trajectory(validation.FREE_FLIGHT_START, vel, spin, times[[0, -1]],
                                          ballistics.from_config(CFG))
    assert np.linalg.norm(pos[-1] - ref[-1]) < 3e-3
    # and the flight really is shaped by the air: vacuum would be centimetres away
    vacuum, _ = ballistics.fly(validation.FREE_FLIGHT_START, vel, spin, 0.5,
                               dataclasses.replace(ballistics.from_config(CFG), drag_k=0.0, magnus=0.0))
    assert np.linalg.norm(pos[-1] - vacuum) > 0.03


# ------------------------------------------------------------------------------------------------- racket

@pytest.mark.parametrize("speed", [3.0, 8.0])
def test_racket_cor_against_the_held_arm(speed):
    shot = validation.racket_shot(CFG, speed)
    assert shot.returned
    assert shot.cor == pytest.approx(RACKET_COR, abs=0.02)


# 29.95 m/s: the shot starts 3 cm off the face, so the first touching step sinks the ball almost a full step
# (29.9 mm) into the blade, the worst phase at this speed; 30.0 m/s lands exactly on the face.
@pytest.mark.parametrize("speed", [29.95, 30.0])
def test_no_tunnelling_at_30_m_per_s(speed):
    shot = validation.racket_shot(CFG, speed)
    assert shot.returned
    assert shot.cor > 0.5   # bounced off the face it came to, not pushed through or stuck in the blade


def test_configured_racket_cor_is_what_the_ball_does():
    cfg = with_section(CFG, "racket", cor=0.7)
    for speed in (3.0, 8.0):
        assert validation.racket_shot(cfg, speed).cor == pytest.approx(0.70, abs=0.02)



# ---------------------------------------------------------------------------------------------- the real table
# Ground truth: DeepMind's identified MuJoCo model of the real table (docs/real_table.md), rolled
# out on real serves; its published normal COR is "about 0.97" and its friction 0.1.

ROOT = Path(__file__).resolve().parents[1]
REAL_TABLE = config_mod.load(ROOT / "configs" / "identified_table.toml")
IDENTIFIED_COR = 0.97


def test_real_table_is_a_world_only_configuration():
    default = Config()
    assert REAL_TABLE.replace(table=default.table, ball=default.ball, realism=default.realism) == default
    assert REAL_TABLE.racket == default.racket and REAL_TABLE.physics == default.physics


@pytest.mark.parametrize("speed", [1.0, 4.5, 8.0, 29.95])
def test_real_table_keeps_the_speed_independent_cor(speed):
    # the one-step recipe at any speed, 30 m/s included: the ball comes back up (no tunnelling) with the same COR
    assert validation.table_cor(REAL_TABLE, speed) == pytest.approx(IDENTIFIED_COR, abs=0.005)


def test_real_table_leaves_the_racket_as_it_was():
    assert validation.racket_shot(REAL_TABLE, 5.0).cor == pytest.approx(RACKET_COR, abs=0.02)
    assert validation.racket_shot(REAL_TABLE, 29.95).returned


def test_without_buoyancy_the_ball_falls_at_g():
    cfg = with_section(REAL_TABLE, "ball", drag_k=0.0, magnus=0.0)
    times, pos = validation.free_flight(cfg, np.zeros(3), np.zeros(3), 0.3)
    assert 2.0 * (pos[0, 2] - pos[-1, 2]) / times[-1] ** 2 == pytest.approx(9.81, rel=1e-6)


@pytest.fixture(scope="module")
def real_serve_pairs():
    """Every 300th real serve (9 of them) in the identified model and in the real table's scene."""
    states = load_ball_states(ROOT / "data" / "real_serves.json", REAL_TABLE)[::300]
    return validation.against_identified(REAL_TABLE, states)


def tangential_ratio_difference(p: validation.Pairing) -> float:
    """Speed along the table after / before the first bounce, ours minus theirs."""
    o, t = p.ours.bounces[0], p.theirs.bounces[0]
    return float(np.linalg.norm(o.vel_out[:2]) / np.linalg.norm(o.vel_in[:2])
                 - np.linalg.norm(t.vel_out[:2]) / np.linalg.norm(t.vel_in[:2]))


def test_real_table_bounces_real_serves_as_the_identified_model(real_serve_pairs):
    second = []
    for p in real_serve_pairs:
        assert not p.touched
        assert len(p.ours.bounces) >= 2 and len(p.theirs.bounces) >= 2
        second.append(np.linalg.norm(p.ours.bounces[1].point - p.theirs.bounces[1].point))
    assert np.median(second) < 0.02 and max(second) < 0.05, np.round(second, 4)
    ratio = [tangential_ratio_difference(p) for p in real_serve_pairs]
    assert np.max(np.abs(ratio)) < 0.02, np.round(ratio, 4)


def test_real_table_brings_rally_balls_to_the_robot_when_the_identified_model_does():
    # the serves' arrival at y = -1.2 m comes after their second bounce, where the identified contact's COR
    # scatter (with the arrival phase against the step) spreads it; a rally ball arrives after one bounce
    pairs = validation.against_identified(REAL_TABLE, validation.rally_states(10, REAL_TABLE, seed=3))
    arrival = [abs(p.ours.end_time - p.theirs.end_time) for p in pairs if not p.touched]
    assert len(arrival) >= 8
    assert np.median(arrival) < 0.003, np.round(arrival, 4)
    assert np.max(np.abs([tangential_ratio_difference(p) for p in pairs])) < 0.02


def test_the_ittf_table_does_not_reproduce_the_real_one(real_serve_pairs):
    # the check above has teeth: the default table (friction 0.2) lands these serves' second bounce far short
    cfg = REAL_TABLE.replace(table=Config().table)
    pairs = validation.against_identified(cfg, [p.state for p in real_serve_pairs[:3]])
    shortfall = [p.ours.bounces[1].point[1] - p.theirs.bounces[1].point[1] for p in pairs if len(p.ours.bounces) > 1]
    assert min(shortfall) > 0.1   # toward +y: short of the robot's end
