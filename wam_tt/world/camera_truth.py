"""The realistic world's truth of the cameras: true models, timing and detection faults (docs/realism.md).

The brain has a calibration (`perception.*`, its belief); the world's cameras are drawn around it. Per
installation (`realism.installation`): each camera's true pose (camera_pose), focal length and principal point
(intrinsics), lens k1 (distortion), the stamps' jitter and the clock offset (timing), each camera's exposure
offset (sync). Per trial (the trial seed): each camera's bursty misses (misses, a Gilbert-Elliott chain), a
persistent false blob (false_blob), and the exposure that smears the blob along the image velocity (blur).
Each source draws from its own stream (world.streams); the per-frame randomness of the trial's faults comes from
generators seeded by those streams (`RigTruth.*_seed`), so switching one source off changes no other's draws.
`world.cameras.CameraRig` applies a `RigTruth`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wam_tt.camera_model import Camera, cameras_from_config
from wam_tt.world.streams import signed, stream, uniform

if TYPE_CHECKING:
    from wam_tt.config import Config

SOURCES = ("camera_pose", "intrinsics", "distortion", "timing", "sync", "misses", "false_blob", "blur")
_SEED_RANGE = 2**63


@dataclass(frozen=True)
class FalseBlob:
    """A blob the detector takes for a ball (a lamp, a reflection): one camera, one pixel, the whole trial."""

    camera: int
    u: float
    v: float
    win: float   # chance it is picked over a visible ball, per frame


@dataclass(frozen=True)
class RigTruth:
    """The cameras as they are: true models and their faults. Neutral values where a source is off."""

    cameras: tuple[Camera, ...]                     # true poses, intrinsics and lenses
    stamp_jitter: float = 0.0                       # std of each frame's stamp error [s]
    clock_offset: float = 0.0                       # every stamp off by this [s]
    sync_offsets: tuple[float, ...] | None = None   # camera k exposes at t + offset [s], stamped t
    miss_rates: tuple[float, ...] | None = None     # Gilbert-Elliott chain per camera: mean miss fraction
    miss_bursts: tuple[float, ...] | None = None    # ... and mean burst length [frames]
    false_blob: FalseBlob | None = None
    exposure: float = 0.0                           # blur: the blob centre moves along the image streak
    timing_seed: int = 0                            # per-frame generators of the trial's faults
    misses_seed: int = 0
    false_blob_seed: int = 0
    blur_seed: int = 0

    def describe(self) -> dict:
        return {
            "cameras": [{"position": c.position.tolist(), "rotation": c.rotation.tolist(), "focal": c.focal,
                         "principal": list(c.centre), "k1": c.k1} for c in self.cameras],
            "stamp_jitter": self.stamp_jitter, "clock_offset": self.clock_offset,
            "sync_offsets": None if self.sync_offsets is None else list(self.sync_offsets),
            "miss_rates": None if self.miss_rates is None else list(self.miss_rates),
            "miss_bursts": None if self.miss_bursts is None else list(self.miss_bursts),
            "false_blob": None if self.false_blob is None else dataclasses.asdict(self.false_blob),
            "exposure": self.exposure,
        }


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix by `angle` [rad] about the unit vector `axis` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _unit(rng: np.random.Generator) -> np.ndarray:
    """A direction uniform on the sphere."""
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _true_cameras(cfg: Config) -> tuple[Camera, ...]:
    """The calibrated cameras moved, re-focused and re-ground by the installation's draws of the sources on."""
    r = cfg.realism
    cams = cameras_from_config(cfg.perception)
    n = len(cams)
    if r.applies("camera_pose"):
        rng = stream(cfg, "camera_pose", None)
        moved = []
        for c in cams:
            shift = uniform(rng, r.camera_position_error) * _unit(rng)
            turn = rotation_about(_unit(rng), math.radians(uniform(rng, r.camera_rotation_error)))
            # the camera body turns by `turn` in the world: its axes (the rows) are turned, R' = R turnᵀ
            moved.append(dataclasses.replace(c, position=c.position + shift, rotation=c.rotation @ turn.T))
        cams = moved
    if r.applies("intrinsics"):
        rng = stream(cfg, "intrinsics", None)
        focal = 1.0 + signed(rng, r.focal_error, n)
        centre = signed(rng, r.principal_point_error, (n, 2))
        cams = [dataclasses.replace(c, focal=c.focal * float(focal[k]),
                                    principal=(c.centre[0] + float(centre[k, 0]), c.centre[1] + float(centre[k, 1])))
                for k, c in enumerate(cams)]
    if r.applies("distortion"):
        lens = 1.0 + signed(stream(cfg, "distortion", None), r.distortion_error, n)
        cams = [dataclasses.replace(c, k1=c.k1 * float(lens[k])) for k, c in enumerate(cams)]
    return tuple(cams)


def draw(cfg: Config, seed: int) -> RigTruth | None:
    """The cameras' truth in trial `seed`, or None if no camera source applies (the rig as calibrated)."""
    r = cfg.realism
    if not any(r.applies(s) for s in SOURCES):
        return None
    n = len(cfg.perception.cameras)
    fields: dict = {"cameras": _true_cameras(cfg)}
    if r.applies("timing"):
        rng = stream(cfg, "timing", None)
        fields["stamp_jitter"] = float(uniform(rng, r.timestamp_jitter))
        fields["clock_offset"] = float(signed(rng, r.clock_offset))
        fields["timing_seed"] = int(stream(cfg, "timing", seed).integers(_SEED_RANGE))
    # the rendered rig renders each frame at one instant with a sharp shutter: it cannot show an exposure offset
    # or a streak, so neither is drawn (nor recorded as applied) for it
    rendered = cfg.perception.rendered
    if r.applies("sync") and not rendered:
        rng = stream(cfg, "sync", None)
        size = uniform(rng, r.sync_offset, n)
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        fields["sync_offsets"] = tuple((sign * size).tolist())
    if r.applies("misses"):
        rng = stream(cfg, "misses", seed)
        fields["miss_rates"] = tuple(uniform(rng, r.miss_rate, n).tolist())
        fields["miss_bursts"] = tuple(uniform(rng, r.miss_burst, n).tolist())
        fields["misses_seed"] = int(rng.integers(_SEED_RANGE))
    if r.applies("false_blob"):
        rng = stream(cfg, "false_blob", seed)
        present, camera, u, v = rng.random(4)
        if present < r.false_blob_rate:
            p = cfg.perception
            fields["false_blob"] = FalseBlob(int(camera * n), float(u * p.width), float(v * p.height),
                                             r.false_blob_win)
        fields["false_blob_seed"] = int(rng.integers(_SEED_RANGE))
    if r.applies("blur") and not rendered:
        fields["exposure"] = r.exposure
        fields["blur_seed"] = int(stream(cfg, "blur", seed).integers(_SEED_RANGE))
    return RigTruth(**fields)
