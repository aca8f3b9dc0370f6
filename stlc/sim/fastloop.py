"""The walking ticks of the closed loop in C (:class:`WalkKernel`): the same operations, bit for bit.

A walking tick of :class:`stlc.sim.loop.ClosedLoop` with the compiled passivity controller is mostly
bookkeeping around three compiled calls (``mj_step1``, the law, ``mj_step2``): the 500 Hz command (the
swing reference of :class:`~stlc.sim.swing.SwingRef`, the CoM references, the latch into the law's
parameters), the map refresh every ``proj_every`` ticks, the touchdown test on the swing foot's contact
force.  In Python these cost more than MuJoCo's own step (issue 14).  :func:`walk_kernel` compiles them,
once, into a small C library (:func:`stlc.ccache.cached_library`, ``-O2 -ffp-contract=off -fno-builtin``:
every floating-point operation is the IEEE operation Python performs, in the same order; ``x ** n`` is
libm's ``pow``, as in CPython and numpy's scalars -- without ``-fno-builtin`` GCC turns ``pow(x, 2.0)``
into ``x * x``, which differs from glibc's ``pow`` in the last bit for ~1 input in 1000) that calls MuJoCo's C functions and the casadi-generated law
and maps directly (their addresses come from the libraries Python has loaded: the same code).

The kernel runs consecutive walking ticks until a tick needs Python: *before* a tick (the head) when the
walk ends, a plan is due or a replan is, a build tick's plan has a ``swing_path``, a push starts or
changes; *after* a tick's physics step (the tail) when the swing foot's force passes the touchdown
threshold, on fall-check ticks (every 10), trace ticks and the ticks where ``run``'s ``stop`` callback or
progress bar is due.  The loop then does that part in Python, with the state the kernel hands back.
"""
from __future__ import annotations

import ctypes
import functools
import os
import tempfile

import numpy as np

__all__ = ["WalkKernel", "walk_kernel", "Fields", "HEAD", "TAIL", "DONE"]

HEAD, TAIL, DONE = 1, 2, 3

#: the kernel's integer state and inputs (one int64 array), in order
_I = ("event", "tick", "tick_law", "key", "proj_key", "n_fail", "last_ok", "stance", "has_pending",
      "replan_due", "path", "push_armed", "push_after_ok", "push_started", "push_on", "walk_k", "n_walk",
      "plan_every", "trace_every", "anchor", "stop_every", "pbar_every", "timing", "n_times", "startup",
      "phase_end", "trace", "fall_done", "n_err", "leg_contacts", "n_settle",
      "resume", "lean_c")
#: the double inputs (one float64 array)
_D = ("t_cmd", "t_td", "next_pending", "T", "td_half", "fx", "fy", "com_height", "sf0", "sf1", "w2",
      "push_phaseT", "push_end", "x0", "y0", "z0", "x1", "y1", "z1", "h", "z_end", "v_down",
      "rx00", "ry00", "rx01", "ry01", "r", "td_force", "td_force_late",
      "fall_height", "fall_tilt", "H", "c0", "c1", "c2", "c3", "c4", "c5", "shift_x")
#: the constants bound once (a second float64 array) and the pointers (an array of addresses)
_C = (("dt", 1), ("hl0", 4), ("damp0", 10), ("tmax0", 10), ("gear0", 10))   # (first name, length) of each block
_C_AT = {name: sum(n for _, n in _C[:i]) for i, (name, _) in enumerate(_C)}
_P = ("m", "d", "step1", "step2", "subtree_vel", "jac", "full_m", "contact_force", "law", "maps0", "maps1", "maps2",
      "par", "st", "st_out", "check", "tau", "Jraw", "Jeq", "M", "pts", "ax4", "Mbig", "B", "times", "err_h", "err_ori", "geom_leg",
      "is_foot")
#: small integer constants (a third, int64 array)
_K = ("nv", "cmd_every", "proj_every", "i_tc", "g0", "g1", "g2", "g3", "body0", "body1", "geom_l", "geom_r",
      "floor", "pelvis", "act0")  # act: 10 dof indices from act0

