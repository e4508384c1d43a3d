// The shuttle's aerodynamics as a MuJoCo passive-force plugin: the force law of
// twin/aero.py (ShuttleAero._law), computed inside mj_passive instead of in Python.
//
// An instance sits on the shuttle body; it reads the centre of pressure from the site
// "shuttle_pressure" of that body and its four coefficients, in SI, from the custom numeric
// "shuttle_aero" = (q S C_D, q S C_Na, q S C_c, q S C_q l^2), which ShuttleAero writes
// (q = rho / 2). From the centre of pressure's velocity u, the spin w and the shuttle's axis
// a (body z), with u_a = (u.a) a along the axis and u_n = u - u_a across it:
//   F   = -kd |u.a| u_a - (ks |u.a| + kc |u_n|) u_n   applied at the centre of pressure
//   tau = -kq |u| (w - (w.a) a)                         a pure torque (pitch damping)
// both added to qfrc_passive by mj_applyFT.  The library registers the plugin when it is
// loaded (twin/step/plugin.py), and only if it runs against the MuJoCo it was compiled for.
#define PY_SSIZE_T_CLEAN
#include <Python.h>  // first, as Python asks: only for the empty module at the end

#include <stdint.h>

#include <mujoco/mujoco.h>

#define AERO_PLUGIN_NAME "badminton_twin.shuttle_aero"

// An instance's ids (body, site, numeric), 21 bits each, packed into plugin_data itself
// rather than a malloc'd struct: MjData's pickling copies plugin_data as raw values, so a
// pointer there would be shared (and freed twice) by a data and its unpickled copy.
#define AERO_ID_BITS 21
#define AERO_ID_MASK ((uint64_t)((1u << AERO_ID_BITS) - 1))
_Static_assert(sizeof(uintptr_t) >= sizeof(uint64_t), "plugin_data holds 63 bits of ids");

typedef struct {
  int body;     // the shuttle body carrying the instance
  int site;     // its centre of pressure
  int numeric;  // the coefficients
} AeroInstance;

static AeroInstance aero_unpack(uintptr_t packed) {
  uint64_t v = (uint64_t)packed;
  AeroInstance a = {(int)(v & AERO_ID_MASK), (int)((v >> AERO_ID_BITS) & AERO_ID_MASK),
                    (int)((v >> (2 * AERO_ID_BITS)) & AERO_ID_MASK)};
  return a;
}

static int aero_nstate(const mjModel* m, int instance) {
  (void)m;
  (void)instance;
  return 0;
}

static int aero_init(const mjModel* m, mjData* d, int instance) {
  int body = -1;
  for (int b = 1; b < m->nbody; b++) {
    if (m->body_plugin[b] == instance) {
      body = b;
      break;
    }
  }
  int site = mj_name2id(m, mjOBJ_SITE, "shuttle_pressure");
  int numeric = mj_name2id(m, mjOBJ_NUMERIC, "shuttle_aero");
  if (body < 0 || site < 0 || m->site_bodyid[site] != body || numeric < 0 ||
      m->numeric_size[numeric] != 4) {
    mju_warning(AERO_PLUGIN_NAME ": needs a body carrying it, its site 'shuttle_pressure' "
                "and a numeric 'shuttle_aero' of size 4");
    return -1;
  }
  if ((uint64_t)body > AERO_ID_MASK || (uint64_t)site > AERO_ID_MASK ||
      (uint64_t)numeric > AERO_ID_MASK) {
    mju_warning(AERO_PLUGIN_NAME ": ids beyond 2^21 objects");
    return -1;
  }
  d->plugin_data[instance] = (uintptr_t)((uint64_t)body | ((uint64_t)site << AERO_ID_BITS) |
                                         ((uint64_t)numeric << (2 * AERO_ID_BITS)));
  return 0;
}

static void aero_destroy(mjData* d, int instance) { d->plugin_data[instance] = 0; }

static void aero_copy(mjData* dest, const mjModel* m, const mjData* src, int instance) {
  (void)m;
  dest->plugin_data[instance] = src->plugin_data[instance];
}

static void aero_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
  (void)m;
  (void)plugin_state;
  (void)plugin_data;
  (void)instance;
}

static void aero_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  if (!(capability_bit & mjPLUGIN_PASSIVE)) return;
  const AeroInstance a = aero_unpack(d->plugin_data[instance]);
  const mjtNum* k = m->numeric_data + m->numeric_adr[a.numeric];
  mjtNum vel[6];  // spin, then the centre of pressure's velocity (world)
  mj_objectVelocity(m, d, mjOBJ_SITE, a.site, vel, 0);
  const mjtNum* w = vel;
  const mjtNum* u = vel + 3;
  mjtNum speed = mju_norm3(u);
  if (speed == 0) return;
  const mjtNum* r = d->xmat + 9 * a.body;
  mjtNum axis[3] = {r[2], r[5], r[8]};
  mjtNum along = mju_dot3(u, axis);
  mjtNum spin = mju_dot3(w, axis);
  mjtNum n[3] = {u[0] - along * axis[0], u[1] - along * axis[1], u[2] - along * axis[2]};
  mjtNum across = mju_sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  mjtNum ka = k[0] * mju_abs(along), kn = k[1] * mju_abs(along) + k[2] * across;
  mjtNum kq = k[3] * speed;
  mjtNum force[3], torque[3];
  for (int i = 0; i < 3; i++) {
    force[i] = -ka * along * axis[i] - kn * n[i];
    torque[i] = -kq * (w[i] - spin * axis[i]);
  }
  mj_applyFT(m, d, force, torque, d->site_xpos + 3 * a.site, a.body, d->qfrc_passive);
}

