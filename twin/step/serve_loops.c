// The serve's loops around the guarded step (twin/step/stepper.c), in C: the motion phase
// of ServeRunner._motion (twin/serve.py) for an open-loop profile and the phase after the
// hit (_after_hit), and the fall of
// serve_timeline.simulate_fall. twin/step/serve_loops.py drives the first and holds the
// predicate of when a serve runs it (motion_runs_in_c); twin/step/native.py owns the
// structs' ctypes declarations (_Motion, _Record).
#include <math.h>
#include <string.h>

#include "stepper.h"

// The serve's phases of ServeRunner (twin/serve.py) around the guarded step, one loop:
// phase 0, _motion for an open-loop profile (its voltages read no sensor, so a noisy
// encoder changes nothing here: Python draws its noise, twin/step/serve_loops.py); phase 1,
// _after_hit (coast, then the proportional brake). The drive delay is a ring of n_delay
// commands (Python's delay line from its oldest, at delay_pos). The contact log gathers over
// the steps of one call; the loop notes the contact's looks of watch_contact for Python to
// take afterwards (first_contact_step, note_settled) and stops only where Python must look
// at once (a first contact whose settling look could come at its own step). Keep in step
// with _Motion in twin/step/native.py.
// inputs: the profile's voltages, the serve's recording (rows of nq), the loop's constants;
// in and out: the step, the next control period, the loop's state; out: the reason it
// stopped (0 the cap, 1 q crossed q_hit, 2 a buffer, 3 a contact for Python to watch, 4 a
// reading Python must take (a non-finite angle at a quantized encoder), 5 the log's rows
// nearly full), whether it logged something (then read the Guard), and the looks it went on
// past (first_seen, the step of a first contact, and the C loop's first_step for it;
// settled_at, the step the flight was read, and it: settle_v*, settle_w*; -1 for none).
// chain (phase 0): where the motion ends (the hit or a buffer, at step hit_i for hit_reason 1
// or 2) and no contact look must be taken there at once, the loop goes on with phase 1 as
// _after_hit sets it up (the brake from hit_i, or brake_delay_steps later after the hit; the
// last step min(n_max, max(hit_i, hit_step) + follow_steps)), and keeps what Python's end of
// the motion reads: hit_q, hit_vel, hit_time (the state at hit_i) and the loop's q_prev,
// qd_prev, t_prev then (hit_q_prev, ...). phase then reads 1; hit_reason 0: not chained.
#define MOTION_FIELDS(P, I, D)                                                              \
  P(u) P(r_qpos) P(r_qd) P(r_ucmd) P(r_uapp) P(delay)                                       \
  I(nu) I(i_start) I(n_ctrl) I(n_max) I(act) I(hq) I(hv) I(nq) I(logging)                   \
  I(phase) I(n_delay) I(i_brake) I(quantized) I(settle_steps) I(first_step) I(watching)     \
  I(want_first) D(q_hit) D(buffer_low) D(buffer_high) D(limit) D(brake_gain) I(i) I(k)     \
  I(delay_pos) I(in_buffer_after) I(touching) D(u_cmd) D(q_prev) D(qd_prev) D(t_prev)      \
  I(reason) I(changed) I(shuttle_body) I(spin_adr) D(grid_tol) I(first_seen) I(settled_at)   \
  D(settle_v0) D(settle_v1) D(settle_v2) D(settle_w0) D(settle_w1) D(settle_w2)              \
  I(chain) I(brake_delay_steps) I(hit_step) I(follow_steps) I(hit_i) I(hit_reason) D(hit_q)    \
  D(hit_vel) D(hit_time) D(hit_q_prev) D(hit_qd_prev) D(hit_t_prev)

typedef struct {
  MOTION_FIELDS(AS_PTR, AS_INT, AS_DBL)
} Motion;

#define STRUCT Motion
static const int motion_layout[] = {MOTION_FIELDS(OFFSET_OF, OFFSET_OF, OFFSET_OF)};
#undef STRUCT

// The field offsets of Motion into out[0..n); returns their count.
int badminton_twin_motion_layout(int* out, int n) {
  int count = (int)(sizeof(motion_layout) / sizeof(int));
  for (int k = 0; k < count && k < n; k++) out[k] = motion_layout[k];
  return count;
}

int badminton_twin_motion_size(void) { return (int)sizeof(Motion); }

