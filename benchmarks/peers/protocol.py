"""What both sides of the peer benchmark share (standard library only: the peers' side imports it
as a top-level module, next to it, from the peers' environment): the message framing and the
peer solvers' names."""

from __future__ import annotations

import pickle
import struct

#: The peer solvers' algorithms: name -> (solver, constrained model, iteration limit). "fddp" and
#: "boxfddp": Crocoddyl's; "csqp": mim-solvers' (input bounds and joint limits as constraints).
ALGORITHMS = {
    "fddp-1it": ("fddp", False, 1),
    "fddp": ("fddp", False, 50),
    "boxfddp-1it": ("boxfddp", False, 1),
    "boxfddp": ("boxfddp", False, 50),
    "csqp-1it": ("csqp", True, 1),
    "csqp": ("csqp", True, 50),
}
#: The peer solvers: each algorithm on Crocoddyl's own integrator (one RK4 step of dt per interval,
#: the running cost integrated by it; C++ but for the actuation and the tracking residual), or,
#: prefixed "exact-", on a Python action model of exactly our OCP (our RK4 substeps, the cost at
#: the interval's first state).
SOLVERS = {**{name: ("crocoddyl", name) for name in ALGORITHMS}, **{f"exact-{n}": ("exact", n) for n in ALGORITHMS}}


def read_message(stream):
    """One pickled message (8-byte little-endian length, then the pickle), or None at EOF."""
    head = stream.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(stream.read(n))


def write_message(stream, obj) -> None:
    """Write ``obj`` as one message (see :func:`read_message`)."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)))
    stream.write(data)
    stream.flush()
