"""Hand-written C kernels the generated QP data calls (CasADi ``external`` functions).

CasADi generates scalar straight-line C from SX: a dense product of small matrices compiles to
one scalar multiply-add per entry, which no compiler vectorizes. :func:`condensing_columns` and
:func:`condensing_backward` are the condensing's two sweeps
(:func:`~ssmm_pin.control.nmpc.condensing.condensed_qp`) as plain loops over contiguous columns
(the matrix products written as column updates), which ``gcc -O3 -march=native`` turns into SIMD
code. Their SX twins in ``condensed_qp`` stay the reference (and what runs
interpreted); the two are tested equal.
"""

from __future__ import annotations

import casadi as ca

from ssmm_pin.dynamics.codegen import compiled_source
from ssmm_pin.errors import ControllerError

#: The forward sweep of the condensing, for sizes N, NX, NU (#defines prepended), in CasADi's
#: calling convention. Inputs (dense, column-major): A (NX x N NX), B (NX x N NU), K (NU x N NX),
#: D (1 x N NX). For each input i < N - 1 and stage j = i+1..N-1, pair p in that order, with
#: Gam_{i+1,i} = B_i: G_p = A_j Gam_{j,i} (= Gam_{j+1,i}), Y_p = K_j Gam_{j,i}, E_p = D_j Gam_{j,i}.
COLUMNS_C = r"""
int NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {
  const casadi_real *A = arg[0], *B = arg[1], *K = arg[2], *D = arg[3];
  casadi_real *G = res[0], *Y = res[1], *E = res[2];
  (void)iw; (void)w; (void)mem;
  for (int i = 0; i < N - 1; ++i) {
    const casadi_real *gam = B + i * NX * NU;
    for (int j = i + 1; j < N; ++j) {
      const casadi_real *a = A + j * NX * NX, *k = K + j * NU * NX, *d = D + j * NX;
      casadi_real g[NU][NX] = {{0}}, y[NU][NU] = {{0}};
      for (int l = 0; l < NX; ++l) {
        const casadi_real *al = a + l * NX, *kl = k + l * NU;
        for (int c = 0; c < NU; ++c) {
          const casadi_real s = gam[c * NX + l];
          for (int r = 0; r < NX; ++r) g[c][r] += al[r] * s;
          for (int r = 0; r < NU; ++r) y[c][r] += kl[r] * s;
        }
      }
      for (int c = 0; c < NU; ++c) {
        casadi_real e = 0;
        for (int l = 0; l < NX; ++l) e += d[l] * gam[c * NX + l];
        E[c] = e;
        for (int r = 0; r < NX; ++r) G[c * NX + r] = g[c][r];
        for (int r = 0; r < NU; ++r) Y[c * NU + r] = y[c][r];
      }
      gam = G;
      G += NX * NU;
      Y += NU * NU;
      E += NU;
    }
  }
  return 0;
}
"""


#: The backward sweep of the condensing, for sizes N, NX, NU (NZ = NX + NU), in CasADi's calling
#: convention. Inputs (dense, column-major): P_N (NX x NX, symmetric), lam_N (NX), A (NX x N NX),
#: B (NX x N NU), H (NZ x N NZ: the stage Hessians [[Q, S^T], [S, R]]), g (NZ x N: [q; r]),
#: c (NX x N). From k = N-1 down to 0: K_k = S_k + B_k^T P_{k+1} A_k, Rbar_k = R_k + B_k^T
#: P_{k+1} B_k, gbar_k = r_k + S_k c_k + B_k^T lam_{k+1}; P_k = Q_k + A_k^T P_{k+1} A_k,
#: lam_k = q_k + Q_k c_k + A_k^T lam_{k+1}. Outputs K (NU x N NX), Rbar (NU x N NU), gbar (NU x N).
BACKWARD_C = r"""
/* out (m) += M x, M (m x n, column-major): one column update per entry of x, which vectorizes. */
static inline void add_product(casadi_real *out, const casadi_real *M, int m, int n, const casadi_real *x) {
  for (int l = 0; l < n; ++l) {
    const casadi_real s = x[l];
    for (int r = 0; r < m; ++r) out[r] += M[l * m + r] * s;
  }
}

static inline void copy(casadi_real *dst, const casadi_real *src, int n) {
  for (int i = 0; i < n; ++i) dst[i] = src[i];
}

int NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {
  const casadi_real *PN = arg[0], *lamN = arg[1], *A = arg[2], *B = arg[3], *Hs = arg[4], *gs = arg[5], *cs = arg[6];
  casadi_real *Ks = res[0], *Rs = res[1], *gb = res[2];
  casadi_real P[NX * NX], lam[NX], PA[NX * NX], T[NX * NX], aT[NX * NX], bT[NU * NX], BP[NU * NX], Q[NX * NX];
  casadi_real SR[NU * NZ];
  (void)iw; (void)w; (void)mem;
  copy(P, PN, NX * NX);
  copy(lam, lamN, NX);
  for (int k = N - 1; k >= 0; --k) {
    const casadi_real *a = A + k * NX * NX, *b = B + k * NX * NU, *h = Hs + k * NZ * NZ, *g = gs + k * NZ;
    const casadi_real *c = cs + k * NX;
    casadi_real *K = Ks + k * NU * NX, *R = Rs + k * NU * NU, *gbar = gb + k * NU;
    for (int l = 0; l < NX; ++l)
      for (int r = 0; r < NX; ++r) aT[l * NX + r] = a[r * NX + l];
    for (int l = 0; l < NX; ++l)
      for (int r = 0; r < NU; ++r) bT[l * NU + r] = b[r * NX + l];
    /* Q = h[:NX, :NX] and [S R] = h[NX:, :], column-major (NX x NX and NU x NZ) */
    for (int j = 0; j < NX; ++j) copy(Q + j * NX, h + j * NZ, NX);
    for (int j = 0; j < NZ; ++j) copy(SR + j * NU, h + j * NZ + NX, NU);
    /* PA = P a; T = PA^T = a^T P; BP = b^T P */
    for (int i = 0; i < NX * NX; ++i) PA[i] = 0;
    for (int i = 0; i < NU * NX; ++i) BP[i] = 0;
    for (int j = 0; j < NX; ++j) {
      add_product(PA + j * NX, P, NX, NX, a + j * NX);
      add_product(BP + j * NU, bT, NU, NX, P + j * NX);
    }
    for (int j = 0; j < NX; ++j)
      for (int r = 0; r < NX; ++r) T[r * NX + j] = PA[j * NX + r];
    /* [K Rbar] = [S R] + BP [a b], column j of both */
    for (int j = 0; j < NZ; ++j) {
      casadi_real *out = j < NX ? K + j * NU : R + (j - NX) * NU;
      copy(out, SR + j * NU, NU);
      add_product(out, BP, NU, NX, j < NX ? a + j * NX : b + (j - NX) * NX);
    }
    /* gbar = r + S c + b^T lam */
    copy(gbar, g + NX, NU);
    add_product(gbar, SR, NU, NX, c);
    add_product(gbar, bT, NU, NX, lam);
    /* lam = q + Q c + a^T lam (into PA's first column, free by now); P = Q + a^T P a = Q + T a */
    copy(PA, g, NX);
    add_product(PA, Q, NX, NX, c);
    add_product(PA, aT, NX, NX, lam);
    copy(lam, PA, NX);
    for (int j = 0; j < NX; ++j) {
      copy(P + j * NX, Q + j * NX, NX);
      add_product(P + j * NX, T, NX, NX, a + j * NX);
    }
  }
  return 0;
}
"""


