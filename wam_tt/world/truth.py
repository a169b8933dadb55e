"""The world's truth of one trial: how the realistic world differs from what the robot believes.

The configuration's sections are the setup as the robot knows it; `realism` says how the world departs from
that (docs/realism.md). `draw(cfg, seed)` draws the truth of trial `seed`: the physics of ball, table and racket
per trial, the cameras' calibration errors and the arm's friction and inertials per installation
(`realism.installation`), and the faults of sensing and actuation. Every source draws from its own random stream,
so that a run with one source switched off has the same draws for every other source. In the ideal world
(`realism.profile = "ideal"`), or with no source of a group switched on, the group's truth is None and the world
is exactly the configured one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from wam_tt.world import arm_truth, camera_truth, physics_truth

if TYPE_CHECKING:
    from wam_tt.config import Config


#: the camera faults drawn per trial (the rest of camera_truth is the installation's)
_CAMERA_TRIAL_KEYS = ("miss_rates", "miss_bursts", "false_blob")


@dataclass(frozen=True)
class Truth:
    """One trial's truth, by group; None where the world is as configured."""

    physics: Any = None   # world.physics_truth.PhysicsTruth: ball, table and racket parameters
    cameras: Any = None   # world.camera_truth.RigTruth: true camera models, timing and detection faults
    arm: Any = None       # world.arm_truth.ArmTruth: friction, inertials, encoders, actuation

    def world_config(self, cfg: Config) -> Config:
        """`cfg` with the true physics of ball, table and racket: what the world's judge and analytic checks
        use (is a ball long, where does it land)."""
        return cfg if self.physics is None else self.physics.config(cfg)

    def per_trial(self) -> dict | None:
        """The values drawn for this trial alone (the physics, the cameras' misses and false blob), JSON-able;
        None in the ideal world. What belongs to the installation is `per_installation`."""
        out = {}
        if self.physics is not None:
            out.update(self.physics.describe())
        if self.cameras is not None:
            cams = self.cameras.describe()
            out.update({key: cams[key] for key in _CAMERA_TRIAL_KEYS})
        return out or None

    def per_installation(self) -> dict:
        """The values drawn for the robot's installation (the same in every trial of a configuration)."""
        cams = self.cameras.describe() if self.cameras is not None else None
        return {"cameras": None if cams is None else {k: v for k, v in cams.items() if k not in _CAMERA_TRIAL_KEYS},
                "arm": None if self.arm is None else self.arm.describe()}


def draw(cfg: Config, seed: int) -> Truth:
    """The truth of trial `seed` under `cfg.realism`."""
    return Truth(physics=physics_truth.draw(cfg, seed), cameras=camera_truth.draw(cfg, seed),
                 arm=arm_truth.draw(cfg, seed))
