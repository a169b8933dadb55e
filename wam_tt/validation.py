"""Measurements of what the simulated world does, for `scripts/validate_physics.py` and the physics tests.

Each function sets up one small experiment in the real scene (the full model, not a copy) and reads the result
from ground truth. Experiments that isolate a contact switch off gravity and air so that the velocities just
before and after the contact are the impact velocities themselves.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from wam_tt.config import Config
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World

#: a point beside the table where the ball flies freely (nothing to hit but the floor)
FREE_FLIGHT_START = np.array([3.0, 1.5, 2.0])


def contact_only(cfg: Config) -> Config:
    """The same scene with gravity and air switched off: a ball moves in a straight line until it touches."""
    return cfg.replace(physics=dataclasses.replace(cfg.physics, gravity=0.0),
                       ball=dataclasses.replace(cfg.ball, drag_k=0.0, magnus=0.0))


def _run_until_released(world: World, geom: int, max_steps: int = 2000, controller=None, hold=None,
                        approach: list | None = None) -> int:
    """Step until the ball has touched `geom` and left it again; returns the steps taken (-1 if no touch).

    `approach`, if given, receives the ball's velocity just before the first touch.
    """
    m, d = world.model, world.data
    ball = world.scene.geom_ids["ball"]
    touched = False
    for i in range(max_steps):
        if not touched and approach is not None:
            approach[:] = [world.ball_truth().vel]
        if controller is not None:
            q, qd = world.encoders()
            zeros = np.zeros_like(q)
            d.ctrl[world.scene.arm_actuators] = controller.torque(q, qd, hold, zeros, zeros)
        mujoco.mj_step(m, d)
        g = d.contact.geom[:d.ncon]
        now = bool((((g[:, 0] == ball) & (g[:, 1] == geom)) | ((g[:, 1] == ball) & (g[:, 0] == geom))).any())
        if now and _pushing(m, d, ball, geom):
            touched = True
        elif touched and not now:
            return i + 1
    return -1


def _pushing(m: mujoco.MjModel, d: mujoco.MjData, ball: int, geom: int) -> bool:
    force = np.zeros(6)
    for i in range(d.ncon):
        g = d.contact.geom[i]
        if {int(g[0]), int(g[1])} == {ball, geom}:
            mujoco.mj_contactForce(m, d, i, force)
            if force[0] > 0:
                return True
    return False


def table_impact(cfg: Config, vel: np.ndarray, spin: np.ndarray, world: World | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Ball velocity and spin just after one table bounce, gravity and air off. `vel` points down."""
    world = world or World(contact_only(cfg))
    vel = np.asarray(vel, dtype=float)
    # start 1 cm above contact, far from the net and the edges
    gap = 0.01
    start = np.array([0.2, -0.7, cfg.table.height + cfg.ball.radius + gap])
    world.reset(BallState(pos=start, vel=vel, spin=np.asarray(spin, dtype=float)), _park(cfg))
    if _run_until_released(world, world.scene.geom_ids["table"]) < 0:
        raise RuntimeError("the ball never touched the table")
    truth = world.ball_truth()
    return truth.vel, truth.spin


def table_cor(cfg: Config, impact_speed: float, world: World | None = None) -> float:
    """Normal coefficient of restitution of a straight-down impact at `impact_speed`."""
    vel_after, _ = table_impact(cfg, np.array([0.0, 0.0, -impact_speed]), np.zeros(3), world)
    return float(vel_after[2] / impact_speed)


def drop_rebound_height(cfg: Config, drop_height: float) -> float:
    """Rebound height of a ball dropped from rest `drop_height` above the table (full physics: gravity, air)."""
    world = World(cfg)
    start = np.array([0.2, -0.7, cfg.table.height + cfg.ball.radius + drop_height])
    world.reset(BallState(pos=start, vel=np.zeros(3), spin=np.zeros(3)), _park(cfg))
    if _run_until_released(world, world.scene.geom_ids["table"], max_steps=5000) < 0:
        raise RuntimeError("the ball never touched the table")
    m, d = world.model, world.data
    top = world.ball_truth().pos[2]
    while d.qvel[world.scene.ball_dof + 2] > 0:
        mujoco.mj_step(m, d)
        top = max(top, d.xpos[world.scene.ball_body][2])
    return float(top - cfg.table.height - cfg.ball.radius)