IX = {n: i for i, n in enumerate(_I)}
DX = {n: i for i, n in enumerate(_D)}


class Fields:
    """A run of consecutive kernel inputs (``first`` .. ``last`` of ``order``, :data:`_I` or :data:`_D`),
    written by name: :meth:`put` takes every one of them, and only them, so a field added to the kernel
    or renamed cannot be written at another's position."""

    def __init__(self, order: tuple, first: str, last: str):
        self.start = order.index(first)
        self.names = order[self.start:order.index(last) + 1]

    def put(self, arr: np.ndarray, **values) -> None:
        if len(values) != len(self.names):
            raise KeyError(f"kernel inputs {sorted(set(self.names) ^ set(values))} missing or unknown")
        arr[self.start:self.start + len(self.names)] = [values[n] for n in self.names]

    def get(self, arr: np.ndarray) -> list:
        """The run's values as Python numbers, in its order."""
        return arr[self.start:self.start + len(self.names)].tolist()

_SOURCE = r"""
#include <math.h>
#include <string.h>
#include <time.h>
#include <mujoco/mujoco.h>

typedef long long ci;  /* casadi_int */
typedef int (*cfun)(const double**, double**, ci*, double*, int);
typedef void (*step_t)(const mjModel*, mjData*);
typedef void (*jac_t)(const mjModel*, const mjData*, mjtNum*, mjtNum*, const mjtNum[3], int);
typedef void (*fullm_t)(const mjModel*, const mjData*, mjtNum*);
typedef void (*cforce_t)(const mjModel*, const mjData*, int, mjtNum[6]);

/* a casadi function with its argument, result and work arrays (bound in Python) */
typedef struct { cfun f; const double** arg; double** res; ci* iw; double* w; } cf_t;

@DEFINES@

static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

/* Python's max(x, lo) and min(x, hi) on floats (the first argument wins ties and NaNs) */
static double pmax(double x, double lo) { return (lo > x) ? lo : x; }
static double pmin(double x, double hi) { return (hi < x) ? hi : x; }

static double foot_force(const mjModel* m, const mjData* d, cforce_t cf, int g) {
  double tot = 0.0, f6[6];
  for (int i = 0; i < d->ncon; i++) {
    if (d->contact[i].geom[0] == g || d->contact[i].geom[1] == g) {
      cf(m, d, i, f6);
      tot += fabs(f6[0]);
    }
  }
  return tot;
}

/* CassiePlant.fall_check where it finds nothing (1, the leg-leg contacts in *n), else 0 (Python's tail
   redoes it: it raises or declares the fall); tilt is CassiePlant.tilt */
static int fall_ok(const mjModel* m, const mjData* d, const double* D, const long long* leg, const long long* is_foot,
                   int floor, double tilt, long long* n) {
  if (d->warning[mjWARN_BADQACC].number > 0) return 0;
  for (int i = 0; i < m->nq; i++) if (!(fabs(d->qpos[i]) <= 1e300)) return 0;  /* Python sums them: no doubt */
  for (int i = 0; i < m->nv; i++) if (!(fabs(d->qvel[i]) <= 1e300)) return 0;
  if (d->qpos[2] < D[X_fall_height]) return 0;
  if (tilt > D[X_fall_tilt]) return 0;
  long long c = 0;
  for (int i = 0; i < d->ncon; i++) {
    int g1 = d->contact[i].geom[0], g2 = d->contact[i].geom[1];
    if (g1 < 0 || g2 < 0) return 0;
    if ((g1 == floor && !is_foot[g2]) || (g2 == floor && !is_foot[g1])) return 0;
    if (leg[g1] >= 0 && leg[g2] >= 0 && leg[g1] != leg[g2]) c++;
  }
  *n = c;
  return 1;
}

/* SwingRef.__call__ without a swing path, then the command and the latch (_take_cmd) into par[0:27] */
static void build(const double* D, const mjData* d, int pelvis_off, double t, double* par) {
  double x0 = D[X_x0], y0 = D[X_y0], z0 = D[X_z0], x1 = D[X_x1], y1 = D[X_y1], z1 = D[X_z1];
  double T = D[X_T], t_in = t - D[X_t_td];
  double fx = D[X_fx], fy = D[X_fy], r = D[X_r];
  double tx0 = D[X_rx00] + fx, ty0 = D[X_ry00] + fy, tx1 = D[X_rx01] + fx, ty1 = D[X_ry01] + fy;
  (void)r;
  double Th = 0.85 * T;
  double sh = pmin(pmax(t_in / Th, 0.0), 1.0);
  double sh2 = pow(sh, 2.0), sh3 = pow(sh, 3.0), sh4 = pow(sh, 4.0);
  double b = 10.0 * sh3 - 15.0 * sh4 + 6.0 * pow(sh, 5.0);
  double db, ddb;
  if (sh >= 1.0) { db = ddb = 0.0; }
  else { db = 30.0 * sh2 - 60.0 * sh3 + 30.0 * sh4; ddb = 60.0 * sh - 180.0 * sh2 + 120.0 * sh3; }
  double dx0 = tx0 - x0, dy0 = ty0 - y0, dx1 = tx1 - x1, dy1 = ty1 - y1;
  double px0 = x0 + dx0 * b, py0 = y0 + dy0 * b, px1 = x1 + dx1 * b, py1 = y1 + dy1 * b;
  double vx0 = dx0 * db / Th, vy0 = dy0 * db / Th, vx1 = dx1 * db / Th, vy1 = dy1 * db / Th;
  double Th2 = Th * Th;
  double ax0 = dx0 * ddb / Th2, ay0 = dy0 * ddb / Th2, ax1 = dx1 * ddb / Th2, ay1 = dy1 * ddb / Th2;
  double pz0, pz1, vz0, vz1, az0, az1;
  if (t_in < T) {
    double s = pmin(pmax(t_in / T, 0.0), 1.0);
    double s2 = pow(s, 2.0), s3 = pow(s, 3.0), s4 = pow(s, 4.0);
    double bz = 10.0 * s3 - 15.0 * s4 + 6.0 * pow(s, 5.0), dbz = 30.0 * s2 - 60.0 * s3 + 30.0 * s4;
    double ddbz = 60.0 * s - 180.0 * s2 + 120.0 * s3;
    double h = D[X_h], u = 1.0 - s;
    double hb = h * (16.0 * s2 * pow(u, 2.0));
    double hdb = h * (32.0 * s * pow(u, 2.0) - 32.0 * s2 * u);
    double hddb = h * (32.0 * pow(u, 2.0) - 128.0 * s * u + 32.0 * s2);
    double dz0 = D[X_z_end] - z0, dz1 = D[X_z_end] - z1;
    pz0 = z0 + dz0 * bz + hb; pz1 = z1 + dz1 * bz + hb;
    vz0 = (dz0 * dbz + hdb) / T; vz1 = (dz1 * dbz + hdb) / T;
    double TT = T * T;
    az0 = (dz0 * ddbz + hddb) / TT; az1 = (dz1 * ddbz + hddb) / TT;
  } else {
    pz0 = pz1 = D[X_z_end] - D[X_v_down] * (t_in - T);
    vz0 = vz1 = -D[X_v_down];
    az0 = az1 = 0.0;
  }
  const double* com = d->subtree_com + pelvis_off;
  double w2 = D[X_w2];
  par[0] = com[0]; par[1] = com[1]; par[2] = D[X_com_height];
  par[3] = par[4] = par[5] = 0.0;
  par[6] = w2 * (com[0] - D[X_sf0]); par[7] = w2 * (com[1] - D[X_sf1]); par[8] = 0.0;
  par[9] = px0; par[10] = py0; par[11] = pz0; par[12] = px1; par[13] = py1; par[14] = pz1;
  par[15] = vx0; par[16] = vy0; par[17] = vz0; par[18] = vx1; par[19] = vy1; par[20] = vz1;
  par[21] = ax0; par[22] = ay0; par[23] = az0; par[24] = ax1; par[25] = ay1; par[26] = az1;
}

/* StartupPhases.weight_shift once its quintic is known (the foot points it also computes are then unused),
   then the latch into par[0:9] (par[9:27], the swing references, stay those of the last latch: the same
   command's) */
static void lean_build(const double* D, double t, double t_settle, double* par) {
  double tt = t - t_settle, p = 0.0, v = 0.0, a = 0.0;
  const double* c = D + X_c0;
  for (int i = 0; i < 6; i++) p = p + c[i] * pow(tt, (double)i);  /* poly_eval: sum(...) from 0 */
  for (int i = 1; i < 6; i++) v = v + ((double)i * c[i]) * pow(tt, (double)(i - 1));
  for (int i = 2; i < 6; i++) a = a + ((double)(i * (i - 1)) * c[i]) * pow(tt, (double)(i - 2));
  par[0] = D[X_shift_x]; par[1] = p; par[2] = D[X_H];
  par[3] = 0.0; par[4] = v; par[5] = 0.0;
  par[6] = 0.0; par[7] = a; par[8] = 0.0;
}

/* ticks k0 .. k1 - 1 while none needs Python (module docstring); returns the next tick */
long walk_run(void** P, const double* C, const long long* K, long long* I, const double* D,
              const double* sw_block, long long pelvis_off, long long k0, long long k1) {
  const mjModel* m = (const mjModel*)P[P_m];
  mjData* d = (mjData*)P[P_d];
  step_t step1 = (step_t)P[P_step1], step2 = (step_t)P[P_step2], svel = (step_t)P[P_subtree_vel];
  jac_t jac = (jac_t)P[P_jac];
  fullm_t fullm = (fullm_t)P[P_full_m];
  cforce_t cforce = (cforce_t)P[P_contact_force];
  cf_t* law = (cf_t*)P[P_law];
  double *par = (double*)P[P_par], *st = (double*)P[P_st], *st_out = (double*)P[P_st_out];
  double *check = (double*)P[P_check], *tau = (double*)P[P_tau];
  double *Jraw = (double*)P[P_Jraw], *Jeq = (double*)P[P_Jeq], *M = (double*)P[P_M];
  double *pts = (double*)P[P_pts], *ax4 = (double*)P[P_ax4], *times = (double*)P[P_times];
  const double dt = C[C_dt];
  const long long nv = K[K_nv], cmd_every = K[K_cmd_every], proj_every = K[K_proj_every];
  const int swing_geom = (I[I_stance] == 0) ? (int)K[K_geom_r] : (int)K[K_geom_l];
  const int stance_left = I[I_stance] == 0;
  const int mode = stance_left ? 1 : 2;  /* _WALK_MODES: ((True, False), RIGHT), ((False, True), LEFT) */
  long long key = I[I_key];  /* the latched command's contact mode (0, 1, 2: _WALK_MODES) */
  long long tick = I[I_tick], tick_law = I[I_tick_law], proj_key = I[I_proj_key], n_fail = I[I_n_fail];
  long long n_times = I[I_n_times];
  double t_cmd = D[X_t_cmd];
  int last_ok = (int)I[I_last_ok];
  long long k;
  I[I_event] = DONE;
  for (k = k0; k < k1; k++) {
    double t = (double)k * dt;
    int is_build = tick % cmd_every == 0;
    double t0 = 0.0;
    if (k == k0 && I[I_resume]) {  /* Python made this tick's head and latch */
      if (I[I_timing]) t0 = now();
      goto resumed;
    }
    /* the head: what tick() and walk_tick() would do in Python before the step; in the start-up phases
       (settle, lean, launch) every command build and the phase changes are Python's */
    if (I[I_startup]) {
      if ((is_build && !I[I_lean_c]) || k >= I[I_phase_end]) {
        I[I_event] = HEAD;
        break;
      }
    } else if (k - I[I_walk_k] >= I[I_n_walk]
        || (I[I_has_pending] && D[X_next_pending] <= t + 1e-12)
        || I[I_replan_due] || (k % I[I_plan_every] == 0 && !I[I_has_pending])
        || (is_build && I[I_path])
        || (I[I_push_armed] && stance_left && I[I_push_after_ok] && t - D[X_t_td] >= D[X_push_phaseT])
        || (I[I_push_started] && ((t < D[X_push_end]) != (I[I_push_on] != 0)))) {
      I[I_event] = HEAD;
      break;
    }
    step1(m, d);
    if (is_build) {  /* the 500 Hz command (walk_tick, or the lean's) */
      if (I[I_startup]) lean_build(D, t, (double)I[I_n_settle] * dt, par);
      else build(D, d, (int)pelvis_off, t, par);
    }
    if (I[I_timing]) t0 = now();
    if (is_build) {  /* its latch (PassivityController._take_cmd) */
      memcpy(par + 27, sw_block, 11 * sizeof(double));
      key = I[I_startup] ? 0 : mode;
      t_cmd = d->time;
    }
  resumed:
    tick++;
    if (tick_law % proj_every == 0 || proj_key != key) {  /* the map refresh (PassivityController._refresh) */
      for (int i = 0; i < 4; i++) {
        int g = (int)K[K_g0 + i];
        for (int j = 0; j < 3; j++) {
          ax4[3 * i + j] = d->geom_xmat[9 * g + 2 + 3 * j] * C[C_hl0 + i];
          pts[3 * i + j] = d->geom_xpos[3 * g + j] + ax4[3 * i + j];
        }
      }
      for (int i = 0; i < 4; i++)
        jac(m, d, Jraw + 3 * i * nv, NULL, pts + 3 * i, (int)K[K_body0 + i / 2]);
      memcpy(Jeq, d->efc_J, 12 * nv * sizeof(double));
      if (key != 0) fullm(m, d, M);  /* a swing leg (sw >= 0) */
      cf_t* mp = (cf_t*)P[P_maps0 + key];
      mp->f(mp->arg, mp->res, mp->iw, mp->w, 0);
      proj_key = key;
    }
    tick_law++;
    par[K[K_i_tc]] = d->time - t_cmd;
    svel(m, d);
    law->f(law->arg, law->res, law->iw, law->w, 0);
    if (isfinite(check[0])) {
      memcpy(st, st_out, 4 * sizeof(double));
      last_ok = 1;
    } else {  /* the controller's fallback: motor damping only */
      n_fail++;
      last_ok = 0;
      for (int i = 0; i < 10; i++) {
        double qd = d->qvel[K[K_act0 + i]];
        double v = (-C[C_damp0 + i]) * (isfinite(qd) ? qd : 0.0);
        double lo = -C[C_tmax0 + i], hi = C[C_tmax0 + i];
        v = (v < lo) ? lo : v;
        v = (v > hi) ? hi : v;
        tau[i] = v;
        d->ctrl[i] = v / C[C_gear0 + i];
      }
      proj_key = -1;
    }
    if (I[I_timing]) times[n_times++] = now() - t0;
    step2(m, d);
    /* the tail: touchdown's force test, then the ticks that Python's tail must see */
    int tail = 0;
    double t_in = d->time - D[X_t_td];
    if (!I[I_startup] && t_in > D[X_td_half]) {
      double f = foot_force(m, d, cforce, swing_geom);
      if (f > ((t_in < D[X_T]) ? D[X_td_force] : D[X_td_force_late])) tail = 1;
    }
    I[I_fall_done] = 0;
    if (!tail && k % 10 == 0) {  /* ClosedLoop.check_fall */
      double r22 = d->xmat[9 * K[K_pelvis] + 8];
      double m1 = (r22 < 1.0) ? r22 : 1.0;  /* math.acos(max(-1.0, min(1.0, r22))) */
      double tilt = acos((m1 > -1.0) ? m1 : -1.0);
      long long n = 0;
      if (fall_ok(m, d, D, (const long long*)P[P_geom_leg], (const long long*)P[P_is_foot], (int)K[K_floor], tilt, &n)) {
        if (k >= I[I_n_settle]) {
          ((double*)P[P_err_h])[I[I_n_err]] = d->subtree_com[3 * K[K_pelvis] + 2] - D[X_H];
          ((double*)P[P_err_ori])[I[I_n_err]] = tilt;
          I[I_n_err]++;
        }
        I[I_leg_contacts] += n;
        I[I_fall_done] = 1;
      } else tail = 1;
    }
    if ((I[I_trace] && (k - I[I_anchor]) % I[I_trace_every] == 0)
        || (I[I_stop_every] && k % I[I_stop_every] == 0) || (I[I_pbar_every] && k % I[I_pbar_every] == 0))
      tail = 1;
    if (tail) {
      I[I_event] = TAIL;
      k++;
      break;
    }
  }
  I[I_tick] = tick; I[I_tick_law] = tick_law; I[I_proj_key] = proj_key; I[I_n_fail] = n_fail;
  I[I_last_ok] = last_ok; I[I_n_times] = n_times;
  I[I_key] = key;
  ((double*)D)[X_t_cmd] = t_cmd;
  return (long)k;
}
"""


