/* The guard's hot path in C: the substep meter's loop (detectors/substeps.py holds the numpy
   reference and says what is metered and why) and the snapshot read with the detectors'
   quick test (detectors/snapshot.py, DetectorSuite.clean_at_a_glance in detectors/guard.py).
   One call steps every substep of an env step and updates the meter's outputs; one call
   reads a snapshot and tests it against the one read before. On a clean step the guard then
   costs a few microseconds, not dozens of numpy calls.

   MuJoCo errors: mj_step reports a fatal error through the log handler and must not return
   into it. As the Python bindings do, a thread-local handler longjmps back here; the call then
   returns -1 with the message in `error` and Python raises mujoco.FatalError, so an error in
   a metered step surfaces exactly as it would from mujoco.mj_step. */
/* Python.h first, as the C API asks: this file is also the extension module that Python calls
   (the sg_py_* functions at the end); a call through it costs a few dozen nanoseconds, a ctypes
   call a few hundred, which on a 6 us env step is the difference that matters. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <setjmp.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <mujoco/mujoco.h>

/* MuJoCo's per-thread log handler (what the Python bindings use): resolved by the loader. */
typedef mjfLogHandler (*sg_set_tls_handler)(mjfLogHandler);
typedef mjfLogHandler (*sg_get_handler)(void);

typedef struct {
  const mjModel* m;
  mjData* d;
  sg_set_tls_handler set_tls_handler;
  sg_get_handler get_global_handler;
  int nq, nv, nlin;
  int rk4;         /* RK4 leaves its last stage's constraint force: actuators only */
  int gravcomp;    /* add qfrc_gravcomp * gravcomp_mask */
  int plain;       /* linear coordinates are qpos[0:nlin] = qvel dofs [0:nlin] */
  double h;
  const int64_t* lin_qpos;
  const int64_t* lin_dof;
  const double* gravcomp_mask;  /* nv */
  double* out;                  /* work | constraint work | error (nlin) | slack (nlin) */
  double* q_start;              /* nq */
  double* vsum;                 /* nv: sum of end velocities (RK4: trapezoid means) */
  double* dvabs;                /* nv: sum |v_after - v_before| (RK4 slack) */
  double* vbefore;              /* nv scratch */
  double work_actuators, work_constraints;
  int64_t substeps;               /* in this env step; 0 = the next call opens one */
  char error[1024];
} sg_meter;

static _Thread_local jmp_buf sg_jump;
static _Thread_local char sg_message[1024];
static _Thread_local mjfLogHandler sg_forward;

static void sg_log_handler(const mjLogMessage* msg) {
  if (msg->level != mjLOG_ERROR) {
    if (sg_forward != NULL) sg_forward(msg);
    return;
  }
  if (msg->func != NULL) {
    snprintf(sg_message, sizeof(sg_message), "%s: %s", msg->func, msg->subject);
  } else {
    snprintf(sg_message, sizeof(sg_message), "%s", msg->subject);
  }
  longjmp(sg_jump, 1);
}

static void sg_outputs(sg_meter* s) {
  const mjData* d = s->d;
  double half_h = 0.5 * s->h;
  s->out[0] = half_h * (s->work_actuators + s->work_constraints);
  s->out[1] = half_h * s->work_constraints;
  double* err = s->out + 2;
  double* slack = s->out + 2 + s->nlin;
  for (int i = 0; i < s->nlin; i++) {
    int64_t q = s->plain ? i : s->lin_qpos[i];
    int64_t v = s->plain ? i : s->lin_dof[i];
    err[i] = (d->qpos[q] - s->q_start[q]) - s->h * s->vsum[v];
    slack[i] = s->rk4 ? half_h * s->dvabs[v] : 0.0;
  }
}

/* Steps `n` substeps, metering each; returns 0, or -1 on a MuJoCo error (message in
   s->error). */
