"""The realistic world's truth of ball, table and racket parameters per trial (docs/realism.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from wam_tt.config import Config


def draw(cfg: Config, seed: int) -> None:
    """PLACEHOLDER while the group is being built: the world as configured."""
    return None
