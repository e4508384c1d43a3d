// The MPC's Kalman filter in C: the compiled mirror of control/kalman.py's KalmanFilter
// predict and update (the layout of filt: mpc_native.h). The same operations in a fixed
// summation order: equal to numpy's to round-off (tests/test_mpc_solver.py).
#include <math.h>

#include "mpc_native.h"

static double row_dot(const double* a, const double* x, int n) {
  double s = 0.0;
  for (int k = 0; k < n; k++) s += a[k] * x[k];
  return s;
}

// KalmanFilter.effective_input: saturated, minus Coulomb friction (by the estimate's velocity)
static double effective_input(int ns, const double* filt, const double* x, double u_v) {
  const double lim = filt[0], c = filt[1], stick = filt[2];
  const double u = u_v > lim ? lim : (u_v < -lim ? -lim : u_v);
  if (c <= 0.0) return u;
  const double* v_row = filt + 3 + ns * ns + ns + ns;  // C's second row
  const double v = row_dot(v_row, x, ns);
  if (fabs(v) > stick) return u - copysign(c, v);
  if (fabs(u) <= c) return 0.0;
  return u - copysign(c, u);
}

void badminton_twin_kalman_predict(int ns, const double* filt, const double* x, double u, double* x_out) {
  const double* ad = filt + 3;
  const double* bd = ad + ns * ns;
  const double eff = effective_input(ns, filt, x, u);
  for (int i = 0; i < ns; i++) x_out[i] = row_dot(ad + i * ns, x, ns) + bd[i] * eff;
}

void badminton_twin_kalman_update(int ns, const double* filt, const double* x, double q, double qdot,
                                  double* x_out) {
  const double* c = filt + 3 + ns * ns + ns;
  const double* gain = c + 2 * ns;
  const double innov_q = q - row_dot(c, x, ns), innov_v = qdot - row_dot(c + ns, x, ns);
  for (int i = 0; i < ns; i++) x_out[i] = x[i] + (gain[2 * i] * innov_q + gain[2 * i + 1] * innov_v);
}
