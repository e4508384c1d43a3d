// The Python module of the MPC's compiled mirror (badminton_twin.control._mpc_solve): the
// solve (mpc_solve.c) and the Kalman filter (mpc_filter.c) on float64 buffers, checked here.
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#include "mpc_native.h"

static int float64_buffer(PyObject* obj, Py_buffer* view, Py_ssize_t need, int writable, const char* what) {
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) != 0)
    return -1;
  if (view->itemsize != 8 || view->format == NULL || strcmp(view->format, "d") != 0 ||
      view->len != need * 8) {
    PyBuffer_Release(view);
    PyErr_Format(PyExc_ValueError, "solve: %s must be %zd contiguous float64 values", what, need);
    return -1;
  }
  return 0;
}

static PyObject* py_solve(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  if (nargs != 11) {
    PyErr_SetString(PyExc_TypeError,
                    "solve(m, ns, n_max, hard_iter, soft_iter, consts, state, x, n, tail | None, u)");
    return NULL;
  }
  long dims[5];
  for (int i = 0; i < 5; i++) dims[i] = PyLong_AsLong(args[i]);
  const long n = PyLong_AsLong(args[8]);
  if (PyErr_Occurred()) return NULL;
  const long m = dims[0], ns = dims[1], n_max = dims[2];
  if (m < 1 || m > MAX_ROWS || ns < 1 || n_max < 1 || n < 1 || n > n_max || dims[3] < 1 || dims[4] < 1) {
    PyErr_SetString(PyExc_ValueError, "solve: dimensions out of range");
    return NULL;
  }
  const Py_ssize_t n_consts = 2 + 2 * m + m * n_max + m * (n_max + 1) + (n_max + 1) * m * ns;
  Py_buffer bc, bs, bx, bt, bu;
  int code = FAILED, have_tail = args[9] != Py_None;
  if (float64_buffer(args[5], &bc, n_consts, 0, "consts") != 0) return NULL;
  if (float64_buffer(args[6], &bs, 3 + 2 * m, 1, "state") != 0) goto release_c;
  if (float64_buffer(args[7], &bx, ns, 0, "x") != 0) goto release_s;
  if (have_tail && float64_buffer(args[9], &bt, n, 0, "tail") != 0) goto release_x;
  if (float64_buffer(args[10], &bu, n, 1, "u") != 0) goto release_t;
  code = badminton_twin_mpc_solve((int)m, (int)ns, (int)n_max, (int)dims[3], (int)dims[4], bc.buf, bs.buf,
                                  bx.buf, (int)n, have_tail ? bt.buf : NULL, bu.buf);
  PyBuffer_Release(&bu);
release_t:
  if (have_tail) PyBuffer_Release(&bt);
release_x:
  PyBuffer_Release(&bx);
release_s:
  PyBuffer_Release(&bs);
release_c:
  PyBuffer_Release(&bc);
  if (PyErr_Occurred()) return NULL;
  return PyLong_FromLong(code);
}

// predict(filt, x, u, x_out) and update(filt, x, q, qdot, x_out): the Kalman filter's steps
static PyObject* filter_step(PyObject* const* args, Py_ssize_t nargs, int update) {
  const Py_ssize_t want = update ? 5 : 4;
  if (nargs != want) {
    PyErr_SetString(PyExc_TypeError, update ? "update(filt, x, q, qdot, x_out)" : "predict(filt, x, u, x_out)");
    return NULL;
  }
  const double a = PyFloat_AsDouble(args[2]);
  const double b = update ? PyFloat_AsDouble(args[3]) : 0.0;
  if (PyErr_Occurred()) return NULL;
  Py_buffer bx, bo, bf;
  if (PyObject_GetBuffer(args[1], &bx, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) return NULL;
  const Py_ssize_t ns = bx.len / 8;
  int ok = bx.itemsize == 8 && bx.format != NULL && strcmp(bx.format, "d") == 0 && ns >= 1;
  if (!ok) {
    PyBuffer_Release(&bx);
    PyErr_SetString(PyExc_ValueError, "filter: x must be contiguous float64 values");
    return NULL;
  }
  if (float64_buffer(args[0], &bf, 3 + ns * ns + 5 * ns, 0, "filt") != 0) {
    PyBuffer_Release(&bx);
    return NULL;
  }
  if (float64_buffer(args[want - 1], &bo, ns, 1, "x_out") != 0) {
    PyBuffer_Release(&bf);
    PyBuffer_Release(&bx);
    return NULL;
  }
  if (update)
    badminton_twin_kalman_update((int)ns, bf.buf, bx.buf, a, b, bo.buf);
  else
    badminton_twin_kalman_predict((int)ns, bf.buf, bx.buf, a, bo.buf);
  PyBuffer_Release(&bo);
  PyBuffer_Release(&bf);
  PyBuffer_Release(&bx);
  Py_RETURN_NONE;
}

static PyObject* py_predict(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  return filter_step(args, nargs, 0);
}

static PyObject* py_update(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  return filter_step(args, nargs, 1);
}

static PyMethodDef mpc_methods[] = {
    {"solve", (PyCFunction)(void (*)(void))py_solve, METH_FASTCALL,
     "One control period's remaining problem (control/mpc_solver.py's PythonSolver.solve, in C)."},
    {"predict", (PyCFunction)(void (*)(void))py_predict, METH_FASTCALL,
     "KalmanFilter.predict in C: x_out = Ad x + Bd u_eff(u)."},
    {"update", (PyCFunction)(void (*)(void))py_update, METH_FASTCALL,
     "KalmanFilter.update in C: x_out = x + L (y - C x)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mpc_module = {
    PyModuleDef_HEAD_INIT, "_mpc_solve",
    "The MPC's remaining problem in C (see badminton_twin.control.mpc_solver).", -1, mpc_methods,
    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__mpc_solve(void) {
  PyObject* mod = PyModule_Create(&mpc_module);
  if (mod != NULL && PyModule_AddIntConstant(mod, "MAX_ROWS", MAX_ROWS) != 0) {
    Py_DECREF(mod);
    return NULL;
  }
  return mod;
}
