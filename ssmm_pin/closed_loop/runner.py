"""Closed-loop runs: a controller in a scenario's world; its result is a
:class:`~ssmm_pin.closed_loop.result.Result` (a run folder).

A run says whether it failed: ``metrics["status"]`` is "ok" or "failed", and
``metrics["status_reason"]`` says why. A run fails when its controller failed in more than
:data:`MAX_FAILED_SHARE` of its steps, when its world went unstable
(:class:`~ssmm_pin.errors.SimulationError`: a non-finite state, a MuJoCo reset), or when a
controller step took more than :data:`OVERRUN_FACTOR` times its budget
(:class:`~ssmm_pin.errors.StepOverrunError`: a solver that ran away); the run then stops there,
its folder holds the steps until then, and :func:`run` issues a
:class:`~ssmm_pin.errors.RunFailedWarning`.
"""

from __future__ import annotations

import signal
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ssmm_pin.angles import wrap_angle
from ssmm_pin.closed_loop.metrics import compute_metrics
from ssmm_pin.closed_loop.result import TIMESERIES_DOC, Result
from ssmm_pin.control import MPCS
from ssmm_pin.control.base import zero_non_finite
from ssmm_pin.control.nmpc.params import NmpcParams
from ssmm_pin.errors import (
    Interrupted,
    RunAborted,
    RunFailedWarning,
    ScenarioError,
    SimulationError,
    SsmmError,
    StepOverrunError,
)
from ssmm_pin.plant import Plant
from ssmm_pin.plant.world import World
from ssmm_pin.reference import ArmReference

#: A run whose controller failed (did not converge, infeasible QP) in more than this share of its
#: steps is a failed run [-]. An occasional failed solve is survivable (the controller falls back
#: to its last plan); one in twenty steps is not a controller that works.
MAX_FAILED_SHARE = 0.05
#: A controller step that takes more than this many times its budget (the control period, or
#: ``control.time_limit`` when that is longer) stops the run as failed (:class:`StepOverrunError`):
#: no real-time loop survives it, and a solver that ran away would make a run take hours.
OVERRUN_FACTOR = 100


def run_status(failed_steps: int, steps: int, world_error: str = "", overrun: str = "") -> tuple[str, str]:
    """(status, reason) of a run: "failed" when its world failed (``world_error``), a step overran
    its budget (``overrun``) or its controller failed in more than :data:`MAX_FAILED_SHARE` of its
    ``steps``, else "ok"."""
    if world_error:
        return "failed", f"world unstable: {world_error}"
    if overrun:
        return "failed", f"step overrun: {overrun}"
    if steps and failed_steps > MAX_FAILED_SHARE * steps:
        return "failed", (
            f"the controller failed in {failed_steps} of {steps} steps ({100.0 * failed_steps / steps:.0f} %, "
            f"more than MAX_FAILED_SHARE = {100.0 * MAX_FAILED_SHARE:.0f} %)"
        )
    return "ok", ""


#: Relative tolerance of the input-bound check [-] (floating-point round-off of a saturation).
BOUND_TOLERANCE = 1e-9


def input_events(u: np.ndarray, u_max: np.ndarray) -> tuple[int, int]:
    """(inputs beyond their bounds, non-finite inputs) in one command ``u`` with bounds ``u_max``."""
    finite = np.isfinite(u)
    beyond = finite & (np.abs(np.where(finite, u, 0.0)) > u_max * (1.0 + BOUND_TOLERANCE))
    return int(beyond.sum()), int((~finite).sum())


def check_world(scenario, robot) -> None:
    """Refuse what the world of ``scenario`` cannot run, before it is built: rough terrain on our
    planar plant, continuous arm joints on MuJoCo.

    Raises:
        ScenarioError: the world cannot run the scenario with ``robot``.
    """
    if scenario.plant.engine != "mujoco":
        from ssmm_pin.plant.simulator import check_flat

        check_flat(scenario.terrain)
        return
    continuous = [n for n in robot.arm_joint_names if robot.joint(n).nq == 2]
    if continuous:
        raise ScenarioError(
            f"plant.engine = 'mujoco': arm joints {continuous} are continuous, which the MuJoCo "
            "world does not run yet: kinova's NMPC diverges there while it tracks on our plant "
            "(docs/howto/arm.md); use plant.engine = 'pinocchio'"
        )


