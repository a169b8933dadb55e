"""The realistic world's ball, table and racket (world.physics_truth) against physical ground truth.

A World built with a drawn truth is measured the way the real quantities are: the table's restitution and
friction from a bounce, the racket's from a shot at a racket held still, the drag and Magnus from a flight, the
radius from where the ball touches the table. The expected values are the drawn ones; the belief (the config) is
checked to be measurably different, so that each test would fail on a world that ignored its truth.
"""

import copy
import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wam_tt import ballistics, validation
from wam_tt import config as config_mod
from wam_tt.config import Config
from wam_tt.world import physics_truth
from wam_tt.world import scene as scene_mod
from wam_tt.world import truth as world_truth
from wam_tt.world.launcher import BallState
from wam_tt.world.physics_truth import PhysicsTruth
from wam_tt.world.sim import World

SOURCES = physics_truth.SOURCES
REAL_TABLE_TOML = Path(config_mod.__file__).parent / "configs" / "real_table.toml"


def only(cfg: Config, *sources: str) -> Config:
    """`cfg` in the realistic world with just `sources` switched on."""
    return cfg.replace(realism=dataclasses.replace(cfg.realism, profile="realistic", sources=sources))


def with_section(cfg: Config, section: str, **changes) -> Config:
    return cfg.replace(**{section: dataclasses.replace(getattr(cfg, section), **changes)})


def seed_where(cfg: Config, differs) -> tuple[int, PhysicsTruth]:
    """The first trial seed whose drawn physics is measurably off the belief by `differs(truth)`."""
    for seed in range(1000):
        truth = physics_truth.draw(cfg, seed)
        if differs(truth):
            return seed, truth
    raise AssertionError("no seed draws a truth far enough from the belief")


def nominal_truth(cfg: Config) -> PhysicsTruth:
    """The truth that equals the belief."""
    return PhysicsTruth(drag_k=cfg.ball.drag_k, magnus=cfg.ball.magnus, ball_mass=cfg.ball.mass,
                        ball_radius=cfg.ball.radius, table_cor=cfg.table.cor, table_friction=cfg.table.friction,
                        racket_cor=cfg.racket.cor)


def model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    arrays = {name: getattr(model, name) for name in dir(model) if not name.startswith("_")}
    arrays = {name: np.array(a) for name, a in arrays.items() if isinstance(a, np.ndarray)}
    arrays.update({f"stat.{name}": np.array(getattr(model.stat, name))
                   for name in ("center", "extent", "meaninertia", "meanmass", "meansize")})
    arrays.update({f"opt.{name}": np.array(getattr(model.opt, name))
                   for name in ("timestep", "impratio", "gravity", "density", "noslip_iterations")})
    return arrays