// the command of this step: phase 0 the profile's (k-th period), phase 1 the brake's
static double command(const mjData* d, Motion* mo, int i, int* k, double u_cmd) {
  if (mo->phase == 0) {
    if ((i - mo->i_start) % mo->n_ctrl == 0) {
      u_cmd = *k < mo->nu ? mo->u[*k] : 0.0;
      (*k)++;
    }
    return u_cmd;
  }
  if (i < mo->i_brake) return 0.0;
  double b = -mo->brake_gain * d->qvel[mo->hv];  // min(limit, max(-limit, b)) of Python
  b = b > -mo->limit ? b : -mo->limit;
  return b < mo->limit ? b : mo->limit;
}

// The looks of watch_contact (twin/serve_contact.py) the loop takes itself and goes on past,
// for Python to take afterwards at their steps (twin/step/serve_loops.py: _looked_back): the
// first contact (its step, Python's min(i - 1, floor(t / dt + GRID_TOL_S)); only where the
// settling look cannot come at that same step) and the shuttle's flight once it has
// settled (its velocity as Twin.shuttle_com_velocity reads it, its angular velocity).
static int first_contact_step(const mjModel* m, const Guard* g, const Motion* mo, int i) {
  double f = floor(g->first_time / m->opt.timestep + mo->grid_tol);
  return (double)(i - 1) < f ? i - 1 : (int)f;
}

static void note_settled(const mjModel* m, mjData* d, Motion* mo, int i) {
  double v[6];
  mj_objectVelocity(m, d, mjOBJ_BODY, mo->shuttle_body, v, 0);
  mo->settle_v0 = v[3];
  mo->settle_v1 = v[4];
  mo->settle_v2 = v[5];
  mo->settle_w0 = d->qvel[mo->spin_adr];
  mo->settle_w1 = d->qvel[mo->spin_adr + 1];
  mo->settle_w2 = d->qvel[mo->spin_adr + 2];
  mo->settled_at = i;
}

static void serve_phase(mjModel* m, mjData* d, Guard* g, Motion* mo) {
  int i = mo->i, k = mo->k, pos = mo->delay_pos, reason = 0, noted = 0;
  int touching = mo->touching, in_after = mo->in_buffer_after;
  int first_known = !mo->want_first, watching = mo->watching, first_step = mo->first_step;
  mo->first_seen = mo->settled_at = -1;
  if (mo->phase == 0) mo->hit_reason = 0;
  double u_cmd = mo->u_cmd, q_prev = mo->q_prev, qd_prev = mo->qd_prev, t_prev = mo->t_prev;
  double limit = mo->limit;
  // a step closes at most two contacts per (sub)step noted
  int most = g->substeps > g->feather_substeps ? g->substeps : g->feather_substeps;
  int spare = 2 * (most > 1 ? most : 1);
  reset_log(g);
  while (i < mo->n_max) {
    if (g->n_closed > 0 && g->n_closed + spare > MAX_CLOSED) {
      reason = 5;
      break;
    }
    if (mo->phase == 0 && mo->quantized && (i - mo->i_start) % mo->n_ctrl == 0 &&
        !isfinite(d->qpos[mo->hq])) {
      reason = 4;  // Python's reading of it raises
      break;
    }
    u_cmd = command(d, mo, i, &k, u_cmd);
    double u_drive = u_cmd;
    if (mo->n_delay > 0) {  // delay.append(u_cmd); u_drive = delay.pop(0)
      u_drive = mo->delay[pos];
      mo->delay[pos] = u_cmd;
      pos = pos + 1 == mo->n_delay ? 0 : pos + 1;
    }
    d->ctrl[mo->act] = u_drive;
    mo->r_ucmd[i] = u_cmd;
    mo->r_uapp[i] = u_drive > limit ? limit : (u_drive < -limit ? -limit : u_drive);
    g->noted = 0;
    guarded_steps(m, d, g, 1, mo->logging);
    if (g->noted) {
      noted = 1;
      touching = g->touching;
    }
    i++;
    memcpy(mo->r_qpos + (size_t)i * mo->nq, d->qpos, sizeof(double) * mo->nq);
    double vel = d->qvel[mo->hv];
    mo->r_qd[i] = vel;
    double q = d->qpos[mo->hq];
    int buffer = q <= mo->buffer_low || q >= mo->buffer_high;
    int end = 0;  // phase 0: the motion ends here (1 the hit, 2 a buffer)
    if (mo->phase == 0) {
      if (q >= mo->q_hit && q_prev < mo->q_hit) {
        end = 1;
      } else if (buffer) {
        end = 2;
      }
      if (end && !mo->chain) {
        reason = end;
        break;
      }
    } else if (buffer) {
      in_after = 1;
    }
    int look = 0;
    if (!first_known && g->has_first) {  // the first contact: noted here, looked at later
      first_known = 1;
      int at = first_contact_step(m, g, mo, i);
      if (i - 1 - at < mo->settle_steps) {
        mo->first_seen = i;
        first_step = at;
        watching = 1;
      } else {
        look = 1;
      }
    }
    if (end && look) {  // Python looks at the contact here, then sets up the phase after the hit
      reason = end;
      break;
    }
    if (!look && watching && !touching && i - 1 - first_step >= mo->settle_steps) {
      note_settled(m, d, mo, i);  // the flight read; nothing more to watch
      watching = 0;
    }
    if (end) {  // chained: the motion's end as Python reads it, then _after_hit's phase
      mo->hit_i = i;
      mo->hit_reason = end;
      mo->hit_q = q;
      mo->hit_vel = vel;
      mo->hit_time = d->time;
      mo->hit_q_prev = q_prev;
      mo->hit_qd_prev = qd_prev;
      mo->hit_t_prev = t_prev;
      mo->phase = 1;
      mo->i_brake = end == 2 ? i : i + mo->brake_delay_steps;
      int last = (i > mo->hit_step ? i : mo->hit_step) + mo->follow_steps;
      mo->n_max = last < mo->n_max ? last : mo->n_max;
    }
    q_prev = q;
    qd_prev = vel;
    t_prev = d->time;
    if (look) {
      reason = 3;
      break;
    }
  }
  g->noted = noted;
  mo->i = i;
  mo->k = k;
  mo->delay_pos = pos;
  mo->in_buffer_after = in_after;
  mo->touching = touching;
  mo->u_cmd = u_cmd;
  mo->q_prev = q_prev;
  mo->qd_prev = qd_prev;
  mo->t_prev = t_prev;
  mo->reason = reason;
  mo->changed = noted || g->substeps_taken;
  mo->first_step = first_step;
}

