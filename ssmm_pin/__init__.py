"""ssmm_pin: robust NMPC for skid-steer mobile manipulators, built on Pinocchio.

The closed loop reads as three objects: a :class:`~ssmm_pin.model.Robot` (URDF -> Pinocchio
model), a plant (:mod:`ssmm_pin.plant`: what the world does) and a controller
(:mod:`ssmm_pin.control`: what it believes and commands), run by :mod:`ssmm_pin.experiments`.
"""

from ssmm_pin.errors import (
    ArmError,
    CacheRebuildWarning,
    CompilationError,
    CompilerInterrupted,
    ControllerError,
    FrameNotFoundError,
    IdentificationError,
    InertiaError,
    Interrupted,
    JointNotFoundError,
    LogNotFiniteError,
    LogTooShortError,
    MissingJointError,
    ModelStructureError,
    NameNotFoundError,
    NotExcitedError,
    PeerSetupError,
    ResultError,
    RunAborted,
    RunFailedWarning,
    ScenarioError,
    SimulationError,
    SsmmError,
    SymbolicBackendError,
    TrajectoryError,
    UnreachableTargetError,
    UrdfError,
    UrdfNotFoundError,
    UrdfParseError,
    ViewerError,
)
from ssmm_pin.model import Robot, load_robot

__version__ = "0.1.0"

__all__ = [
    "ArmError",
    "CacheRebuildWarning",
    "CompilationError",
    "CompilerInterrupted",
    "ControllerError",
    "FrameNotFoundError",
    "IdentificationError",
    "InertiaError",
    "Interrupted",
    "JointNotFoundError",
    "LogNotFiniteError",
    "LogTooShortError",
    "MissingJointError",
    "ModelStructureError",
    "NameNotFoundError",
    "NotExcitedError",
    "PeerSetupError",
    "ResultError",
    "Robot",
    "RunAborted",
    "RunFailedWarning",
    "ScenarioError",
    "SimulationError",
    "SsmmError",
    "SymbolicBackendError",
    "TrajectoryError",
    "UnreachableTargetError",
    "UrdfError",
    "UrdfNotFoundError",
    "UrdfParseError",
    "ViewerError",
    "__version__",
    "load_robot",
]