def assert_models_equal(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    arrays_a, arrays_b = model_arrays(a), model_arrays(b)
    differ = [name for name in arrays_a if not np.array_equal(arrays_a[name], arrays_b[name])]
    assert not differ, f"fields differ: {differ}"


# ------------------------------------------------------------------------------------------------- the table

def sliding_bounce(cfg: Config, world: World) -> tuple[float, float]:
    """(normal COR, friction coefficient) measured on one oblique bounce without spin, gravity and air off.

    2 m/s down and 5 m/s along the table: the ball slides through the whole contact for any friction up to 0.4,
    so the tangential speed lost is mu times the normal speed change."""
    vel_in = np.array([0.0, -5.0, -2.0])
    vel_out, _ = validation.table_impact(cfg, vel_in, np.zeros(3), world)
    return float(-vel_out[2] / vel_in[2]), float((vel_out[1] - vel_in[1]) / (vel_out[2] - vel_in[2]))


def test_the_table_bounces_with_the_drawn_restitution_and_friction():
    cfg = only(validation.contact_only(Config()), "table")
    seed, drawn = seed_where(cfg, lambda t: abs(t.table_cor - cfg.table.cor) > 0.015
                             and abs(t.table_friction - cfg.table.friction) > 0.05)
    world = World(cfg, truth=world_truth.draw(cfg, seed))
    for speed in (1.0, 4.0, 8.0):
        assert validation.table_cor(cfg, speed, world) == pytest.approx(drawn.table_cor, abs=0.005)
    cor, mu = sliding_bounce(cfg, world)
    assert cor == pytest.approx(drawn.table_cor, abs=0.005)
    assert mu == pytest.approx(drawn.table_friction, abs=0.005)
    # the belief's table would have been measurably different
    belief_cor, belief_mu = sliding_bounce(cfg, World(cfg))
    assert abs(belief_cor - cor) > 0.01 and abs(belief_mu - mu) > 0.04


def test_a_frictionless_belief_gets_the_true_friction_and_back():
    # condim 1 (no friction rows) where the belief's table is frictionless; the truth's friction must still act
    cfg = only(validation.contact_only(with_section(Config(), "table", friction=0.0)), "table")
    drawn = physics_truth.draw(cfg, 0)
    world = World(cfg, truth=world_truth.draw(cfg, 0))
    assert sliding_bounce(cfg, world)[1] == pytest.approx(drawn.table_friction, abs=0.005)
    # and a frictionless truth on a table believed to have friction slides through without losing speed
    cfg = dataclasses.replace(Config(), realism=dataclasses.replace(cfg.realism, table_friction=(0.0, 0.0)))
    cfg = validation.contact_only(cfg)
    assert physics_truth.draw(cfg, 0).table_friction == 0.0
    assert sliding_bounce(cfg, World(cfg, truth=world_truth.draw(cfg, 0)))[1] == 0.0
    assert sliding_bounce(cfg, World(cfg))[1] == pytest.approx(cfg.table.friction, abs=0.005)


# ------------------------------------------------------------------------------------------------- the racket

def racket_cor(world: World, speed: float) -> float:
    """Normal restitution of a shot along the racket's normal at its centre, the arm still in its rest posture
    (gravity off, no torque: nothing moves it but the ball); relative normal speeds after / before."""
    cfg, m, d = world.cfg, world.model, world.data
    world.reset(BallState(pos=np.array([3.0, 3.0, 0.5]), vel=np.zeros(3), spin=np.zeros(3)),
                np.array(cfg.robot.rest_posture))
    centre, rot = world.site_pose("racket_centre")
    normal = rot[:, 2]
    start = centre + normal * (cfg.racket.thickness / 2 + cfg.ball.radius + 0.03)
    world.set_ball(BallState(pos=start, vel=-speed * normal, spin=np.zeros(3)))
    racket, racket_vel = m.body("racket").id, np.zeros(6)

    def relative_normal_speed() -> float:
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, racket, racket_vel, 0)
        return float((world.ball_truth().vel - racket_vel[3:]) @ normal)

    before = relative_normal_speed()
    assert np.abs(racket_vel).max() == 0.0   # held still until the ball arrives
    for _ in range(200):
        mujoco.mj_step(m, d)
        after = relative_normal_speed()
        if after > 0 and d.ncon == 0:
            return -after / before
    raise AssertionError("the ball never left the racket")


def test_the_racket_returns_the_ball_with_the_drawn_restitution():
    cfg = only(validation.contact_only(Config()), "racket")
    seed, drawn = seed_where(cfg, lambda t: abs(t.racket_cor - cfg.racket.cor) > 0.02)
    world = World(cfg, truth=world_truth.draw(cfg, seed))
    belief = World(cfg)
    for speed in (3.0, 8.0):
        measured = racket_cor(world, speed)
        assert measured == pytest.approx(drawn.racket_cor, abs=0.005)
        assert abs(racket_cor(belief, speed) - measured) > 0.015


# ------------------------------------------------------------------------------------------------- the ball

def flight_end(world: World, vel: np.ndarray, spin: np.ndarray, duration: float) -> tuple[float, np.ndarray]:
    start = validation.FREE_FLIGHT_START
    world.reset(BallState(pos=start.copy(), vel=vel, spin=spin), np.array(world.cfg.robot.rest_posture))
    for _ in range(round(duration / world.timestep)):
        mujoco.mj_step(world.model, world.data)
    return float(world.data.time), world.ball_truth().pos


@pytest.mark.parametrize("spin", [[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]], ids=["no spin", "topspin"])
def test_the_ball_flies_with_the_drawn_drag_and_magnus(spin):
    cfg = only(Config(), "ball")
    seed, drawn = seed_where(cfg, lambda t: abs(t.drag_k - cfg.ball.drag_k) > 0.006
                             and abs(t.magnus - cfg.ball.magnus) > 0.002)
    world = World(cfg, truth=world_truth.draw(cfg, seed))
    vel, spin = 6.0 * np.array([0.0, -math.cos(0.17), math.sin(0.17)]), np.array(spin)
    t, end = flight_end(world, vel, spin, 0.5)
    start = validation.FREE_FLIGHT_START
    true_end, _ = ballistics.fly(start, vel, spin, t, ballistics.from_config(drawn.config(cfg)))
    belief_end, _ = ballistics.fly(start, vel, spin, t, ballistics.from_config(cfg))
    assert np.linalg.norm(end - true_end) < 1e-3
    assert np.linalg.norm(end - belief_end) > 1e-2


