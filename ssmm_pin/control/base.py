"""The contract every controller follows.

``reset()`` restores the state a controller had when built; ``step(t, measurement, reference)``
returns a :class:`Command`. Everything that changes during a run lives on the instance.
"""

from __future__ import annotations

import abc
import contextlib
import warnings
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ssmm_pin.errors import ControllerError, StepTimingWarning
from ssmm_pin.reference.errors import base_errors

if TYPE_CHECKING:
    from ssmm_pin.model import Robot
    from ssmm_pin.plant import Measurement
    from ssmm_pin.reference import Reference, ReferenceSamples


@dataclass(frozen=True)
class StepStats:
    """What a controller reports of one step (controllers that report more subclass it).

    Attributes:
        solve_time: the controller's wall time of the step [s].
        failed: the step failed (e.g. the solver did not succeed) and a fallback was applied.
        iterations: the solver's iterations (0 for a controller without one).
        status: the solver's status text.
        time_limited: the step reached its time limit (``control.time_limit``) and returned the
            best plan it had so far, or the shifted previous plan (not a failure).
    """

    solve_time: float = 0.0
    failed: bool = False
    iterations: int = 0
    status: str = ""
    time_limited: bool = False


@dataclass(frozen=True)
class Command:
    """One control decision.

    Attributes:
        u_n: nominal input (NMPC, or the whole input of a controller without a compensator).
        u_c: compensation (ADRC); zeros for controllers without one.
        u: the input applied, ``sat(u_n + u_c)`` within the input bounds.
        stats: :class:`StepStats` (or a controller's subclass of it).
    """

    u_n: np.ndarray
    u_c: np.ndarray
    u: np.ndarray
    stats: StepStats = field(default_factory=StepStats)


def zero_non_finite(u: np.ndarray) -> np.ndarray:
    """``u`` with every NaN or inf entry replaced by 0."""
    return np.where(np.isfinite(u), u, 0.0)


def check_gains(
    params: object, lengths: dict[str, int], positive: Collection[str] = (), unit_interval: Collection[str] = ()
) -> None:
    """Validate the numeric fields of a frozen gain dataclass ``params``: finite and >= 0 (> 0 for
    the fields in ``positive``, in (0, 1] for those in ``unit_interval``), tuples of the lengths in
    ``lengths``. Raises :class:`~ssmm_pin.errors.ControllerError` naming the field and its value."""
    owner = type(params).__name__
    for name, value in vars(params).items():
        if isinstance(value, bool) or isinstance(value, str):
            continue
        flat = value if isinstance(value, tuple) else (value,)
        if name in lengths and len(flat) != lengths[name]:
            raise ControllerError(f"{owner}.{name}: needs {lengths[name]} values, got {value!r}")
        for v in flat:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ControllerError(f"{owner}.{name}: needs finite numbers, got {value!r}")
            if name in unit_interval and not 0 < v <= 1:
                raise ControllerError(f"{owner}.{name}: needs values in (0, 1], got {value!r}")
            if v < 0 or (name in positive and v == 0):
                valid = "> 0" if name in positive else ">= 0"
                raise ControllerError(f"{owner}.{name}: needs values {valid}, got {value!r}")


@dataclass(frozen=True)
class TrackingErrors:
    """The errors of the paper's outputs at one instant, as reference minus measurement (what
    :func:`tracking_errors` returns).

    Attributes:
        yaw: the wrapped heading error [rad].
        along, cross: the position error along and across the reference heading [m].
        v: the forward speed error [m/s].
        w: the yaw-rate error [rad/s].
        arm: the arm's joint errors [rad], shape (n_arm,).
        arm_v: the arm's joint speed errors [rad/s] (the reference is at rest), shape (n_arm,).
    """

    yaw: float
    along: float
    cross: float
    v: float
    w: float
    arm: np.ndarray
    arm_v: np.ndarray


def tracking_errors(robot: Robot, q: np.ndarray, v: np.ndarray, ref: ReferenceSamples, k: int = 0) -> TrackingErrors:
    """Errors of the paper's outputs at reference row ``k``, as reference minus measurement.

    Args:
        robot: the robot ``q`` and ``v`` are of.
        q: the measured configuration, shape (nq,).
        v: the measured velocity (base vx, vy [m/s] in the world frame, yaw rate [rad/s], arm
            rates [rad/s]), shape (nv,).
        ref: the reference rows (:meth:`~ssmm_pin.reference.Reference.sample`).
        k: the row of ``ref`` to compare with.

    Returns:
        The base's heading, along, cross, speed and yaw-rate errors and the arm's joint and
        joint speed errors.
    """
    x, y, yaw = robot.base_pose(q)
    e_yaw, e_along, e_cross = base_errors(x, y, yaw, ref.x[k], ref.y[k], ref.yaw[k])[0]
    ix, iy, iw = robot.base_idx_v
    fwd = np.cos(yaw) * v[ix] + np.sin(yaw) * v[iy]
    return TrackingErrors(
        yaw=e_yaw,
        along=e_along,
        cross=e_cross,
        v=ref.v[k] - fwd,
        w=ref.w[k] - v[iw],
        arm=robot.arm_errors(q, ref.arm[k]),
        arm_v=-v[robot.arm_idx_v],
    )


