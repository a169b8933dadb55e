"""One trial: the world and the robot's brain stepped at their own rates, judged from ground truth.

Until the closed loop exists (strategy, primitives on the arm) the brain holds its rest posture by inverse
dynamics (gravity compensation plus PD) from its joint encoders, and the ball flies past: the outcome is
`missed` unless the ball happens to meet the racket.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wam_tt.config import Config, ConfigError
from wam_tt.robot.control import InverseDynamicsController
from wam_tt.robot.model import RobotModel
from wam_tt.world import scene as scene_mod
from wam_tt.world.judge import Judge, Verdict
from wam_tt.world.launcher import BallState, Launcher, Replay, load_ball_states
from wam_tt.world.sim import SimulationError, World

SCENARIOS = ("launcher", "hanging", "replay")
DEFAULT_BALL_STATES = Path(__file__).resolve().parent.parent / "data" / "real_serves.json"


@dataclass
class Episode:
    """What happened, at the control rate: times [s], joint positions, velocities and torques, true ball."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    ball_pos: np.ndarray
    verdict: Verdict


@dataclass
class TrialResult:
    seed: int
    scenario: str
    outcome: str
    hit: bool
    returned: bool
    landing_xy: list[float] | None
    target_xy: list[float]
    hit_time_s: float | None
    racket_velocity_error: float | None
    prediction_error_m: float | None
    sim_s: float
    wall_s: float
    torque_saturation: float
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "extra"}
        out.update(self.extra)
        return out


def scenario_config(cfg: Config, scenario: str) -> Config:
    """The configuration a scenario runs with (the hanging ball needs its string)."""
    if scenario not in SCENARIOS:
        raise ConfigError(f"scenario '{scenario}' is not one of {', '.join(SCENARIOS)}")
    if scenario == "hanging" and not cfg.hanging.enabled:
        cfg = cfg.replace(hanging=dataclasses.replace(cfg.hanging, enabled=True))
    return cfg


# a Config is frozen and hashable: trials of one configuration share one compiled scene
_scene_for = functools.lru_cache(maxsize=4)(scene_mod.build)


def initial_ball(cfg: Config, scenario: str, seed: int, ball_states: list[BallState] | None) -> BallState:
    if scenario == "launcher":
        return Launcher(cfg.launcher).sample(seed)
    if scenario == "replay":
        return Replay(ball_states or load_ball_states(DEFAULT_BALL_STATES, cfg.table.height)).sample(seed)
    anchor = np.array(cfg.hanging.anchor)
    return BallState(pos=anchor - np.array([0.0, 0.0, cfg.hanging.string_length]), vel=np.zeros(3),
                     spin=np.zeros(3))


def default_target(cfg: Config) -> list[float]:
    """The middle of the opponent's half (MPI: centre line, three quarters of the table from the robot)."""
    return [0.0, cfg.table.length / 4]


def run_trial(cfg: Config, scenario: str, seed: int, ball_states: list[BallState] | None = None,
              keep_episode: bool = False) -> tuple[TrialResult, Episode | None]:
    wall0 = time.perf_counter()
    cfg = scenario_config(cfg, scenario)
    scene = _scene_for(cfg)
    world = World(cfg, scene)
    robot = RobotModel.from_config(cfg.robot, cfg.racket)
    controller = InverseDynamicsController(robot, np.array(cfg.robot.kp), np.array(cfg.robot.kd))
    rest = np.array(cfg.robot.rest_posture)
    if rest.shape != (robot.nq,):
        raise ConfigError(f"robot.rest_posture: expected {robot.nq} joint angles, got {rest.size}")
    world.reset(initial_ball(cfg, scenario, seed, ball_states), rest)
    judge = Judge(scene)

    substeps = control_substeps(cfg)
    n_ticks = round(cfg.trial.duration * cfg.robot.control_rate)
    zeros = np.zeros(robot.nq)
    log_t, log_q, log_qd, log_tau, log_ball = [], [], [], [], []
    outcome_override = None
    try:
        for _ in range(n_ticks):
            q, qd = world.encoders()
            tau = controller.torque(q, qd, rest, zeros, zeros)
            if keep_episode:
                log_t.append(world.time)
                log_q.append(q)
                log_qd.append(qd)
                log_tau.append(tau)
                log_ball.append(world.ball_truth().pos)
            for _ in range(substeps):
                world.step(tau)
                judge.observe(world.model, world.data, world.time)
            if judge.decided:
                break
    except SimulationError:
        outcome_override = "sim_error"
    verdict = judge.verdict()
    if outcome_override:
        verdict.outcome, verdict.returned = outcome_override, False
    result = TrialResult(
        seed=seed, scenario=scenario, outcome=verdict.outcome, hit=verdict.hit, returned=verdict.returned,
        landing_xy=list(verdict.landing_xy) if verdict.landing_xy else None, target_xy=default_target(cfg),
        hit_time_s=verdict.hit_time, racket_velocity_error=None, prediction_error_m=None,
        sim_s=world.time, wall_s=time.perf_counter() - wall0, torque_saturation=controller.saturation_fraction)
    episode = None
    if keep_episode:
        episode = Episode(time=np.array(log_t), q=np.array(log_q), qd=np.array(log_qd), torque=np.array(log_tau),
                          ball_pos=np.array(log_ball), verdict=verdict)
    return result, episode


def control_substeps(cfg: Config) -> int:
    """Physics steps per control period (config validation ensures it is a whole number)."""
    return round(1.0 / (cfg.robot.control_rate * cfg.physics.timestep))