int sg_simulate(sg_meter* s, int n) {
  const mjModel* m = s->m;
  mjData* d = s->d;
  int nv = s->nv;
  if (s->substeps == 0) {
    memcpy(s->q_start, d->qpos, sizeof(double) * s->nq);
    memset(s->vsum, 0, sizeof(double) * nv);
    memset(s->dvabs, 0, sizeof(double) * nv);
    s->work_actuators = 0.0;
    s->work_constraints = 0.0;
  }
  mjfLogHandler volatile previous = NULL;  /* volatile: read after a longjmp */
  if (s->set_tls_handler != NULL) {
    previous = s->set_tls_handler(sg_log_handler);
    /* warnings go where they went before: an outer thread handler, else the global one */
    sg_forward = previous != NULL ? previous : s->get_global_handler();
  }
  /* volatile: read after a longjmp */
  volatile int failed = 0;
  if (setjmp(sg_jump) == 0) {
    for (int k = 0; k < n; k++) {
      memcpy(s->vbefore, d->qvel, sizeof(double) * nv);
      mj_step(m, d);
      const double* v = d->qvel;
      const double* vb = s->vbefore;
      const double* fa = d->qfrc_actuator;
      const double* fc = d->qfrc_constraint;
      double wa = 0.0, wc = 0.0;
      if (s->rk4) {
        for (int i = 0; i < nv; i++) {
          double both = vb[i] + v[i];
          wa += fa[i] * both;
          s->vsum[i] += 0.5 * both;
          s->dvabs[i] += fabs(v[i] - vb[i]);
        }
      } else {
        for (int i = 0; i < nv; i++) {
          double both = vb[i] + v[i];
          wa += fa[i] * both;
          wc += fc[i] * both;
          s->vsum[i] += v[i];
        }
      }
      if (s->gravcomp) {
        const double* fg = d->qfrc_gravcomp;
        for (int i = 0; i < nv; i++) wa += fg[i] * s->gravcomp_mask[i] * (vb[i] + v[i]);
      }
      s->work_actuators += wa;
      s->work_constraints += wc;
      s->substeps++;
    }
    /* as in gymnasium: force-related outputs (cacc, cfrc) for whoever reads them */
    mj_rnePostConstraint(m, d);
  } else {
    failed = 1;
  }
  if (s->set_tls_handler != NULL) s->set_tls_handler(previous);
  if (failed) {
    memcpy(s->error, sg_message, sizeof(s->error));
    s->error[sizeof(s->error) - 1] = '\0';
    return -1;
  }
  sg_outputs(s);
  return 0;
}

/* The struct's size, so that the loader can check its ctypes mirror. */
int64_t sg_meter_size(void) { return (int64_t)sizeof(sg_meter); }

/* ---- snapshot read and quick test ------------------------------------------------------ */

/* Bits of sg_read's result: which quick test failed (0: clean at a glance, but for what only
   Python sees: the action, observation and reward). */
enum {
  SG_NO_PREVIOUS = 1,  /* first read, or the test is off */
  SG_STATE = 2,        /* weighted state norm (huge values, velocity limits, exact kinematics) */
  SG_CONTACT = 4,      /* a contact deeper than its pair's penetration alarm */
  SG_MOVED = 8,        /* a geom moved past its tunnelling trigger, or a contact is deep:
                          Python's tunnelling shortcut decides */
  SG_KINEMATICS = 16,  /* RK4: a displacement beyond its tolerance and slack */
  SG_ENERGY = 32,      /* energy residual over tolerance, or constraint work unresolved */
  SG_WARNINGS = 64,    /* a MuJoCo warning counter changed */
  SG_TIME = 128,       /* simulated time did not advance by one env step */
  SG_INPUTS = 256,     /* the action, observation or reward is non-finite or huge */
  SG_UNCHECKED = 512,  /* an action, observation or reward C cannot read: Python tests it */
  SG_RING_ACTION = 1024,  /* the capsule ring's action row is not written: Python writes it */
};

/* The capsule ring (detectors/capsule.py's StateRing owns it): the read pushes the state after
   each step and its action, so that a ring costs a copy, not a Python call. */
typedef struct {
  double* states;               /* rows x state_size */
  double* actions;              /* rows x action_size */
  int64_t* frames;              /* rows: the frame of the step each row is the result of */
  uint8_t* starts;              /* rows: 1 = a reset state (no step led to it) */
  int64_t rows, state_size, action_size;
  int spec;                     /* mj_getState's signature */
  int64_t head, count;          /* the next row to write; rows written, up to `rows` */
} sg_ring;

