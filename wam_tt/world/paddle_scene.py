"""The Ball-Paddling scene: the table-tennis world with the ball tied to the racket's centre by an elastic string.

The string is a MuJoCo spatial tendon from the racket centre to the ball centre with a spring of stiffness k and a
dead band [0, l0] of spring lengths: MuJoCo's tendon spring pushes toward the nearest end of that band, so the
string pulls with k (l - l0) when stretched past its rest length l0 and is slack (no force, no push) below it, as
an elastic band is. It is massless and does not collide; the ball still meets the racket through the scene's
contact pair.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from wam_tt import assets
from wam_tt.config import Config
from wam_tt.world import scene as scene_mod

STRING = "paddle_string"


def add_string(spec: mujoco.MjSpec, cfg: Config) -> None:
    """The elastic string of `cfg.paddle` from the racket centre to the ball centre."""
    p = cfg.paddle
    tendon = spec.add_tendon(name=STRING, stiffness=p.stiffness, springlength=[0.0, p.rest_length],
                             width=0.0008, rgba=[0.95, 0.95, 0.85, 1])
    tendon.wrap_site(assets.RACKET_SITE)
    tendon.wrap_site("ball_centre")


def build(cfg: Config) -> scene_mod.Scene:
    """The table-tennis scene of `cfg` with the paddle's string. A tendon adds no body, joint, geom or actuator,
    so every index of the table-tennis scene holds; only the model is compiled again."""
    scene = scene_mod.build(cfg)
    add_string(scene.spec, cfg)
    model = scene.spec.compile()
    ball = scene.ball_body
    return dataclasses.replace(scene, model=model, compiled_ball=scene_mod.CompiledBall.of(
        model, ball, scene.geom_ids[scene_mod.BALL], scene.ball_dof))


def string_length(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """The string's current length (racket centre to ball centre) [m], after mj_forward or mj_step."""
    return float(data.ten_length[model.tendon(STRING).id])


def string_force(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The force the string puts on the ball now, world frame [N]: MuJoCo's passive tendon force on the ball's
    translational dofs (the ball's free joint)."""
    ball_dof = int(model.jnt_dofadr[model.joint(scene_mod.BALL_JOINT).id])
    return data.qfrc_spring[ball_dof:ball_dof + 3].copy()
