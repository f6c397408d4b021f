"""Parametric dynamics: one generation per structure, equal to Pinocchio at any parameters."""

import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin.dynamics.parametric import (
    parameter_names,
    parameter_vector,
    parametric_functions,
    structure_key,
    with_parameters,
)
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