typedef struct {
  const mjModel* m;
  mjData* d;
  mjData* pose;                 /* private MjData for end-of-step poses, or NULL */
  sg_meter* meter;              /* the substep meter stepping d, or NULL */
  int64_t nparts;
  const int64_t* part_address;  /* where each part of the flat snapshot is read from */
  const int64_t* part_length;
  int64_t size;                 /* of the flat snapshot */
  int mocap;
  int flex;
  double floor;                 /* contacts no deeper are left out of the snapshot */
  /* outputs of the last read */
  double max_depth;
  double energy;
  int64_t kept;                 /* contacts deeper than the floor */
  /* quick test */
  int glance;
  const double* state_weight;   /* size */
  int penetration;
  const double* alarm;          /* ngeom x ngeom */
  int ngeom;
  int tunnels;                  /* tunnelling.paths_to_cast's triggers and broad phase: */
  int64_t positions_at;         /* ngeom geom centres, 3 numbers each */
  const double* jump_sq;        /* per geom: squared move that triggers a check (inf: never) */
  const double* enter_depth;    /* ngeom x ngeom */
  const double* thickness;      /* per geom */
  const double* rbound;         /* per geom */
  const int64_t* candidate_ptr; /* ngeom + 1: g's candidates are */
  const int64_t* candidate_idx; /* candidate_idx[candidate_ptr[g] : candidate_ptr[g + 1]] */
  double min_thickness, min_enter;
  double* moved_sq;             /* ngeom scratch */
  int64_t orientations_at;      /* ngeom row-major rotations, 9 numbers each */
  const double* box_centre;     /* ngeom x 3: bounding box in the geom's frame */
  const double* box_half;
  const double* prev_orientations;  /* set per test */
  const double* now_orientations;
  /* the kept contacts of the last read, up to `capacity` */
  int64_t capacity;
  double* kept_depth;
  int* kept_geom;               /* capacity x 2 */
  int* kept_exclude;
  int kinematics;               /* RK4's own test (exact integrators: in state_weight) */
  int64_t error_at, slack_at, nlin;
  const double* kinematics_tol; /* nlin */
  double slack_scale;
  int energy_check;
  int metered;                  /* work from the meter; else the end-of-step estimate: */
  int64_t force_at, nforce;     /* actuator forces in the flat snapshot */
  const double* work_gear;      /* nforce */
  const int64_t* work_index;    /* nforce: the flat index of each actuator's coordinate */
  int exact;
  int64_t work_at, kinetic_at;
  double tol_j, reset_tol_j, consistency_ratio;
  int instability;
  double step_time, time_tol;
  double huge, huge_sq;         /* the instability limit on |x| and on |action|^2, |obs|^2 */
  sg_ring* ring;                /* pushed on each step's read, or NULL */
  /* the previous read */
  const double* prev_flat;
  int prev_after_reset;
  double prev_time, prev_energy;
  int prev_warnings[mjNWARNING];
} sg_reader;

/* Can g's centre path have come within reach of candidate h (tunnelling.paths_to_cast's
   broad phase)? Slightly generous at the boundary, and yes when anything is not finite:
   Python's shortcut then decides exactly. */
