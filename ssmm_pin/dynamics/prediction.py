"""The nominal model: what a controller believes about the SSMM.

Eq. 7 of the paper on Pinocchio's symbolic ABA, with the viscous friction ``b1..b5`` of the URDF
and the wheel-terrain interaction the controller can know (section 4: "integrated into the
prediction model"): the plant's contact law (:meth:`~ssmm_pin.dynamics.contact.WheelContactModel.resistance_forces`:
rolling resistance and the lateral friction that resists turning) on the
nominal ground ``ground_mu``, smoothed over ``friction_v_eps`` (the plant's 0.02 m/s would make
the prediction too stiff for RK4 at 25 ms), without the friction circle; plus the wheels'
lateral grip as a viscous force ``-c_lat v_lat`` at the base (the skid-steer's "no side slip").
Unknown to it: patches of other ground, slip disturbances, the friction limit.

State ``x = [q, v]`` (size nq + nv); ``step`` advances it by ``dt`` with ``substeps`` RK4 steps
on the configuration manifold (Pinocchio's ``integrate``). The model's parameters are an input
``theta`` of every function, so that one generated code serves every mismatched, sampled or
identified model of a structure. ``theta`` is, in this order (:attr:`NominalModel.names`):

- the parametric dynamics' entries (masses, first moments, inertias, joint placements, armature,
  b1..b5: :class:`~ssmm_pin.dynamics.parametric.ParametricDynamics`), e.g. ``base_yaw.m``,
  ``damping[2]``;
- the wheel-ground law's: ``ground.mu`` (friction coefficient, the lateral friction that makes
  turning cost torque), ``ground.rolling_resistance`` (force per normal load),
  ``ground.v_eps`` (smoothing speed [m/s]), ``ground.lateral_damping`` [N s/m];
- an input offset per input, ``input_offset.<input>`` [N m or N] (zero unless an estimator sets
  it): the model is driven by ``u + d``, what the offset-free NMPC's estimate enters as.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.contact import WheelContactModel
from ssmm_pin.dynamics.parametric import ParametricDynamics
from ssmm_pin.errors import ModelValuesError, SsmmError

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot

#: Lateral damping of the idealised contact [N s/m].
DEFAULT_LATERAL_DAMPING = 200.0
#: Names of the wheel-ground law's entries of ``theta`` (after the parametric dynamics').
GROUND_NAMES = ("ground.mu", "ground.rolling_resistance", "ground.v_eps", "ground.lateral_damping")
#: Configurations (the neutral one, then random ones within the arm's limits) at which
#: :meth:`NominalModel.rk4_margin` looks for the model's stiffest mode at rest.
REST_CONFIGURATIONS = 16
#: A mode decays when its real part is below this [1/s] (the base's position modes are 0).
DECAYING = -1e-9


def rk4_amplification(z: np.ndarray | complex) -> np.ndarray:
    """``|R(z)|``, RK4's amplification of the mode ``dx/dt = lambda x`` over one step ``h``, at
    ``z = h lambda``.

    Returns:
        ``|R(z)|`` [-], of the shape of ``z``.
    """
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def rk4_margin(modes: np.ndarray, h: float) -> tuple[float, complex]:
    """How far the decaying ``modes`` (eigenvalues [1/s] with a negative real part) are from
    making RK4 steps of ``h`` [s] unstable: the largest factor ``s`` by which all of them can
    stiffen with ``|R(s h lambda)| <= 1``, and the mode that sets it; ``(inf, 0)`` without any.
    Below 1, RK4 amplifies a mode the model damps: its predictions oscillate and grow, and so do
    its sensitivities. For a real mode it is ``2.785 / (h |lambda|)`` (RK4's limit on the negative
    real axis).

    Returns:
        The pair ``(s, lambda)`` of the margin [-] and the mode that sets it [1/s].
    """
    modes = np.asarray(modes, dtype=complex).ravel()
    modes = modes[modes.real < DECAYING]
    if modes.size == 0:
        return float("inf"), 0j
    # Along the ray of each mode, the first scale at which RK4 amplifies it (the region is
    # within |z| < 3, so a scan of 3.5 in steps of 1e-3 of |z| finds it).
    t = np.linspace(0.0, 3.5, 3501)[1:, None]
    z = t * (h * modes / np.abs(h * modes))[None, :]
    unstable = rk4_amplification(z) > 1.0 + 1e-12
    first = np.where(unstable.any(axis=0), t[np.argmax(unstable, axis=0), 0], np.inf)
    scales = first / np.abs(h * modes)
    k = int(np.argmin(scales))
    return float(scales[k]), complex(modes[k])


@dataclass(frozen=True)
class NominalModelParams:
    """``dt`` [s] of one prediction step, RK4 ``substeps`` per step, ``lateral_damping`` [N s/m];
    the nominal ground: ``ground_mu`` (friction coefficient, None: no wheel-terrain resistance),
    ``rolling_resistance`` (force per normal load), ``friction_v_eps`` [m/s]."""

    dt: float = 0.05
    substeps: int = 2
    lateral_damping: float = DEFAULT_LATERAL_DAMPING
    ground_mu: float | None = 0.7
    rolling_resistance: float = 0.01
    friction_v_eps: float = 0.5

    def __post_init__(self) -> None:
        if self.ground_mu is not None and not (
            self.ground_mu > 0 and self.friction_v_eps > 0 and self.rolling_resistance >= 0
        ):
            raise SsmmError(
                f"nominal model: need ground_mu > 0, friction_v_eps > 0 m/s, rolling_resistance >= 0; got {self}"
            )
        if not (self.dt > 0 and self.substeps >= 1 and self.lateral_damping >= 0):
            raise SsmmError(f"nominal model: need dt > 0 s, substeps >= 1, lateral_damping >= 0; got {self}")


class NominalModel:
    """Symbolic and numeric prediction model of one robot (see module docstring).

    Its functions take the model's parameters ``theta`` as their last input
    (:class:`~ssmm_pin.dynamics.parametric.ParametricDynamics`): they, and the code generated
    from them, depend on the robot's structure only. A mismatched robot of the same structure
    gives the same functions and another :attr:`theta_value`.

    Attributes:
        sym: the :class:`~ssmm_pin.dynamics.parametric.ParametricDynamics` of the structure.
        theta: the parameters' SX symbol (see the module); names: a name per entry;
        nominal_value: the robot's (and ``params``') values of it; theta_value: what the model
            predicts with (``nominal_value`` with the entries of ``values`` replaced).
        nx: state size (nq + nv).
        ode: ``(x, u, theta) -> xdot``; step: ``(x, u, theta) -> x_next`` (``dt``);
        resistance: ``(x, theta) -> tau``: the generalized forces friction and ground oppose;
        storage: ``(x, theta) -> V`` [J] (kinetic plus potential energy);
        supply: ``(x, u) -> v^T B(q) u`` [W].
    """

    def __init__(self, robot: Robot, params: NominalModelParams = NominalModelParams(), values: dict | None = None):
        self.robot = robot
        self.params = params
        sym = ParametricDynamics.for_robot(robot)
        nq, nv, nu = robot.nq, robot.nv, robot.nu
        ground = ca.SX.sym("ground", len(GROUND_NAMES))
        offset = ca.SX.sym("input_offset", nu)
        self.sym, self.theta = sym, ca.vertcat(sym.theta, ground, offset)
        self.input_offset = offset  # the entries of theta that drive the model with u + d
        self.names = [*sym.names, *GROUND_NAMES, *(f"input_offset.{n}" for n in robot.input_names)]
        mu = params.ground_mu if params.ground_mu is not None else 0.0
        ground_value = [mu, params.rolling_resistance, params.friction_v_eps, params.lateral_damping]
        self.nominal_value = np.concatenate([sym.values(robot), ground_value, np.zeros(nu)])
        self.theta_value = self.with_values(values or {}, where="[values]")
        th = self.theta
        self.nx = nq + nv
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", nu)
        q, v = x[:nq], x[nq:]
        c, s = robot.heading(q)
        ix, iy = robot.joint("base_x").idx_v, robot.joint("base_y").idx_v
        v_lat = -s * v[ix] + c * v[iy]
        c_lat = ground[3]
        passive = -sym.damping * v
        passive[ix] -= c_lat * v_lat * (-s)
        passive[iy] -= c_lat * v_lat * c
        if params.ground_mu is not None:
            # the plant's law, on the nominal ground
            passive += WheelContactModel(robot).resistance_forces(sym, q, v, ground[0], ground[1], ground[2])
        # The input offset acts as an input: what holding the reference needs is reduced by it.
        passive += ca.mtimes(sym.input_map(q), offset)
        self.resistance = ca.Function("nominal_resistance", [x, th], [-passive], ["x", "theta"], ["tau"])
        # The nominal ground is flat and uniform: the dynamics do not depend on where the base is.
        # Evaluated at the base's (x, y) = 0, the graph loses that (numerically null) dependence:
        # 12 % fewer operations in the ODE, 24 % in its Jacobian, whose zero columns become
        # structural (measured with casadi's n_instructions).
        q0 = ca.vertcat(q)
        q0[robot.joint("base_x").idx_q], q0[robot.joint("base_y").idx_q] = 0, 0
        passive0 = ca.substitute(passive, q, q0)
        tau = ca.mtimes(sym.input_map(q0), u) + passive0
        a = sym.aba(q0, v, tau)
        self.ode = ca.Function("nominal_ode", [x, u, th], [ca.vertcat(v, a)], ["x", "u", "theta"], ["xdot"])

        # The step calls the ODE (MX calls of the SX function) instead of inlining it 4 x substeps
        # times: generated code and its Jacobian then hold one copy of the dynamics.
        h = params.dt / params.substeps
        X, U, TH = ca.MX.sym("x", self.nx), ca.MX.sym("u", nu), ca.MX.sym("theta", th.numel())
        xk = X
        for _ in range(params.substeps):
            xk = self._rk4(xk, U, TH, h)
        self.step = ca.Function("nominal_step", [X, U, TH], [xk], ["x", "u", "theta"], ["x_next"])
        V = sym.kinetic_energy(q, v) + sym.potential_energy(q)
        self.storage = ca.Function("storage", [x, th], [V], ["x", "theta"], ["V"])
        self.supply = ca.Function("supply", [x, u], [ca.dot(v, ca.mtimes(sym.input_map(q), u))], ["x", "u"], ["power"])

    def with_values(self, values: dict, where: str = "model values") -> np.ndarray:
        """The nominal ``theta`` with the entries named in ``values`` (name -> value) replaced.

        Returns:
            The new ``theta``; the model is not changed.

        Raises:
            ModelValuesError: a name that is not one of :attr:`names` (the valid ones listed),
                or a value that is not a finite number.
        """
        out = self.nominal_value.copy()
        index = {n: i for i, n in enumerate(self.names)}
        for name, value in values.items():
            if name not in index:
                raise ModelValuesError(
                    f"{where}: '{name}' is not a parameter of this robot's prediction model (valid: "
                    f"{', '.join(self.names)})"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ModelValuesError(f"{where}: '{name}' = {value!r} is not a finite number")
            out[index[name]] = float(value)
        return out

    def _rk4(self, x: ca.SX, u: ca.SX, th: ca.SX, h: float) -> ca.SX:
        nq = self.robot.nq
        integ = self.sym.integrate

        def moved(xx: ca.SX, d: ca.SX, scale: float) -> ca.SX:
            return ca.vertcat(integ(xx[:nq], scale * d[: self.robot.nv]), xx[nq:] + scale * d[self.robot.nv :])

        k1 = self.ode(x, u, th)
        k2 = self.ode(moved(x, k1, h / 2), u, th)
        k3 = self.ode(moved(x, k2, h / 2), u, th)
        k4 = self.ode(moved(x, k3, h), u, th)
        return moved(x, (k1 + 2 * k2 + 2 * k3 + k4) / 6, h)

    def rest_modes(self, q: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """The modes of the model at rest in the configuration ``q`` with no input: the
        eigenvalues [1/s] of its dynamics linearized on the configuration's tangent space, at the
        parameters ``theta`` (default: :attr:`theta_value`). At rest the wheel-ground law is at its
        steepest (``mu N / v_eps`` per wheel), so these hold the stiffest friction modes.

        Returns:
            The eigenvalues [1/s], complex, one per state of the tangent space.
        """
        if not hasattr(self, "_rest_jacobian"):
            nq, nv = self.robot.nq, self.robot.nv
            qs, dq, v = ca.SX.sym("q", nq), ca.SX.sym("dq", nv), ca.SX.sym("v", nv)
            x = ca.vertcat(self.sym.integrate(qs, dq), v)
            f = self.ode(x, ca.SX.zeros(self.robot.nu), self.theta)
            z = ca.vertcat(dq, v)
            J = ca.substitute(ca.jacobian(f, z), z, ca.SX.zeros(2 * nv))
            self._rest_jacobian = ca.Function("nominal_rest_jacobian", [qs, self.theta], [J], {"cse": True})
        th = self.theta_value if theta is None else theta
        return np.linalg.eigvals(np.asarray(self._rest_jacobian(q, th)))

    def rk4_margin(self, theta: np.ndarray | None = None) -> tuple[float, complex, np.ndarray]:
        """:func:`rk4_margin` of the model's RK4 step (``dt / substeps``) at rest, over the neutral
        configuration and ``REST_CONFIGURATIONS - 1`` random ones within the arm's limits (seeded:
        the same every call), at the parameters ``theta`` (default: :attr:`theta_value`): the
        margin, the mode that sets it [1/s] and the configuration it was found in. Below 1 the
        model's prediction is unstable for RK4 at this step (a smoothing speed ``v_eps`` too small
        for its friction and inertias).

        Returns:
            The triple ``(margin, mode, q)`` of the margin [-], the mode that sets it [1/s] and its configuration
            (nq,).
        """
        if not hasattr(self, "_rest_configurations"):
            rng = np.random.default_rng(0)
            qs = [self.robot.configuration()]
            qs += [self.robot.random_configuration(rng, yaw_turns=0.0) for _ in range(REST_CONFIGURATIONS - 1)]
            self._rest_configurations = qs
        h = self.params.dt / self.params.substeps
        best = (float("inf"), 0j, self._rest_configurations[0])
        for q in self._rest_configurations:
            margin, mode = rk4_margin(self.rest_modes(q, theta), h)
            if margin < best[0]:
                best = (margin, mode, q)
        return best

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``x = [q, v]``.

        Returns:
            The state ``[q, v]``, shape (nq + nv,).
        """
        return np.concatenate([q, v])

    def simulate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One numeric step of ``dt`` at the robot's parameters.

        Returns:
            The next state ``[q, v]``, shape (nq + nv,).
        """
        return np.asarray(self.step(x, u, self.theta_value)).ravel()

    def resistance_at(self, x: np.ndarray) -> np.ndarray:
        """The resistance at the robot's parameters [N, N m] (numeric).

        Returns:
            The generalized resistance forces, shape (nv,).
        """
        return np.asarray(self.resistance(x, self.theta_value)).ravel()
