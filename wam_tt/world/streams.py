"""The random streams of the realistic world's error sources (world.truth).

One stream per source, per trial (from the trial seed) or per installation (from `realism.installation`):
switching one source off leaves every other source's draws as they were.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from wam_tt.config import REALISM_SOURCES

if TYPE_CHECKING:
    from wam_tt.config import Config

# spawn keys of the random streams: one per source, per trial and per installation
# (0x1A is also the launcher's spawn key, episode.trial_rng: with realism.installation equal to a trial seed the
# two share a SeedSequence root, whose spawned children are independent streams all the same)
_TRIAL_STREAM, _INSTALLATION_STREAM = 0x7E, 0x1A


def stream(cfg: Config, source: str, seed: int | None = None) -> np.random.Generator:
    """The random stream of error source `source`: of trial `seed`, or of the installation if `seed` is None."""
    index = REALISM_SOURCES.index(source)
    if seed is None:
        return np.random.default_rng(np.random.SeedSequence(cfg.realism.installation,
                                                            spawn_key=(_INSTALLATION_STREAM, index)))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_TRIAL_STREAM, index)))


def uniform(rng: np.random.Generator, bounds: tuple[float, float], size: int | None = None) -> Any:
    """A draw from the range [lo, hi] (lo == hi gives lo)."""
    return rng.uniform(bounds[0], bounds[1], size)


def signed(rng: np.random.Generator, magnitude: float, size: int | None = None) -> Any:
    """An error uniform in [-magnitude, magnitude]."""
    return rng.uniform(-magnitude, magnitude, size)
