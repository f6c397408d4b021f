"""What the NMPC's solvers return (:class:`Solution`) and what its step reports
(:class:`NmpcStats`, in a :class:`Plan`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ssmm_pin.control.base import StepStats


@dataclass(frozen=True)
class Solution:
    """What a solver found.

    Attributes:
        w: the plan (the warm start itself when nothing usable was found).
        found: the solver succeeded (QP solved, NLP converged) and ``w`` is finite.
        status: the solver's own status text.
        iterations: SQP iterations (1 for one RTI step).
        qp_iterations: ProxQP's iterations on the first QP of the last SQP iteration (0 when it
            was solved on its predicted active set, and for the solvers without a condensed QP).
        socs: passivity corrections, over the SQP iterations.
        settled: the last iteration's passivity corrections settled (``True`` without any).
        error_slack: the soft error row's slack in the last step [J] (0 when the row is hard).
        step: the last step's size, scaled by ``Ocp.w_scale`` ("sqp" only, else ``None``).
        time_limited: the solve stopped at its deadline (:mod:`~ssmm_pin.control.nmpc.deadline`):
            ``w`` is the best plan so far, or the warm start (the shifted previous plan) when
            ``found`` is false.
    """

    w: np.ndarray
    found: bool
    status: str = ""
    iterations: int = 0
    qp_iterations: int = 0
    socs: int = 0
    settled: bool = True
    error_slack: float = 0.0
    step: float | None = None
    time_limited: bool = False


def non_finite(w0: np.ndarray) -> Solution:
    """The :class:`Solution` of a step whose linearization at ``w0`` is not finite, or so large
    that the QP's products would overflow (:data:`~ssmm_pin.control.nmpc.qp.QP_DATA_LIMIT`):
    a failed step, handed to no QP solver."""
    return Solution(w0, False, "non-finite linearization", 0)


def out_of_time(w0: np.ndarray, iterations: int = 0) -> Solution:
    """The :class:`Solution` of a step that reached its deadline before its first QP was solved:
    the warm start ``w0`` (the shifted previous plan)."""
    return Solution(w0, False, "time limit", iterations, time_limited=True)


@dataclass(frozen=True)
class NmpcStats(StepStats):
    """One NMPC step: :class:`~ssmm_pin.control.base.StepStats` (``solve_time``: the whole step,
    parameters, warm start and solve; ``iterations`` and ``status``: the solver's), the
    :class:`Solution`'s counts, and the plan's passivity rows.

    Attributes:
        qp_iterations, socs, settled, error_slack, step: as :class:`Solution`.
        passivity_max: the largest of the applied plan's passivity rows [J] (``None`` without
            passivity).
        passivity_active: the plan's passivity rows within ``ACTIVE_ROW_TOL`` of their bound or
            past it (``None`` without passivity).
    """

    qp_iterations: int = 0
    socs: int = 0
    settled: bool = True
    error_slack: float = 0.0
    step: float | None = None
    passivity_max: float | None = None
    passivity_active: int | None = None

    @classmethod
    def of(
        cls, sol: Solution, solve_time: float, failed: bool, time_limited: bool = False, **passivity: Any
    ) -> NmpcStats:
        """The stats of a step whose solver returned ``sol`` (``time_limited``: it, or the step
        around it, reached the time limit).

        Returns:
            The step's stats.
        """
        return cls(
            solve_time=solve_time,
            failed=failed,
            time_limited=time_limited or sol.time_limited,
            iterations=sol.iterations,
            status=sol.status,
            qp_iterations=sol.qp_iterations,
            socs=sol.socs,
            settled=sol.settled,
            error_slack=sol.error_slack,
            step=sol.step,
            **passivity,
        )


@dataclass(frozen=True)
class Plan:
    """What :meth:`~ssmm_pin.control.nmpc.NmpcController.plan` decided.

    Attributes:
        u: the first input of the plan, within the input bounds (never NaN).
        w: the plan applied from (the solver's, or the warm start after a failure).
        stats: :class:`NmpcStats`.
    """

    u: np.ndarray
    w: np.ndarray
    stats: NmpcStats
