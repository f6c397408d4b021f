"""NMPC settings (:class:`NmpcParams`) and the constants of the OCP they configure."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import ClassVar, TypedDict

import casadi as ca

from ssmm_pin.errors import ControllerError
from ssmm_pin.limits import MEMORY_SHARE, memory_bytes, memory_limit
from ssmm_pin.paper import P_N_3R, Q_POS_3R, Q_U_3R, Q_VEL_3R
from ssmm_pin.paper import arm_weights as arm_weights  # the NMPC extends Table 2 by this rule

SOLVERS = ("rti", "sqp", "ipopt", "fatrop", "sqpmethod")
#: The solvers built on the RTI's stage functions and its QP (the one ``qp_solver`` selects): one
#: Gauss-Newton iteration per step ("rti") or iterated to convergence ("sqp"); the others build one
#: NLP for ``nlpsol``.
RTI_SOLVERS = ("rti", "sqp")
SENSITIVITIES = ("frozen", "exact")
#: ``qp_solver`` value of the condensed dense QP (the default): the states condensed out, the QP of
#: the inputs solved on its predicted active set, with proxsuite's dense ProxQP as the fallback.
CONDENSED = "condensed"
#: Older spellings of ``qp_solver`` values, read as the current ones (run folders written before
#: the rename record them in their ``scenario.toml``): old -> current.
QP_SOLVER_ALIASES = {"proxqp-dense": CONDENSED}
#: Slack of the discrete passivity constraint [J] (absorbs the trapezoidal rule's error).
PASSIVITY_EPS = 1e-3
#: Modes of ``NmpcParams.passivity``: no constraint, the paper's energy balance (eq. 10-14) on every
#: interval, or a decrease of a storage function of the tracking error on the first interval.
PASSIVITY_MODES = (False, "energy", "error")


#: Memory the NMPC's construction takes per entry of the horizon's ``N^2 nx nu`` [bytes]: the
#: condensed QP's ``N (N - 1) / 2`` blocks ``Gam_{j,i}`` of ``nx x nu`` and its dense rows, as
#: CasADi graphs (measured peaks: 88 on the 3R arm at N = 640, 107 on the panda at N = 160;
#: rounded up).
BYTES_PER_HORIZON_ENTRY = 128
#: Memory per RK4 substep and entry of ``nx^2 nu`` [bytes]: the prediction step and its
#: sensitivities, built once (measured: 2.6 kB on the 3R arm and 2.7 kB on the panda at 50
#: substeps; rounded up).
BYTES_PER_SUBSTEP_ENTRY = 4096
#: Most RK4 substeps per interval; 100 of the default 50 ms interval are 0.5 ms steps, finer than
#: the plants' 1 ms; building them takes about 1 min and 1 GB on a 7-DoF arm.
MAX_SUBSTEPS = 100
#: The most of each count of iterations a control step may make (more would let one step run
#: away): SQP iterations, RTI iterations, passivity corrections per QP.
ITERATION_LIMITS = {"max_iter": 1000, "rti_max_iter": 50, "passivity_soc": 100}
#: The construction's memory at any horizon [bytes] (20 MB measured at N = 10 on the 3R arm).
NMPC_BASE_BYTES = 64e6


def problem_bytes(horizon: int, nx: int, nu: int, substeps: int = 1) -> float:
    """A conservative estimate of the peak memory of building the NMPC of ``horizon`` intervals
    of ``substeps`` RK4 steps for ``nx`` states and ``nu`` inputs [bytes]: quadratic in the
    horizon (the condensed QP), linear in the substeps (the prediction step)."""
    horizon_part = BYTES_PER_HORIZON_ENTRY * float(horizon) ** 2 * nx * nu
    return NMPC_BASE_BYTES + horizon_part + BYTES_PER_SUBSTEP_ENTRY * float(substeps) * nx**2 * nu


def check_problem_size(params: NmpcParams, nx: int, nu: int, limit: float | None = None) -> None:
    """Refuse an NMPC whose construction would need more memory than ``limit`` (default: the
    machine's :func:`~ssmm_pin.limits.memory_limit`), before anything is built.

    Raises:
        ControllerError: the estimate (:func:`problem_bytes`) is above the limit; the message
            gives both and the longest horizon that fits.
    """
    limit = memory_limit() if limit is None else limit
    need = problem_bytes(params.horizon, nx, nu, params.substeps)
    if need > limit:
        room = limit - problem_bytes(0, nx, nu, params.substeps)
        longest = math.isqrt(int(max(room, 0.0) / (BYTES_PER_HORIZON_ENTRY * nx * nu)))
        raise ControllerError(
            f"control.horizon: {params.horizon} intervals of {params.substeps} RK4 substeps for {nx} states and "
            f"{nu} inputs would need about {need / 1e9:.3g} GB to build (the condensed QP grows as horizon^2 x "
            f"states x inputs), more than the limit of {limit / 1e9:.3g} GB ({MEMORY_SHARE:.0%} of this "
            f"machine's {memory_bytes() / 1e9:.3g} GB); the longest horizon here is {longest}"
        )


#: The OCP's weight fields (of :class:`NmpcWeights` and :class:`NmpcParams`), 3R layout.
WEIGHT_FIELDS = ("q_pos", "q_vel", "q_u", "p_n", "p_n_vel")


@dataclass(frozen=True)
class NmpcWeights:
    """The OCP's weights (Table 2 by default, :mod:`ssmm_pin.paper`), in the paper's 3R layout:
    base heading, base along-track (also the cross-track and lateral terms), then the arm joints
    (the last value repeats for longer arms, :func:`~ssmm_pin.paper.arm_weights`). They are data
    of the compiled OCP, as the model parameters are (``NmpcController.set_weights``): a new set
    compiles nothing.

    Attributes:
        q_pos: ``Q_zeta``'s position weights [1/m^2, 1/rad^2].
        q_vel: ``Q_zeta``'s velocity weights [s^2/m^2, s^2/rad^2].
        q_u: ``Q_u``, the input weights (tau_b, F_b, tau_arm...; on inputs over their bounds
            with ``NmpcParams.input_scaling``) [-, or 1/(N m)^2, 1/N^2].
        p_n: ``P_N``, the terminal position weights.
        p_n_vel: terminal weights on the velocity errors (Table 2 has none: zeros).
    """

    q_pos: tuple = Q_POS_3R
    q_vel: tuple = Q_VEL_3R
    q_u: tuple = Q_U_3R
    p_n: tuple = P_N_3R
    p_n_vel: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in WEIGHT_FIELDS:
            values = tuple(float(v) for v in getattr(self, name))
            object.__setattr__(self, name, values)
            if len(values) < 3 or not all(math.isfinite(v) and v >= 0 for v in values):
                raise ControllerError(
                    f"{name}: needs >= 3 finite weights >= 0 (base heading, along, arm...), got {values} "
                    f"(Table 2's: {getattr(PAPER_WEIGHTS, name)})"
                )

    @classmethod
    def of(cls, params: object) -> NmpcWeights:
        """The weights of ``params`` (any object with the :data:`WEIGHT_FIELDS`, e.g. NmpcParams)."""
        return cls(**{name: getattr(params, name) for name in WEIGHT_FIELDS})

    def as_dict(self) -> dict[str, tuple]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Table 2's weights (the paper's), the NMPC's defaults.
PAPER_WEIGHTS = NmpcWeights()


def passivity_mode(value: bool | str) -> bool | str:
    """``NmpcParams.passivity`` normalized to one of :data:`PASSIVITY_MODES` (``True`` is "energy").

    Raises:
        ControllerError: any other value.
    """
    if value is True:
        return "energy"
    if value is False or (isinstance(value, str) and value in PASSIVITY_MODES):
        return value
    raise ControllerError(f"nmpc.passivity: unknown mode {value!r} (valid: false, true = 'energy', 'energy', 'error')")


@dataclass(frozen=True)
class NmpcParams:
    """NMPC settings.

    Attributes:
        horizon: number of shooting intervals N.
        dt: interval length [s] (= the control period).
        substeps: RK4 steps per interval of the prediction model (1 to :data:`MAX_SUBSTEPS` = 100).
        solver: one of :data:`SOLVERS`.
        qp_solver: QP of "rti" and "sqp": ``"condensed"`` (default: states condensed out, the dense QP
            of N nu inputs solved on its predicted active set, else by proxsuite's ProxQP; see
            :class:`~ssmm_pin.control.nmpc.condensed.CondensedRti`) or a CasADi conic plugin on
            the sparse stage-structured QP: "hpipm" (Riccati interior point), "proxqp", "osqp",
            "qrqp"... The older spelling ``"proxqp-dense"`` is read as ``"condensed"``.
        sensitivities: "frozen" (default): the RTI's A_k, B_k are the RK4 transfer matrices of the
            dynamics linearized at (x_k, u_k) (an inexact-Jacobian SQP: the gaps use the exact
            step, so a converged plan is still dynamically exact); "exact": the Jacobians of the
            RK4 step (about 4x slower to evaluate, 10x slower to compile).
        passivity: the passivity constraint, one of :data:`PASSIVITY_MODES`: ``False`` (none);
            ``"energy"`` (``True`` is read as it): the paper's eq. 10-14 on every interval, the
            mechanical energy ``V`` of the nominal model may grow by no more than the energy the
            inputs supply; ``"error"``: a storage of the tracking error, ``V_e = 1/2 s^T M(q) s``
            with ``s = (v_ref - v) + error_lambda e`` (Slotine and Li's composite error; ``e``
            the configuration error, whose heading part includes ``error_lateral`` times the
            cross-track error: a skid-steer corrects that by turning), may decrease no more slowly under the first input than
            under the passivity-based feedback ``u_p = sat(u_ref + error_gain B^T M s)``:
            ``dV_e/dt(x_0, u_0) <= dV_e/dt(x_0, u_p) + eps`` (Raff, Ebenbauer and Allgower's
            constraint, 2007). Affine in ``u_0``, and ``u_p`` satisfies it: feasible by
            construction. Hard by default; soft with an exact (L1) penalty ``error_penalty`` when
            that is finite. "rti"/"sqp" take it on the condensed QP only; the NLP solvers, hard.
        q_pos, q_vel, q_u, p_n: Table 2 weights (:mod:`ssmm_pin.paper`), 3R layout (first two:
            base; then arm joints, the last value repeats for longer arms); data of the compiled
            OCP (:class:`NmpcWeights`): another set compiles nothing.
        p_n_vel: terminal weights on the velocity errors, the same layout (Table 2 has none: zeros).
        lateral_damping: the nominal model's lateral grip [N s/m].
        friction_v_eps: smoothing of the nominal model's wheel-terrain friction [m/s].
        input_scaling: weigh ``q_u`` on inputs normalized by their bounds (default; Table 2's
            values in N and N m would outweigh metre-scale tracking errors).
        max_iter: iteration limit of the converging solvers (at most 1000).
        sqp_tol: "sqp" has converged when its step is below this, states as they are [m, rad,
            m/s, rad/s], inputs over their bounds.
        passivity_soc: second-order corrections (at most 100) of the passivity rows per QP of the condensed
            "rti" and "sqp" (0: none). After a QP step in which a passivity row is active, its
            bound is shifted by the row's linearization error at the new plan (the nonlinear row
            minus its linear model along the step) and the QP re-solved with the same matrices,
            up to this many times. The shift is zero at a converged plan: the problem is unchanged.
            Without it the RTI's input chatters under disturbance (the rows are concave in u; their
            tangent cuts off the optimum: see docs/design/rti.md).
        rti_max_iter: SQP iterations of "rti" in one control step (at most 50): a further iteration (from the
            last one's plan, re-linearized) only while the passivity corrections of the last one
            did not settle within ``passivity_soc``, or its step was larger than
            ``rti_step_tol``; 1 gives the plain real-time iteration.
        rti_step_tol: a step of "rti" larger than this, scaled as ``Ocp.w_scale`` (states as they
            are [m, rad, m/s, rad/s], inputs by their bounds), is followed by a further iteration
            (up to ``rti_max_iter``): the linearization was too far from the solution, as under a
            persistent slip the model does not know. ``inf``: never.
        per_iteration_active_set: start the QP of each SQP iteration of "rti" (condensed) from the
            active set that the same iteration ended with in the last control step, instead of the
            last QP's (the default). Under a persistent slip the first and the second iteration of
            a step meet different sets, and a step of two iterations then takes 2 active-set solves
            instead of 4 (about 5 % less CPU time in those steps on the paper's robot: the
            step-time tail). The QP's solution is the same KKT point, but where two active sets meet
            its tolerances the other one can be found, so the closed loop can differ slightly (on
            square-mismatch, up to 2e-5 in an input over 30 s).
        codegen: compile the generated C code (else CasADi's VM; slower).
        error_lambda: ``Lambda`` of the composite error ``s = de + Lambda e`` [1/s].
        error_lateral: cross-track error's share of the heading error in ``e`` [rad/m].
        error_gain: the feedback's damping per unit of inertia, ``K_d = error_gain M(q)`` [1/s].
        error_penalty: exact-penalty weight of the "error" row's violation [1/W] (``inf``: hard).
        time_limit: wall time a step may take [s] (``inf``: no limit, the default). The RTI and
            the SQP look at it between their phases (:mod:`~ssmm_pin.control.nmpc.deadline`): past
            it, no ProxQP fallback, passivity correction or further SQP iteration starts, and the
            step returns the best plan so far, or the shifted previous plan when its first QP is
            not solved. Such a step is flagged (``NmpcStats.time_limited``), counted in a run's
            metrics (``time_limited_steps``), and not a failure. A call in progress is never cut,
            so a step can end later than the limit by one of them: the QP data (about 0.3 ms on
            the paper's robot), or a ProxQP solve begun before it (at most 1 050 iterations).
    """

    #: The settings that may be ``inf``, and what it means there (every other number is finite).
    unbounded_keys: ClassVar[dict[str, str]] = {
        "rti_step_tol": "never iterate again",
        "error_penalty": "a hard row",
        "time_limit": "no limit",
    }

    horizon: int = 20
    dt: float = 0.05
    substeps: int = 2
    solver: str = "rti"
    qp_solver: str = CONDENSED
    sensitivities: str = "frozen"
    passivity: bool | str = True
    q_pos: tuple = Q_POS_3R
    q_vel: tuple = Q_VEL_3R
    q_u: tuple = Q_U_3R
    p_n: tuple = P_N_3R
    p_n_vel: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    lateral_damping: float = 200.0
    friction_v_eps: float = 0.5
    input_scaling: bool = True
    max_iter: int = 50
    sqp_tol: float = 1e-6
    passivity_soc: int = 10
    rti_max_iter: int = 3
    rti_step_tol: float = 1.0
    per_iteration_active_set: bool = False
    codegen: bool = True
    error_lambda: float = 1.0
    error_gain: float = 2.0
    error_lateral: float = 0.0
    error_penalty: float = float("inf")
    time_limit: float = float("inf")

    def __post_init__(self) -> None:
        for name, values in NmpcWeights.of(self).as_dict().items():  # validated, as tuples of floats
            object.__setattr__(self, name, values)
        object.__setattr__(self, "passivity", passivity_mode(self.passivity))
        object.__setattr__(self, "qp_solver", QP_SOLVER_ALIASES.get(self.qp_solver, self.qp_solver))
        if self.passivity == "error" and self.solver in RTI_SOLVERS and self.qp_solver != CONDENSED:
            raise ControllerError(
                f"nmpc.passivity: 'error' is built on the condensed QP (qp_solver='{CONDENSED}'), "
                f"not on qp_solver='{self.qp_solver}'"
            )
        if not (self.error_lambda > 0 and self.error_gain > 0 and self.error_penalty > 0 and self.error_lateral >= 0):
            raise ControllerError(
                f"nmpc: need error_lambda > 0 1/s, error_gain > 0 1/s, error_lateral >= 0 rad/m, error_penalty > 0 "
                f"(inf: hard); got error_lambda={self.error_lambda}, error_gain={self.error_gain}, "
                f"error_lateral={self.error_lateral}, error_penalty={self.error_penalty}"
            )
        if self.solver not in SOLVERS:
            raise ControllerError(f"nmpc.solver: unknown solver '{self.solver}' (valid: {', '.join(SOLVERS)})")
        if self.sensitivities not in SENSITIVITIES:
            raise ControllerError(
                f"nmpc.sensitivities: unknown value '{self.sensitivities}' (valid: {', '.join(SENSITIVITIES)})"
            )
        if self.qp_solver != CONDENSED and not ca.has_conic(self.qp_solver):
            raise ControllerError(
                f"nmpc.qp_solver: unknown QP solver '{self.qp_solver}' (valid: {CONDENSED}, the condensed dense "
                f"QP, or a CasADi conic plugin on the sparse QP such as hpipm, proxqp, osqp, qrqp)"
            )
        if not self.time_limit > 0:
            raise ControllerError(f"nmpc.time_limit: needs a time > 0 s (inf: no limit), got {self.time_limit}")
        if self.rti_max_iter < 1:
            raise ControllerError(f"nmpc.rti_max_iter: needs >= 1 iteration, got {self.rti_max_iter}")
        if not self.rti_step_tol > 0:
            raise ControllerError(f"nmpc.rti_step_tol: needs a step size > 0 (inf: never), got {self.rti_step_tol}")
        if self.passivity_soc < 0:
            raise ControllerError(f"nmpc.passivity_soc: needs >= 0 corrections, got {self.passivity_soc}")
        if self.max_iter < 1 or not self.sqp_tol > 0:
            raise ControllerError(
                f"nmpc: need max_iter >= 1 and sqp_tol > 0; got max_iter={self.max_iter}, sqp_tol={self.sqp_tol}"
            )
        if self.horizon < 1 or self.dt <= 0 or not 1 <= self.substeps <= MAX_SUBSTEPS:
            raise ControllerError(
                f"nmpc: need horizon >= 1, dt > 0 s, 1 <= substeps <= {MAX_SUBSTEPS}; got horizon={self.horizon}, "
                f"dt={self.dt}, substeps={self.substeps}"
            )
        for name, most in ITERATION_LIMITS.items():  # each one's work is done in every control step
            if getattr(self, name) > most:
                raise ControllerError(f"nmpc.{name}: at most {most}, got {getattr(self, name)}")

    @property
    def weights(self) -> NmpcWeights:
        """The OCP's weights of these settings."""
        return NmpcWeights.of(self)


class NmpcOptions(TypedDict, total=False):
    """The :class:`NmpcParams` fields but ``dt`` (the control period, given on its own), as keyword
    arguments: :func:`~ssmm_pin.control.make_controller`'s ``**nmpc_options``, typed. Their
    meanings, units and defaults are :class:`NmpcParams`'s; a weight may be any sequence of
    numbers (it is read as a tuple). Every key is optional."""

    horizon: int
    substeps: int
    solver: str
    qp_solver: str
    sensitivities: str
    passivity: bool | str
    q_pos: Sequence[float]
    q_vel: Sequence[float]
    q_u: Sequence[float]
    p_n: Sequence[float]
    p_n_vel: Sequence[float]
    lateral_damping: float
    friction_v_eps: float
    input_scaling: bool
    max_iter: int
    sqp_tol: float
    passivity_soc: int
    rti_max_iter: int
    rti_step_tol: float
    per_iteration_active_set: bool
    codegen: bool
    error_lambda: float
    error_gain: float
    error_lateral: float
    error_penalty: float
    time_limit: float
