// The loop of FreeFlight.fly (twin/flight.py) in C: the shuttle alone in its own model,
// stepped (mj_step1, then mj_step2: Euler) and sampled as the Python loop samples it (the
// centre of mass and the axis of body 1 after mj_step1), until a sample where Python must
// look: the first one past the net's plane (court y crosses 0 upwards, while no crossing
// is known), or the first whose lowest point touches the floor (where Python's look ends the
// flight; at the samples within reach of the floor that do not touch it, it decides nothing). The
// loop stops there after mj_step1 (before mj_step2), where the Python loop takes its
// decisions; twin/step/flight_loop.py takes them there with the Python loop's own code and
// goes on. Keep in step with _Flight in twin/step/flight_loop.py.
#include <math.h>

#include "stepper.h"

// pos, axes: (k_end, 3) samples; k: the next sample (in: where to start, out: where it
// stopped, or k_end); prev_y: the court y of sample k - 1 (NaN for none); sy, cy, ry: the
// court's y = sy x + cy y + ry of a world point; reach, floor_z: stop when z - reach <=
// floor_z and the shuttle's lowest point (ShuttleShape.lowest_point's z: the cork sphere at
// cork_c along the axis, radius cork_r, and the n_circles rims of circles, (along, radius)
// pairs) is at or below floor_z; crossed: a crossing is known (no stop for the net); reason:
// 0 ran to k_end, 1 the net's plane, 2 on the floor; dt, error: for GUARDED (dt always 0)
#define FLIGHT_FIELDS(P, I, D)                                                                \
  P(pos) P(axes) P(circles) I(k) I(k_end) I(crossed) I(reason) I(error) I(n_circles) D(prev_y) \
  D(sy) D(cy) D(ry) D(reach) D(floor_z) D(cork_c) D(cork_r) D(dt)

typedef struct {
  FLIGHT_FIELDS(AS_PTR, AS_INT, AS_DBL)
} Flight;

#define STRUCT Flight
static const int flight_layout[] = {FLIGHT_FIELDS(OFFSET_OF, OFFSET_OF, OFFSET_OF)};
#undef STRUCT

int badminton_twin_flight_layout(int* out, int n) {
  int count = (int)(sizeof(flight_layout) / sizeof(int));
  for (int k = 0; k < count && k < n; k++) out[k] = flight_layout[k];
  return count;
}

int badminton_twin_flight_size(void) { return (int)sizeof(Flight); }

// The z of ShuttleShape.lowest_point (twin/shape.py) with the centre of mass at height z and
// the axis's z component az: the same operations in the same order (no FMA contraction).
static double lowest_z(const Flight* f, double z, double az) {
  double best = z + f->cork_c * az - f->cork_r;
  double v = 1.0 - az * az;
  double across = sqrt(v > 0.0 ? v : 0.0);  // Python's max(0.0, v)
  for (int c = 0; c < f->n_circles; c++) {
    double h = z + f->circles[2 * c] * az - f->circles[2 * c + 1] * across;
    if (h < best) best = h;
  }
  return best;
}

static void flight_steps(mjModel* m, mjData* d, Flight* f) {
  int k = f->k, reason = 0;
  double prev_y = f->prev_y;
  const double* com = d->xipos + 3;  // body 1, the shuttle
  const double* rot = d->xmat + 9;
  for (; k < f->k_end; k++) {
    mj_step1(m, d);
    double* p = f->pos + 3 * (size_t)k;
    double* ax = f->axes + 3 * (size_t)k;
    p[0] = com[0];
    p[1] = com[1];
    p[2] = com[2];
    ax[0] = rot[2];
    ax[1] = rot[5];
    ax[2] = rot[8];
    double y = f->sy * p[0] + f->cy * p[1] + f->ry;
    if (!f->crossed && prev_y < 0.0 && 0.0 <= y) {
      reason = 1;
      break;
    }
    // within reach of the floor (else it is above it), and touching: Python's look ends it
    if (p[2] - f->reach <= f->floor_z && lowest_z(f, p[2], ax[2]) <= f->floor_z) {
      reason = 2;
      break;
    }
    prev_y = y;
    mj_step2(m, d);
  }
  f->k = k;
  f->prev_y = prev_y;
  f->reason = reason;
}

// -1 after a MuJoCo error (Python raises it).
int badminton_twin_flight_steps(mjModel* m, mjData* d, Flight* f) {
  f->dt = 0.0;
  GUARDED(f, m, flight_steps(m, d, f));
  return 0;
}

// The same for the Python module's fast call (twin/step/plugin.c), on an untyped struct address.
int badminton_twin_flight_steps_at(mjModel* m, mjData* d, void* f) {
  return badminton_twin_flight_steps(m, d, (Flight*)f);
}
