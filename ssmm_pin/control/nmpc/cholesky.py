"""LAPACK's Cholesky factorization and solve, called directly.

scipy.linalg's checking wrappers cost as much as the factorization of a condensed Hessian of a
few hundred inputs, so the RTI calls LAPACK's ``potrf``/``potrs`` itself.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import get_lapack_funcs

_POTRF, _POTRS = get_lapack_funcs(("potrf", "potrs"), dtype=np.float64)

#: ``(upper Cholesky factor, lower=False)``, the layout of ``scipy.linalg.cho_factor``.
Factor = tuple[np.ndarray, bool]


def cho_factor(H: np.ndarray) -> Factor | None:
    """The upper Cholesky factor of the symmetric ``H`` as ``(factor, lower=False)`` (the layout of
    ``scipy.linalg.cho_factor``), or ``None`` if ``H`` is not numerically positive definite."""
    c, info = _POTRF(H, lower=False, clean=False)
    return (c, False) if info == 0 else None


def cho_solve(factor: Factor, b: np.ndarray, overwrite: bool = False) -> np.ndarray:
    """``H^-1 b`` from ``cho_factor(H)`` (or ``scipy.linalg.cho_factor``'s); with ``overwrite``, in
    ``b``'s own memory when it is in LAPACK's (column-major) layout."""
    x, info = _POTRS(factor[0], b, lower=factor[1], overwrite_b=overwrite)
    if info != 0:
        raise np.linalg.LinAlgError(f"potrs: argument {-info} is invalid")
    return x
