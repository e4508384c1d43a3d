// The MPC's compiled mirror (control/mpc_solver.py): the remaining problem's solve
// (mpc_solve.c) and the Kalman filter's predict and update (mpc_filter.c); the Python
// module over them is mpc_module.c.
#ifndef BADMINTON_TWIN_MPC_NATIVE_H
#define BADMINTON_TWIN_MPC_NATIVE_H

#define MAX_ROWS 8  // terminal rows (the twin's model has 4: q, qdot, one flex mode's pair)

enum { KEPT_TAIL = 0, EXACT = 1, SOFT = 2, FAILED = -1 };

// PythonSolver.solve: one period's remaining problem from the estimate x with n samples to
// go. Returns KEPT_TAIL (u untouched), EXACT or SOFT (u written), or FAILED.
// consts = [limit, offset, y_t (m), soft (m), gen_rev (m x n_max), cum (m x (n_max + 1)),
//           free ((n_max + 1) x m x ns)]; state = [has_lam, has_lam_soft, soft_mode, lam, lam_soft].
int badminton_twin_mpc_solve(int m, int ns, int n_max, int hard_iter, int soft_iter, const double* consts,
                             double* state, const double* x, int n, const double* tail, double* u);

// KalmanFilter.predict and .update (control/kalman.py) on the state x (ns) into x_out:
// filt = [limit, coulomb, stick, Ad (ns x ns), Bd (ns), C (2 x ns), L (ns x 2)].
void badminton_twin_kalman_predict(int ns, const double* filt, const double* x, double u, double* x_out);
void badminton_twin_kalman_update(int ns, const double* filt, const double* x, double q, double qdot,
                                  double* x_out);

#endif