// A phase of the serve (see serve_phase); -1 after a MuJoCo error (the serve is then given
// up: Python raises it).
int badminton_twin_serve_phase(mjModel* m, mjData* d, Guard* g, Motion* mo) {
  GUARDED(g, m, serve_phase(m, d, g, mo));
  return 0;
}

// The same for the Python module's fast call (twin/step/plugin.c), on untyped struct addresses.
int badminton_twin_serve_phase_at(mjModel* m, mjData* d, void* g, void* mo) {
  return badminton_twin_serve_phase(m, d, (Guard*)g, (Motion*)mo);
}

// The controller-independent fall of serve_timeline.simulate_fall: for i in [first, last],
// record state i (qpos row, the hit joint's qdot, MuJoCo's warning counters, the state of
// `spec`), then take the guarded step if i < step_below. Keep in step with _Record in
// twin/step/native.py.
#define RECORD_FIELDS(P, I) \
  P(qpos) P(qdot) P(states) P(counts) I(nq) I(hv) I(nstate) I(spec) I(first) I(last) I(step_below)

#define AS_VOID(n) void* n;
typedef struct {
  RECORD_FIELDS(AS_VOID, AS_INT)
} Record;

#define STRUCT Record
static const int record_layout[] = {RECORD_FIELDS(OFFSET_OF, OFFSET_OF)};
#undef STRUCT

int badminton_twin_record_layout(int* out, int n) {
  int count = (int)(sizeof(record_layout) / sizeof(int));
  for (int k = 0; k < count && k < n; k++) out[k] = record_layout[k];
  return count;
}

int badminton_twin_record_size(void) { return (int)sizeof(Record); }

static void record_steps(mjModel* m, mjData* d, Guard* g, const Record* r) {
  double* qpos = (double*)r->qpos;
  double* qdot = (double*)r->qdot;
  double* states = (double*)r->states;
  long long* counts = (long long*)r->counts;
  for (int i = r->first; i <= r->last; i++) {
    memcpy(qpos + (size_t)i * r->nq, d->qpos, sizeof(double) * r->nq);
    qdot[i] = d->qvel[r->hv];
    for (int k = 0; k < mjNWARNING; k++) counts[(size_t)i * mjNWARNING + k] = d->warning[k].number;
    mj_getState(m, d, states + (size_t)i * r->nstate, r->spec);
    if (i < r->step_below) guarded_step(m, d, g, 1, 0);
  }
}

// -1 after a MuJoCo error.
int badminton_twin_record_steps(mjModel* m, mjData* d, Guard* g, const Record* r) {
  GUARDED(g, m, record_steps(m, d, g, r));
  return 0;
}
