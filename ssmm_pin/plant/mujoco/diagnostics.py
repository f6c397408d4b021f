"""MuJoCo's warnings: the counts a run records, and its messages kept out of the current folder."""

from __future__ import annotations

import collections
import functools
import logging
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import mujoco

#: MuJoCo's warnings (``mjtWarning``) read after each control period, by name in the run's
#: ``world_warnings``. The first three are those after which MuJoCo resets the simulation to the
#: model's initial state and carries on (:data:`RESET_WARNINGS`): here that is a failed run.
WARNINGS = {
    "mjWARN_BADQACC": "bad (NaN, inf or huge) accelerations: MuJoCo reset the simulation",
    "mjWARN_BADQPOS": "bad positions: MuJoCo reset the simulation",
    "mjWARN_BADQVEL": "bad velocities: MuJoCo reset the simulation",
    "mjWARN_CONTACTFULL": "the contact buffer overflowed (contacts were dropped)",
    "mjWARN_CNSTRFULL": "the constraint buffer overflowed (constraints were dropped)",
    "mjWARN_INERTIA": "a body's inertia is not physical",
    "mjWARN_BADCTRL": "bad (NaN or inf) controls: MuJoCo set them to 0",
}
RESET_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")

#: MuJoCo's warning messages of this process (newest last; MuJoCo's default handler would print
#: them and append them to ``MUJOCO_LOG.TXT`` in the current folder).
MESSAGES: collections.deque[str] = collections.deque(maxlen=100)


@functools.cache
def capture_mujoco_warnings() -> None:
    """Route MuJoCo's warning messages to :data:`MESSAGES` and the ``ssmm_pin.mujoco`` logger,
    instead of stdout and a ``MUJOCO_LOG.TXT`` in the current folder (once per process; the
    counts a run records come from ``MjData.warning``)."""
    import mujoco

    log = logging.getLogger("ssmm_pin.mujoco")

    def handler(message: str) -> None:
        MESSAGES.append(str(message))
        log.warning("MuJoCo: %s", message)

    mujoco.set_mju_user_warning(handler)


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """How many times each of :data:`WARNINGS` was raised in ``data`` (an ``MjData``) since its
    last reset, the ones raised only."""
    import mujoco

    counts = {name: int(data.warning[int(getattr(mujoco.mjtWarning, name))].number) for name in WARNINGS}
    return {name: n for name, n in counts.items() if n}
