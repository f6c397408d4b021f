"""Hand-written C kernels the generated QP data calls (CasADi ``external`` functions).

CasADi generates scalar straight-line C from SX: a dense product of small matrices compiles to
one scalar multiply-add per entry, which no compiler vectorizes. :func:`condensing_columns` is the
condensing's forward sweep (:func:`~ssmm_pin.control.nmpc.linearization.condensed_qp`) as plain
loops over contiguous columns, which ``gcc -O3 -march=native`` turns into SIMD code. Its SX
twin in ``condensed_qp`` stays the reference (and what runs interpreted); the two are tested
equal.
"""

from __future__ import annotations

import casadi as ca

from ssmm_pin.dynamics.codegen import compiled_source

#: The forward sweep of the condensing, for sizes N, NX, NU (#defines prepended), in CasADi's
#: calling convention. Inputs (dense, column-major): A (NX x N NX), B (NX x N NU), K (NU x N NX),
#: D (1 x N NX). For each input i < N - 1 and stage j = i+1..N-1, pair p in that order, with
#: Gam_{i+1,i} = B_i: G_p = A_j Gam_{j,i} (= Gam_{j+1,i}), Y_p = K_j Gam_{j,i}, E_p = D_j Gam_{j,i}.
COLUMNS_C = r"""
typedef double casadi_real;
typedef long long int casadi_int;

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

static const casadi_int NAME_sp_in[4][3] = {{NX, N * NX, 1}, {NX, N * NU, 1}, {NU, N * NX, 1}, {1, N * NX, 1}};
static const casadi_int NAME_sp_out[3][3] = {{NX, PAIRS * NU, 1}, {NU, PAIRS * NU, 1}, {1, PAIRS * NU, 1}};
casadi_int NAME_n_in(void) { return 4; }
casadi_int NAME_n_out(void) { return 3; }
const casadi_int* NAME_sparsity_in(casadi_int i) { return NAME_sp_in[i]; }
const casadi_int* NAME_sparsity_out(casadi_int i) { return NAME_sp_out[i]; }
"""


def condensing_columns(N: int, nx: int, nu: int) -> tuple[ca.Function, str]:
    """``nmpc_cond_columns_<N>_<nx>_<nu>(A, B, K, D) -> G, Y, E``: the condensing's forward sweep
    (:data:`COLUMNS_C`) as a CasADi external (from its own small library, compiled once and
    cached) and its C source, to be compiled with the generated code that calls it.

    Raises:
        CompilationError: no C compiler works.
    """
    if N < 2:
        raise ValueError(f"condensing_columns: needs a horizon of at least 2 stages, got N={N}")
    name = f"nmpc_cond_columns_{N}_{nx}_{nu}"
    pairs = N * (N - 1) // 2
    defines = f"#define N {N}\n#define NX {nx}\n#define NU {nu}\n#define PAIRS {pairs}\n"
    source = defines + COLUMNS_C.replace("NAME", name)
    lib = compiled_source(source, name)
    return ca.external(name, str(lib)), source
