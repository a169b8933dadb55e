"""Lines of sight in the simulated world, for the camera rig's occlusion model (world side: it reads MuJoCo)."""

from __future__ import annotations

import mujoco
import numpy as np


class Occluders:
    """Ray casts in the world's MuJoCo model, the ball's own body excluded.

    Every visible geom blocks the line of sight (arm, racket, net, table, launcher); the ball counts as occluded
    when the ray from the camera centre to the ball centre hits anything before it.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, ball_body: int):
        self.model, self.data, self.ball_body = model, data, ball_body
        self._geomid = np.zeros(1, dtype=np.int32)

    def blocked(self, origin: np.ndarray, target: np.ndarray) -> bool:
        # vec = target - origin, so the hit distance is in units of the camera-ball distance: < 1 means in front
        x = mujoco.mj_ray(self.model, self.data, origin, target - origin, None, 1, self.ball_body, self._geomid)
        return 0.0 <= x < 1.0
