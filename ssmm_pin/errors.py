"""One exception hierarchy for ssmm_pin.

Every error a user can cause derives from :class:`SsmmError`; each message names the bad value,
where it came from (file, element, key) and what would be valid.

Each error says how the CLI ends on it, in ``exit_status``: 2 for bad input (a file, a name, a
setting: the default), 3 for a run that failed at run time (:class:`SimulationError`,
:class:`RunAborted`), 1 for an environment that cannot do the work (a compiler, a backend, a
server, the peers' packages); a compiler killed by a signal ends with ``128 + signal``.

:class:`Interrupted` (SIGINT, SIGTERM) is not an :class:`SsmmError`: it derives from
``KeyboardInterrupt``, so that no ``except Exception`` swallows it; it ends with ``128 + signal``.
"""

from __future__ import annotations

__all__ = [
    "ArmError",
    "CacheRebuildWarning",
    "CompilationError",
    "CompilerInterrupted",
    "ControllerError",
    "ControllerFactoryError",
    "ControllerNotFoundError",
    "EXIT_ENVIRONMENT",
    "EXIT_RUN_FAILED",
    "EXIT_USAGE",
    "FrameNotFoundError",
    "IdentificationError",
    "InertiaError",
    "InfeasibleTrajectoryError",
    "Interrupted",
    "JointNotFoundError",
    "LogNotFiniteError",
    "LogTooShortError",
    "MissingJointError",
    "ModelStructureError",
    "ModelTooStiffError",
    "ModelValuesError",
    "NameNotFoundError",
    "NotExcitedError",
    "OutputFolderError",
    "PeerSetupError",
    "ResultError",
    "RunAborted",
    "RunFailedWarning",
    "ScenarioError",
    "SimulationError",
    "SsmmError",
    "StepOverrunError",
    "StepTimingWarning",
    "SymbolicBackendError",
    "TrajectoryError",
    "UnreachableTargetError",
    "UrdfError",
    "UrdfNotFoundError",
    "UrdfParseError",
    "ViewerError",
]

#: ``exit_status`` of bad input (the default), of a run that failed, of an environment that cannot work.
EXIT_USAGE, EXIT_RUN_FAILED, EXIT_ENVIRONMENT = 2, 3, 1


class SsmmError(Exception):
    """Base class of every ssmm_pin error.

    Attributes:
        exit_status: the CLI's exit status when it stops on this error (see the module docstring).
    """

    exit_status = EXIT_USAGE


class UrdfError(SsmmError):
    """A URDF that cannot be used as an SSMM description."""


class UrdfNotFoundError(UrdfError, FileNotFoundError):
    """The URDF file does not exist."""


class UrdfParseError(UrdfError):
    """The URDF file is not well-formed XML or not a URDF."""


class MissingJointError(UrdfError):
    """A joint the SSMM needs (the planar base joints) is missing or has the wrong type."""


class NameNotFoundError(UrdfError, KeyError):
    """A name looked up in the model is not there; the message names the URDF and lists the
    model's names of that kind."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class FrameNotFoundError(NameNotFoundError):
    """A frame (e.g. the end effector) is not in the model."""


class JointNotFoundError(NameNotFoundError):
    """A joint is not in the model."""


class InertiaError(UrdfError):
    """A link's inertial parameters are not physical."""


class ArmError(UrdfError):
    """An arm cannot be mounted (unknown name, floating root, nothing actuated, unreadable mesh)."""


class SymbolicBackendError(SsmmError):
    """The symbolic dynamics cannot be generated (no pinocchio.casadi, no compiled generator)."""

    exit_status = EXIT_ENVIRONMENT


class ModelStructureError(SymbolicBackendError):
    """A robot handed to functions built for another structure (joints, tree, frames, zeros)."""


class CompilationError(SsmmError):
    """Code generation or compilation of a CasADi function failed."""

    exit_status = EXIT_ENVIRONMENT


class CompilerInterrupted(SsmmError):
    """The C compiler was killed by a signal (an interrupt, a supervisor's SIGTERM, the OOM
    killer) while it built a library; nothing was cached.

    Attributes:
        signal: the number of the signal that killed it.
    """

    def __init__(self, message: str, signal: int):
        super().__init__(message)
        self.signal = signal

    @property
    def exit_status(self) -> int:  # type: ignore[override]
        """``128 + signal``, as a shell reports a process killed by that signal."""
        return 128 + self.signal


