"""The robot's state between trials, made once per installation: its friction identification run.

A real robot identifies its joints' friction in an identification run and keeps the result. `robot_state(cfg)`
runs the brain's identification procedure (robot/friction_id.py) in a World with the installation's arm
(world.arm_truth, drawn per `realism.installation`; the ball parked on the floor far from the arm), the brain's
controller on the world's encoders and motors only. It is cached per process on what determines it, so a trial
stays a pure function of (config, seed) on any number of workers and a batch pays for the run once per worker.
"""

from __future__ import annotations

import functools

import numpy as np

from wam_tt import belief
from wam_tt.config import Config, HangingConfig, LauncherConfig, StrategyConfig, TrialConfig
from wam_tt.robot.friction_id import FrictionIdentification
from wam_tt.strategy.brain import robot_model
from wam_tt.world import arm_truth
from wam_tt.world import scene as scene_mod
from wam_tt.world.launcher import BallState
from wam_tt.world.sim import World
from wam_tt.world.truth import Truth

#: where the ball waits during the run: on the floor, a few metres from the arm and the table
_PARKED_BALL_XY = (4.0, 4.0)


def robot_state(cfg: Config) -> belief.RobotState:
    """The state the robot of `cfg` starts its trials with: the friction its installation's identification run
    found (`robot.friction_identification`), or none."""
    if not cfg.robot.friction_identification:
        return belief.RobotState()
    return _identified(_installation(cfg))


def _installation(cfg: Config) -> Config:
    """`cfg` with the sections that do not change the run (the balls' sources, the trial, the strategy, the
    hanging string) at their defaults: the cache key of the installation's run."""
    return cfg.replace(launcher=LauncherConfig(), hanging=HangingConfig(), trial=TrialConfig(),
                       strategy=StrategyConfig())


@functools.lru_cache(maxsize=8)
def _identified(cfg: Config) -> belief.RobotState:
    scene = scene_mod.build(cfg)
    # the arm's truth draws nothing per trial (seed 0 is any): friction, inertials, encoders, delay, motors
    world = World(cfg, scene, truth=Truth(arm=arm_truth.draw(cfg, 0)))
    robot = belief.of(cfg).robot
    dt = 1.0 / robot.control_rate
    rest = np.array(robot.rest_posture)
    run = FrictionIdentification(robot_model(robot, belief.of(cfg).racket), np.array(robot.kp),
                                 np.array(robot.kd), rest, dt)
    parked = np.array([*_PARKED_BALL_XY, cfg.ball.radius])
    world.reset(BallState(pos=parked, vel=np.zeros(3), spin=np.zeros(3)), rest)
    substeps = round(dt / world.timestep)
    for k in range(int(np.ceil(run.duration / dt))):
        q, qd = world.encoders()
        world.step(run.torque(k * dt, q, qd), substeps)
        world.check_stable()
    estimate = run.estimate()
    return belief.RobotState(coulomb=tuple(float(f) for f in estimate.coulomb),
                             viscous=tuple(float(b) for b in estimate.viscous))
