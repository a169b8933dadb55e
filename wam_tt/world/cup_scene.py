"""The Ball-in-a-Cup scene: the table-tennis room with the toy's cup on the wrist in place of the racket and its
ball hanging from the cup on a string (docs/cup.md).

The string is a spatial tendon from its knot under the cup to the ball's centre with an upper length limit: no
force while slack, a one-sided constraint when taut. Measured against a chain of small bodies
(scripts/make_cup_string_figure.py) it swings with the pendulum's period, stretches under half a millimetre
when it snaps taut and costs two fifths of the chain's time. The limit's time constant is the shortest MuJoCo
keeps stable, two physics steps, with critical damping: the jerk takes the ball's outward velocity along the
string and leaves the rest, as an inextensible string does. It is derived from the step, never written down.

The ball meets the cup's bottom and wall, and the arm up to the forearm, through contact pairs by the scene's
one-step restitution recipe; nothing else in the room is within its reach.
"""

from __future__ import annotations

import mujoco
import numpy as np

from wam_tt import assets, cup_tool
from wam_tt.config import Config
from wam_tt.world import scene as scene_mod

STRING = "cup_string"
#: the links whose collision capsules reach into the cup where it sits on the wrist (the last link's end cap
#: stands 4 cm into it): the ball meets the cup there, not them (measured: a caught ball came to rest on the cap)
WRIST_LINKS = (5, 6, 7)
#: drag coefficient of a sphere at the ball's Reynolds numbers (1e4): F = 0.5 rho c_d A v^2
SPHERE_DRAG = 0.47


#: physics steps in the time constant of the string's limit: MuJoCo's stable minimum
STRING_TIME_STEPS = 2


def string_solref(timestep: float) -> tuple[float, float]:
    """The string's limit: critically damped, its time constant a few physics steps."""
    return (STRING_TIME_STEPS * timestep, 1.0)


def _add_ball(world: mujoco.MjsBody, cfg: Config) -> None:
    c = cfg.cup
    body = world.add_body(name=scene_mod.BALL, pos=[0, 0, 1.0])
    body.add_freejoint(name=scene_mod.BALL_JOINT)
    body.mass = c.ball_mass
    body.ipos = [0, 0, 0]
    body.inertia = [0.4 * c.ball_mass * c.ball_radius**2] * 3   # a solid wooden ball
    body.explicitinertial = True
    geom = body.add_geom(name=scene_mod.BALL, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[c.ball_radius, 0, 0],
                         rgba=[0.8, 0.15, 0.1, 1], contype=0, conaffinity=0, mass=c.ball_mass)
    # the sphere's own fluid model (rather than MuJoCo's default box), blunt drag only: c_d 0.47, 3 % of the
    # ball's weight at 4 m/s
    geom.fluid_ellipsoid = 1
    geom.fluid_coefs = [0.5 * SPHERE_DRAG, 0.0, 0.0, 0.0, 0.5]
    body.add_site(name="ball_centre", size=[0.002, 0, 0], group=4)


def _add_string(spec: mujoco.MjSpec, cfg: Config) -> None:
    tendon = spec.add_tendon(name=STRING, limited=True, range=[0.0, cfg.cup.string_length], width=0.001,
                             rgba=[0.95, 0.95, 0.9, 1])
    tendon.solref_limit = list(string_solref(cfg.physics.timestep))
    tendon.wrap_site(cup_tool.STRING_ANCHOR)
    tendon.wrap_site("ball_centre")


def build_spec(cfg: Config) -> mujoco.MjSpec:
    arm = cup_tool.swap_racket_for_cup(assets.arm_spec(cfg.robot.model, cfg.racket), cfg.cup)
    spec = scene_mod.room_spec(cfg, arm)
    _add_ball(spec.worldbody, cfg)
    _add_string(spec, cfg)
    for name in cup_tool.cup_geom_names():
        scene_mod._add_ball_pair(spec, name, cfg.cup.cor, cfg.cup.friction, cfg)
    prefix = assets.ARM_PREFIX[cfg.robot.model]
    for name in scene_mod._arm_collision_geoms(spec, prefix):
        if not name.startswith(tuple(f"{prefix}_link{i}" for i in WRIST_LINKS)):
            scene_mod._add_ball_pair(spec, name, scene_mod.ARM_COR, scene_mod.ARM_FRICTION, cfg)
    return spec


def build(cfg: Config) -> scene_mod.Scene:
    scene = scene_mod.compile_scene(cfg, build_spec(cfg), (scene_mod.BALL, *cup_tool.cup_geom_names()))
    return scene


def set_string(model: mujoco.MjModel, length: float) -> None:
    """The string's length, on a trial's own model (World.model), never the scene's shared compile."""
    model.tendon_range[model.tendon(STRING).id] = (0.0, length)


def hanging_ball_position(data: mujoco.MjData, length: float) -> np.ndarray:
    """Where the ball hangs at rest under the cup of the arm's current posture (after mj_kinematics)."""
    return data.site(cup_tool.STRING_ANCHOR).xpos - np.array([0.0, 0.0, length])
