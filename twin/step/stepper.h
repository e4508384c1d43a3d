// What twin/step/stepper.c (the contact-guarded step) shares with twin/step/serve_loops.c
// (the serve's loops around it): the Guard struct, the guarded step itself, and the handler
// of MuJoCo's fatal errors inside a call (GUARDED).
#ifndef BADMINTON_TWIN_STEPPER_H
#define BADMINTON_TWIN_STEPPER_H

#include <setjmp.h>
#include <stddef.h>

#include <mujoco/mujoco.h>

#define BADMINTON_TWIN_HIDDEN __attribute__((visibility("hidden")))

// The structs are declared once, as lists of fields: the C struct and the table of field
// offsets that twin/step/native.py compares with its ctypes declaration (_Guard, _Motion,
// _Record) before it uses the library (badminton_twin_*_layout).
#define AS_INT(n) int n;
#define AS_DBL(n) double n;
#define AS_ARR(n, k) double n[k];
#define AS_PTR(n) double* n;
#define OFFSET_OF(n) (int)offsetof(STRUCT, n),
#define OFFSET_OF_ARR(n, k) (int)offsetof(STRUCT, n),

// constants; the guard's state (ShuttleStepper.reset); the log of one call (zeroed by it);
// dt: the model's own step while substeps run (0 otherwise); then the contacts going on
// (ev: per part, cork then skirt, [start, duration, end, impulse x, y, z], ContactLog.open;
// kept between calls) and those that ended in this call (closed: rows of [part, start,
// duration, end, impulse x, y, z], at most MAX_CLOSED; more are counted in closed_lost). The serve's loops
// (serve_loops.c) let one log gather over many steps.
#define GUARD_FIELDS(I, D, A)                                                               \
  I(bed) I(cork) I(skirt) I(hold) I(sweet) I(body) I(vadr) I(substeps) I(feather_substeps) \
  A(bed_half, 3) D(cork_c) D(cork_r) D(z0) D(r0) D(z1) D(r1) D(reach)                       \
  D(guard_m) D(guard_steps) D(far_m) D(max_closing)                                         \
  D(gap_prev_cork) D(gap_prev_skirt) I(skip) I(since) I(near) I(fine_last)                  \
  I(touching) I(noted) I(substeps_taken) I(coarse_contact_steps) I(parts) I(has_first)       \
  I(first_part) I(has_last) D(first_time) A(first_point, 3) A(first_sweet, 3)               \
  D(first_speed) D(last_time) D(dt) I(error)                                                \
  A(ev, 12) A(ev_open, 2) I(n_closed) I(closed_lost) A(closed, 448)

#define MAX_CLOSED 64  // rows of Guard.closed (7 doubles each)

typedef struct {
  GUARD_FIELDS(AS_INT, AS_DBL, AS_ARR)
} Guard;

// ShuttleStepper.step for nstep steps, without the error handler (stepper.c): the call's log
// zeroed first (reset_log), then the steps (guarded_steps, which add to it)
BADMINTON_TWIN_HIDDEN int guarded_step(mjModel* m, mjData* d, Guard* g, int nstep, int logging);
BADMINTON_TWIN_HIDDEN void reset_log(Guard* g);
BADMINTON_TWIN_HIDDEN void guarded_steps(mjModel* m, mjData* d, Guard* g, int nstep, int logging);

// MuJoCo's fatal errors inside a call: MuJoCo's default handler would end the process
// (Python's bindings catch them only in their own calls), so the calls install one that
// jumps back out, give the model its own step back, and flag the error (g->error,
// badminton_twin_error_message); Python raises it as mujoco.FatalError.
BADMINTON_TWIN_HIDDEN extern _Thread_local jmp_buf* error_jump;
BADMINTON_TWIN_HIDDEN void on_error(const char* msg);

#define GUARDED(g, m, call)                                     \
  do {                                                          \
    jmp_buf here;                                               \
    jmp_buf* outer = error_jump;                                \
    void (*previous)(const char*) = mju_user_error;             \
    (g)->error = 0;                                             \
    if (setjmp(here)) {                                         \
      mju_user_error = previous;                                \
      error_jump = outer;                                       \
      if ((g)->dt > 0) {                                        \
        (m)->opt.timestep = (g)->dt;                            \
        (g)->dt = 0;                                            \
      }                                                         \
      (g)->error = 1;                                           \
      return -1;                                                \
    }                                                           \
    error_jump = &here;                                         \
    mju_user_error = on_error;                                  \
    call;                                                       \
    mju_user_error = previous;                                  \
    error_jump = outer;                                         \
  } while (0)

#endif  // BADMINTON_TWIN_STEPPER_H
