"""The arm as the brain knows it: Pinocchio built from the same MJCF as the simulation."""

from wam_tt.robot.model import RobotModel, mounted_arm_spec

__all__ = ["RobotModel", "mounted_arm_spec"]