static int sg_near(const sg_reader* r, const double* p0, const double* p1, int64_t g,
                   int64_t h) {
  double rel0[3], d[3], dd = 0.0, rd = 0.0;
  for (int k = 0; k < 3; k++) {
    rel0[k] = p0[3 * g + k] - p0[3 * h + k];
    d[k] = (p1[3 * g + k] - p1[3 * h + k]) - rel0[k];
    dd += d[k] * d[k];
    rd += rel0[k] * d[k];
  }
  double t = -rd / (dd > 1e-300 ? dd : 1e-300);
  if (t != t) return 1;
  t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
  double near = 0.0;
  for (int k = 0; k < 3; k++) {
    double c = rel0[k] + t * d[k];
    near += c * c;
  }
  double reach = r->rbound[h] + sqrt(r->moved_sq[h]);
  if (near > reach * reach * (1.0 + 1e-9)) return 0;
  /* narrow phase: the path in h's own frame (row vector times rotation) against h's
     bounding box, a slab test with the box widened by a hair */
  const double* m0 = r->prev_orientations + 9 * h;
  const double* m1 = r->now_orientations + 9 * h;
  const double* centre = r->box_centre + 3 * h;
  const double* half = r->box_half + 3 * h;
  double enter = -INFINITY, leave = INFINITY;
  for (int k = 0; k < 3; k++) {
    double a = 0.0, b = 0.0;
    for (int j = 0; j < 3; j++) {
      a += (p0[3 * g + j] - p0[3 * h + j]) * m0[3 * j + k];
      b += (p1[3 * g + j] - p1[3 * h + j]) * m1[3 * j + k];
    }
    a -= centre[k];
    b -= centre[k];
    double w = half[k] * (1.0 + 1e-9) + 1e-12;
    double dk = b - a;
    if (a != a || b != b) return 1;
    if (dk == 0.0) {
      if (fabs(a) > w) return 0;
      continue;
    }
    double t1 = (-w - a) / dk, t2 = (w - a) / dk;
    double lo = t1 < t2 ? t1 : t2, hi = t1 < t2 ? t2 : t1;
    if (lo > enter) enter = lo;
    if (hi < leave) leave = hi;
  }
  return enter <= leave && leave >= 0.0 && enter <= 1.0;
}

/* True when tunnelling.paths_to_cast may find a path to cast: a geom that moved farther than
   its trigger past a thin enough candidate, or a contact deep enough for a centre to be in,
   and the path comes within the candidate's reach. Otherwise it returns None for sure. */
static int sg_may_tunnel(sg_reader* r, const double* now, const double* before) {
  r->prev_orientations = before + r->orientations_at;
  r->now_orientations = now + r->orientations_at;
  const double* p1 = now + r->positions_at;
  const double* p0 = before + r->positions_at;
  int64_t n = r->ngeom;
  double most = 0.0;
  for (int64_t g = 0; g < n; g++) {
    double dx = p1[3 * g] - p0[3 * g], dy = p1[3 * g + 1] - p0[3 * g + 1];
    double dz = p1[3 * g + 2] - p0[3 * g + 2];
    double m = dx * dx + dy * dy + dz * dz;
    if (m != m) return 1;
    r->moved_sq[g] = m;
    if (m > most) most = m;
  }
  for (int64_t g = 0; g < n; g++) {
    double m = r->moved_sq[g];
    if (!(m > r->jump_sq[g])) continue;
    for (int64_t k = r->candidate_ptr[g]; k < r->candidate_ptr[g + 1]; k++) {
      int64_t h = r->candidate_idx[k];
      if (4.0 * r->thickness[h] * r->thickness[h] < m && sg_near(r, p0, p1, g, h)) return 1;
    }
  }
  if (!(r->max_depth >= r->min_thickness && r->max_depth + sqrt(most) >= r->min_enter)) {
    return 0;
  }
  const mjData* d = r->d;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* c = d->contact + i;
    double depth = c->includemargin - c->dist;
    int g0 = c->geom[0], g1 = c->geom[1];
    if (!(depth > r->floor) || c->exclude != 0 || g0 < 0 || g1 < 0) continue;
    if (depth + sqrt(r->moved_sq[g0]) >= r->enter_depth[(int64_t)g0 * n + g1]
        && sg_near(r, p0, p1, g0, g1)) return 1;
    if (depth + sqrt(r->moved_sq[g1]) >= r->enter_depth[(int64_t)g1 * n + g0]
        && sg_near(r, p0, p1, g1, g0)) return 1;
  }
  return 0;
}

