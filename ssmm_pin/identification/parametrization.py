"""The map from the identified parameters ``s`` to the prediction model's ``theta``: CasADi
expressions built entry by entry (the ground law, the viscous friction, the base, the arm and a
payload), with each parameter's nominal value, physical bounds and prior."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.errors import IdentificationError
from ssmm_pin.identification.knobs import GROUPS, available_parameters

#: The smoothing speed's bound [m/s]; what keeps the model stable for the NMPC's RK4 step is the
#: fit's stability margin (:data:`~ssmm_pin.identification.fitting.IDENTIFIED_RK4_MARGIN`).
V_EPS_FLOOR = 0.005
#: The ground law's knobs and their entries of ``theta``.
GROUND = ("mu", "rolling_resistance", "v_eps", "lateral_damping")
GN = ("ground.mu", "ground.rolling_resistance", "ground.v_eps", "ground.lateral_damping")
#: A link's dynamic parameters in ``theta`` (``<joint>.<name>``).
LINK_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class _Theta:
    """``theta`` as expressions of ``s``, each entry the nominal until a step sets it."""

    def __init__(self, model: NominalModel, names: list[str]):
        self.th0 = model.theta_value
        self.idx = {n: i for i, n in enumerate(model.names)}
        self.s = ca.SX.sym("s", len(names))
        self.value = {n: self.s[k] for k, n in enumerate(names)}
        self.entries = [ca.SX(float(v)) for v in self.th0]

    def get(self, name: str) -> float:
        """The nominal of an entry; one that is zero in the structure is not in theta."""
        return float(self.th0[self.idx[name]]) if name in self.idx else 0.0

    def put(self, name: str, expr) -> None:
        if name in self.idx:
            self.entries[self.idx[name]] = expr

    def scale(self, name: str, factor) -> None:
        if name in self.idx:
            self.entries[self.idx[name]] = self.entries[self.idx[name]] * factor

    def add(self, name: str, expr) -> None:
        if name in self.idx:
            self.entries[self.idx[name]] = self.entries[self.idx[name]] + expr


@dataclass
class _Ranges:
    """Per parameter: nominal value, lower and upper bound, prior standard deviation (its units)."""

    nominal: dict = field(default_factory=dict)
    lower: dict = field(default_factory=dict)
    upper: dict = field(default_factory=dict)
    prior: dict = field(default_factory=dict)

    def arrays(self, names: list[str]) -> tuple[np.ndarray, ...]:
        return tuple(np.array([float(d[n]) for n in names]) for d in (self.nominal, self.lower, self.upper, self.prior))


def _ground(th: _Theta, rg: _Ranges, model: NominalModel) -> None:
    """The wheel-ground law: friction, rolling resistance, smoothing speed, lateral grip."""
    ground = dict(zip(GROUND, th.th0[[th.idx[g] for g in GN]]))
    for k, g in zip(GROUND, GN):
        rg.nominal[k] = float(ground[k])
        th.put(g, th.value.get(k, rg.nominal[k]))
    # A sharper law fits a Coulomb world's data better, but makes the prediction stiff: how sharp
    # it may be depends on the friction and the inertias fitted with it, so the fit keeps the
    # model's RK4 stability margin instead of a fixed floor (fitting.stable).
    rg.lower.update(mu=0.05, rolling_resistance=0.0, v_eps=V_EPS_FLOOR, lateral_damping=0.0)
    rg.upper.update(mu=3.0, rolling_resistance=0.3, v_eps=2.0, lateral_damping=5000.0)
    rg.prior.update(
        mu=0.5 * rg.nominal["mu"],
        rolling_resistance=0.02,
        v_eps=0.5 * rg.nominal["v_eps"],
        lateral_damping=0.5 * rg.nominal["lateral_damping"],
    )


def damping_dofs(robot) -> dict[str, list[int]]:
    """The velocity indices of each viscous friction: b1 the yaw, b2 x and y, b3.. the arm joints."""
    ix, iy, iw = robot.base_idx_v
    out = {"b1": [iw], "b2": [ix, iy]}
    for k, iv in enumerate(robot.arm_idx_v):
        out[f"b{3 + k}"] = [int(iv)]
    return out


def _damping(th: _Theta, rg: _Ranges, robot) -> None:
    """The viscous friction: b1 on the yaw, b2 on x and y, b3.. on the arm joints."""
    for b, dofs in damping_dofs(robot).items():
        entries = [f"damping[{i}]" for i in dofs if f"damping[{i}]" in th.idx]
        rg.nominal[b] = float(th.get(entries[0])) if entries else 0.0
        rg.lower[b], rg.upper[b], rg.prior[b] = 0.0, max(10.0 * rg.nominal[b], 1.0), max(0.5 * rg.nominal[b], 0.05)
        for e in entries:
            th.put(e, th.value.get(b, rg.nominal[b]))


def _base(th: _Theta, rg: _Ranges, base: str = "base_yaw") -> None:
    """The base: mass with its centre of mass kept (unless fitted), yaw inertia."""
    m_b = th.get(f"{base}.m")
    c_b = np.array([th.get(f"{base}.mc{a}") for a in "xyz"]) / m_b
    rg.nominal.update(base_mass=m_b, base_inertia=th.get(f"{base}.Izz"), base_com_x=c_b[0], base_com_y=c_b[1])
    inertia = rg.nominal["base_inertia"]
    rg.lower.update(base_mass=0.2 * m_b, base_inertia=0.05 * inertia, base_com_x=-0.5, base_com_y=-0.5)
    rg.upper.update(base_mass=5.0 * m_b, base_inertia=20.0 * inertia, base_com_x=0.5, base_com_y=0.5)
    rg.prior.update(base_mass=0.3 * m_b, base_inertia=0.5 * inertia, base_com_x=0.05, base_com_y=0.05)
    mb = th.value.get("base_mass", m_b)
    cb = [th.value.get("base_com_x", c_b[0]), th.value.get("base_com_y", c_b[1]), c_b[2]]
    for a, c in zip("xyz", cb):
        th.put(f"{base}.mc{a}", mb * c)
    th.put(f"{base}.m", mb)
    th.put(f"{base}.Izz", th.value.get("base_inertia", inertia))


def _arm(th: _Theta, rg: _Ranges, links: list[str]) -> float:
    """The arm: every link scaled by one factor (centres of mass kept). Returns its mass [kg]."""
    arm_m = float(sum(th.get(f"{j}.m") for j in links if f"{j}.m" in th.idx))
    rg.nominal["arm_mass"] = arm_m
    rg.lower["arm_mass"], rg.upper["arm_mass"], rg.prior["arm_mass"] = 0.2 * arm_m, 5.0 * arm_m, 0.3 * arm_m
    scale = th.value.get("arm_mass", arm_m) / arm_m if arm_m > 0 else 1.0
    for j in links:
        for d in LINK_PARAMETERS:
            th.scale(f"{j}.{d}", scale)
    return arm_m


def _payload(th: _Theta, rg: _Ranges, last: str, arm_m: float) -> None:
    """A point payload at the last link's centre of mass (or where fitted)."""
    m_l = th.get(f"{last}.m")
    c_l = np.array([th.get(f"{last}.mc{a}") for a in "xyz"]) / m_l
    rg.nominal.update(payload_mass=0.0, payload_com_x=c_l[0], payload_com_y=c_l[1], payload_com_z=c_l[2])
    rg.lower.update(payload_mass=0.0, payload_com_x=-1.0, payload_com_y=-1.0, payload_com_z=-1.0)
    rg.upper.update(payload_mass=5.0 * max(arm_m, 1.0), payload_com_x=1.0, payload_com_y=1.0, payload_com_z=1.0)
    rg.prior.update(payload_mass=max(0.5 * arm_m, 0.5), payload_com_x=0.1, payload_com_y=0.1, payload_com_z=0.1)
    pm = th.value.get("payload_mass", 0.0)
    pc = [th.value.get(f"payload_com_{a}", c) for a, c in zip("xyz", c_l)]
    # A point mass pm at pc: m += pm, mc += pm pc, I += pm (|pc|^2 1 - pc pc^T) (about the origin).
    r2 = pc[0] * pc[0] + pc[1] * pc[1] + pc[2] * pc[2]
    add = {
        "m": pm,
        "mcx": pm * pc[0],
        "mcy": pm * pc[1],
        "mcz": pm * pc[2],
        "Ixx": pm * (r2 - pc[0] * pc[0]),
        "Iyy": pm * (r2 - pc[1] * pc[1]),
        "Izz": pm * (r2 - pc[2] * pc[2]),
        "Ixy": -pm * pc[0] * pc[1],
        "Ixz": -pm * pc[0] * pc[2],
        "Iyz": -pm * pc[1] * pc[2],
    }
    for d, e in add.items():
        th.add(f"{last}.{d}", e)


