"""An excitation run for identification (``ssmm-pin identify --excite``).

:class:`ExcitationController` drives the robot through a stated input sequence, the same on any
world, for :mod:`ssmm_pin.identification` to fit from. The base is held near a regime like
the tests' (speeds up to 1 m/s both ways, turns up to 0.5 rad/s) by a proportional loop on its
forward speed and yaw rate (with an integral, which pushes through the ground's friction), whose references are steps and chirps; the arm by a PD with gravity
compensation around joint chirps. On every input a pseudo-random binary dither is added, and the
whole input is clipped to ``limit`` of the input bounds:

- forward speed reference: steps through :data:`SPEED_STEPS` [m/s], ``step_time`` each, plus a
  chirp of 0.15 m/s from 0.05 to 1 Hz; ``F_b = k_v (v_ref - v) + k_i int (v_ref - v) + 5 N x PRBS``;
- yaw-rate reference: steps through :data:`TURN_STEPS` [rad/s], plus a chirp of 0.1 rad/s from 0.05 to
  1 Hz; ``tau_b = k_w (w_ref - w) + k_i int (w_ref - w) + 10 N m x PRBS``;
- each arm joint: a chirp from 0.05 to 0.5 Hz over 40 % of its range (at most 0.8 rad) around
  its mid-range, phases staggered by joint; ``tau = G(q) + k_p (q_ref - q) - k_d qdot + 1 N m x
  PRBS``;
- PRBS: +-1, held for 0.25 s, from the seed (another seed gives the held-out run).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssmm_pin.control.base import Command, Controller

#: Forward-speed reference steps [m/s] (one every ``step_time``, cycled).
SPEED_STEPS = (0.6, 0.2, -0.3, 0.9, 0.0, -0.6, 0.4, 1.0, -0.1)
#: Yaw-rate reference steps [rad/s] (cycled).
TURN_STEPS = (0.3, -0.2, 0.5, 0.0, -0.5, 0.1, 0.4, -0.35)


@dataclass(frozen=True)
class ExcitationParams:
    """The excitation sequence (module docstring): ``duration`` [s] of the chirps' sweep,
    ``step_time`` [s] per reference step, ``seed`` of the dither, ``limit`` (fraction of the
    input bounds), loop gains ``k_v`` [N/(m/s)], ``k_w`` [N m/(rad/s)], ``k_i`` (the integral
    of both base loops [N/m, N m/rad]: it pushes through the ground's friction), ``k_p``
    [N m/rad], ``k_d`` [N m s/rad] (low enough for the 50 ms period)."""

    duration: float = 60.0
    step_time: float = 4.0
    seed: int = 0
    limit: float = 0.8
    k_v: float = 60.0
    k_w: float = 10.0
    k_i: float = 40.0
    k_p: float = 10.0
    k_d: float = 1.5


def chirp(t: float, f0: float, f1: float, duration: float, phase: float = 0.0) -> float:
    """A linear chirp from ``f0`` to ``f1`` [Hz] over ``duration`` [s] (repeated after)."""
    tt = t % duration
    return float(np.sin(2 * np.pi * (f0 * tt + 0.5 * (f1 - f0) / duration * tt * tt) + phase))


class ExcitationController(Controller):
    """Plays the excitation sequence (it ignores the reference)."""

    name = "excitation"

    def __init__(self, robot, params: ExcitationParams = ExcitationParams()):
        super().__init__(robot)
        self.params = params
        rng = np.random.default_rng(params.seed)
        self.prbs = rng.choice([-1.0, 1.0], size=(int(np.ceil(params.duration / 0.25)) + 8, robot.nu))
        lo = robot.model.lowerPositionLimit[list(robot.arm_idx_q)]
        hi = robot.model.upperPositionLimit[list(robot.arm_idx_q)]
        self.arm_mid = 0.5 * (lo + hi)
        self.arm_amp = np.minimum(0.2 * (hi - lo), 0.8)
        self.speeds = np.roll(SPEED_STEPS, params.seed)
        self.turns = np.roll(TURN_STEPS, 2 * params.seed)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self._t: float | None = None

    def elapsed(self, t: float) -> float:
        """The time since the last step [s] (0 at the first)."""
        last, self._t = getattr(self, "_t", None), t
        return 0.0 if last is None or t < last else t - last

    def references(self, t: float) -> tuple[float, float, np.ndarray]:
        """(forward speed [m/s], yaw rate [rad/s], arm joints [rad]) at ``t`` [s]."""
        p = self.params
        k = int(t // p.step_time)
        v = self.speeds[k % len(self.speeds)] + 0.15 * chirp(t, 0.05, 1.0, p.duration)
        w = self.turns[k % len(self.turns)] + 0.1 * chirp(t, 0.05, 1.0, p.duration, 1.0)
        arm = np.array(
            [
                self.arm_mid[j] + self.arm_amp[j] * chirp(t, 0.05, 0.5, p.duration, 2.0 * j + p.seed)
                for j in range(self.robot.n_arm)
            ]
        )
        return float(v), float(w), arm

    def step(self, t, measurement, reference) -> Command:
        r, p = self.robot, self.params
        q, vel = measurement.q, measurement.v
        v_ref, w_ref, arm_ref = self.references(t)
        ix, iy, iw = r.base_idx_v
        yaw = r.base_pose(q)[2]
        forward = np.cos(yaw) * vel[ix] + np.sin(yaw) * vel[iy]
        dither = self.prbs[int(t // 0.25) % self.prbs.shape[0]]
        err = np.array([w_ref - vel[iw], v_ref - forward])
        lim = p.limit * self.u_max[:2] / p.k_i
        self.integral = np.clip(self.integral + err * self.elapsed(t), -lim, lim)
        u = np.zeros(r.nu)
        u[0] = p.k_w * err[0] + p.k_i * self.integral[0] + 10.0 * dither[0]
        u[1] = p.k_v * err[1] + p.k_i * self.integral[1] + 5.0 * dither[1]
        arm_q = r.arm_positions(q)
        gravity = r.gravity(q)[list(r.arm_idx_v)]
        u[2:] = gravity + p.k_p * (arm_ref - arm_q) - p.k_d * vel[list(r.arm_idx_v)] + 1.0 * dither[2:]
        u = np.clip(u, -p.limit * self.u_max, p.limit * self.u_max)
        return Command(u_n=u, u_c=np.zeros_like(u), u=u)


def excite(scenario, robot, out, params: ExcitationParams = ExcitationParams(), progress: bool = True):
    """Run the excitation sequence in ``scenario``'s world (its disturbances and mismatch off,
    ``params.duration`` long) and save the run folder ``out``. Returns the
    :class:`~ssmm_pin.closed_loop.result.Result`."""
    import dataclasses

    from ssmm_pin.closed_loop.runner import run

    scen = dataclasses.replace(
        scenario,
        duration=float(params.duration),
        disturbance=dataclasses.replace(scenario.disturbance, enabled=False),
        mismatch=dataclasses.replace(scenario.mismatch, enabled=False),
    )
    res = run(
        scen, ExcitationController(robot, params), robot, progress=progress, label=f"excitation seed {params.seed}"
    )
    res.metadata["excitation"] = dataclasses.asdict(params)
    res.save(out)
    return res
