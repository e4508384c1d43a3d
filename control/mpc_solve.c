// The MPC's remaining problem in C: the compiled mirror of control/mpc_solver.py.
//
// One call per control period does what PythonSolver.solve does (control/mpc_solver.py):
// the remaining problem's right-hand side r_n from the estimate, the previous solution's
// tail kept where it still meets the terminal rows, the exact dual Newton solve of
// energy_box_solve (control/planner_fast.py) warm-started from the last multipliers, and
// the soft fallback of soft_box_solve (control/mpc_problem.py), with the same tolerances,
// the same branches and the same iteration limits. The sums run in a fixed order (numpy's
// BLAS and LAPACK order theirs otherwise), so the two agree to round-off, not to the bit:
// tests/test_mpc_solver.py holds them together on random problems and whole serves.
//
// The data (one float64 array, laid out by mpc_solver.py's _pack):
//   consts = [limit, offset, y_t (m), soft (m), gen_rev (m x n_max), cum (m x (n_max + 1)),
//             free ((n_max + 1) x m x ns)]
//   state  = [has_lam, has_lam_soft, soft_mode, lam (m), lam_soft (m)]   (read and written)
// gen_rev's column n_max - 1 - j is the generator g_j = C_T Ad^j Bd (+ D_T for j = 0), so
// G_n is its last n columns in time order; free[n] = C_T Ad^n; cum[:, n] = sum_{j<n} g_j.
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mpc_native.h"

#define FLAT_REL 1e-13  // planner_fast.FLAT_REL: the dual's round-off (energy_box_solve(flat_steps=True))

enum { FEASIBLE = 0, INFEASIBLE = 1, UNKNOWN = 2 };

typedef struct {
  int m, n, stride;   // rows, columns (samples to go), the row stride of g
  const double* g;    // g[i * stride + k]: row i, column k (time order)
  const double* r;    // (m)
  double limit;
} Problem;

static double clip(double z, double lim) { return z < -lim ? -lim : (z > lim ? lim : z); }

// a = L L' in place (lower triangle); non-zero, as LAPACK's dpotrf, where a pivot is not > 0
static int cholesky(double* a, int m) {
  for (int j = 0; j < m; j++) {
    double d = a[j * m + j];
    for (int k = 0; k < j; k++) d -= a[j * m + k] * a[j * m + k];
    if (!(d > 0.0)) return j + 1;
    d = sqrt(d);
    a[j * m + j] = d;
    for (int i = j + 1; i < m; i++) {
      double s = a[i * m + j];
      for (int k = 0; k < j; k++) s -= a[i * m + k] * a[j * m + k];
      a[i * m + j] = s / d;
    }
  }
  return 0;
}

static void cholesky_solve(const double* l, double* b, int m) {
  for (int i = 0; i < m; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++) s -= l[i * m + k] * b[k];
    b[i] = s / l[i * m + i];
  }
  for (int i = m - 1; i >= 0; i--) {
    double s = b[i];
    for (int k = i + 1; k < m; k++) s -= l[k * m + i] * b[k];
    b[i] = s / l[i * m + i];
  }
}

// a x = b by LU with partial pivoting (numpy.linalg.solve: it fails on an exact zero pivot only)
static int lu_solve(double* a, double* b, int m) {
  for (int j = 0; j < m; j++) {
    int p = j;
    for (int i = j + 1; i < m; i++)
      if (fabs(a[i * m + j]) > fabs(a[p * m + j])) p = i;
    if (a[p * m + j] == 0.0) return 1;
    if (p != j) {
      for (int k = 0; k < m; k++) {
        double t = a[j * m + k];
        a[j * m + k] = a[p * m + k];
        a[p * m + k] = t;
      }
      double t = b[j];
      b[j] = b[p];
      b[p] = t;
    }
    for (int i = j + 1; i < m; i++) {
      double f = a[i * m + j] / a[j * m + j];
      for (int k = j; k < m; k++) a[i * m + k] -= f * a[j * m + k];
      b[i] -= f * b[j];
    }
  }
  for (int i = m - 1; i >= 0; i--) {
    double s = b[i];
    for (int k = i + 1; k < m; k++) s -= a[i * m + k] * b[k];
    b[i] = s / a[i * m + i];
  }
  return 0;
}

static double dot(const double* a, const double* b, int n) {
  double s = 0.0;
  for (int k = 0; k < n; k++) s += a[k] * b[k];
  return s;
}