def build_plant(scenario, robot, codegen: bool = True) -> World:
    """The world of ``scenario`` for the true ``robot``: our plant, or MuJoCo's when the
    scenario's ``[plant] engine`` is "mujoco"."""
    check_world(scenario, robot)
    common = {
        "terrain": scenario.terrain,
        "contact": scenario.contact,
        "disturbance": scenario.disturbance,
        "duration": scenario.duration,
        "control_period": scenario.timing.control_period,
    }
    if scenario.plant.engine == "mujoco":
        from ssmm_pin.plant.mujoco import MujocoPlant

        return MujocoPlant(robot, params=scenario.plant.mujoco_params(), **common)
    return Plant(robot, dt=scenario.timing.plant_dt, codegen=codegen, **common)


def initial_configuration(scenario, robot, reference) -> np.ndarray:
    """Start on the reference (plus the scenario's offset) with the arm at its first target."""
    r0 = reference.sample([0.0])
    dx, dy, dyaw = scenario.initial.offset
    return robot.configuration(r0["x"][0] + dx, r0["y"][0] + dy, r0["yaw"][0] + dyaw, arm=r0["arm"][0])


def run(
    scenario,
    controller,
    robot,
    *,
    reference=None,
    plant=None,
    progress: bool = True,
    label: str = "",
    abort_error: float | None = None,
    observer=None,
    stop: threading.Event | None = None,
) -> Result:
    """Run ``controller`` in ``scenario``'s world on the true ``robot``, with one BLAS thread.

    The result's ``metrics["status"]`` is "ok" or "failed" (``metrics["status_reason"]``, see
    :func:`run_status`); a failed run also issues a :class:`~ssmm_pin.errors.RunFailedWarning`.
    A world that fails mid-run (:class:`~ssmm_pin.errors.SimulationError`) ends the run there:
    the result holds the steps until then.

    The controllers' matrices are small (the NMPC's condensed QP is 100 x 100): OpenBLAS threads
    only cost there, and with two runs in parallel their busy-waiting made each NMPC step many
    times slower (``docs/design/rti.md``); the thread count is restored after the run.

    Args:
        scenario: a :class:`~ssmm_pin.scenarios.scenario.Scenario`.
        controller: a :class:`~ssmm_pin.control.Controller` (reset before the run).
        robot: the true robot (the plant's); the controller holds its own model.
        reference, plant: prebuilt ones (default: built from the scenario).
        progress: show a progress bar over simulated time.
        label: the progress bar's text (default: the controller's and the scenario's names).
        abort_error: stop with :class:`~ssmm_pin.errors.RunAborted` as soon as the base is farther
            than this from the reference [m] (a diverging loop, e.g. while tuning; default: never).
        observer: called as ``observer(t, q, base_pose)`` at each control instant, e.g. a
            :class:`~ssmm_pin.viz.meshcat.LiveScene`'s (it should return quickly).
        stop: when set (e.g. by a signal handler: it is signal-handler safe), the run stops at
            its next control step with :class:`~ssmm_pin.errors.Interrupted` (of the event's
            ``signal``, SIGINT by default) and clears it. The CLI's handler also raises at once
            (:func:`ssmm_pin.interrupts.handled_signals`); the event stops the loop as well when
            that exception is lost inside CasADi's or NumPy's C code.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        reference = scenario.build_reference(robot) if reference is None else reference
        plant = _checked_world(build_plant(scenario, robot) if plant is None else plant)
        loop = _ClosedLoop(
            scenario, controller, robot, reference, plant, abort_error=abort_error, observer=observer, stop=stop
        )
        return loop.run(progress=progress, label=label)


def _checked_world(plant) -> World:
    """``plant``, if it implements the :class:`~ssmm_pin.plant.world.World` contract."""
    if not isinstance(plant, World):
        raise SsmmError(
            f"run: plant {type(plant).__name__} does not implement the World contract "
            "(robot, duration, control_period, reset, advance, record, describe, model_files; "
            "ssmm_pin/plant/world.py)"
        )
    return plant


#: The rows of a run logged at each control step (the world's own ``world_*`` come on top).
_STEP_KEYS = (
    "t",
    "q",
    "v",
    "u_n",
    "u_c",
    "u",
    "slip",
    "mu",
    "solve_time",
    "failed",
    "time_limited",
    "bound_violation",
    "non_finite",
    "ee",
)


class _Log:
    """The rows of a closed loop, one per control step, and the base's unwrapped yaw."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.rows: dict[str, list] = {k: [] for k in _STEP_KEYS}
        self.yaw_unwrapped: list[float] = []
        self._prev_yaw: float | None = None

    def step(self, meas, cmd, u: np.ndarray, beyond: int, non_finite: int, yaw: float) -> None:
        """The measurement, the controller's command and the input applied at one instant."""
        rows, prev_yaw = self.rows, self._prev_yaw
        prev_yaw = yaw if prev_yaw is None else prev_yaw + wrap_angle(yaw - prev_yaw)
        self._prev_yaw = prev_yaw
        self.yaw_unwrapped.append(prev_yaw)
        rows["t"].append(meas.t)
        rows["q"].append(meas.q)
        rows["v"].append(meas.v)
        rows["ee"].append(self.robot.frame_position(meas.q))
        rows["u_n"].append(cmd.u_n)
        rows["u_c"].append(cmd.u_c)
        rows["u"].append(u)
        rows["solve_time"].append(float(cmd.stats.solve_time))
        rows["failed"].append(bool(cmd.stats.failed))
        rows["time_limited"].append(bool(cmd.stats.time_limited))
        rows["bound_violation"].append(beyond)
        rows["non_finite"].append(non_finite)

    def world(self, last: dict[str, np.ndarray]) -> None:
        """What the world reported of the period that followed (:meth:`World.record`)."""
        rows = self.rows
        rows["slip"].append(last["slip"])
        rows["mu"].append(last["mu"])
        for k, value in last.items():  # what only this world has, e.g. MuJoCo's 3D base pose
            if k not in ("slip", "mu"):
                rows.setdefault(f"world_{k}", []).append(value)

    def world_missing(self) -> None:
        """The world did not report the period that followed (it failed, or the run stopped before
        it): NaN for what it would have reported."""
        rows = self.rows
        for k in ("slip", "mu"):
            rows[k].append(np.full(len(rows[k][-1]) if rows[k] else {"slip": 2, "mu": 4}[k], np.nan))
        for k in [k for k in rows if k.startswith("world_")]:
            rows[k].append(np.full_like(np.asarray(rows[k][-1], dtype=float), np.nan))

    def series(self, reference) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The run's time series (:data:`TIMESERIES_DOC`), and the reference at its instants."""
        robot = self.robot
        series = {k: np.asarray(v, dtype=float) for k, v in self.rows.items()}
        series["failed"] = series["failed"].astype(np.int8)
        series["time_limited"] = series["time_limited"].astype(np.int8)
        for k in ("bound_violation", "non_finite"):
            series[k] = series[k].astype(np.int32)
        ref = reference.sample(series["t"])
        for k in ("x", "y", "yaw", "v", "w", "s"):
            series[f"ref_{k}"] = ref[k]
        series["ref_arm"] = ref["arm"]
        pose = np.array([robot.base_pose(q) for q in series["q"]])
        pose[:, 2] = self.yaw_unwrapped
        series["base_pose"] = pose
        # The arm's positions as reference minus the manifold's error: a continuous joint's angle on
        # the turn nearest its reference (the metrics and figures then never see a 2 pi jump).
        series["arm"] = np.array([ra - robot.arm_errors(q, ra) for q, ra in zip(series["q"], ref["arm"])])
        return series, ref


