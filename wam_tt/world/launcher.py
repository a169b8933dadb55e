"""Where balls come from: a parametric ball gun, and replay of measured real ball states.

Both give a `BallState` in the world frame from a seed alone, so a trial is a pure function of (config, seed).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wam_tt.config import LauncherConfig

#: the keys of one record of the real-ball format (shared/data/README.md)
BALL_STATE_KEYS = ("pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "w_vel_x", "w_vel_y", "w_vel_z")


class BallStateError(ValueError):
    """A ball-state file that cannot be used, described in one line naming the file (and record)."""


@dataclass(frozen=True)
class BallState:
    """Ball position [m], velocity [m/s] and spin (angular velocity) [rad/s], world frame."""

    pos: np.ndarray
    vel: np.ndarray
    spin: np.ndarray

    def as_dict(self) -> dict:
        return {"pos": self.pos.tolist(), "vel": self.vel.tolist(), "spin": self.spin.tolist()}


def trial_rng(seed: int) -> np.random.Generator:
    """The launcher's random stream of one trial; separate from any other stream drawn from the same seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x1A,)))


class Launcher:
    """A ball gun that draws position, velocity and spin uniformly from the configured boxes.

    The default ranges (config.LauncherConfig) mimic the MPI ball gun behind the far end: balls that clear the
    net, bounce once on the robot's half and reach the hitting area in front of the robot.
    """

    def __init__(self, cfg: LauncherConfig):
        self.cfg = cfg
        self._lo = np.array([cfg.position_min, cfg.velocity_min, cfg.spin_min])
        self._hi = np.array([cfg.position_max, cfg.velocity_max, cfg.spin_max])

    def sample(self, seed: int) -> BallState:
        u = trial_rng(seed).random((3, 3))
        pos, vel, spin = self._lo + u * (self._hi - self._lo)
        return BallState(pos=pos, vel=vel, spin=spin)


def _record_to_state(record: dict, table_height: float, where: str) -> BallState:
    if not isinstance(record, dict):
        raise BallStateError(f"{where}: expected an object with keys {', '.join(BALL_STATE_KEYS)}")
    missing = [k for k in BALL_STATE_KEYS if k not in record]
    if missing:
        raise BallStateError(f"{where}: missing key(s) {', '.join(missing)}")
    values = []
    for key in BALL_STATE_KEYS:
        v = record[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise BallStateError(f"{where}: '{key}' must be a finite number, got {v!r}")
        values.append(float(v))
    p, v, w = np.array(values[:3]), np.array(values[3:6]), np.array(values[6:])
    # the data's origin is on the table surface; ours is on the floor under the table centre
    p[2] += table_height
    return BallState(pos=p, vel=v, spin=w)


def load_ball_states(path: str | Path, table_height: float) -> list[BallState]:
    """Read the real-ball format of shared/data/README.md (a JSON list of records) into world-frame states."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise BallStateError(f"ball-state file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BallStateError(f"ball-state file '{path}' cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise BallStateError(f"ball-state file '{path}' is not valid JSON: {exc}") from None
    if not isinstance(data, list) or not data:
        raise BallStateError(f"ball-state file '{path}': expected a non-empty JSON list of ball states")
    return [_record_to_state(r, table_height, f"ball-state file '{path}', record {i}") for i, r in enumerate(data)]


class Replay:
    """Replays measured ball states: trial seed s takes record s modulo the number of records."""

    def __init__(self, states: list[BallState]):
        if not states:
            raise BallStateError("no ball states to replay")
        self.states = states

    def sample(self, seed: int) -> BallState:
        return self.states[seed % len(self.states)]
