"""URDF -> pinocchio.Model, named joints and frames, the skid-steer input map."""

from ssmm_pin.model.build import DEFAULT_ARM_ARMATURE, DEFAULT_EE_FRAME, GRAVITY
from ssmm_pin.model.loading import load_robot
from ssmm_pin.model.robot import JointInfo, Robot

__all__ = ["DEFAULT_ARM_ARMATURE", "DEFAULT_EE_FRAME", "GRAVITY", "JointInfo", "Robot", "load_robot"]
