"""The robot's belief: the part of the configuration its brain is built from, and the task it is given.

A `Config` describes the setup as the robot knows it (its ball, table and racket model, its camera calibration,
its arm model, its controller and strategy) together with what only the world knows: the physics step and
contact numerics, the launcher, the cameras' noise and faults, and the `realism` section from which the world
draws its truth (docs/realism.md). `of(cfg)` takes out the robot's side, and nothing else: the `Brain`
(strategy.brain) is constructed from a `Belief` and a `Task`, so it cannot read a world-only key, and the
dynamic honesty test (tests/test_honesty_dynamic.py) checks that scrambling the world's side changes no torque.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from wam_tt.config import (
    BallConfig,
    Config,
    PerceptionConfig,
    RacketConfig,
    RobotConfig,
    StrategyConfig,
    TableConfig,
)

TASKS = ("rally", "hanging")


@dataclass(frozen=True)
class PhysicsBelief:
    """The brain's constants of the air and of gravity (its ball model's)."""

    gravity: float
    air_density: float


@dataclass(frozen=True)
class PerceptionBelief:
    """The rig as calibrated (poses, intrinsics, lens distortion) and the settings of triangulation and filter.

    The cameras' misses, false blobs and delivery latency are the world's (world.cameras), not here. One key is
    on both sides: `pixel_noise`, the detector's noise, which the triangulator weights by and the world's cameras
    add; no realism source draws it off the belief yet (docs/realism.md)."""

    cameras: tuple[tuple[float, float, float, float, float, float], ...]
    rate: float
    width: int
    height: int
    focal_length: float
    distortion: float
    pixel_noise: float
    reprojection_threshold: float
    process_noise: float
    bounce_velocity_noise: float
    bounce_spin_noise: float
    spin_prior: float
    learn_bounce: bool
    gate: float
    init_points: int
    reinit_gap: float
    max_rejects: int


@dataclass(frozen=True)
class Belief:
    """Everything the brain knows of the world and of itself."""

    physics: PhysicsBelief
    ball: BallConfig
    table: TableConfig
    racket: RacketConfig
    robot: RobotConfig
    perception: PerceptionBelief
    strategy: StrategyConfig


@dataclass(frozen=True)
class Task:
    """What the robot is asked to do: return balls to `strategy.target` (rally), or hit a ball hanging still
    at the desired racket velocity (hanging)."""

    kind: str = "rally"
    racket_velocity: tuple[float, float, float] = (0.0, 2.0, 0.6)

    def __post_init__(self) -> None:
        if self.kind not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {self.kind!r}")


@dataclass(frozen=True)
class RobotState:
    """What the robot keeps between trials: the joints' friction it identified in its installation's
    identification run (robot/friction_id.py), fed forward by its controller. Empty: none identified."""

    coulomb: tuple[float, ...] = ()   # Coulomb friction per joint [N m]
    viscous: tuple[float, ...] = ()   # viscous friction off the modelled damping per joint [N m s/rad]


_PERCEPTION_KEYS = tuple(f.name for f in dataclasses.fields(PerceptionBelief))
assert set(_PERCEPTION_KEYS) <= {f.name for f in dataclasses.fields(PerceptionConfig)}


def of(cfg: Config) -> Belief:
    """The robot's side of `cfg`."""
    p = cfg.perception
    return Belief(physics=PhysicsBelief(cfg.physics.gravity, cfg.physics.air_density), ball=cfg.ball,
                  table=cfg.table, racket=cfg.racket, robot=cfg.robot,
                  perception=PerceptionBelief(**{k: getattr(p, k) for k in _PERCEPTION_KEYS}),
                  strategy=cfg.strategy)


def task_of(cfg: Config, scenario: str) -> Task:
    """The task a scenario gives the robot: the hanging ball and its desired racket velocity, or the rally."""
    if scenario == "hanging":
        return Task("hanging", cfg.hanging.racket_velocity)
    return Task("rally")
