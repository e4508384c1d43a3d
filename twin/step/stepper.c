// The serve scene's physics step with the contact guard, in C: ShuttleStepper.step of
// twin/step/stepper.py for a model with the compiled aerodynamics and an Euler-type integrator,
// the same decisions in the same order (tests/test_native.py holds the two to identical
// serves). twin/step/native.py owns the Guard struct (ctypes) and reads its log.
//
// A step: far from the string bed (a look scheduled later), a bare mj_step; else mj_step1,
// the gaps of the cork and of the skirt from this state's kinematics, and either mj_step2
// or the step split into fine substeps (m->opt.timestep changed between them); string-bed
// contacts are logged at every (sub)step that may touch.
#include <math.h>
#include <stdio.h>

#include "stepper.h"

int badminton_twin_guard_size(void) { return (int)sizeof(Guard); }

#define STRUCT Guard
static const int guard_layout[] = {GUARD_FIELDS(OFFSET_OF, OFFSET_OF, OFFSET_OF_ARR)};
#undef STRUCT

// The field offsets of Guard into out[0..n); returns their count.
int badminton_twin_guard_layout(int* out, int n) {
  int count = (int)(sizeof(guard_layout) / sizeof(int));
  for (int k = 0; k < count && k < n; k++) out[k] = guard_layout[k];
  return count;
}

// _gaps of stepper.py: lower bounds of the cork's and the skirt's distance from the bed
static void gaps(const mjData* d, const Guard* g, double* cork, double* skirt) {
  const double* c = d->xipos + 3 * g->body;
  const double* rs = d->xmat + 9 * g->body;
  double ax = rs[2], ay = rs[5], az = rs[8];
  const double* gp = d->geom_xpos + 3 * g->bed;
  const double* r = d->geom_xmat + 9 * g->bed;
  double dx = c[0] - gp[0], dy = c[1] - gp[1], dz = c[2] - gp[2];
  double lx = r[0] * dx + r[3] * dy + r[6] * dz;
  double lz = r[2] * dx + r[5] * dy + r[8] * dz;
  double ex = fabs(lx) - g->bed_half[0], ez = fabs(lz) - g->bed_half[2];
  ex = ex > 0.0 ? ex : 0.0;
  ez = ez > 0.0 ? ez : 0.0;
  double nx = r[1], ny = r[4], nz = r[7];
  double side = nx * dx + ny * dy + nz * dz >= 0.0 ? 1.0 : -1.0;
  nx = side * nx;
  ny = side * ny;
  nz = side * nz;
  double h = nx * dx + ny * dy + nz * dz - g->bed_half[1];
  if (ex != 0.0 || ez != 0.0) {
    double hp = h > 0.0 ? h : 0.0;
    double edge = sqrt(ex * ex + ez * ez + hp * hp) - g->reach;
    if (edge > 0.0) {
      *cork = edge;
      *skirt = edge;
      return;
    }
  }
  double na = nx * ax + ny * ay + nz * az;
  double c2 = 1.0 - na * na;
  double across = c2 > 0.0 ? sqrt(c2) : 0.0;
  double s0 = na * g->z0 - g->r0 * across, s1 = na * g->z1 - g->r1 * across;
  *cork = h + na * g->cork_c - g->cork_r;
  *skirt = h + (s0 < s1 ? s0 : s1);
}

// _look of stepper.py: into how many substeps the next step is split
static int look(const mjModel* m, const mjData* d, Guard* g) {
  double cork, skirt;
  gaps(d, g, &cork, &skirt);
  double gap = cork < skirt ? cork : skirt;
  g->near = gap < g->far_m;
  double closing_cork, closing_skirt;
  if (g->gap_prev_cork < INFINITY) {
    double since = (double)g->since;
    closing_cork = g->gap_prev_cork > cork ? (g->gap_prev_cork - cork) / since : 0.0;
    closing_skirt = g->gap_prev_skirt > skirt ? (g->gap_prev_skirt - skirt) / since : 0.0;
    g->since = 1;
  } else {
    const double* v = d->qvel + g->vadr;
    closing_cork = closing_skirt = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) * m->opt.timestep;
  }
  g->gap_prev_cork = cork;
  g->gap_prev_skirt = skirt;
  if (cork < g->guard_m + g->guard_steps * closing_cork) return g->substeps;
  if (skirt < g->guard_m + g->guard_steps * closing_skirt) return g->feather_substeps;
  if (gap > 2 * g->far_m) {
    double skip = (gap - g->far_m) / (g->max_closing * m->opt.timestep);
    g->skip = skip < (double)(1 << 30) ? (int)skip : 1 << 30;  // _MAX_SKIP of stepper.py
    g->since = g->skip + 1;
  }
  return 1;
}