def _park(cfg: Config) -> np.ndarray:
    """An arm posture out of the way of the test balls (the rest posture: the experiments stay clear of it)."""
    return np.array(cfg.robot.rest_posture)


def free_flight(cfg: Config, vel: np.ndarray, spin: np.ndarray, duration: float,
                start: np.ndarray = FREE_FLIGHT_START) -> tuple[np.ndarray, np.ndarray]:
    """(times, positions) of a ball flying freely in MuJoCo, sampled every physics step."""
    world = World(cfg)
    world.reset(BallState(pos=start.copy(), vel=np.asarray(vel, float), spin=np.asarray(spin, float)), _park(cfg))
    n = round(duration / world.timestep)
    times, positions = np.empty(n + 1), np.empty((n + 1, 3))
    times[0], positions[0] = 0.0, start
    m, d = world.model, world.data
    for i in range(1, n + 1):
        mujoco.mj_step(m, d)
        times[i], positions[i] = d.time, world.ball_truth().pos
    return times, positions


@dataclasses.dataclass
class RacketShot:
    cor: float                  # relative normal velocity after / before, sign flipped
    returned: bool              # the ball came back out on the side it came from (no tunnelling)
    ball_vel_after: np.ndarray
    racket_vel_before: np.ndarray
    racket_vel_after: np.ndarray


def racket_shot(cfg: Config, speed: float, settle_s: float = 0.3) -> RacketShot:
    """Fire the ball along the racket normal at its centre while the arm holds its rest posture under control.

    Full physics (gravity, air): the ball starts 3 cm from the face, and the COR is taken from its velocity
    just before the touch. The arm is held by the brain's own inverse-dynamics controller, so the racket is as
    stiff as the real arm makes it.
    """
    world = World(cfg)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    controller = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))
    hold = np.array(cfg.robot.rest_posture)
    far = BallState(pos=np.array([3.0, 3.0, 0.5]), vel=np.zeros(3), spin=np.zeros(3))
    world.reset(far, hold)
    m, d = world.model, world.data
    zeros = np.zeros_like(hold)
    for _ in range(int(settle_s / world.timestep)):   # let the held arm settle before the shot
        q, qd = world.encoders()
        d.ctrl[world.scene.arm_actuators] = controller.torque(q, qd, hold, zeros, zeros)
        world.set_ball(far)
        mujoco.mj_step(m, d)
    centre, rot = world.site_pose("racket_centre")
    normal = rot[:, 2]
    gap = cfg.racket.thickness / 2 + cfg.ball.radius + 0.03
    start = centre + normal * gap
    world.set_ball(BallState(pos=start, vel=-speed * normal, spin=np.zeros(3)))
    mujoco.mj_forward(m, d)
    racket_body = m.body("racket").id
    racket_vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, racket_body, racket_vel, 0)
    v_racket_before = racket_vel[3:].copy()
    approach: list = []
    steps = _run_until_released(world, world.scene.geom_ids["racket"], max_steps=200, controller=controller,
                                hold=hold, approach=approach)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, racket_body, racket_vel, 0)
    v_ball = world.ball_truth().vel
    rel_before = ((approach[0] if approach else -speed * normal) - v_racket_before) @ normal
    rel_after = (v_ball - racket_vel[3:]) @ normal
    side = (world.ball_truth().pos - world.site_pose("racket_centre")[0]) @ normal
    return RacketShot(cor=float(-rel_after / rel_before), returned=bool(steps > 0 and side > 0),
                      ball_vel_after=v_ball, racket_vel_before=v_racket_before, racket_vel_after=racket_vel[3:].copy())
