"""The time limit of one NMPC step (``NmpcParams.time_limit``), as the solvers check it.

A deadline is a :func:`time.perf_counter` instant [s] (``inf``: none). The solvers look at it
between their phases, never inside a compiled call: before ProxQP's fallback, before each
passivity correction and before each further SQP iteration. A step that reaches it returns the
best plan it has (the last QP step's) or, before its first QP is solved, the shifted previous plan
(:attr:`~ssmm_pin.control.nmpc.results.Solution.time_limited`).
"""

from __future__ import annotations

import time

#: No deadline.
NONE = float("inf")
#: :attr:`~ssmm_pin.control.nmpc.qp.QpResult.status` of a QP left unsolved at its deadline.
TIME_LIMIT = "TIME_LIMIT"


def deadline_after(limit: float) -> float:
    """The deadline ``limit`` [s] from now (``inf``: none).

    Returns:
        The deadline on ``time.perf_counter``'s clock [s], or ``inf``.
    """
    return time.perf_counter() + limit if limit < NONE else NONE


def passed(deadline: float) -> bool:
    """The deadline has passed (never for ``inf``).

    Returns:
        True once ``time.perf_counter()`` has reached ``deadline``.
    """
    return deadline < NONE and time.perf_counter() >= deadline
