"""The realistic world's truth of ball, table and racket parameters per trial (docs/realism.md).

Three error sources, each on its own random stream of the trial (world.streams): "ball" (its drag k, Magnus
coefficient, mass and radius), "table" (its normal restitution and friction) and "racket" (its normal
restitution). A source that does not apply keeps the robot's belief, the configured value.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from wam_tt.world import scene as scene_mod
from wam_tt.world import streams

if TYPE_CHECKING:
    import mujoco

    from wam_tt.config import Config

SOURCES = ("ball", "table", "racket")


@dataclass(frozen=True)
class PhysicsTruth:
    """The true ball, table and racket of one trial."""

    drag_k: float          # [1/m], a = -k |v| v
    magnus: float          # C_M, a = C_M (w x v)
    ball_mass: float       # [kg]
    ball_radius: float     # [m]
    table_cor: float       # normal restitution of the ball on the table
    table_friction: float  # Coulomb friction of the ball on the table
    racket_cor: float      # normal restitution of the ball on the racket

    def config(self, cfg: Config) -> Config:
        """`cfg` with its ball, table and racket sections carrying the true values."""
        return cfg.replace(
            ball=dataclasses.replace(cfg.ball, drag_k=self.drag_k, magnus=self.magnus, mass=self.ball_mass,
                                     radius=self.ball_radius),
            table=dataclasses.replace(cfg.table, cor=self.table_cor, friction=self.table_friction),
            racket=dataclasses.replace(cfg.racket, cor=self.racket_cor))

    def apply(self, model: mujoco.MjModel, scene: scene_mod.Scene) -> None:
        """Write the true values into `model`, a copy of `scene.model`, from the nominal scene and its config
        (never from `model`'s current values: the dm-control environment reuses one model for every trial)."""
        scene_mod.apply_ball_table_racket(model, scene, self.config(scene.config))

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def draw(cfg: Config, seed: int) -> PhysicsTruth | None:
    """The true ball, table and racket of trial `seed`; None when none of the three sources applies."""
    r = cfg.realism
    if not any(r.applies(source) for source in SOURCES):
        return None
    ball, table, racket = cfg.ball, cfg.table, cfg.racket
    truth = PhysicsTruth(drag_k=ball.drag_k, magnus=ball.magnus, ball_mass=ball.mass, ball_radius=ball.radius,
                         table_cor=table.cor, table_friction=table.friction, racket_cor=racket.cor)
    if r.applies("ball"):
        rng = streams.stream(cfg, "ball", seed)
        truth = dataclasses.replace(truth, drag_k=float(streams.uniform(rng, r.drag_k)),
                                    magnus=float(streams.uniform(rng, r.magnus)),
                                    ball_mass=ball.mass + float(streams.signed(rng, r.ball_mass_error)),
                                    ball_radius=ball.radius + float(streams.signed(rng, r.ball_radius_error)))
    if r.applies("table"):
        rng = streams.stream(cfg, "table", seed)
        truth = dataclasses.replace(truth, table_cor=float(streams.uniform(rng, r.table_cor)),
                                    table_friction=float(streams.uniform(rng, r.table_friction)))
    if r.applies("racket"):
        rng = streams.stream(cfg, "racket", seed)
        truth = dataclasses.replace(truth, racket_cor=float(streams.uniform(rng, r.racket_cor)))
    return truth
