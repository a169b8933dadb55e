"""Perception: what the robot knows of the ball, from camera pixels only (docs/design.md, the rule of honesty).

The brain's side only: `Tracker` triangulates each delivered `camera_model.Frame` with the rig's calibration
(poses, intrinsics and lens k1 as the belief has them: each detection is undistorted first) and feeds the
contact-aware `BallFilter`, which predicts the crossing of the virtual hitting plane. The cameras that make the
frames from the true ball are the world's (`world.cameras`); nothing here sees ground truth.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wam_tt import ballistics
from wam_tt.camera_model import cameras_from_config
from wam_tt.perception.ball_filter import BallFilter, CrossingPrediction
from wam_tt.perception.triangulation import Point3, Triangulator

if TYPE_CHECKING:
    from wam_tt.belief import Belief
    from wam_tt.camera_model import Frame

__all__ = ["BallFilter", "CrossingPrediction", "Point3", "Tracker", "Triangulator"]


class Tracker:
    """The brain's ball perception: frames in (as delivered), filtered ball state and plane predictions out."""

    def __init__(self, cfg: Belief):
        p = cfg.perception
        self.cameras = cameras_from_config(p)
        self.triangulator = Triangulator(self.cameras, p.reprojection_threshold, p.pixel_noise)
        self.filter = BallFilter(p, ballistics.from_config(cfg), cfg.racket.thickness / 2)
        self.last_point: Point3 | None = None

    def process(self, frame: Frame) -> bool:
        """Triangulate one delivered frame and fuse it; True if it updated the estimate."""
        point = self.triangulator.triangulate(frame.detections)
        self.last_point = point
        return point is not None and self.filter.update(point)

    def predict_crossing(self, plane_y: float, direction: int = -1, until: float | None = None
                         ) -> CrossingPrediction | None:
        return self.filter.predict_crossing(plane_y, direction, until=until)

    def predict_crossings(self, planes, direction: int = -1, until: float | None = None
                          ) -> list[CrossingPrediction | None]:
        return self.filter.predict_crossings(planes, direction, until=until)

    def racket_contact(self, t: float, centre, normal, velocity, radius: float) -> bool:
        return self.filter.racket_contact(t, centre, normal, velocity, radius)

    def racket_beyond(self, t: float, centre, slack: float) -> bool:
        return self.filter.racket_beyond(t, centre, slack)