static int sg_quick_test(sg_reader* r, const double* now, double time) {
  const double* before = r->prev_flat;
  int flags = 0;
  double sum = 0.0;
  /* only weighted elements: an unmetered env's work is NaN, and 0 * NaN would fail the test
     on every step */
  for (int64_t i = 0; i < r->size; i++) {
    double w = r->state_weight[i];
    if (w != 0.0) sum += now[i] * now[i] * w;
  }
  if (!(sum <= 1.0)) flags |= SG_STATE;
  int deep = r->max_depth > r->floor;
  if (deep && r->penetration) {
    const mjData* d = r->d;
    for (int i = 0; i < d->ncon; i++) {
      const mjContact* c = d->contact + i;
      double depth = c->includemargin - c->dist;
      int g0 = c->geom[0], g1 = c->geom[1];
      if (depth > r->floor && c->exclude == 0 && g0 >= 0 && g1 >= 0
          && depth > r->alarm[(int64_t)g0 * r->ngeom + g1]) {
        flags |= SG_CONTACT;
        break;
      }
    }
  }
  if (r->tunnels && sg_may_tunnel(r, now, before)) flags |= SG_MOVED;
  if (r->kinematics) {
    for (int64_t i = 0; i < r->nlin; i++) {
      double bound = r->kinematics_tol[i] + r->slack_scale * now[r->slack_at + i];
      if (!(fabs(now[r->error_at + i]) <= bound)) {
        flags |= SG_KINEMATICS;
        break;
      }
    }
  }
  if (r->energy_check) {
    double work = now[r->work_at];
    if (!r->metered) {
      work = 0.0;
      for (int64_t i = 0; i < r->nforce; i++) {
        int64_t q = r->work_index[i];
        work += now[r->force_at + i] * r->work_gear[i] * (now[q] - before[q]);
      }
    }
    double residual = r->energy - r->prev_energy - work;
    double tol = r->prev_after_reset ? r->reset_tol_j : r->tol_j;
    if (!(residual <= tol)) {
      flags |= SG_ENERGY;
    } else if (r->exact) {
      double constraint = now[r->work_at + 1];
      double room = before[r->kinetic_at] + now[r->kinetic_at] + tol + fabs(work - constraint);
      if (constraint > r->consistency_ratio * room) flags |= SG_ENERGY;
    }
  }
  if (r->instability) {
    for (int w = 0; w < mjNWARNING; w++) {
      if (r->d->warning[w].number != r->prev_warnings[w]) {
        flags |= SG_WARNINGS;
        break;
      }
    }
    if (fabs(time - r->prev_time - r->step_time) > r->time_tol) flags |= SG_TIME;
  }
  return flags;
}

/* Closes the meter's env step (SubstepMeter.finish), then fills `flat` (r->size doubles)
   from MjData, with MuJoCo's energies and the end-of-step poses computed first; then, if the quick test is on and there was a previous read, tests
   it against that one. Returns the failed tests' bits (sg_read's enum), 0 when clean. */
int sg_read(sg_reader* r, double* flat, int after_reset) {
  const mjModel* m = r->m;
  mjData* d = r->d;
  if (r->meter != NULL) {  /* SubstepMeter.finish: close the env step being read */
    sg_meter* s = r->meter;
    if (s->substeps == 0) {  /* no metered substep: work unknown, no displacement judged */
      s->out[0] = s->out[1] = NAN;
      memset(s->out + 2, 0, sizeof(double) * 2 * s->nlin);
    }
    s->substeps = 0;
  }
  mj_energyPos(m, d);
  mj_energyVel(m, d);
  if (r->pose != NULL) {
    mjData* pose = r->pose;
    memcpy(pose->qpos, d->qpos, sizeof(double) * m->nq);
    if (r->mocap) {
      memcpy(pose->mocap_pos, d->mocap_pos, sizeof(double) * 3 * m->nmocap);
      memcpy(pose->mocap_quat, d->mocap_quat, sizeof(double) * 4 * m->nmocap);
    }
    mj_kinematics(m, pose);
  }
  double* at = flat;
  for (int64_t k = 0; k < r->nparts; k++) {
    memcpy(at, (const double*)(intptr_t)r->part_address[k],
           sizeof(double) * r->part_length[k]);
    at += r->part_length[k];
  }
  double max_depth = 0.0;
  int64_t kept = 0;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* c = d->contact + i;
    double depth = c->includemargin - c->dist;
    if (i == 0 || depth > max_depth) max_depth = depth;
    if (depth > r->floor && (!r->flex || (c->geom[0] >= 0 && c->geom[1] >= 0))) {
      if (kept < r->capacity) {
        r->kept_depth[kept] = depth;
        r->kept_geom[2 * kept] = c->geom[0];
        r->kept_geom[2 * kept + 1] = c->geom[1];
        r->kept_exclude[kept] = c->exclude;
      }
      kept++;
    }
  }
  r->max_depth = max_depth;
  r->kept = kept;
  r->energy = d->energy[0] + d->energy[1];
  int flags = SG_NO_PREVIOUS;
  if (r->glance && r->prev_flat != NULL) flags = sg_quick_test(r, flat, d->time);
  r->prev_flat = flat;
  r->prev_after_reset = after_reset;
  r->prev_time = d->time;
  r->prev_energy = r->energy;
  for (int w = 0; w < mjNWARNING; w++) r->prev_warnings[w] = d->warning[w].number;
  return flags;
}

