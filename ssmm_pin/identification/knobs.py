"""What ``identify`` can fit: the parameters (:data:`KNOBS`), their groups for ``--params``, the
default set, and the fit's rollout length."""

from __future__ import annotations

from dataclasses import dataclass

#: Rollout length of the fit [periods] (the NMPC's horizon at 50 ms: 1 s).
STEPS = 20


@dataclass(frozen=True)
class Knob:
    """One identifiable parameter.

    Attributes:
        name: its name (``--params``).
        unit: its unit.
        doc: what it is.
        excited_by: which input excites it (for :class:`~ssmm_pin.errors.NotExcitedError`).
    """

    name: str
    unit: str
    doc: str
    excited_by: str


#: The parameters ``identify`` can fit (names for ``--params``; groups in :data:`GROUPS`).
KNOBS = {
    k.name: k
    for k in (
        Knob("mu", "-", "friction coefficient of the wheels' lateral friction (the turning resistance)", "tau_b turns"),
        Knob("rolling_resistance", "-", "rolling resistance, force per normal load", "F_b driving"),
        Knob("v_eps", "m/s", "smoothing speed of the wheel-ground law", "slow turns and starts"),
        Knob("lateral_damping", "N s/m", "the wheels' lateral grip as a viscous force", "turning while driving"),
        Knob("b1", "N m s/rad", "viscous friction of the base yaw", "tau_b turns"),
        Knob("b2", "N s/m", "viscous friction of the base translation", "F_b driving"),
        Knob("base_mass", "kg", "the base's mass (its centre of mass kept)", "F_b steps"),
        Knob("base_inertia", "kg m^2", "the base's yaw inertia about its joint", "tau_b steps"),
        Knob("base_com_x", "m", "the base's centre of mass, forward of the base frame", "turning, F_b"),
        Knob("base_com_y", "m", "the base's centre of mass, left of the base frame", "turning, F_b"),
        Knob("arm_mass", "kg", "the arm links' mass (all scaled, centres of mass kept)", "arm motion"),
        Knob("payload_mass", "kg", "a point mass at the last link's centre of mass", "arm motion against gravity"),
        Knob("payload_com_x", "m", "the payload's position in the last link's frame, x", "arm motion with a payload"),
        Knob("payload_com_y", "m", "the payload's position in the last link's frame, y", "arm motion with a payload"),
        Knob("payload_com_z", "m", "the payload's position in the last link's frame, z", "arm motion with a payload"),
    )
}
#: Names ``--params`` also accepts for several parameters.
GROUPS = {
    "ground": ("mu", "rolling_resistance", "v_eps", "lateral_damping"),
    "friction": ("b1", "b2"),  # and b3.. per arm joint, added per robot ("arm_friction": those alone)
    "base": ("base_mass", "base_inertia"),
    "base_com": ("base_com_x", "base_com_y"),
    "arm": ("arm_mass", "payload_mass"),
}
#: What ``identify`` fits without ``--params`` (b2, on the base's translation, is left out: see
#: docs/identification.md).
DEFAULT_PARAMS = ("ground", "b1", "arm_friction", "base_mass", "base_inertia", "arm_mass", "payload_mass")


def available_parameters(robot) -> list[str]:
    """The parameter names of :data:`KNOBS` for ``robot`` (b3, b4... one per arm joint)."""
    arm_b = [f"b{3 + k}" for k in range(robot.n_arm)]
    names = list(KNOBS)
    at = names.index("b2") + 1
    return names[:at] + arm_b + names[at:]


def expand_params(robot, spec: list[str] | None) -> list[str]:
    """``--params`` (names and group names, comma-separated or repeated) as parameter names."""
    items = [p.strip() for s in (spec or DEFAULT_PARAMS) for p in str(s).split(",") if p.strip()]
    arm_b = tuple(f"b{3 + k}" for k in range(robot.n_arm))
    out = []
    for it in items:
        group = GROUPS.get(it)
        if group is not None:
            out += list(group) + (list(arm_b) if it == "friction" else [])
        elif it == "arm_friction":
            out += list(arm_b)
        else:
            out.append(it)
    return list(dict.fromkeys(out))


def excited_by(name: str) -> str:
    """Which input excites the parameter ``name`` (the arm joints' friction: arm motion)."""
    if name in KNOBS:
        return KNOBS[name].excited_by
    return "arm motion" if name.startswith("b") else "?"


def unit(name: str) -> str:
    """The unit of the parameter ``name`` (the arm joints' friction: N m s/rad)."""
    return KNOBS[name].unit if name in KNOBS else "N m s/rad"