//: the MuJoCo version this library was compiled against (mjVERSION_HEADER)
int badminton_twin_aero_header_version(void) { return mjVERSION_HEADER; }

//: 1 if the plugin is registered in the running MuJoCo
int badminton_twin_aero_registered(void) {
  int slot = -1;
  return mjp_getPlugin(AERO_PLUGIN_NAME, &slot) != NULL;
}

mjPLUGIN_LIB_INIT(badminton_twin_shuttle_aero) {
  if (mj_version() != mjVERSION_HEADER) return;  // another MuJoCo's structs: do not register
  if (badminton_twin_aero_registered()) return;
  mjpPlugin p;
  mjp_defaultPlugin(&p);
  p.name = AERO_PLUGIN_NAME;
  p.capabilityflags = mjPLUGIN_PASSIVE;
  p.nattribute = 0;
  p.attributes = NULL;
  p.nstate = aero_nstate;
  p.init = aero_init;
  p.destroy = aero_destroy;
  p.copy = aero_copy;
  p.reset = aero_reset;
  p.compute = aero_compute;
  mjp_registerPlugin(&p);
}

//: the registry slot of the plugin (-1: not registered)
int badminton_twin_aero_slot(void) {
  int slot = -1;
  mjp_getPlugin(AERO_PLUGIN_NAME, &slot);
  return slot;
}

// The Python module of the same name: twin/step/plugin.py loads the library through ctypes (the
// plugin, the structs, the motion), and twin/step/native.py calls step() once per physics
// step through it, which costs a tenth of a ctypes call.
int badminton_twin_guarded_step(mjModel* m, mjData* d, void* g, int nstep, int logging);

static PyObject* py_step(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  if (nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "step(model_address, data_address, guard_address, nstep, logging)");
    return NULL;
  }
  mjModel* m = (mjModel*)PyLong_AsVoidPtr(args[0]);
  mjData* d = (mjData*)PyLong_AsVoidPtr(args[1]);
  void* g = PyLong_AsVoidPtr(args[2]);
  long nstep = PyLong_AsLong(args[3]);
  long logging = PyLong_AsLong(args[4]);
  if (PyErr_Occurred()) return NULL;
  if (!m || !d || !g || nstep < 0) {
    PyErr_SetString(PyExc_ValueError, "step: null address or negative nstep");
    return NULL;
  }
  int changed;
  Py_BEGIN_ALLOW_THREADS
  changed = badminton_twin_guarded_step(m, d, g, (int)nstep, (int)logging);
  Py_END_ALLOW_THREADS
  return PyLong_FromLong(changed);
}

// The serve's phase (serve_loops.c) and the flight's loop (flight_loop.c) the same way: their
// structs by address, called once or twice a serve (a ctypes call's conversions cost more).
int badminton_twin_serve_phase_at(mjModel* m, mjData* d, void* g, void* mo);
int badminton_twin_flight_steps_at(mjModel* m, mjData* d, void* f);

static int addresses(PyObject* const* args, Py_ssize_t nargs, Py_ssize_t want, void** out,
                     const char* usage) {
  if (nargs != want) {
    PyErr_SetString(PyExc_TypeError, usage);
    return -1;
  }
  for (Py_ssize_t k = 0; k < want; k++) {
    out[k] = PyLong_AsVoidPtr(args[k]);
    if (PyErr_Occurred()) return -1;
    if (!out[k]) {
      PyErr_SetString(PyExc_ValueError, "null address");
      return -1;
    }
  }
  return 0;
}

static PyObject* py_serve_phase(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  void* a[4];
  if (addresses(args, nargs, 4, a, "serve_phase(model, data, guard, motion addresses)") < 0) return NULL;
  int out;
  Py_BEGIN_ALLOW_THREADS
  out = badminton_twin_serve_phase_at((mjModel*)a[0], (mjData*)a[1], a[2], a[3]);
  Py_END_ALLOW_THREADS
  return PyLong_FromLong(out);
}

static PyObject* py_flight_steps(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  void* a[3];
  if (addresses(args, nargs, 3, a, "flight_steps(model, data, flight addresses)") < 0) return NULL;
  int out;
  Py_BEGIN_ALLOW_THREADS
  out = badminton_twin_flight_steps_at((mjModel*)a[0], (mjData*)a[1], a[2]);
  Py_END_ALLOW_THREADS
  return PyLong_FromLong(out);
}

static PyMethodDef aero_methods[] = {
    {"step", (PyCFunction)(void (*)(void))py_step, METH_FASTCALL,
     "The guarded physics step (twin/step/stepper.c) on raw addresses: internal."},
    {"serve_phase", (PyCFunction)(void (*)(void))py_serve_phase, METH_FASTCALL,
     "A phase of the serve (twin/step/serve_loops.c) on raw addresses: internal."},
    {"flight_steps", (PyCFunction)(void (*)(void))py_flight_steps, METH_FASTCALL,
     "The flight's loop (twin/step/flight_loop.c) on raw addresses: internal."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef aero_module = {
    PyModuleDef_HEAD_INIT, "_shuttle_aero",
    "The compiled shuttle aerodynamics and physics step (see badminton_twin.twin.step.plugin).", -1,
    aero_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__shuttle_aero(void) { return PyModule_Create(&aero_module); }
