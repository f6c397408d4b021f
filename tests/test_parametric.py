"""Parametric dynamics: one generation per structure, equal to Pinocchio at any parameters."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin.control.nmpc import NmpcController
from ssmm_pin.dynamics.cache import cache_root
from ssmm_pin.dynamics.parametric import (
    ParametricDynamics,
    parameter_names,
    parameter_vector,
    parametric_functions,
    structure_key,
    with_parameters,
)
from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.errors import ModelStructureError
from ssmm_pin.model.variants import mismatched_robot


@pytest.fixture(scope="module")
def fns(robot):
    return parametric_functions(robot.model)


def _random_parameters(model, rng) -> np.ndarray:
    """Physical parameters around the model's: masses x0.5-2, centres of mass moved by 2 cm,
    rotational inertias x0.5-2 about the centre of mass, joint translations moved by 1 cm,
    armature x0.5-2."""
    p = []
    for j in range(1, model.njoints):
        body = model.inertias[j]
        if body.mass > 0:
            body = pin.Inertia(
                body.mass * rng.uniform(0.5, 2.0),
                body.lever + rng.uniform(-0.02, 0.02, 3),
                body.inertia * rng.uniform(0.5, 2.0),
            )
        p.append(np.asarray(body.toDynamicParameters()).ravel())
        p.append(model.jointPlacements[j].translation + rng.uniform(-0.01, 0.01, 3))
    p.append(model.armature * rng.uniform(0.5, 2.0, model.nv))
    return np.concatenate(p)


def test_parametric_functions_equal_pinocchio_at_random_parameters(robot, fns, rng):
    model = robot.model
    assert np.allclose(parameter_vector(with_parameters(model, parameter_vector(model))), parameter_vector(model))
    assert len(parameter_names(model)) == parameter_vector(model).size
    for _ in range(5):
        p = _random_parameters(model, rng)
        ref = with_parameters(model, p)
        data = ref.createData()
        q = robot.random_configuration(rng)
        v, tau, a = rng.normal(size=model.nv), rng.normal(size=model.nv), rng.normal(size=model.nv)
        np.testing.assert_allclose(
            np.asarray(fns["aba_p"](q, v, tau, p)).ravel(), pin.aba(ref, data, q, v, tau), atol=1e-9
        )
        np.testing.assert_allclose(
            np.asarray(fns["rnea_p"](q, v, a, p)).ravel(), pin.rnea(ref, data, q, v, a), atol=1e-9
        )
        M = pin.crba(ref, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(np.asarray(fns["crba_p"](q, p)), M, atol=1e-9)
        np.testing.assert_allclose(
            np.asarray(fns["center_of_mass_p"](q, p)).ravel(), pin.centerOfMass(ref, data, q), atol=1e-9
        )
        pin.computeJointJacobians(ref, data, q)
        pin.updateFramePlacements(ref, data)
        fid = robot.ee_frame_id
        pos = np.asarray(fns["frames_position_p"](q, p))[:, fid]
        np.testing.assert_allclose(pos, data.oMf[fid].translation, atol=1e-9)
        J = np.asarray(fns["frames_jacobian_p"](q, p))[6 * fid : 6 * fid + 6]
        np.testing.assert_allclose(J, pin.getFrameJacobian(ref, data, fid, pin.LOCAL_WORLD_ALIGNED), atol=1e-9)
        T = float(fns["kinetic_energy_p"](q, v, p))
        assert T == pytest.approx(pin.computeKineticEnergy(ref, data, q, v), abs=1e-9)
        P = float(fns["potential_energy_p"](q, p))
        assert P == pytest.approx(pin.computePotentialEnergy(ref, data, q), abs=1e-9)
        q1 = robot.random_configuration(rng)
        np.testing.assert_allclose(np.asarray(fns["integrate"](q, v)).ravel(), pin.integrate(ref, q, v), atol=1e-12)
        np.testing.assert_allclose(np.asarray(fns["difference"](q, q1)).ravel(), pin.difference(ref, q, q1), atol=1e-12)


def test_a_mismatched_model_is_the_same_structure_with_other_parameters(robot, fns, rng, tmp_path):
    """The paper's mismatch (masses, inertia, first link's length) needs no new generation: same
    structure key, and its parameter vector in the nominal structure's functions gives its dynamics."""
    other = mismatched_robot(robot, tmp_path)
    assert structure_key(other.model) == structure_key(robot.model)
    p = parameter_vector(other.model)
    assert not np.allclose(p, parameter_vector(robot.model))
    q = other.random_configuration(rng)
    v, tau = rng.normal(size=other.nv), rng.normal(size=other.nv)
    np.testing.assert_allclose(
        np.asarray(fns["aba_p"](q, v, tau, p)).ravel(), other.forward_dynamics(q, v, tau), atol=1e-9
    )
    from ssmm_pin import load_robot

    assert structure_key(load_robot(arm="z1").model) != structure_key(robot.model)