def test_the_drawn_mass_and_radius_reach_the_model():
    cfg = only(Config(), "ball")
    seed, drawn = seed_where(cfg, lambda t: abs(t.ball_radius - cfg.ball.radius) > 5e-5
                             and abs(t.ball_mass - cfg.ball.mass) > 2.5e-5)
    world = World(cfg, truth=world_truth.draw(cfg, seed))
    m, d, s = world.model, world.data, world.scene
    assert m.body_mass[s.ball_body] == drawn.ball_mass
    np.testing.assert_allclose(m.body_inertia[s.ball_body], 2.0 / 3.0 * drawn.ball_mass * drawn.ball_radius**2,
                               rtol=1e-12)
    # the table's contact starts where the true surfaces meet: 20 um into the table by the true radius
    table_top = cfg.table.height
    depth = 2e-5
    world.reset(BallState(pos=np.array([0.2, -0.7, table_top + drawn.ball_radius - depth]), vel=np.zeros(3),
                          spin=np.zeros(3)), np.array(cfg.robot.rest_posture))
    table = s.geom_ids[scene_mod.TABLE]
    dists = [float(d.contact.dist[i]) for i in range(d.ncon) if table in d.contact.geom[i]]
    assert dists == [pytest.approx(-depth, abs=1e-9)]
    # at rest only gravity and the buoyancy of the true ball act: g (1 - rho V / m)
    world.reset(BallState(pos=validation.FREE_FLIGHT_START.copy(), vel=np.zeros(3), spin=np.zeros(3)),
                np.array(cfg.robot.rest_posture))
    d.qvel[s.ball_dof:s.ball_dof + 6] = 0.0   # reset starts it half a step back: no air at all
    mujoco.mj_forward(m, d)
    volume = 4.0 / 3.0 * math.pi * drawn.ball_radius**3
    expected = -cfg.physics.gravity * (1.0 - cfg.physics.air_density * volume / drawn.ball_mass)
    assert d.qacc[s.ball_dof + 2] == pytest.approx(expected, rel=1e-12)


# ------------------------------------------------------------------------------------------- applying a truth

@pytest.fixture(scope="module")
def scene() -> scene_mod.Scene:
    return scene_mod.build(Config())


def test_applying_a_truth_compiles_the_scene_of_the_true_config(scene):
    # everything the compiler derives from the ball's mass, inertia and size follows the truth; the only fields
    # left nominal are the camera and light offsets from the centre of mass (read by com-tracking cameras only)
    # and the visualisation statistics
    cfg = scene.config
    truth = physics_truth.draw(cfg, 7)
    model = copy.copy(scene.model)
    truth.apply(model, scene)
    compiled = scene_mod.build(truth.config(cfg)).model
    arrays, expected = model_arrays(model), model_arrays(compiled)
    left_nominal = {"cam_poscom0", "light_poscom0", "stat.center", "stat.extent", "stat.meanmass", "stat.meansize"}
    differ = [name for name in arrays
              if not np.allclose(arrays[name], expected[name], rtol=1e-12, atol=0.0) and name not in left_nominal]
    assert not differ, f"fields differ from the compiled true scene: {differ}"
    changed = [name for name in arrays if not np.array_equal(arrays[name], model_arrays(scene.model)[name])]
    assert {"geom_size", "geom_rbound", "geom_fluid", "body_mass", "pair_solref", "pair_friction"} <= set(changed)


def test_a_truth_applied_over_another_leaves_nothing_of_it(scene):
    cfg = scene.config
    a, b = physics_truth.draw(cfg, 1), physics_truth.draw(cfg, 2)
    once = copy.copy(scene.model)
    b.apply(once, scene)
    reused = copy.copy(scene.model)
    for truth in (a, b, b):
        truth.apply(reused, scene)
    assert_models_equal(reused, once)
    nominal_truth(cfg).apply(reused, scene)
    assert_models_equal(reused, scene.model)


def test_a_truth_applied_onto_the_scenes_own_model_leaves_nothing_of_the_last(scene):
    # the dm-control environment's World has a scene whose model is the one it reuses for every trial
    cfg = scene.config
    own = copy.copy(scene.model)
    shared = dataclasses.replace(scene, model=own)
    expected = copy.copy(scene.model)
    physics_truth.draw(cfg, 2).apply(expected, scene)
    for seed in (1, 2, 2, 1, 2):
        physics_truth.draw(cfg, seed).apply(own, shared)
    assert_models_equal(own, expected)
    nominal_truth(cfg).apply(own, shared)
    assert_models_equal(own, scene.model)


def test_a_world_reused_for_another_truth_bounces_with_the_new_one():
    cfg = only(validation.contact_only(Config()), "table")
    world = World(cfg, truth=world_truth.draw(cfg, 0))
    for seed in (1, 2):
        world.set_truth(world_truth.draw(cfg, seed))
        assert validation.table_cor(cfg, 4.0, world) == pytest.approx(physics_truth.draw(cfg, seed).table_cor,
                                                                      abs=0.005)