// z = G' lam, zc = clip(z) (= u(lam)); returns sum phi(z_k) = zc' (z - zc / 2)
static double phi_sum(const Problem* p, const double* lam, double* z, double* zc) {
  const int n = p->n;
  for (int k = 0; k < n; k++) z[k] = 0.0;
  for (int i = 0; i < p->m; i++) {
    const double* gi = p->g + (size_t)i * p->stride;
    const double li = lam[i];
    for (int k = 0; k < n; k++) z[k] += li * gi[k];
  }
  double phi = 0.0;
  for (int k = 0; k < n; k++) {
    zc[k] = clip(z[k], p->limit);
    phi += zc[k] * (z[k] - 0.5 * zc[k]);
  }
  return phi;
}

// the energy dual D(lam) = lam' r - sum phi(g_k' lam)
static double dual(const Problem* p, const double* lam, double* z, double* zc) {
  const double phi = phi_sum(p, lam, z, zc);
  return dot(lam, p->r, p->m) - phi;
}

// grad = r - G u
static void residual(const Problem* p, const double* u, double* grad) {
  for (int i = 0; i < p->m; i++) grad[i] = p->r[i] - dot(p->g + (size_t)i * p->stride, u, p->n);
}

// scale_i = |r_i| + limit sum_k |g_ik|: the tolerances' scale of row i
static void scale_of(const Problem* p, double* scale) {
  for (int i = 0; i < p->m; i++) {
    const double* gi = p->g + (size_t)i * p->stride;
    double s = 0.0;
    for (int k = 0; k < p->n; k++) s += fabs(gi[k]);
    scale[i] = fabs(p->r[i]) + p->limit * s;
  }
}

// h = sum over the free columns of g_k g_k' (full, symmetric)
static void free_gram(const Problem* p, const unsigned char* free, double* h) {
  const int m = p->m;
  for (int i = 0; i < m; i++) {
    for (int j = 0; j <= i; j++) {
      const double* gi = p->g + (size_t)i * p->stride;
      const double* gj = p->g + (size_t)j * p->stride;
      double s = 0.0;
      for (int k = 0; k < p->n; k++)
        if (free[k]) s += gi[k] * gj[k];
      h[i * m + j] = s;
      h[j * m + i] = s;
    }
  }
}

static int certifies(const Problem* p, const double* lam, const double* z) {
  double l1 = 0.0;
  for (int k = 0; k < p->n; k++) l1 += fabs(z[k]);
  return dot(lam, p->r, p->m) > p->limit * l1 * (1.0 + 1e-9) + 1e-300;
}

static int all_finite(const double* a, int m) {
  for (int i = 0; i < m; i++)
    if (!isfinite(a[i])) return 0;
  return 1;
}