@dataclass
class _ClosedLoop:
    """One run's parts: the controller in the world, with its guards (stop, abort, observer)."""

    scenario: Any
    controller: Any
    robot: Any
    reference: Any
    plant: World
    abort_error: float | None = None
    observer: Callable[[float, np.ndarray, tuple], None] | None = None
    stop: threading.Event | None = None
    #: Steps the controller ran while its compiled code was being built (``Controller.building``).
    interpreted_steps: int = 0

    @property
    def _name(self) -> str:
        return f"{self.controller.name} on {self.scenario.name}"

    def run(self, progress: bool, label: str) -> Result:
        """Reset the world and the controller, run the loop, and the result."""
        from tqdm import tqdm

        scenario, plant = self.scenario, self.plant
        world = plant.describe()
        n_steps = int(round(scenario.duration / scenario.timing.control_period))
        meas = plant.reset(initial_configuration(scenario, self.robot, self.reference))
        self.controller.reset()
        log = _Log(self.robot)
        wall = time.perf_counter()
        with tqdm(
            total=n_steps,
            desc=label or f"{self.controller.name} {scenario.name}",
            unit="step",
            disable=not progress,
            leave=False,
            mininterval=0.5,
        ) as bar:
            world_error, overrun = self._loop(meas, n_steps, log, bar)
        wall = time.perf_counter() - wall
        series, ref = log.series(self.reference)
        metrics = self._metrics(series, ref, n_steps, wall, world_error, overrun)
        return Result(
            series=series,
            metrics=metrics,
            metadata=self._metadata(world, wall),
            scenario_toml=scenario.to_toml(),
            extra_texts=plant.model_files(),
        )

    @property
    def step_budget(self) -> float:
        """A controller step's budget [s]: the control period, or ``control.time_limit`` when that
        is longer (a shorter limit cuts the step itself)."""
        limit = self.scenario.control.time_limit
        period = float(self.scenario.timing.control_period)
        return max(float(limit), period) if np.isfinite(limit) else period

    def _loop(self, meas, n_steps: int, log: _Log, bar) -> tuple[str, str]:
        """The closed loop's steps; the world's error when it failed mid-run, and the
        :class:`StepOverrunError` of a step that overran its budget ("" if not)."""
        budget = OVERRUN_FACTOR * self.step_budget
        for _ in range(n_steps):
            self._check_stop(meas)
            # What is compiled for the controller in the background while it runs without it (a
            # controller that is not a Controller, e.g. a test's wrapper, builds nothing).
            building = getattr(self.controller, "building", "")
            if building or self.interpreted_steps:
                self.interpreted_steps += bool(building)
                bar.set_postfix_str(building or "compiled", refresh=False)
            cmd = self.controller.step(meas.t, meas, self.reference)
            # The command is applied as the controller returned it (no clipping here: a controller
            # that leaves its bounds is counted, not silently corrected); a NaN or inf cannot be
            # applied to a plant, so it is counted and replaced by 0.
            u = np.asarray(cmd.u, dtype=float)
            beyond, non_finite = input_events(u, self.robot.input_limits)
            if non_finite:
                u = zero_non_finite(u)
            x, y, yaw = self.robot.base_pose(meas.q)
            self._check_abort(meas, x, y)
            if self.observer is not None:
                self.observer(meas.t, meas.q, (x, y, yaw))
            log.step(meas, cmd, u, beyond, non_finite, yaw)
            if cmd.stats.solve_time > budget:  # the run ends here, after this step's row
                exc = StepOverrunError(
                    f"{self._name}: the step at t = {meas.t:.2f} s took {cmd.stats.solve_time:.3g} s, more than "
                    f"{OVERRUN_FACTOR} times its budget of {self.step_budget:g} s (the control period, or "
                    "control.time_limit if longer): its solver ran away; the run stops"
                )
                log.world_missing()
                bar.update(1)
                return "", f"{type(exc).__name__}: {exc}"
            try:
                meas = self.plant.advance(u)
            except SimulationError as exc:  # the run ends here; its rows so far are its result
                log.world_missing()
                bar.update(1)
                return str(exc), ""
            log.world(self.plant.record())  # the slip and the friction under each wheel during that period
            bar.update(1)
        return "", ""

    def _check_stop(self, meas) -> None:
        """Stop (``KeyboardInterrupt``) when :attr:`stop` is set, and clear it."""
        if self.stop is not None and self.stop.is_set():
            self.stop.clear()
            raise Interrupted(
                f"{self._name} stopped at t = {meas.t:.2f} s; no run folder written",
                getattr(self.stop, "signal", None) or signal.SIGINT,
            )

    def _check_abort(self, meas, x: float, y: float) -> None:
        """:class:`~ssmm_pin.errors.RunAborted` when the base is beyond :attr:`abort_error`."""
        if self.abort_error is None:
            return
        r = self.reference.sample([meas.t])
        off = float(np.hypot(x - r["x"][0], y - r["y"][0]))
        if not off <= self.abort_error:
            raise RunAborted(
                f"{self._name}: the base is {off:.3g} m from the reference "
                f"at t = {meas.t:.2f} s (abort_error = {self.abort_error} m)"
            )

    def _metrics(self, series: dict, ref: dict, n_steps: int, wall: float, world_error: str, overrun: str) -> dict:
        """The tracking metrics, the solver's and the inputs' counts, the step times (median,
        p95, p99, max), and the run's status."""
        scenario, t = self.scenario, series["t"]
        metrics: dict[str, Any] = compute_metrics(
            series["base_pose"], ref, series["arm"], series["u"], scenario.timing.control_period
        )
        st = series["solve_time"] * 1e3
        warned = getattr(self.plant, "warnings", None)
        world_warnings = dict(warned()) if callable(warned) else {}
        status, reason = run_status(int(series["failed"].sum()), len(t), world_error, overrun)
        metrics.update(
            solve_time_ms_median=float(np.median(st)),
            solve_time_ms_p95=float(np.percentile(st, 95)),
            solve_time_ms_p99=float(np.percentile(st, 99)),
            solve_time_ms_max=float(np.max(st)),
            solver_failures=int(series["failed"].sum()),
            interpreted_steps=self.interpreted_steps,
            time_limited_steps=int(series["time_limited"].sum()),
            input_bound_violations=int(series["bound_violation"].sum()),
            non_finite_inputs=int(series["non_finite"].sum()),
            realtime_factor=float(scenario.duration / wall),
            duration_s=float(scenario.duration),
            controller=self.controller.name,
            scenario=scenario.name,
            steps=len(t),
            steps_planned=n_steps,
            world_warnings=world_warnings,
            status=status,
            status_reason=reason,
        )
        if status != "ok":
            warnings.warn(f"{self._name}: run failed: {reason}", RunFailedWarning, stacklevel=4)
        return metrics

    def _weights(self) -> dict:
        """An MPC's weights and where they came from (``nmpc_weights``, ``nmpc_weights_source``:
        a gains file's, or Table 2's when the scenario's gains have none for it); nothing for
        another controller."""
        params = getattr(getattr(self.controller, "nmpc", self.controller), "params", None)
        mpc = self.controller.name
        if not isinstance(params, NmpcParams) or mpc not in MPCS:
            return {}
        weights = params.weights
        source = self.scenario.weights_source(mpc)
        if weights != self.scenario.weights.of(mpc):
            source = "the controller's own (not the scenario's)"
        return {"nmpc_weights": {k: list(v) for k, v in weights.as_dict().items()}, "nmpc_weights_source": source}

    def _metadata(self, world: dict, wall: float) -> dict:
        """What ran where: the controller, the scenario, the robot, the world, the wall time."""
        scenario, robot = self.scenario, self.robot
        return {
            "controller": self.controller.name,
            "scenario": scenario.name,
            "robot_urdf": str(robot.urdf_path),
            "arm_joints": list(robot.arm_joint_names),
            "input_names": list(robot.input_names),
            "disturbance_step_times": world["disturbance_step_times"],
            "arm_switch_times": [f * scenario.duration for f in scenario.arm.switch_fractions]
            if isinstance(getattr(self.reference, "arm", None), ArmReference)
            else [],  # an arm trajectory from outside has no corners
            "wall_time_s": wall,
            "plant_codegen": world.get("codegen", False),
            **self._weights(),
            "world": world,
            "timeseries": TIMESERIES_DOC,
        }