class CacheRebuildWarning(UserWarning):
    """A cache entry was unusable (checksum, load, compiler, fallback level) and is rebuilt."""


class ScenarioError(SsmmError):
    """A scenario file or override is invalid."""


class ModelValuesError(ScenarioError):
    """Values for the prediction model (a model file's ``[values]``) that do not fit the robot's:
    a name that is not one of its parameters, a value that is not a finite number."""


class TrajectoryError(SsmmError):
    """A reference cannot be built (e.g. an unreachable arm target)."""


class UnreachableTargetError(TrajectoryError):
    """An arm target lies outside the arm's reach or joint limits.

    Attributes:
        center: a centre of the same arm square that the arm does reach (relative to the
            shoulder, base frame) [m], when one was found; else ``None``.
    """

    center: tuple[float, float, float] | None = None


class InfeasibleTrajectoryError(TrajectoryError):
    """A trajectory asks for more than the robot can do: a speed beyond its joints' velocity
    limits or an input beyond its bounds; the message names the first offending sample."""


class ControllerError(SsmmError):
    """A controller is misconfigured."""


class ControllerNotFoundError(ControllerError):
    """A controller name that is neither shipped, nor installed (entry point group
    ``ssmm_pin.controllers``), nor an importable ``module:factory``; the message lists the valid
    names."""


class ControllerFactoryError(ControllerError):
    """A controller's factory failed, or returned something that is not a
    :class:`~ssmm_pin.control.Controller`."""


class StepTimingWarning(UserWarning):
    """A controller's ``step`` was called at a time that does not advance by its period (the
    rate its prediction and its observers assume)."""


class ModelTooStiffError(ControllerError):
    """The prediction model is too stiff for the NMPC's RK4 step: RK4 amplifies a mode the model
    damps (e.g. the wheels' friction at rest with a small smoothing speed ``v_eps``), so its
    predictions and the QP's data grow over the horizon."""


class StepOverrunError(SsmmError):
    """A controller step took far longer than its budget (a solver that ran away); the run
    stops there as failed."""

    exit_status = EXIT_RUN_FAILED


class RunAborted(SsmmError):
    """A closed-loop run stopped early: the robot left the reference by more than allowed."""

    exit_status = EXIT_RUN_FAILED


class SimulationError(SsmmError):
    """A world failed at run time: its state became non-finite, MuJoCo reset it (bad
    accelerations), or the robot left the simulated ground. The CLI exits with status 3."""

    exit_status = EXIT_RUN_FAILED


class RunFailedWarning(UserWarning):
    """A run finished but failed: its solver failed in too many steps, or its world went
    unstable (the run's ``status`` says why; the CLI then exits with status 3)."""


class ResultError(SsmmError):
    """A run folder cannot be read or written."""


class OutputFolderError(ResultError):
    """An output path (``--out``) that would lose a user's files, or that cannot be written: a
    file, a folder of files that are not ssmm-pin's output, a read-only place. Raised before any
    work."""


class ViewerError(SsmmError):
    """The meshcat server cannot be started or reached."""

    exit_status = EXIT_ENVIRONMENT


class PeerSetupError(SsmmError):
    """The peer solvers' environment (Crocoddyl, mim-solvers) could not be made, or its process
    failed (``scripts/bench_peers.py``)."""

    exit_status = EXIT_ENVIRONMENT


class IdentificationError(SsmmError):
    """The prediction model cannot be identified from the given logs or parameters."""


class LogTooShortError(IdentificationError):
    """A log has fewer control instants than one prediction rollout needs."""


class LogNotFiniteError(IdentificationError):
    """A log holds a NaN or an infinite value."""


class NotExcitedError(IdentificationError):
    """The logs do not excite a parameter: they say less about it than its prior."""


class Interrupted(KeyboardInterrupt):
    """The work was stopped by a signal: SIGINT (Ctrl-C) or SIGTERM (a supervisor, ``timeout``).

    It derives from ``KeyboardInterrupt``, not from :class:`SsmmError`: no ``except Exception``
    swallows it, and whatever cleans up after a Ctrl-C cleans up after it.

    Attributes:
        signal: the number of the signal.
    """

    def __init__(self, message: str = "", signal: int = 2):
        super().__init__(message)
        self.signal = signal

    @property
    def exit_status(self) -> int:
        """``128 + signal`` (130 for SIGINT, 143 for SIGTERM), as a shell reports it."""
        return 128 + self.signal