def _source() -> str:
    lines = [f"#define I_{n} {i}" for i, n in enumerate(_I)]
    lines += [f"#define X_{n} {i}" for i, n in enumerate(_D)]
    lines += [f"#define C_{n} {i}" for n, i in _C_AT.items()]
    lines += [f"#define P_{n} {i}" for i, n in enumerate(_P)]
    lines += [f"#define K_{n} {i}" for i, n in enumerate(_K)]
    lines += [f"#define HEAD {HEAD}", f"#define TAIL {TAIL}", f"#define DONE {DONE}"]
    return _SOURCE.replace("@DEFINES@", "\n".join(lines))


@functools.cache
def _library():
    """The kernel's shared library (compiled once, cached on disk), or None without a C compiler."""
    import mujoco

    from ..ccache import CompileError, cached_library, say

    inc = os.path.join(os.path.dirname(mujoco.__file__), "include")
    lib = None
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "walk_kernel.c")
        with open(src, "w") as fh:
            fh.write(_source())
        try:
            so = cached_library(src, "walk_kernel", ("-O2", "-ffp-contract=off", "-fno-builtin", "-I", inc),
                                salt=mujoco.__version__, announce="compiling the closed loop's walking kernel")
            lib = ctypes.PyDLL(so)
            lib.walk_run.restype = ctypes.c_long
            lib.walk_run.argtypes = [ctypes.c_void_p] * 6 + [ctypes.c_longlong] * 3
        except (CompileError, OSError) as exc:
            say(f"the closed loop's walking kernel is not available ({exc}); the ticks run in Python")
            lib = None
    return lib