def test_the_nominal_model_of_a_mismatched_robot_is_the_same_code_with_other_parameters(robot, rng, tmp_path):
    """Mismatch is data: the mismatched robot's prediction model has the nominal one's functions
    (same serialization, so the same generated code) and its own ``theta``, at which its ABA,
    energies and damping are the mismatched robot's (Pinocchio, numeric)."""
    other = mismatched_robot(robot, tmp_path)
    nominal, mismatched = NominalModel(robot), NominalModel(other)
    assert mismatched.sym is nominal.sym
    assert mismatched.step.serialize() == nominal.step.serialize()
    th = mismatched.theta_value
    assert th.size == nominal.theta_value.size and not np.allclose(th, nominal.theta_value)
    sym = mismatched.sym
    q, v, tau = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv), ca.SX.sym("tau", robot.nv)
    aba = ca.Function("f", [q, v, tau, sym.theta], [sym.aba(q, v, tau)])
    energy = ca.Function("e", [q, v, sym.theta], [sym.kinetic_energy(q, v) + sym.potential_energy(q)])
    extras = ca.Function("d", [sym.theta], [sym.damping, sym.total_mass])
    th_model, th = th, th[: sym.theta.numel()]  # the model's theta: the parametric dynamics' entries first
    assert np.array_equal(th_model[th.size :], nominal.theta_value[th.size :])  # same ground, no offset
    for _ in range(3):
        qn = other.random_configuration(rng)
        vn, tn = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        np.testing.assert_allclose(
            np.asarray(aba(qn, vn, tn, th)).ravel(), other.forward_dynamics(qn, vn, tn), atol=1e-9
        )
        expected = other.kinetic_energy(qn, vn) + other.potential_energy(qn)
        assert float(energy(qn, vn, th)) == pytest.approx(expected, abs=1e-9)
    damping, mass = extras(th)
    np.testing.assert_allclose(np.asarray(damping).ravel(), other.damping)
    assert float(mass) == pytest.approx(other.total_mass)
    x, u = np.concatenate([robot.configuration(), np.zeros(robot.nv)]), np.zeros(robot.nu)
    assert not np.allclose(mismatched.simulate(x, u), nominal.simulate(x, u))  # gravity on the arm differs


def test_parameters_of_another_structure_are_refused_by_name(robot):
    """Another arm is another structure; a parameter that is zero in the structure (here a product
    of inertia) and not in the robot needs functions of its own: both are named errors, and
    ``for_robot`` gives such a robot its own instance."""
    from ssmm_pin import load_robot
    from ssmm_pin.model.robot import Robot

    sym = ParametricDynamics.for_robot(robot)
    with pytest.raises(ModelStructureError, match="structure"):
        sym.values(load_robot(arm="z1"))
    model = robot.model.copy()
    j = robot.joint("arm_joint_2").id
    body = model.inertias[j]
    inertia = body.inertia.copy()
    inertia[0, 1] = inertia[1, 0] = 1e-4
    model.inertias[j] = pin.Inertia(body.mass, body.lever, inertia)
    skewed = Robot(model, robot.urdf_path, robot.ee_frame)
    with pytest.raises(ModelStructureError, match="arm_joint_2.Ixy"):
        sym.values(skewed)
    assert ParametricDynamics.for_robot(skewed).key != sym.key


@pytest.mark.slow
def test_an_nmpc_of_a_mismatched_model_compiles_and_generates_nothing_new(robot, tmp_path):
    """Building the NMPC of a new mismatched model after the nominal one's adds no build to the
    cache's logs (no symbolic generation, no C compilation)."""
    NmpcController(robot).wait_for_build()  # its library in the cache (built now if it was not)

    def builds():
        logs = [cache_root() / part / "build.log" for part in ("codegen", "symbolic", "parametric")]
        return sum(len(f.read_text().splitlines()) for f in logs if f.is_file())

    before = builds()
    other = mismatched_robot(robot, tmp_path, base_mass=0.123, arm_mass=-0.05, link1_length=0.2)
    ctrl = NmpcController(other)
    assert builds() == before
    np.testing.assert_allclose(ctrl.ocp.theta_value, NominalModel(other).theta_value)