int64_t sg_reader_size(void) { return (int64_t)sizeof(sg_reader); }

/* ---- the Python module ------------------------------------------------------------------ */

/* |x|^2 of a float buffer into *out (NaN if it holds one): 1; 0 when `obj` is no C-contiguous
   buffer of float64 or float32 (the caller marks the input unchecked and Python decides). A
   Python float (numpy's float64 is one) is its own square. */
/* A C-contiguous buffer of `obj` and its item format as one letter (a byte-order prefix
   '=', '@' or '<' dropped; 0 for anything longer): 1, the view to release after; 0 when it
   has none (the error cleared). */
static int sg_buffer(PyObject* obj, Py_buffer* view, char* kind) {
  if (!PyObject_CheckBuffer(obj)) return 0;
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    return 0;
  }
  const char* f = view->format != NULL ? view->format : "B";
  if (f[0] == '=' || f[0] == '@' || f[0] == '<') f++;
  *kind = f[1] == '\0' ? f[0] : 0;
  return 1;
}

static int sg_is_int(char k) {
  return k != 0 && strchr("bBhHiIlLqQ?", k) != NULL;
}

static int sg_square_norm(PyObject* obj, double* out) {
  if (PyFloat_Check(obj)) {
    double x = PyFloat_AS_DOUBLE(obj);
    *out = x * x;
    return 1;
  }
  if (PyLong_Check(obj)) {  /* as instability.square_norm: not a float, nothing to test */
    *out = 0.0;
    return 1;
  }
  Py_buffer view;
  char k;
  if (!sg_buffer(obj, &view, &k)) return 0;
  int ok = 1;
  double sum = 0.0;
  if (k == 'd' && view.itemsize == 8) {
    const double* x = (const double*)view.buf;
    for (Py_ssize_t i = 0; i < view.len / 8; i++) sum += x[i] * x[i];
  } else if (k == 'f' && view.itemsize == 4) {
    const float* x = (const float*)view.buf;
    for (Py_ssize_t i = 0; i < view.len / 4; i++) sum += (double)x[i] * (double)x[i];
  } else if (!sg_is_int(k)) {  /* integers: 0, as instability.square_norm */
    ok = 0;
  }
  PyBuffer_Release(&view);
  *out = sum;
  return ok;
}

/* The instability detector's tests of what only Python holds (DetectorSuite.run_tested):
   SG_INPUTS when one fails, SG_UNCHECKED when C cannot read one. */
static int sg_test_inputs(const sg_reader* r, PyObject* action, PyObject* observation,
                          PyObject* reward) {
  double sq;
  int flags = 0;
  if (!sg_square_norm(action, &sq)) flags |= SG_UNCHECKED;
  else if (!(sq <= r->huge_sq)) return SG_INPUTS;
  if (!sg_square_norm(observation, &sq)) flags |= SG_UNCHECKED;
  else if (!(sq <= r->huge_sq)) return SG_INPUTS;
  if (reward != Py_None) {
    if (!PyFloat_Check(reward)) return flags | SG_UNCHECKED;
    if (!(fabs(PyFloat_AS_DOUBLE(reward)) <= r->huge)) return SG_INPUTS;
  }
  return flags;
}

