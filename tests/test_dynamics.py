"""Pinocchio's numeric dynamics of the SSMM against its own identities, and symbolic == numeric."""

import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin.dynamics.prediction import NominalModel

N_STATES = 50


def random_states(robot, rng, n=N_STATES):
    for _ in range(n):
        q = robot.random_configuration(rng, yaw_turns=3.0)
        v = rng.normal(0.0, 1.0, robot.nv)
        a = rng.normal(0.0, 1.0, robot.nv)
        yield q, v, a


def np_(x):
    return np.asarray(x, dtype=float).reshape(-1) if np.ndim(np.asarray(x)) <= 1 or 1 in np.shape(x) else np.asarray(x)


def test_symbolic_matches_numeric(robot, sym, rng):
    worst = {}
    for q, v, a in random_states(robot, rng):
        tau = robot.rnea(q, v, a)
        q1 = robot.random_configuration(rng)
        pairs = {
            "aba": (sym.aba(q, v, tau), robot.forward_dynamics(q, v, tau)),
            "rnea": (sym.rnea(q, v, a), tau),
            "coriolis": (sym.coriolis(q, v), robot.coriolis_matrix(q, v)),
            "gravity": (sym.gravity(q), robot.gravity(q)),
            "nonlinear_effects": (sym.nonlinear_effects(q, v), robot.nonlinear_effects(q, v)),
            "kinetic_energy": (sym.kinetic_energy(q, v), robot.kinetic_energy(q, v)),
            "potential_energy": (sym.potential_energy(q), robot.potential_energy(q)),
            "integrate": (sym.integrate(q, v), pin.integrate(robot.model, q, v)),
            "difference": (sym.difference(q, q1), pin.difference(robot.model, q, q1)),
            "frame_position": (sym.frame_position(q), robot.frame_position(q)),
            "input_map": (sym.input_map(q), robot.input_map(q)),
            "center_of_mass": (sym.center_of_mass(q), robot.center_of_mass(q)),
        }
        for name, (s, n) in pairs.items():
            err = np.max(np.abs(np.asarray(s, dtype=float).reshape(np.shape(n)) - n))
            worst[name] = max(worst.get(name, 0.0), err)
        M = robot.mass_matrix(q)
        rel = np.max(np.abs(np.asarray(sym.crba(q)) - M)) / np.max(np.abs(M))
        worst["crba (relative)"] = max(worst.get("crba (relative)", 0.0), rel)
    bad = {k: e for k, e in worst.items() if not e <= 1e-9}
    assert not bad, f"symbolic != numeric beyond 1e-9: {bad}"