// a contact of part p (0 cork, 1 skirt) ended: into this call's rows (ContactLog.closed)
static void close_event(Guard* g, int p) {
  const double* o = g->ev + 6 * p;
  if (g->n_closed < MAX_CLOSED) {
    double* row = g->closed + 7 * g->n_closed;
    row[0] = (double)p;
    for (int k = 0; k < 6; k++) row[k + 1] = o[k];
    g->n_closed++;
  } else {
    g->closed_lost++;
  }
  g->ev_open[p] = 0.0;
}

// ContactLog.touch of twin/contacts.py: the (sub)step of length h from the state at t
static void touch(Guard* g, int p, int touching, double t, double h, const double* f) {
  double* o = g->ev + 6 * p;
  if (touching) {
    if (g->ev_open[p] != 0.0 && t <= o[2] + 0.5 * h) {
      o[1] += h;
      o[2] = t + h;
      o[3] += f[0] * h;
      o[4] += f[1] * h;
      o[5] += f[2] * h;
      return;
    }
    if (g->ev_open[p] != 0.0) close_event(g, p);
    o[0] = t;
    o[1] = h;
    o[2] = t + h;
    o[3] = f[0] * h;
    o[4] = f[1] * h;
    o[5] = f[2] * h;
    g->ev_open[p] = 1.0;
  } else if (g->ev_open[p] != 0.0) {
    close_event(g, p);
  }
}

// _note of stepper.py: log the string-bed contacts of the state the last mj_step started
// from: the first contact, and each part's contact force on the shuttle (world)
static void note(const mjModel* m, const mjData* d, double h, Guard* g) {
  int touching = 0, best_i = -1;
  int hit[2] = {0, 0};
  double force[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  double best = INFINITY;
  double t = d->time - h;
  g->noted = 1;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* con = d->contact + i;
    if (con->geom[0] == g->bed || con->geom[1] == g->bed) {
      touching = 1;
      if (con->dist < best) {
        best = con->dist;
        best_i = i;
      }
      int other_i = con->geom[0] == g->bed ? con->geom[1] : con->geom[0];
      int p = other_i == g->cork ? 0 : 1;
      hit[p] = 1;
      double f[6];
      mj_contactForce(m, d, i, f);
      const double* r = con->frame;
      double wx = f[0] * r[0] + f[1] * r[3] + f[2] * r[6];  // the force on geom2, world
      double wy = f[0] * r[1] + f[1] * r[4] + f[2] * r[7];
      double wz = f[0] * r[2] + f[1] * r[5] + f[2] * r[8];
      double* fp = force + 3 * p;
      if (con->geom[0] == g->bed) {  // the shuttle is geom2
        fp[0] += wx;
        fp[1] += wy;
        fp[2] += wz;
      } else {
        fp[0] -= wx;
        fp[1] -= wy;
        fp[2] -= wz;
      }
    }
  }
  g->touching = touching;
  touch(g, 0, hit[0], t, h, force);
  touch(g, 1, hit[1], t, h, force + 3);
  if (best_i < 0) return;
  g->has_last = 1;
  g->last_time = t;
  const mjContact* con = d->contact + best_i;
  int other = con->geom[0] == g->bed ? con->geom[1] : con->geom[0];
  int part = other == g->cork ? 0 : 1;  // 0 cork, 1 skirt
  g->parts |= 1 << part;
  if (!g->has_first) {
    double vel[6];
    mj_objectVelocity(m, d, mjOBJ_SITE, g->sweet, vel, 0);
    g->has_first = 1;
    g->first_time = t;
    g->first_part = part;
    for (int k = 0; k < 3; k++) {
      g->first_point[k] = con->pos[k];
      g->first_sweet[k] = d->site_xpos[3 * g->sweet + k];
    }
    g->first_speed = sqrt(vel[3] * vel[3] + vel[4] * vel[4] + vel[5] * vel[5]);
  }
}

