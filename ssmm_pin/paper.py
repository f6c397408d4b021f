"""The paper's constants, each defined once: Table 2 (the NMPC's weights and the ADRC's
configuration), Table 3 (the SSMM's parameters) and the bounds of section 6.1.

The shipped URDF (``urdf/ssmm.urdf``) carries Table 3's masses, inertia, friction and lengths and
section 6.1's limits as the robot description; the tests check it against the values here. The
code reads Table 2 and the gravity from here: the NMPC's default weights
(:class:`~ssmm_pin.control.nmpc.params.NmpcParams`), the performance indices
(:mod:`ssmm_pin.closed_loop.metrics`), the ADRC's scales and the model's gravity.
"""

from __future__ import annotations

import math

# ---------------------------------------------------------------------------- Table 2
#: ``Q_zeta``'s position weights in the paper's 3R layout: base heading theta_b, base along-track
#: s, arm joints theta_1..theta_3 (Table 2's first five entries).
Q_POS_3R = (60.0, 100.0, 150.0, 70.0, 90.0)
#: ``Q_zeta``'s velocity weights, same layout (Table 2's last five entries).
Q_VEL_3R = (0.1, 1.0, 1.0, 0.1, 0.1)
#: ``Q_u``: the input weights, tau_b, F_b, tau_1..tau_3.
Q_U_3R = (0.1, 1.0, 1.0, 0.1, 0.1)
#: ``P_N``: the terminal weights (the position weights of ``Q_zeta``).
P_N_3R = Q_POS_3R


def arm_weights(values: tuple, n_arm: int) -> list[float]:
    """The arm part of a 3R-layout weight tuple for ``n_arm`` joints (the last value repeats for
    longer arms): the one rule by which the NMPC and the indices extend Table 2."""
    arm = list(values[2:])
    return [arm[min(i, len(arm) - 1)] for i in range(n_arm)]


#: ADRC: beta_i, the scale of the observer's gains (both entries of Table 2 alike).
ADRC_OBSERVER_SCALE = 0.9
#: ADRC: beta_bar_i, the scale of the controller's gains (base, arm).
ADRC_CONTROLLER_SCALE = (0.5, 0.8)
#: ADRC: delta_bar, the linear zone of the observer's fal (base, arm) [channel units].
ADRC_OBSERVER_DELTA = (0.2, 1.2)

# ---------------------------------------------------------------------------- Table 3
#: Gravity acceleration g [m/s^2].
GRAVITY = 9.8062
#: Masses [kg]: the base without the arm (m_b) and the arm's links (m_3, m_4, m_5).
MASSES = {"base_link": 12.0, "arm_link_1": 2.867, "arm_link_2": 0.633, "arm_link_3": 0.79}
#: The base's inertia about the vertical axis, J_b [kg m^2].
BASE_INERTIA = 0.5
#: Viscous friction b_1..b_5 per joint: b_1 on the heading [N m s/rad], b_2 on the planar motion
#: [N s/m] (both directions alike), b_3..b_5 on the arm joints [N m s/rad].
FRICTION = {
    "base_yaw": 1.0,
    "base_x": 0.07,
    "base_y": 0.07,
    "arm_joint_1": 0.12,
    "arm_joint_2": 0.12,
    "arm_joint_3": 0.12,
}
#: Link lengths d_1..d_3 [m].
LINK_LENGTHS = (0.06, 0.019, 0.139)

# ---------------------------------------------------------------------------- section 6.1
#: Input bounds ``|u_i| <= bound`` [N m for the torques, N for F_b].
INPUT_BOUNDS = {"tau_b": 100.0, "F_b": 50.0, "tau_arm": 100.0}
#: Joint limits ``|theta| <= limit`` of the arm [rad].
JOINT_LIMITS = {"arm_joint_1": math.pi, "arm_joint_2": 0.7 * math.pi, "arm_joint_3": 0.6 * math.pi}

__all__ = [
    "ADRC_CONTROLLER_SCALE",
    "ADRC_OBSERVER_DELTA",
    "ADRC_OBSERVER_SCALE",
    "BASE_INERTIA",
    "FRICTION",
    "GRAVITY",
    "INPUT_BOUNDS",
    "JOINT_LIMITS",
    "LINK_LENGTHS",
    "MASSES",
    "P_N_3R",
    "Q_POS_3R",
    "Q_U_3R",
    "Q_VEL_3R",
    "arm_weights",
]