static void* sg_address(PyObject* obj) { return PyLong_AsVoidPtr(obj); }

/* Copies `obj`, a C-contiguous float64 or float32 buffer of exactly n numbers, into `to` as
   doubles: 1; 0 (nothing written) for anything else. */
static int sg_copy_floats(PyObject* obj, double* to, int64_t n) {
  Py_buffer view;
  if (PyLong_Check(obj) && n == 1) {  /* a Discrete action */
    double x = PyLong_AsDouble(obj);
    if (x == -1.0 && PyErr_Occurred()) {
      PyErr_Clear();
      return 0;
    }
    to[0] = x;
    return 1;
  }
  char k;
  if (!sg_buffer(obj, &view, &k)) return 0;
  int copied = 0;
  if (view.len == (Py_ssize_t)view.itemsize * n) {
    if (k == 'd' && view.itemsize == 8) {
      memcpy(to, view.buf, sizeof(double) * n);
      copied = 1;
    } else if (k == 'f' && view.itemsize == 4) {
      const float* x = (const float*)view.buf;
      for (int64_t i = 0; i < n; i++) to[i] = (double)x[i];
      copied = 1;
    } else if ((k == 'q' || k == 'l') && view.itemsize == 8) {  /* int64 */
      const int64_t* x = (const int64_t*)view.buf;
      for (int64_t i = 0; i < n; i++) to[i] = (double)x[i];
      copied = 1;
    }
  }
  PyBuffer_Release(&view);
  return copied;
}

/* simulate(meter address, ctrl, n) -> 0 | -1 (MuJoCo error: in the struct's `error`) | -2
   (`ctrl` is no float buffer of nu numbers, nothing ran: copy it into MjData.ctrl and call
   again with None). gymnasium's _step_mujoco_simulation: ctrl into MjData, n metered
   substeps, mj_rnePostConstraint. */
static PyObject* sg_py_simulate(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  if (nargs != 3) {
    PyErr_SetString(PyExc_TypeError, "simulate(meter, ctrl, n) takes 3 arguments");
    return NULL;
  }
  sg_meter* s = (sg_meter*)sg_address(args[0]);
  long n = PyLong_AsLong(args[2]);
  if ((s == NULL || n == -1) && PyErr_Occurred()) return NULL;
  PyObject* ctrl = args[1];
  if (ctrl != Py_None && !sg_copy_floats(ctrl, s->d->ctrl, s->m->nu)) {
    return PyLong_FromLong(-2);
  }
  return PyLong_FromLong(sg_simulate(s, (int)n));
}

/* read(reader address, flat address, flat, frame, after_reset, action, observation, reward,
   proto) -> (Snapshot | None, failed bits). `proto` = (Snapshot type, layout, empty depth,
   empty geom pairs, empty excludes). The snapshot is built here when no contact was kept
   (None otherwise: Python copies the kept contacts out). With `action` None (a reset) the
   inputs are not tested and the ring is not pushed. */
