"""Records ``nmpc_golden.npz``: what the default NMPC does. First recorded by the single-module
``ssmm_pin/control/nmpc.py`` to check its split into a package (commit ddb2bc7), re-recorded when
the passivity corrections were meant to change (commit 2c1ce20), again when the real-time
iteration was given its step-size criterion (``rti_step_tol``; with ``rti_step_tol=inf`` the
previous recording is reproduced to 1e-12), and when the QP came to be solved exactly on its
predicted active set instead of by ProxQP to 1e-6 (the recorded step reproduced to 1e-7, the
3 s closed loop moved by 1.8e-4 N m).

    python tests/data/record_nmpc_golden.py

Contents: ``u`` (the commands of a 3 s ``circle-disturbance`` closed loop, (60, nu)), and one
recorded RTI step at a disturbed state where a passivity correction is active: its warm start
``w0``, parameters ``p`` and the plan ``w`` a freshly built controller's step makes of them (a
fresh ProxQP: the closed loop's one carries its state from step to step). ``tests/test_nmpc_qp.py`` checks that the
current code reproduces both. Re-recording it with the current code makes the test vacuous: do it
only when the controller is meant to change, and say so in the commit.
"""

from pathlib import Path

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.runner import build_plant, initial_configuration
from ssmm_pin.control import NmpcController
from ssmm_pin.scenarios import load_scenario


def main() -> None:
    robot = load_robot()
    scen = load_scenario("circle-disturbance").with_duration(3.0)
    ref = scen.build_reference(robot)
    plant = build_plant(scen, robot)
    ctrl = NmpcController(robot)
    meas = plant.reset(initial_configuration(scen, robot, ref))
    us, step = [], None
    for _ in range(60):
        x0 = ctrl.model.state(meas.q, meas.v)
        pvec, rows = ctrl.ocp.parameters(meas.t, x0, ref)
        w0 = ctrl.warm_start(x0, rows)
        cmd = ctrl.step(meas.t, meas, ref)
        if step is None and cmd.stats.socs > 0:
            step = {"w0": w0, "p": pvec, "w": NmpcController(robot).rti.solve(w0, pvec).w}
        us.append(cmd.u)
        meas = plant.advance(cmd.u)
    if step is None:
        raise SystemExit("no step with a passivity correction in the recorded run")
    out = Path(__file__).with_name("nmpc_golden.npz")
    np.savez_compressed(out, u=np.array(us), **step)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
