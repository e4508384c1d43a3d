// The calibration's replay loop (twin/replay.py, _corrected_loop_python) in C: the same
// loop, the same floating-point operations in the same order (compiled without FMA
// contraction), no interpreter between the physics steps. Once a sample, from the angle
// before its steps:
//   ef_new = ef + alpha (q - q_meas[k] - ef)
//   corr   = -kp ef_new - kd (ef_new - ef) / T
// then, every physics step of the sample, ctrl = applied[i] + corr and mj_step.
// tests/test_replay.py holds it to the Python loop to the last bit.
//
// While it runs, MuJoCo's profiling clock (mjcb_time: MuJoCo's Python bindings install one when
// imported, even with no Python callback set, and MuJoCo reads it twice per pipeline stage,
// about 30 times a step) is a function returning 0: on the bench's machine that clock was a
// third of a step's cost. Only d->timer, a diagnostic, sees it (its
// durations do not grow during a replay); the previous callback is put back on return.
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <mujoco/mujoco.h>

static int take(PyObject* obj, Py_buffer* view, int writable, const char* name) {
  int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
  if (PyObject_GetBuffer(obj, view, flags) != 0) return -1;
  if (view->itemsize != (Py_ssize_t)sizeof(double) || !view->format || view->format[0] != 'd' ||
      view->format[1] != '\0') {
    PyBuffer_Release(view);
    PyErr_Format(PyExc_TypeError, "corrected: %s must be a contiguous float64 array", name);
    return -1;
  }
  return 0;
}

static mjtNum no_clock(void) { return 0; }

static void loop(mjModel* m, mjData* d, long hq, long act, const double* applied, const double* qm,
                 double* out, Py_ssize_t n, long sub, double alpha, double kp, double kd,
                 double sample_time) {
  double ef = 0.0;
  Py_ssize_t i = 0;
  for (Py_ssize_t k = 0; k < n; k++) {
    double qk = d->qpos[hq];
    out[k] = qk;
    double ef_new = ef + alpha * (qk - qm[k] - ef);
    double corr = -kp * ef_new - kd * (ef_new - ef) / sample_time;
    ef = ef_new;
    for (long s = 0; s < sub; s++, i++) {
      d->ctrl[act] = applied[i] + corr;
      mj_step(m, d);
    }
  }
}

// corrected(model_address, data_address, hit_qpos, ctrl_index, applied, q_meas, out, sub,
//           alpha, kp, kd, sample_time_s): fills out (len(q_meas)) with the angle before each
// sample's steps; applied holds len(q_meas) * sub commands.
static PyObject* py_corrected(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  if (nargs != 12) {
    PyErr_SetString(PyExc_TypeError,
                    "corrected(model_address, data_address, hit_qpos, ctrl_index, applied, q_meas, "
                    "out, sub, alpha, kp, kd, sample_time_s)");
    return NULL;
  }
  mjModel* m = (mjModel*)PyLong_AsVoidPtr(args[0]);
  mjData* d = (mjData*)PyLong_AsVoidPtr(args[1]);
  long hq = PyLong_AsLong(args[2]);
  long act = PyLong_AsLong(args[3]);
  long sub = PyLong_AsLong(args[7]);
  double alpha = PyFloat_AsDouble(args[8]);
  double kp = PyFloat_AsDouble(args[9]);
  double kd = PyFloat_AsDouble(args[10]);
  double sample_time = PyFloat_AsDouble(args[11]);
  if (PyErr_Occurred()) return NULL;
  if (!m || !d || hq < 0 || hq >= m->nq || act < 0 || act >= m->nu || sub < 1) {
    PyErr_SetString(PyExc_ValueError, "corrected: null address, index out of range or sub < 1");
    return NULL;
  }
  Py_buffer applied, qm, out;
  if (take(args[4], &applied, 0, "applied") != 0) return NULL;
  if (take(args[5], &qm, 0, "q_meas") != 0) {
    PyBuffer_Release(&applied);
    return NULL;
  }
  if (take(args[6], &out, 1, "out") != 0) {
    PyBuffer_Release(&applied);
    PyBuffer_Release(&qm);
    return NULL;
  }
  Py_ssize_t n = qm.len / (Py_ssize_t)sizeof(double);
  int fits = out.len == qm.len && applied.len / (Py_ssize_t)sizeof(double) >= n * sub;
  if (fits) {
    mjfTime clock = mjcb_time;
    mjcb_time = no_clock;
    loop(m, d, hq, act, applied.buf, qm.buf, out.buf, n, sub, alpha, kp, kd, sample_time);
    mjcb_time = clock;
  }
  PyBuffer_Release(&applied);
  PyBuffer_Release(&qm);
  PyBuffer_Release(&out);
  if (!fits) {
    PyErr_SetString(PyExc_ValueError, "corrected: out must match q_meas, applied hold len(q_meas) * sub");
    return NULL;
  }
  Py_RETURN_NONE;
}

static PyMethodDef replay_methods[] = {
    {"corrected", (PyCFunction)(void (*)(void))py_corrected, METH_FASTCALL,
     "The replay loop on raw addresses (twin/replay.py): internal."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef replay_module = {
    PyModuleDef_HEAD_INIT, "_replay_loop",
    "The calibration's replay loop in C (see badminton_twin.twin.replay).", -1,
    replay_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__replay_loop(void) {
  if (mj_version() != mjVERSION_HEADER) {  // the structs' layout is that of the headers
    PyErr_Format(PyExc_ImportError, "_replay_loop: built for MuJoCo %d, running %d", mjVERSION_HEADER,
                 mj_version());
    return NULL;
  }
  return PyModule_Create(&replay_module);
}