class ModelParametrization:
    """The map from the identified parameters to the prediction model's ``theta``.

    Args:
        model: the :class:`~ssmm_pin.dynamics.prediction.NominalModel` (its ``theta_value`` is
            the nominal).
        names: parameter names of :data:`~ssmm_pin.identification.knobs.KNOBS` (and
            ``b3``, ``b4``... per arm joint).

    Attributes:
        names, nominal, lower, upper, prior: per parameter, its name, nominal value, bounds and
            prior standard deviation (its units).
        theta: ``(s) -> theta`` (CasADi).

    Raises:
        IdentificationError: an unknown name, or one that moves no entry of this robot's model.
    """

    def __init__(self, model: NominalModel, names: list[str]):
        self.model = model
        robot = model.robot
        self.available = available_parameters(robot)
        unknown = [n for n in names if n not in self.available]
        if unknown:
            raise IdentificationError(
                f"--params: unknown parameter(s) {unknown} (valid: {', '.join(self.available)}; groups: "
                f"{', '.join(GROUPS)})"
            )
        self.names = list(dict.fromkeys(names))
        th = _Theta(model, self.names)
        rg = _Ranges()
        _ground(th, rg, model)
        _damping(th, rg, robot)
        _base(th, rg)
        links = [robot.model.names[robot.joint(n).id] for n in robot.arm_joint_names]
        arm_m = _arm(th, rg, links)
        _payload(th, rg, links[-1], arm_m)
        self.nominal, self.lower, self.upper, self.prior = rg.arrays(self.names)
        expr = ca.vertcat(*th.entries)
        self._check_each_moves_theta(expr, th.s)
        self.theta = ca.Function("identified_theta", [th.s], [expr], ["s"], ["theta"])
        self._touched = [i for i in range(expr.numel()) if ca.depends_on(expr[i], th.s)]  # what a model file records

    def _check_each_moves_theta(self, expr, s) -> None:
        inert = [n for k, n in enumerate(self.names) if not ca.depends_on(expr, s[k])]
        if inert:
            raise IdentificationError(
                f"--params: {inert} move no entry of this robot's prediction model (the entries they would "
                "set are zero in its structure, e.g. a centre of mass on an axis of symmetry); leave them out"
            )

    def values(self, s: np.ndarray) -> dict[str, float]:
        """The ``theta`` entries these parameters set (name -> value): a model file's ``[values]``."""
        th = np.asarray(self.theta(s)).ravel()
        return {self.model.names[i]: float(th[i]) for i in self._touched}