def external_kernel(name: str, body: str, sizes: dict, inputs: list, outputs: list) -> tuple[ca.Function, str]:
    """A C kernel ``body`` (function ``NAME``, sizes as macros) as a CasADi external: its source
    with the typedefs, ``#define`` s of ``sizes`` and the dense sparsities of ``inputs`` and
    ``outputs`` ((rows, cols) each), compiled once into its own small library (cached).

    Raises:
        CompilationError: no C compiler works.
    """
    shape = lambda dims: "{" + ", ".join(f"{{{r}, {c}, 1}}" for r, c in dims) + "}"  # noqa: E731
    source = "\n".join(
        [
            "typedef double casadi_real;",
            "typedef long long int casadi_int;",
            *(f"#define {k} {v}" for k, v in sizes.items()),
            body.replace("NAME", name),
            f"static const casadi_int NAME_sp_in[{len(inputs)}][3] = {shape(inputs)};",
            f"static const casadi_int NAME_sp_out[{len(outputs)}][3] = {shape(outputs)};",
            f"casadi_int NAME_n_in(void) {{ return {len(inputs)}; }}",
            f"casadi_int NAME_n_out(void) {{ return {len(outputs)}; }}",
            "const casadi_int* NAME_sparsity_in(casadi_int i) { return NAME_sp_in[i]; }",
            "const casadi_int* NAME_sparsity_out(casadi_int i) { return NAME_sp_out[i]; }",
            "",
        ]
    ).replace("NAME_", f"{name}_")
    return ca.external(name, str(compiled_source(source, name))), source


def condensing_columns(N: int, nx: int, nu: int) -> tuple[ca.Function, str]:
    """``nmpc_cond_columns_<N>_<nx>_<nu>(A, B, K, D) -> G, Y, E``: the condensing's forward sweep
    (:data:`COLUMNS_C`) as a CasADi external and its C source, to be compiled with the generated
    code that calls it (:func:`external_kernel`).

    Raises:
        ControllerError: ``N < 2`` (no pair to sweep).
        CompilationError: no C compiler works.
    """
    if N < 2:
        raise ControllerError(f"condensing_columns: needs a horizon of at least 2 stages, got N={N}")
    pairs = N * (N - 1) // 2
    return external_kernel(
        f"nmpc_cond_columns_{N}_{nx}_{nu}",
        COLUMNS_C,
        {"N": N, "NX": nx, "NU": nu},
        [(nx, N * nx), (nx, N * nu), (nu, N * nx), (1, N * nx)],
        [(nx, pairs * nu), (nu, pairs * nu), (1, pairs * nu)],
    )


def condensing_backward(N: int, nx: int, nu: int) -> tuple[ca.Function, str]:
    """``nmpc_cond_backward_<N>_<nx>_<nu>(P_N, lam_N, A, B, H, g, c) -> K, Rbar, gbar``: the
    condensing's backward sweep (:data:`BACKWARD_C`) as a CasADi external and its C source."""
    nz = nx + nu
    return external_kernel(
        f"nmpc_cond_backward_{N}_{nx}_{nu}",
        BACKWARD_C,
        {"N": N, "NX": nx, "NU": nu, "NZ": nz},
        [(nx, nx), (nx, 1), (nx, N * nx), (nx, N * nu), (nz, N * nz), (nz, N), (nx, N)],
        [(nu, N * nx), (nu, N * nu), (nu, N)],
    )