// _fine_step of stepper.py
static void fine_step(mjModel* m, mjData* d, int n, Guard* g, int logging) {
  double dt = m->opt.timestep;
  double t_end = d->time + dt;
  double h = dt / n;
  g->dt = dt;
  m->opt.timestep = h;
  for (int k = 0; k < n; k++) {
    mj_step(m, d);
    if (logging) {
      g->substeps_taken++;
      note(m, d, h, g);
    }
  }
  m->opt.timestep = dt;
  g->dt = 0;  // restored (Python restores it from g->dt after an error inside the loop)
  d->time = t_end;
  g->fine_last = 1;
}

// The log of one call zeroed (its contacts going on, ev, are kept).
void reset_log(Guard* g) {
  g->noted = g->substeps_taken = g->coarse_contact_steps = g->parts = 0;
  g->has_first = g->has_last = 0;
  g->n_closed = g->closed_lost = 0;
}

// ShuttleStepper.step for nstep steps, adding to the call's log; logging != 0: log contacts
// (a ContactLog is given). `touching` keeps its value between calls, as ContactLog.touching
// does: it changes only where a (sub)step is noted.
void guarded_steps(mjModel* m, mjData* d, Guard* g, int nstep, int logging) {
  for (int s = 0; s < nstep; s++) {
    if (g->skip > 0) {  // far from the strings
      g->skip--;
      g->near = 0;
      mj_step(m, d);
      continue;
    }
    if (d->eq_active[g->hold]) {
      mj_step(m, d);
      continue;
    }
    int n;
    if (g->fine_last) {  // likely split again: look from the kinematics alone
      mj_kinematics(m, d);
      n = look(m, d, g);
      if (n > 1) {
        fine_step(m, d, n, g, logging);
        continue;
      }
      g->fine_last = 0;
      mj_step1(m, d);
    } else {
      mj_step1(m, d);
      n = look(m, d, g);
      if (n > 1) {
        fine_step(m, d, n, g, logging);
        continue;
      }
    }
    mj_step2(m, d);
    if (g->near && logging) {
      note(m, d, m->opt.timestep, g);
      if (g->touching) g->coarse_contact_steps++;
    }
  }
}

// ShuttleStepper.step for nstep steps with a fresh log. Returns 0 when nothing was logged
// (the log need not be read).
int guarded_step(mjModel* m, mjData* d, Guard* g, int nstep, int logging) {
  reset_log(g);
  guarded_steps(m, d, g, nstep, logging);
  return g->noted || g->substeps_taken;
}

_Thread_local jmp_buf* error_jump = NULL;
static _Thread_local char error_message[1024];

void on_error(const char* msg) {
  snprintf(error_message, sizeof(error_message), "%s", msg);
  longjmp(*error_jump, 1);
}

const char* badminton_twin_error_message(void) { return error_message; }

// ShuttleStepper.step for nstep steps (see guarded_step); -1 after a MuJoCo error.
int badminton_twin_guarded_step(mjModel* m, mjData* d, void* guard, int nstep, int logging) {
  Guard* g = (Guard*)guard;
  int changed = 0;
  GUARDED(g, m, changed = guarded_step(m, d, g, nstep, logging));
  return changed;
}

// A MuJoCo error raised inside a substep, for tests/test_native.py: the handler above must
// give the model its step back and report the message.
int badminton_twin_error_selftest(mjModel* m, Guard* g) {
  GUARDED(g, m, {
    g->dt = m->opt.timestep;
    m->opt.timestep = g->dt / 8;
    mju_error("badminton_twin: the error self-test");
  });
  return 0;
}

// mjNWARNING of the MuJoCo this was compiled against (the counters' row length)
int badminton_twin_nwarning(void) { return mjNWARNING; }