// energy_box_solve(flat_steps=True): min sum u^2 s.t. G u = r, |u| <= limit. lam (m): the warm start when
// lam0 is set, the multipliers out; u (n) out. work: 4 n doubles and 2 n bytes.
static int energy_solve(const Problem* p, int max_iter, const double* lam0, double* lam, double* u,
                        double* work, unsigned char* flags) {
  const int m = p->m, n = p->n;
  double scale[MAX_ROWS], gram[MAX_ROWS * MAX_ROWS], hess[MAX_ROWS * MAX_ROWS];
  double grad[MAX_ROWS], step[MAX_ROWS], trial[MAX_ROWS];
  double *z = work, *zc = work + n, *z_new = work + 2 * n, *zc_new = work + 3 * n;
  unsigned char *free = flags, *prev_free = flags + n;
  scale_of(p, scale);
  memset(gram, 0, sizeof gram);
  for (int k = 0; k < n; k++) free[k] = 1;
  free_gram(p, free, gram);
  double trace = 0.0;
  for (int i = 0; i < m; i++) trace += gram[i * m + i];
  const double ridge = 1e-12 * trace;
  if (lam0 != NULL && all_finite(lam0, m)) {
    memcpy(lam, lam0, sizeof(double) * m);
  } else {
    double a[MAX_ROWS * MAX_ROWS];
    memcpy(a, gram, sizeof(double) * m * m);
    for (int i = 0; i < m; i++) a[i * m + i] += ridge;
    memcpy(lam, p->r, sizeof(double) * m);
    if (lu_solve(a, lam, m) != 0) return UNKNOWN;
  }
  double val = dual(p, lam, z, zc);
  int have_prev = 0;
  for (int it = 0; it < max_iter; it++) {
    residual(p, zc, grad);
    int tight = 1, loose = 1, same = have_prev, any_free = 0;
    for (int i = 0; i < m; i++) {
      const double err = fabs(grad[i]);
      tight &= err <= 1e-11 * scale[i];
      loose &= err <= 1e-8 * scale[i];
    }
    for (int k = 0; k < n; k++) {
      free[k] = zc[k] == z[k];
      any_free |= free[k];
      if (have_prev && free[k] != prev_free[k]) same = 0;
    }
    if (tight || (have_prev && loose && same)) {
      memcpy(u, zc, sizeof(double) * n);
      return FEASIBLE;
    }
    if (certifies(p, lam, z)) return INFEASIBLE;
    if (any_free) {
      free_gram(p, free, hess);
    } else {
      for (int i = 0; i < m * m; i++) hess[i] = 1e-6 * gram[i];
    }
    for (int i = 0; i < m; i++) hess[i * m + i] += ridge;
    if (cholesky(hess, m) != 0) return UNKNOWN;
    memcpy(step, grad, sizeof(double) * m);
    cholesky_solve(hess, step, m);
    double t = 1.0, new_val = 0.0;
    const double slope = 1e-4 * dot(grad, step, m);
    const double flat = FLAT_REL * (fabs(val) + 2.0 * fabs(dot(lam, p->r, m)));  // flat_steps=True
    int accepted = 0;
    while (t > 1e-12) {
      for (int i = 0; i < m; i++) trial[i] = lam[i] + t * step[i];
      new_val = dual(p, trial, z_new, zc_new);
      if (new_val >= val + t * slope - flat) {
        accepted = 1;
        break;
      }
      t *= 0.5;
    }
    if (!accepted) return UNKNOWN;
    have_prev = t == 1.0;
    if (have_prev) memcpy(prev_free, free, n);
    memcpy(lam, trial, sizeof(double) * m);
    val = new_val;
    double* swap = z;
    z = z_new;
    z_new = swap;
    swap = zc;
    zc = zc_new;
    zc_new = swap;
  }
  return certifies(p, lam, z) ? INFEASIBLE : UNKNOWN;
}

// the soft dual: lam' r - lam' S lam / 2 - sum phi(g_k' lam)
static double soft_dual(const Problem* p, const double* s2, const double* lam, double* z, double* zc) {
  double quad = 0.0;
  for (int i = 0; i < p->m; i++) quad += s2[i] * (lam[i] * lam[i]);
  const double phi = phi_sum(p, lam, z, zc);
  return (dot(lam, p->r, p->m) - 0.5 * quad) - phi;
}

// soft_box_solve: min sum u^2 + sum ((G u - r)_i / s_i)^2 s.t. |u| <= limit; lam in/out, u out
static int soft_solve(const Problem* p, const double* soft, int max_iter, const double* lam0,
                      double* lam, double* u, double* work, unsigned char* flags) {
  const int m = p->m, n = p->n;
  double s2[MAX_ROWS], scale[MAX_ROWS], hess[MAX_ROWS * MAX_ROWS];
  double grad[MAX_ROWS], step[MAX_ROWS], trial[MAX_ROWS];
  double *z = work, *zc = work + n, *z_new = work + 2 * n, *zc_new = work + 3 * n;
  unsigned char* free = flags;
  for (int i = 0; i < m; i++) s2[i] = soft[i] * soft[i];
  if (lam0 != NULL && all_finite(lam0, m)) {
    memcpy(lam, lam0, sizeof(double) * m);
  } else {
    double a[MAX_ROWS * MAX_ROWS];
    for (int k = 0; k < n; k++) free[k] = 1;
    free_gram(p, free, a);
    for (int i = 0; i < m; i++) a[i * m + i] += s2[i];
    memcpy(lam, p->r, sizeof(double) * m);
    if (lu_solve(a, lam, m) != 0) return UNKNOWN;
  }
  double val = soft_dual(p, s2, lam, z, zc);
  scale_of(p, scale);
  for (int it = 0; it < max_iter; it++) {
    residual(p, zc, grad);
    int done = 1;
    for (int i = 0; i < m; i++) {
      grad[i] -= s2[i] * lam[i];
      done &= fabs(grad[i]) <= 1e-11 * scale[i] + 1e-15;
    }
    if (done) break;
    for (int k = 0; k < n; k++) free[k] = fabs(zc[k]) < p->limit;
    free_gram(p, free, hess);
    for (int i = 0; i < m; i++) hess[i * m + i] += s2[i];
    if (cholesky(hess, m) != 0) break;
    memcpy(step, grad, sizeof(double) * m);
    cholesky_solve(hess, step, m);
    double t = 1.0, new_val = 0.0;
    const double slope = 1e-4 * dot(grad, step, m);
    int accepted = 0;
    while (t > 1e-12) {
      for (int i = 0; i < m; i++) trial[i] = lam[i] + t * step[i];
      new_val = soft_dual(p, s2, trial, z_new, zc_new);
      if (new_val >= val + t * slope) {
        accepted = 1;
        break;
      }
      t *= 0.5;
    }
    if (!accepted) break;
    memcpy(lam, trial, sizeof(double) * m);
    val = new_val;
    double* swap = z;
    z = z_new;
    z_new = swap;
    swap = zc;
    zc = zc_new;
    zc_new = swap;
  }
  memcpy(u, zc, sizeof(double) * n);
  return FEASIBLE;
}