static PyObject* sg_py_read(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  (void)self;
  if (nargs != 9) {
    PyErr_SetString(PyExc_TypeError, "read() takes 9 arguments");
    return NULL;
  }
  sg_reader* r = (sg_reader*)sg_address(args[0]);
  double* flat = (double*)sg_address(args[1]);
  if ((r == NULL || flat == NULL) && PyErr_Occurred()) return NULL;
  PyObject* proto = args[8];
  if (!PyTuple_Check(proto) || PyTuple_GET_SIZE(proto) != 5) {
    PyErr_SetString(PyExc_TypeError, "read(): proto must be a 5-tuple");
    return NULL;
  }
  int after_reset = PyObject_IsTrue(args[4]);
  if (after_reset < 0) return NULL;
  int failed = sg_read(r, flat, after_reset);
  if (failed == 0 && r->instability && args[5] != Py_None) {
    failed = sg_test_inputs(r, args[5], args[6], args[7]);
  } else if (r->instability && args[5] != Py_None) {
    failed |= SG_UNCHECKED;  /* a slow path runs anyway; Python tests what it needs */
  }
  sg_ring* g = r->ring;
  if (g != NULL && args[5] != Py_None) {
    long long frame = PyLong_AsLongLong(args[3]);
    if (frame == -1 && PyErr_Occurred()) return NULL;
    g->frames[g->head] = (int64_t)frame;
    g->starts[g->head] = 0;
    mj_getState(r->m, r->d, g->states + g->head * g->state_size, g->spec);
    if (!sg_copy_floats(args[5], g->actions + g->head * g->action_size, g->action_size)) {
      failed |= SG_RING_ACTION;
    }
    g->head = g->head + 1 == g->rows ? 0 : g->head + 1;
    if (g->count < g->rows) g->count++;
  }
  PyObject* snapshot = Py_None;
  Py_INCREF(Py_None);
  if (r->kept == 0) {
    PyTypeObject* type = (PyTypeObject*)PyTuple_GET_ITEM(proto, 0);
    int numbers[mjNWARNING];
    for (int w = 0; w < mjNWARNING; w++) numbers[w] = r->d->warning[w].number;
    PyObject* warnings = PyBytes_FromStringAndSize((const char*)numbers, sizeof(numbers));
    PyObject* time = PyFloat_FromDouble(r->d->time);
    PyObject* energy = PyFloat_FromDouble(r->energy);
    PyObject* depth = PyFloat_FromDouble(r->max_depth);
    PyObject* made = type->tp_alloc(type, 11);
    if (warnings == NULL || time == NULL || energy == NULL || depth == NULL || made == NULL) {
      Py_XDECREF(warnings);
      Py_XDECREF(time);
      Py_XDECREF(energy);
      Py_XDECREF(depth);
      Py_XDECREF(made);
      Py_DECREF(Py_None);
      return NULL;
    }
    PyObject* items[11] = {args[3], time, energy, args[2], PyTuple_GET_ITEM(proto, 1), depth,
                           PyTuple_GET_ITEM(proto, 2), PyTuple_GET_ITEM(proto, 3),
                           PyTuple_GET_ITEM(proto, 4), warnings,
                           after_reset ? Py_True : Py_False};
    /* the new references (time, energy, depth, warnings) pass to the tuple; the rest gain one */
    for (int k = 0; k < 11; k++) {
      if (items[k] != time && items[k] != energy && items[k] != depth && items[k] != warnings) {
        Py_INCREF(items[k]);
      }
      PyTuple_SET_ITEM(made, k, items[k]);
    }
    Py_DECREF(Py_None);
    snapshot = made;
  }
  PyObject* result = PyTuple_New(2);
  PyObject* bits = PyLong_FromLong(failed);
  if (result == NULL || bits == NULL) {
    Py_XDECREF(result);
    Py_XDECREF(bits);
    Py_DECREF(snapshot);
    return NULL;
  }
  PyTuple_SET_ITEM(result, 0, snapshot);
  PyTuple_SET_ITEM(result, 1, bits);
  return result;
}

static PyObject* sg_py_sizes(PyObject* self, PyObject* unused) {
  (void)self;
  (void)unused;
  return Py_BuildValue("(LLL)", (long long)sizeof(sg_meter), (long long)sizeof(sg_reader),
                       (long long)sizeof(sg_ring));
}

static PyMethodDef sg_methods[] = {
    {"simulate", (PyCFunction)(void (*)(void))sg_py_simulate, METH_FASTCALL,
     "simulate(meter, ctrl, n) -> 0 | -1 (MuJoCo error) | -2 (ctrl not read)"},
    {"read", (PyCFunction)(void (*)(void))sg_py_read, METH_FASTCALL,
     "read(reader, flat address, flat, frame, after_reset, action, observation, reward, "
     "proto) -> (Snapshot | None, failed)"},
    {"sizes", sg_py_sizes, METH_NOARGS, "(sizeof sg_meter, sizeof sg_reader, sizeof sg_ring)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef sg_module = {
    PyModuleDef_HEAD_INIT, "_hot_path", "simguard's guard hot path (detectors/native)", -1,
    sg_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__hot_path(void) { return PyModule_Create(&sg_module); }