#: Relative tolerance of :meth:`Controller.stepping`'s check that ``t`` advances by the period [-].
PERIOD_TOLERANCE = 1e-6


class Controller(abc.ABC):
    """Base class of all controllers (PID, NMPC, R-NMPC, and yours).

    Attributes:
        name: the controller's name (run folders, figures, reports).
        period: the control period its prediction and observers assume [s] (``None``: any rate);
            :meth:`stepping` checks the times ``step`` is called at against it.
    """

    name: str = "controller"
    period: float | None = None

    def __init__(self, robot: Robot):
        self.robot = robot
        self.u_max = robot.input_limits.copy()
        self._last_t: float | None = None
        self._threadpools: list[Any] | None = None  # threadpoolctl's BLAS controllers, found at the first step

    @contextlib.contextmanager
    def stepping(self, t: float, measurement: Measurement) -> Iterator[None]:
        """What every shipped controller's ``step`` runs in, for a loop the project does not own:
        the measurement's shape is checked (:class:`~ssmm_pin.errors.ControllerError` naming the
        sizes), a time ``t`` [s] that does not advance by :attr:`period` since the last step (after
        :meth:`reset`: any) issues a :class:`~ssmm_pin.errors.StepTimingWarning`, and BLAS runs on
        one thread (threadpoolctl; the matrices are small, and its threads only cost: with two
        loops on two cores an NMPC step was many times slower).

        Yields:
            Nothing; the step's code runs inside the block.

        Raises:
            ControllerError: the measurement's ``q`` or ``v`` has not the robot's size.
        """
        self._check_measurement(measurement)
        period, last = self.period, getattr(self, "_last_t", None)
        if period is not None and last is not None and abs(t - last - period) > PERIOD_TOLERANCE * max(period, 1.0):
            warnings.warn(
                f"{self.name}: step at t = {t:.6g} s, {t - last:.6g} s after the last one at {last:.6g} s; "
                f"it assumes its period {period:g} s (its prediction and observers run at that rate): call step "
                "once per period, or build the controller with your loop's period",
                StepTimingWarning,
                stacklevel=4,  # the caller of step
            )
        self._last_t = float(t)
        libraries = getattr(self, "_threadpools", None)
        if libraries is None:  # found once: the BLAS libraries loaded by now
            from threadpoolctl import ThreadpoolController

            libraries = self._threadpools = ThreadpoolController().select(user_api="blas").lib_controllers
        threads = [lib.get_num_threads() for lib in libraries]
        for lib, n in zip(libraries, threads):
            if n != 1:
                lib.set_num_threads(1)
        try:
            yield
        finally:
            for lib, n in zip(libraries, threads):
                if n != 1:
                    lib.set_num_threads(n)

    def _check_measurement(self, measurement: Measurement) -> None:
        r = self.robot
        for key, size in (("q", r.nq), ("v", r.nv)):
            shape = np.shape(getattr(measurement, key, ()))
            if shape != (size,):
                raise ControllerError(
                    f"{self.name}: measurement.{key} needs shape ({size},) for this robot, got {shape}; "
                    "build it as Measurement(t, q=robot.configuration(x, y, yaw, arm=...), v=...) "
                    "(v: base vx, vy [m/s] in the world frame, yaw rate [rad/s], arm rates)"
                )

    def restart_clock(self) -> None:
        """Forget the last step's time (the next step may be at any ``t``); :meth:`reset` calls it."""
        self._last_t = None

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip ``u`` into the input bounds; a non-finite entry becomes 0.

        Returns:
            The clipped input, shape (nu,).
        """
        return np.clip(zero_non_finite(u), -self.u_max, self.u_max)

    @property
    def building(self) -> str:
        """What is being compiled in the background for this controller while it runs without it
        (e.g. the NMPC's QP data), for a progress bar; "" when nothing is."""
        return ""

    def wait_for_build(self) -> None:  # noqa: B027 - nothing to wait for unless a controller builds
        """Wait until the code being built for this controller (:attr:`building`) runs, e.g.
        before timing its steps."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Restore the state the controller had when it was built."""

    @abc.abstractmethod
    def step(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        """The command at time ``t`` [s] from a :class:`~ssmm_pin.plant.Measurement` and a
        :class:`~ssmm_pin.reference.Reference`.

        Returns:
            The command, with the nominal input ``u_n``, the compensation ``u_c`` and the applied ``u``
            (``u = [tau_b, F_b, arm torques]`` [N m, N, N m]), with the step's statistics.
        """