@functools.cache
def _mujoco_lib():
    """The libmujoco the ``mujoco`` package loaded (its own copy next to it), or None."""
    import mujoco

    d = os.path.dirname(mujoco.__file__)
    names = [f for f in os.listdir(d) if f.startswith("libmujoco.so")]
    return ctypes.CDLL(os.path.join(d, names[0])) if len(names) == 1 else None


class _CasadiCall:
    """A compiled casadi function's C entry point with its argument, result and work arrays."""

    class _S(ctypes.Structure):
        _fields_ = [("f", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p),
                    ("iw", ctypes.c_void_p), ("w", ctypes.c_void_p)]

    def __init__(self, so: ctypes.CDLL, name: str, args, results):
        work = getattr(so, name + "_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise RuntimeError(f"{name}_work failed")
        n_arg, n_res, n_iw, n_w = (max(1, int(s.value)) for s in sz)
        self.keep = list(args) + list(results)
        self.arg = (ctypes.c_void_p * n_arg)(*[a.ctypes.data for a in args])
        self.res = (ctypes.c_void_p * n_res)(*[r.ctypes.data for r in results])
        self.iw = np.zeros(n_iw, dtype=np.int64)
        self.w = np.zeros(n_w)
        fn = ctypes.cast(getattr(so, name), ctypes.c_void_p).value
        self.s = self._S(fn, ctypes.addressof(self.arg), ctypes.addressof(self.res), self.iw.ctypes.data,
                         self.w.ctypes.data)

    @property
    def address(self) -> int:
        return ctypes.addressof(self.s)


class WalkKernel:
    """The bound kernel of one loop (its plant's ``MjData``) and its passivity controller."""

    def __init__(self, lib, mjlib, loop, wbc):
        m, d = loop.m, loop.d
        self.lib, self.d, self.wbc = lib, d, wbc
        so = ctypes.CDLL(wbc._fns_library)
        addr = lambda f: ctypes.cast(getattr(mjlib, f), ctypes.c_void_p).value
        law = _CasadiCall(so, wbc._fns["law"].name(), [
            d.qfrc_bias, d.qfrc_passive, d.qvel, d.qpos, d.subtree_com, d.subtree_linvel, d.xquat, d.xmat,
            d.geom_xpos, d.geom_xmat, wbc._par, wbc._st, wbc._Mbig, wbc._B],
            [d.ctrl, wbc._tau, wbc._check, wbc._st_out, wbc._forces])
        from .passivity import _WALK_MODES

        maps = [_CasadiCall(so, wbc._fns[mode].name(),
                            [wbc._Jraw, wbc._Jeq, wbc._M, d.subtree_com, d.geom_xpos, d.geom_xmat, d.xaxis],
                            [wbc._Mbig, wbc._B]) for mode in _WALK_MODES]
        self._calls = [law] + maps
        n = loop.n_total + 1
        self.times = np.zeros(n if wbc.solve_times is not None else 1)
        self.I = np.zeros(len(_I), dtype=np.int64)
        self.D = np.zeros(len(_D))
        self.sw_block = np.zeros(11)
        idx = wbc.idx
        self.C = np.concatenate([[float(m.opt.timestep)], wbc._hl4[:, 0], wbc.damping, wbc._tau_max, idx.gear])
        assert self.C.shape == (sum(n for _, n in _C),)   # the blocks of _C, in its order
        plant = loop.plant
        self.K = np.array([m.nv, wbc.cmd_every, wbc.proj_every, wbc._i_tc, *wbc._g4, *idx.foot_body, *idx.foot_geom,
                           plant.floor_id, plant.idx.pelvis, *idx.act_dof], dtype=np.int64)
        self.err_h, self.err_ori = np.zeros(n // 10 + 2), np.zeros(n // 10 + 2)
        self.geom_leg = np.ascontiguousarray(plant.geom_leg, dtype=np.int64)
        self.is_foot = np.array([g in plant.foot_geoms for g in range(m.ngeom)], dtype=np.int64)
        ptrs = [m._address, d._address, addr("mj_step1"), addr("mj_step2"), addr("mj_subtreeVel"), addr("mj_jac"),
                addr("mj_fullM"), addr("mj_contactForce"), law.address, *(c.address for c in maps)]
        ptrs += [a.ctypes.data for a in (wbc._par, wbc._st, wbc._st_out, wbc._check, wbc._tau, wbc._Jraw, wbc._Jeq,
                                         wbc._M, wbc._pts, wbc._ax4, wbc._Mbig, wbc._B, self.times, self.err_h,
                                         self.err_ori, self.geom_leg, self.is_foot)]
        self.P = (ctypes.c_void_p * len(ptrs))(*ptrs)
        self._args = (ctypes.addressof(self.P), self.C.ctypes.data, self.K.ctypes.data, self.I.ctypes.data,
                      self.D.ctypes.data, self.sw_block.ctypes.data, 3 * int(idx.pelvis))
        self._run = lib.walk_run


def walk_kernel(loop):
    """A :class:`WalkKernel` for this loop, or None where the kernel cannot run it (no compiled
    passivity controller, frames recorded, no C compiler)."""
    wbc = loop.wbc
    if getattr(wbc, "_fns_library", None) is None or loop.cfg.record_frames is not None:
        return None
    lib = _library()
    mjlib = _mujoco_lib() if lib is not None else None
    if mjlib is None:
        return None
    return WalkKernel(lib, mjlib, loop, wbc)
