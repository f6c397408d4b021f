"""The R-NMPC in a loop of your own: a MuJoCo model of the robot stepped by this script, the
controller called once per period with a measurement built from the script's own state estimate.

The controller comes from ``make_controller("rnmpc", robot, world="mujoco")``: the gains tuned for
the MuJoCo world. Its ``step`` runs BLAS on one thread by itself and warns
(``StepTimingWarning``) when it is not called once per period. The MuJoCo model is the project's
(``MujocoPlant`` builds it and settles the robot on its wheels); the loop, the state estimate and
the wheel torques are this script's.

    python examples/embed_rnmpc_mujoco.py --duration 5 --out runs/embed
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np

from ssmm_pin import Measurement, load_robot, load_scenario, make_controller
from ssmm_pin.dynamics.contact import side_tractions
from ssmm_pin.plant import WorldSetup
from ssmm_pin.plant.mujoco import MujocoPlant

PERIOD = 0.05  # the control period [s]: one controller step per period


def estimate(robot, model, data, t: float) -> Measurement:
    """The script's own state estimate from MuJoCo's state: base position and heading (from the
    free joint's quaternion), their world rates, the arm's joints; in the robot's layout."""
    base = model.joint("base")
    qa, va = base.qposadr[0], base.dofadr[0]
    x, y = data.qpos[qa : qa + 2]
    w, _, _, z = data.qpos[qa + 3 : qa + 7]
    yaw = 2.0 * np.arctan2(z, w)  # the base stays level on flat ground
    arm = np.array([data.qpos[model.joint(n).qposadr[0]] for n in robot.arm_joint_names])
    arm_rate = np.array([data.qvel[model.joint(n).dofadr[0]] for n in robot.arm_joint_names])
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, data.qpos[qa + 3 : qa + 7])
    yaw_rate = (rotation.reshape(3, 3) @ data.qvel[va + 3 : va + 6])[2]  # the free joint's rates are local
    v = np.zeros(robot.nv)
    v[robot.base_idx_v] = [data.qvel[va], data.qvel[va + 1], yaw_rate]
    v[robot.arm_idx_v] = arm_rate
    return Measurement(t=t, q=robot.configuration(x, y, yaw, arm=arm), v=v)


def apply(model, data, robot, u: np.ndarray, track: float, radius: float) -> None:
    """The command as actuator torques: the base's (tau_b, F_b) shared by the wheels of each side
    (the skid-steer relation), the arm's torques as they are."""
    left, right = side_tractions(u[0], u[1], track)
    for wheel in ("fl", "fr", "rl", "rr"):
        side = left if wheel[1] == "l" else right
        data.actuator(f"wheel_{wheel}_motor").ctrl = side / 2 * radius
    for name, torque in zip(robot.arm_joint_names, u[2:]):
        data.actuator(f"{name}_motor").ctrl = torque


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="length of the loop [s]")
    parser.add_argument("--out", default="runs/embed", help="folder of the log (log.json)")
    args = parser.parse_args(argv)

    robot = load_robot()
    scenario = load_scenario("circle-disturbance")  # its reference: the circle and the arm square
    reference = scenario.build_reference(robot)
    controller = make_controller("rnmpc", robot, PERIOD, world="mujoco")

    world = MujocoPlant(robot, WorldSetup(duration=args.duration, control_period=PERIOD))  # the model, settled
    r0 = reference.sample([0.0])
    world.reset(robot.configuration(r0.x[0], r0.y[0], r0.yaw[0], arm=r0.arm[0]))
    model, data = world.model, world.data
    substeps = round(PERIOD / model.opt.timestep)

    controller.reset()
    errors, t = [], 0.0
    for _ in range(round(args.duration / PERIOD)):
        meas = estimate(robot, model, data, t)
        cmd = controller.step(t, meas, reference)
        apply(model, data, robot, cmd.u, world.track, world.wheel_radius)
        mujoco.mj_step(model, data, nstep=substeps)
        ref = reference.sample([t])
        x, y, _ = robot.base_pose(meas.q)
        errors.append(float(np.hypot(x - ref.x[0], y - ref.y[0])))
        t += PERIOD
    log = {"steps": len(errors), "max_position_error_m": max(errors), "final_position_error_m": errors[-1]}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "log.json").write_text(json.dumps(log, indent=2))
    print(json.dumps(log))
    return {**log, "controller": controller}


if __name__ == "__main__":
    main()