def test_frame_by_name_and_jacobian(robot, sym, rng):
    q = robot.random_configuration(rng)
    for name in ("wheel_fl_contact", "arm_link_2", "end_effector"):
        p = np.asarray(sym.frame(name)(q)).ravel()
        assert np.allclose(p, robot.frame_position(q, name), atol=1e-12)
        J = np.asarray(sym.frame_jacobian(name)(q))
        Jn = pin.computeFrameJacobian(robot.model, robot.data, q, robot.frame_id(name), pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(J, Jn, atol=1e-12)


def test_mass_matrix_spd_and_skew_property(robot, rng):
    h = 1e-6
    for q, v, _ in random_states(robot, rng, 20):
        M = robot.mass_matrix(q)
        assert np.allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0
        Mdot = (
            robot.mass_matrix(pin.integrate(robot.model, q, v * h))
            - robot.mass_matrix(pin.integrate(robot.model, q, -v * h))
        ) / (2 * h)
        S = Mdot - 2 * robot.coriolis_matrix(q, v)
        assert np.max(np.abs(S + S.T)) < 1e-6, "Mdot - 2C is not skew-symmetric"


def test_rnea_inverts_aba(robot, rng):
    for q, v, _ in random_states(robot, rng):
        tau = rng.normal(0, 5, robot.nv)
        assert np.allclose(robot.rnea(q, v, robot.forward_dynamics(q, v, tau)), tau, atol=1e-9)


def test_gravity_is_gradient_of_potential(robot, rng):
    h = 1e-6
    for q, _, _ in random_states(robot, rng, 20):
        grad = np.zeros(robot.nv)
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = h
            grad[i] = (
                robot.potential_energy(pin.integrate(robot.model, q, e))
                - robot.potential_energy(pin.integrate(robot.model, q, -e))
            ) / (2 * h)
        assert np.allclose(grad, robot.gravity(q), atol=1e-6)


def rk4(robot, q, v, force, dt):
    """One RK4 step on the configuration manifold; ``force(q, v)`` gives generalized forces."""

    def f(qq, vv):
        return vv, robot.forward_dynamics(qq, vv, force(qq, vv))

    k1 = f(q, v)
    k2 = f(pin.integrate(robot.model, q, 0.5 * dt * k1[0]), v + 0.5 * dt * k1[1])
    k3 = f(pin.integrate(robot.model, q, 0.5 * dt * k2[0]), v + 0.5 * dt * k2[1])
    k4 = f(pin.integrate(robot.model, q, dt * k3[0]), v + dt * k3[1])
    dq = (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
    dv = (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
    return pin.integrate(robot.model, q, dt * dq), v + dt * dv


def energy(robot, q, v):
    return robot.kinetic_energy(q, v) + robot.potential_energy(q)


def test_energy_is_conserved_without_friction_and_inputs(robot, rng):
    q = robot.configuration(1.0, -2.0, 0.3, arm=[0.2, 0.5, -0.4])
    v = np.array([0.3, -0.2, 0.4, 1.0, -0.5, 0.8])
    e0 = energy(robot, q, v)
    zero = np.zeros(robot.nv)
    drift = 0.0
    for _ in range(5000):  # 5 s at 1 ms
        q, v = rk4(robot, q, v, lambda qq, vv: zero, 1e-3)
        drift = max(drift, abs(energy(robot, q, v) - e0) / abs(e0))
    assert drift < 1e-6, f"energy drift {drift:.2e} over 5 s"


def test_storage_rate_equals_supplied_minus_dissipated_power(robot, rng):
    """Eq. 14: dV/dt = qdot^T B u - qdot^T D qdot along the dynamics with friction and inputs."""
    D = np.diag(robot.damping)
    h = 1e-4
    for q, v, _ in random_states(robot, rng, 10):
        u = rng.uniform(-1, 1, robot.nu) * robot.input_limits * 0.2

        def force(qq, vv):
            return robot.input_map(qq) @ u - D @ vv  # noqa: B023 (used within the iteration)

        qf, vf = rk4(robot, q, v, force, h)
        qb, vb = rk4(robot, q, v, force, -h)
        dV = (energy(robot, qf, vf) - energy(robot, qb, vb)) / (2 * h)
        expected = v @ (robot.input_map(q) @ u) - v @ D @ v
        assert dV == pytest.approx(expected, rel=1e-5, abs=1e-6)


def test_nominal_ode_equals_pinocchio_aba_anywhere_on_the_ground(robot, rng):
    """The nominal ODE (evaluated at the base's origin, see NominalModel) is Pinocchio's numeric
    ABA under B(q) u minus the nominal resistance, at base positions far from the origin."""
    model = NominalModel(robot)
    for q, v, _ in random_states(robot, rng, 5):
        q = q.copy()
        q[robot.joint("base_x").idx_q], q[robot.joint("base_y").idx_q] = rng.uniform(-50, 50, 2)
        u = rng.uniform(-1, 1, robot.nu) * robot.input_limits * 0.3
        x = model.state(q, v)
        tau = robot.input_map(q) @ u - model.resistance_at(x)
        expected = pin.aba(robot.model, robot.data, q, v, tau)
        xdot = np.asarray(model.ode(x, u, model.theta_value)).ravel()
        np.testing.assert_allclose(xdot[: robot.nv], v)
        np.testing.assert_allclose(xdot[robot.nv :], expected, rtol=1e-9, atol=1e-9)