// whether the tail (n < m samples left) still meets the rows: |G tail - r| <= 1e-9 scale
static int tail_meets(const Problem* p, const double* tail) {
  double scale[MAX_ROWS];
  scale_of(p, scale);
  for (int i = 0; i < p->m; i++) {
    const double miss = fabs(dot(p->g + (size_t)i * p->stride, tail, p->n) - p->r[i]);
    if (!(miss <= 1e-9 * scale[i])) return 0;
  }
  return 1;
}

// PythonSolver.solve (mpc_native.h)
int badminton_twin_mpc_solve(int m, int ns, int n_max, int hard_iter, int soft_iter, const double* consts,
                             double* state, const double* x, int n, const double* tail, double* u) {
  if (m < 1 || m > MAX_ROWS || n < 1 || n > n_max) return FAILED;
  const double limit = consts[0], offset = consts[1];
  const double *y_t = consts + 2, *soft = y_t + m, *gen_rev = soft + m;
  const double *cum = gen_rev + (size_t)m * n_max, *free_resp = cum + (size_t)m * (n_max + 1);
  double r[MAX_ROWS];
  const double* f = free_resp + (size_t)n * m * ns;
  for (int i = 0; i < m; i++) r[i] = (y_t[i] - dot(f + (size_t)i * ns, x, ns)) + offset * cum[i * (n_max + 1) + n];
  Problem p = {m, n, n_max, gen_rev + (n_max - n), r, limit};
  double *lam = state + 3, *lam_soft = state + 3 + m;
  if (n < m && tail != NULL && tail_meets(&p, tail)) return KEPT_TAIL;
  double* work = malloc(sizeof(double) * 4 * (size_t)n + 2 * (size_t)n);
  if (work == NULL) return FAILED;
  unsigned char* flags = (unsigned char*)(work + 4 * (size_t)n);
  int out = SOFT;
  if (state[2] == 0.0 && n >= m) {
    double lam_new[MAX_ROWS];
    const int status = energy_solve(&p, hard_iter, state[0] != 0.0 ? lam : NULL, lam_new, u, work, flags);
    if (status == FEASIBLE) {
      memcpy(lam, lam_new, sizeof(double) * m);
      state[0] = 1.0;
      out = EXACT;
    }
  }
  if (out == SOFT) {
    double lam_new[MAX_ROWS];
    if (soft_solve(&p, soft, soft_iter, state[1] != 0.0 ? lam_soft : NULL, lam_new, u, work, flags) != FEASIBLE) {
      out = FAILED;
    } else {
      memcpy(lam_soft, lam_new, sizeof(double) * m);
      state[1] = 1.0;
      // in the fallback while the miss is large; near feasibility the exact problem again
      double worst = 0.0;
      int nan = 0;
      for (int i = 0; i < m; i++) {
        const double miss = fabs(dot(p.g + (size_t)i * p.stride, u, n) - r[i]) / soft[i];
        nan |= isnan(miss);
        if (miss > worst) worst = miss;
      }
      state[2] = (!nan && worst > 1.0) ? 1.0 : 0.0;
    }
  }
  free(work);
  return out;
}
