"""Your own controller beside the shipped ones: a PD controller with feedforward, its frozen
parameters, its factory, and a comparison with the PID and the R-NMPC on a shipped scenario.

From the command line the same controller, kept in a module of yours (``my_pkg/pd.py``), is
``ssmm-pin compare circle-disturbance --controller pid --controller my_pkg.pd:pd``; a package
that registers it under the entry point group ``ssmm_pin.controllers`` makes it ``--controller pd``.

    python examples/own_controller.py --duration 5 --out runs/own
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ssmm_pin import Command, Controller, compare, load_robot, load_scenario
from ssmm_pin.control import tracking_errors
from ssmm_pin.control.registry import controller_entry


@dataclass(frozen=True)
class PdParams:
    """Gains: heading [N m/rad, N m s/rad], along-track [N/m, N s/m], arm [N m/rad, N m s/rad]."""

    heading: tuple[float, float] = (30.0, 8.0)
    along: tuple[float, float] = (40.0, 30.0)
    arm: tuple[float, float] = (8.0, 1.5)


class PdController(Controller):
    """PD loops on the heading, the along-track error and the arm joints, plus the friction and
    gravity the reference needs."""

    def __init__(self, robot, period: float, params: PdParams):
        super().__init__(robot)
        self.period, self.params = period, params

    def reset(self) -> None:
        self.restart_clock()

    def step(self, t, measurement, reference) -> Command:
        with self.stepping(t, measurement):  # one BLAS thread; a warning when t skips a period
            p, r = self.params, self.robot
            ref = reference.sample([t])
            e = tracking_errors(r, measurement.q, measurement.v, ref)
            err = np.concatenate([[e.yaw + 0.6 * e.cross, e.along], e.arm])
            rate = np.concatenate([[e.w, e.v], e.arm_v])
            kp = np.array([p.heading[0], p.along[0]] + [p.arm[0]] * r.n_arm)
            kd = np.array([p.heading[1], p.along[1]] + [p.arm[1]] * r.n_arm)
            ff = np.zeros(r.nu)
            ff[2:] = r.gravity(r.with_arm(measurement.q, ref.arm[0]))[r.arm_idx_v]
            u = self.saturate(ff + kp * err + kd * rate)
            return Command(u_n=u, u_c=np.zeros_like(u), u=u)


def pd(robot, period: float, params: PdParams) -> PdController:
    """The factory: ``pd(robot, period, params)``; ``params`` from the scenario's ``[pd]`` table."""
    return PdController(robot, period, params)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="length of each run [s]")
    parser.add_argument("--out", default="runs/own", help="the comparison's folder")
    args = parser.parse_args(argv)

    controller_entry(pd, name="pd")  # known by its name from here on, its table [pd] too
    scenario = load_scenario("circle-disturbance", ["pd.along=[60.0, 30.0]"]).with_duration(args.duration)
    results = compare(scenario, load_robot(), Path(args.out), controllers=["pid", "rnmpc", "pd"], progress=False)
    for name, res in results.items():
        print(f"{name:6s} C_zeta_b = {res.metrics['C_zeta_b']:.4g}  C_u_b = {res.metrics['C_u_b']:.4g}")
    print(f"report: {Path(args.out) / 'report.md'}")
    return results


if __name__ == "__main__":
    main()
