"""The effort any controller must spend: the inputs that hold the reference motion against the
ground, the drives' friction and gravity, with no tracking error and no disturbance.

At each instant the robot is placed on the reference (pose, arm angles) with the reference
velocities (base forward speed ``v`` and yaw rate ``w``, arm rates by finite differences); with
the scenario's slip disturbance the ground moves under it, so its velocity relative to the
ground is ``v_g = v_ref - slip`` (as in :class:`~ssmm_pin.plant.Plant`), and the generalized force
that motion needs at zero acceleration is ``tau = RNEA(q, v_g, 0) + R(q, v_g)``
(Coriolis and gravity by Pinocchio, ``R`` the viscous friction b1..b5 and the wheel-terrain
resistance of the plant's law: rolling resistance and the lateral friction that resists turning,
at the scenario's ground and smoothing), is mapped to the inputs by the least-squares inverse of
``B(q)`` (the lateral, centripetal part is the ground's). ``C_u`` of these inputs is about the
floor no controller goes below on that test (friction patches not included): what the paper's
C_u comparisons cannot show when every controller pays it.
"""

from __future__ import annotations

import numpy as np


def holding_inputs(robot, scenario, t: np.ndarray) -> np.ndarray:
    """The holding inputs ``u = [tau_b, F_b, arm torques]`` (K, nu) at the instants ``t`` [s] of
    ``scenario``'s reference, under its slip disturbance, on its base ground (``terrain.mu``)."""
    from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams

    ref = scenario.build_reference(robot).sample(np.asarray(t, dtype=float))
    model = NominalModel(
        robot,
        NominalModelParams(
            lateral_damping=0.0,
            ground_mu=scenario.terrain.mu,
            rolling_resistance=scenario.contact.rolling_resistance,
            friction_v_eps=scenario.contact.v_eps,
        ),
    )
    arm_rate = np.gradient(ref["arm"], t, axis=0) if len(t) > 1 else np.zeros_like(ref["arm"])
    jx, jy, jyaw = robot.base_idx_v
    out = np.zeros((len(t), robot.nu))
    for k in range(len(t)):
        q = robot.configuration(ref["x"][k], ref["y"][k], ref["yaw"][k], arm=ref["arm"][k])
        v = np.zeros(robot.nv)
        v[jx], v[jy] = ref["v"][k] * np.cos(ref["yaw"][k]), ref["v"][k] * np.sin(ref["yaw"][k])
        v[jyaw] = ref["w"][k]
        dv, dw = scenario.disturbance.at(float(t[k]), scenario.duration)
        v[jx] -= dv * np.cos(ref["yaw"][k])
        v[jy] -= dv * np.sin(ref["yaw"][k])
        v[jyaw] -= dw
        v[robot.arm_idx_v] = arm_rate[k]
        tau = robot.rnea(q, v, np.zeros(robot.nv)) + model.resistance_at(model.state(q, v))
        out[k] = np.linalg.lstsq(robot.input_map(q), tau, rcond=None)[0]
    return out


def holding_effort(robot, scenario, t: np.ndarray) -> dict[str, float]:
    """``C_u_b`` and ``C_u_a`` [N^2 m^2 s...] of :func:`holding_inputs` over the instants ``t``
    (uniform, the control period apart)."""
    u = holding_inputs(robot, scenario, t)
    dt = float(t[1] - t[0]) if len(t) > 1 else scenario.timing.control_period
    return {"C_u_b": float(np.sum(u[:, :2] ** 2) * dt), "C_u_a": float(np.sum(u[:, 2:] ** 2) * dt)}