# ------------------------------------------------------------------------------------------------- drawing

def test_the_ideal_world_and_a_world_without_these_sources_draw_nothing():
    assert physics_truth.draw(config_mod.load([REAL_TABLE_TOML.parent / "ideal.toml"]), 0) is None
    assert physics_truth.draw(Config().replace(realism=dataclasses.replace(Config().realism, profile="ideal")),
                              0) is None
    others = tuple(s for s in config_mod.REALISM_SOURCES if s not in SOURCES)
    assert physics_truth.draw(only(Config(), *others), 0) is None
    assert world_truth.draw(only(Config(), *others), 0).physics is None


@pytest.mark.parametrize("off", SOURCES)
def test_a_source_switched_off_keeps_the_belief_and_the_others_their_draws(off):
    cfg = Config()
    belief = nominal_truth(cfg)
    fields = {"ball": ("drag_k", "magnus", "ball_mass", "ball_radius"), "table": ("table_cor", "table_friction"),
              "racket": ("racket_cor",)}
    for seed in range(5):
        everything = physics_truth.draw(only(cfg, *SOURCES), seed)
        without = physics_truth.draw(only(cfg, *(s for s in SOURCES if s != off)), seed)
        for source, names in fields.items():
            for name in names:
                expected = getattr(belief if source == off else everything, name)
                assert getattr(without, name) == expected, (source, name)
                if source != off:
                    assert getattr(everything, name) != getattr(belief, name)


def test_draws_stay_in_their_ranges_and_spread_over_them():
    cfg = Config()
    r = cfg.realism
    draws = [physics_truth.draw(cfg, seed) for seed in range(200)]
    ranges = {"drag_k": r.drag_k, "magnus": r.magnus, "table_cor": r.table_cor, "table_friction": r.table_friction,
              "racket_cor": r.racket_cor,
              "ball_mass": (cfg.ball.mass - r.ball_mass_error, cfg.ball.mass + r.ball_mass_error),
              "ball_radius": (cfg.ball.radius - r.ball_radius_error, cfg.ball.radius + r.ball_radius_error)}
    for name, (lo, hi) in ranges.items():
        values = np.array([getattr(t, name) for t in draws])
        assert values.min() >= lo and values.max() <= hi, name
        assert values.min() < lo + 0.1 * (hi - lo) and values.max() > hi - 0.1 * (hi - lo), name
    assert len({t for t in draws}) == 200   # a new truth every trial


def test_describe_gives_the_drawn_values():
    truth = physics_truth.draw(Config(), 3)
    described = truth.describe()
    assert PhysicsTruth(**described) == truth
    assert all(isinstance(v, float) for v in described.values())


def test_the_true_config_carries_the_truth_and_keeps_the_rest():
    cfg = Config()
    truth = physics_truth.draw(cfg, 4)
    true_cfg = truth.config(cfg)
    assert (true_cfg.ball.drag_k, true_cfg.ball.magnus, true_cfg.ball.mass, true_cfg.ball.radius) == (
        truth.drag_k, truth.magnus, truth.ball_mass, truth.ball_radius)
    assert (true_cfg.table.cor, true_cfg.table.friction, true_cfg.racket.cor) == (
        truth.table_cor, truth.table_friction, truth.racket_cor)
    assert true_cfg.replace(ball=cfg.ball, table=cfg.table, racket=cfg.racket) == cfg
    assert world_truth.Truth(physics=truth).world_config(cfg) == true_cfg


def test_the_real_table_draws_around_its_identified_contact():
    cfg = config_mod.load([REAL_TABLE_TOML])
    assert cfg.realism.table_cor == (0.955, 0.985) and cfg.realism.table_friction == (0.05, 0.15)
    draws = [physics_truth.draw(cfg, seed) for seed in range(50)]
    assert all(0.955 <= t.table_cor <= 0.985 and 0.05 <= t.table_friction <= 0.15 for t in draws)
    # around the identified contact (configs/identified_table.toml), not around the robot's belief: the robot
    # believes the ITTF table and learns this one's from the bounces it sees
    identified = config_mod.load([REAL_TABLE_TOML.parent / "identified_table.toml"])
    assert cfg.realism.table_cor[0] < identified.table.cor < cfg.realism.table_cor[1]
    assert cfg.realism.table_friction[0] < identified.table.friction < cfg.realism.table_friction[1]
    assert not cfg.realism.table_cor[0] < cfg.table.cor < cfg.realism.table_cor[1]
