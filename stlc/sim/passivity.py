"""A 2 kHz passivity-based whole-body controller for Cassie: closed form, no QP.

A drop-in alternative to :class:`stlc.sim.wbc.WholeBodyController` (same constructor shape, the same
``control(data, cmd: WbcCommand) -> tau``, ``reset_integrators()``, ``will_solve()``, and the
attributes ``idx``, ``n_fail``, ``last_vcom``, ``last_tau``, ``last_forces``, ``solve_times`` that
:func:`stlc.sim.run.simulate` reads).

The law
-------
It is the balancing controller of Ott, Roa and Hirzinger ("Posture and balance control for biped
robots based on contact force optimization", Humanoids 2011) in the multi-contact form of Henze, Ott
and Roa ("Passivity-based whole-body balancing for torque-controlled humanoid robots in multi-contact
scenarios", IJRR 35(12), 2016), with the QP of the force distribution replaced by a closed-form
weighted pseudo-inverse plus a projection on the friction cone, and with the swing leg as a
Cartesian impedance (the task-space compliance of the same papers).  The Cassie-specific pieces
(closed chains, springs, line feet) follow :mod:`stlc.sim.wbc`; the split of the outputs (CoM height
and pelvis orientation by the stance leg(s), horizontal CoM left to foot placement in single support,
swing foot as a task-space output) is the one of Gong et al., "Feedback control of a Cassie bipedal
robot: walking, standing, and riding a Segway" (ACC 2019), there realised by joint-level PD on
virtual constraints, here by forces.

Notation: m the total mass, c the CoM, p_i the stance contact points (the two ends of each stance
foot's line capsule, i = 1..n, n = 2 or 4), f_i in R^3 their ground reaction forces, R the pelvis
orientation, omega its angular velocity (world), g = (0, 0, -9.81).

1. Desired centroidal wrench (a PD, i.e. a spring-damper, on the centroidal outputs):

       f_d   = m (a_ff + K_p (c_d - c) + K_d (cdot_d - cdot) + k_i int e_z dt e_z - g)
       tau_d = I_c (K_R e_R - D_R omega + k_iR int e_R dt)

   e_R the rotation vector of R_d R^T (R_d: yaw only), I_c the centroidal inertia at the home pose
   (diagonal, computed once).  In single support (``cmd.com_xy_feedback`` False) the horizontal
   rows keep only the feed-forward a_ff,xy = w^2 (c - p_pivot) of the planner's LIP: horizontal
   balance is the planner's job, by foot placement; the height keeps its PD.

2. Force distribution.  The centroidal dynamics are exact:
       m cddot = sum_i f_i + m g,   Ldot = sum_i (p_i - c) x f_i,
   i.e. A f = (f_d, tau_d) with A = [[I ... I], [[p_1 - c]x ... [p_n - c]x]] (6 x 3n).  We take the
   regularised weighted least-squares solution (closed form, one 6x6 Cholesky solve)

       f* = W^-1 A^T (A W^-1 A^T + Lambda)^-1 (f_d, tau_d)

   (W: per-component weights, tangential components dearer than normal ones; Lambda: a small
   regulariser which makes the rank-5 single-support case, a line foot that cannot produce a moment
   about its own axis, well posed), then clamp every point's force onto the friction cone:
   f_z <- min(max(f_z, f_min), f_max,foot / 2), f_t <- f_t min(1, mu f_z / |f_t|).  The clamp is a
   projection on a convex set; the wrench it cannot deliver is lost (it is what the QP would also give
   up), never turned into a NaN.

3. Joint torques.  Cassie's loops and springs are eliminated as in :mod:`stlc.sim.wbc`:
   qdot = G v, v = (base 6, motors 10), springs rigid, dependent rod dofs from the loop Jacobian.
   With h = qfrc_bias - qfrc_passive and the reduced Jacobians J_c = J_c,raw G, J_s = J_s,raw G,

       tau = [G^T h]_act                              gravity / Coriolis compensation (all motors)
             - [J_c^T]_act f*                          the stance legs push the ground with f*
             - sum_stance H_s^-1 M_p / n_stance         the stance hips hold the pelvis (below)
             + [J_s^T]_swing (K_s (x_s,d - x_s) + D_s (xdot_s,d - xdot_s))   swing foot impedance
             + M_ss J_s,swing^+ xddot_s,d              feed-forward of the swing reference
             - D_m qdot_m                              motor-side damping (all motors)

   Pelvis term: M_p = K_h e_R - D_h omega is a rotational spring-damper between the world and the
   pelvis, exerted by the stance hip joints (H_s = [roll, yaw, pitch axes] of that hip in world
   coordinates; a hip torque tau_i acts with +a_i tau_i on the thigh and -a_i tau_i on the pelvis, so
   -H_s tau_hip = M_p).  It is the "stance hip regulates the torso" of Gong et al. (there a joint PD on
   the virtual constraints), and it is Ott et al.'s choice of the trunk orientation (not the
   whole-body angular momentum) as the rotational coordinate: without it the force-controlled stance
   leg leaves the pelvis attitude to the centroidal moment alone, and single support shook the pelvis
   (~9 deg rms tilt in the first trial, 0.5 deg with it).  M_ss = G_s^T M G_s is the swing leg's
   motor-space inertia (loops closed), J^+ a damped least-squares inverse (J^T J + 1e-4 I)^-1 J^T.

   then clipped to the motor torque limits (gear x ctrlrange).  In static equilibrium the joint rows
   of M vdot + h = S^T tau + J_c^T f give exactly f = f*, and the base rows are the wrench balance of
   step 2 (the base rows of a floating base's gravity vector are the total gravity wrench m g at c).

Why it is passive.  Take coordinates (c, R, q) as in Ott et al.; in them the gravity acts on c only
(potential m g^T c) and the closed loop with the desired wrench realised is

       M(q) nu_dot + C nu + D nu + dV/d(c, R) = f_ext-terms,
   V = 1/2 e_c^T m K_p e_c + 1/2 e_R^T (I_c K_R + K_h) e_R (rotational springs) + 1/2 e_s^T K_s e_s,
   storage S = 1/2 nu^T M nu + V.

With the skew symmetry of Mdot - 2C, Sdot = -nu^T D nu + nu^T tau_ext <= nu^T tau_ext: passive
w.r.t. the external port (a push), with the damping matrices D = (m K_d, I_c D_R + D_h, D_s, D_m) > 0
dissipating.  Three things are not covered by the argument and are stated, not hidden: the
feed-forward terms (a_ff, the swing acceleration) make the error system non-autonomous; the
friction-cone clamp, when active, leaves the wrench short (it is passive -- it removes energy
input -- but no longer tracks); and the integral terms (bounded, slow) are a bias estimator for
the model error of the rigid-spring projection, not part of the storage.

Rates.  The whole law runs at every ``control`` call (2 kHz, one per physics step), on the state of
that tick: CoM position and velocity, pelvis orientation and angular velocity, swing-foot positions,
bias and passive forces, joint velocities.  A tick is one compiled casadi function
(:mod:`stlc.sim.passivity_law`) that reads these from ``MjData`` in place and writes ``data.ctrl``;
``run.py`` builds a new :class:`WbcCommand` only on the ticks where ``will_solve()`` is True, every
``cmd_every`` ticks (default: the ``qp_every`` it is constructed with, ``SimConfig.qp_every`` = 4:
references at 500 Hz), and the law extrapolates the references in between (c_d + cdot_d dt +
1/2 cddot_d dt^2, the same for the swing points).  The configuration-dependent maps -- the loop
projection G, the point Jacobians of the four foot points through G, the force-distribution map
B = W^-1 A^T (A W^-1 A^T + Lambda)^-1 (so f* = B w is one product per tick; the clamp is per tick), the
hip axes, the swing feed-forward map M_ss J^+ -- are recomputed every ``proj_every`` ticks (default 8,
4 ms) and at every change of the contact set (a second casadi function,
:func:`~stlc.sim.passivity_law.build_maps`; both are compiled to C and built once per model, see
:class:`PassivityController`), and held in between; they are stacked into one motor map,
so that a tick is ``tau = M_big @ (h, qdot, f, M_p, F_s, xddot_s,d)`` with the damping terms (motor
damping, swing-point damping on the measured point velocities) folded into its velocity block.

What holding the maps costs, measured (the torques of a tick with the held maps against the maps
recomputed on that tick's state, every tick of a 3 s ALIP walk at 0.6 m/s, |tau_held - tau_fresh|
over the 10 motors; |tau| peaks at ~88 N m per tick):

    proj_every   median    p95       max       relative 2-norm p95 / max   walk (CoM height rms, touchdown)
    2            0.003     0.15      0.32 N m  0.17 % / 0.4 %              2.29 mm, 8.28 mm
    4            0.025     0.37      0.96 N m  0.43 % / 1.2 %              2.29 mm, 8.23 mm
    8            0.071     0.80      2.19 N m  0.95 % / 2.8 %              2.29 mm, 8.15 mm

i.e. under 1 % of the torque at p95 with the walk unchanged; 8 is the default for speed.  (Changes
from the Python-float version of this law, which this one reproduces to 1e-5 m/s in walking speed
over a 3 s walk: the swing leg's motor-space inertia M_ss is now recomputed with the other maps instead
of every 4th refresh.)

Call :meth:`PassivityController.control` between ``mj_step1`` and ``mj_step2`` (the loop in
run.py does): it needs the current kinematics, bias forces, mass matrix and the dense equality
rows of ``efc_J``.
"""
from __future__ import annotations

import math
import weakref
from dataclasses import astuple, dataclass
from time import perf_counter as _perf_counter

import numpy as np

from .cassie import LEFT, RIGHT, SIDE_NAME, CassieIndex, WbcCommand
from .passivity_law import N_PAR, N_Z, PAR, build_law, build_maps, compile_functions, distribute_wrench

__all__ = ["PassivityController", "PbcGains", "distribute_wrench"]

#: model -> {(what, gains, constants): casadi Function(s)}: the law and the maps depend only on the model, the
#: gains and the constants derived from them, and building them costs ~20-40 ms a contact mode (~80 ms a
#: walk, paid inside the loop when a mode is first met), so every controller on the same model shares them
_BUILT = weakref.WeakKeyDictionary()

#: the contact modes of a walk, compiled with the law at construction (others are built when first met)
_WALK_MODES = (((True, True), -1), ((True, False), RIGHT), ((False, True), LEFT))


@dataclass
class PbcGains:
    """Gains of the passivity-based controller (see the module docstring for where each enters).

    ``reg_moment`` = 1e-2 (10x ``reg_force``): the regularised least squares penalises the wrench residual
    by Lambda^-1, so the force rows now take priority over the moment rows. In single support a line foot
    cannot make a moment about its own axis; with moments first (1e-4, the first version) the solution
    bought the roll moment of the orientation PD with lateral ground force, i.e. a lateral CoM
    acceleration that the planner's LIP does not expect: with the STL-MPC the robot drifted sideways and
    fell (0 m/s at 5.9 s, 0.6 m/s at 6.6 s); with 1e-2 both walk (10 s), and ALIP walking is unchanged
    within 0.2 mm (the pelvis attitude is held by the stance-hip spring, not by the ground force).
    """

    com_kp: tuple = (15.0, 20.0, 120.0)  # [1/s^2], times m
    com_kd: tuple = (8.0, 9.0, 22.0)  # [1/s], times m
    com_ki_z: float = 60.0  # [1/s^3], times m; |int e_z| <= 0.05 m s
    ori_kp: tuple = (150.0, 150.0, 60.0)  # [1/s^2], times the centroidal inertia
    ori_kd: tuple = (25.0, 25.0, 15.0)  # [1/s]
    ori_ki: float = 40.0  # [1/s^3]; |int e_R| <= 0.1 rad s
    swing_kp: float = 900.0  # [N/m] per swing-foot end point (1500 chattered at 2 kHz: light foot)
    swing_kd: float = 25.0  # [N s/m] per end point
    swing_ff: bool = True  # feed-forward M_ss J^+ xddot_d of the swing reference
    mu: float = 0.6  # friction coefficient of the clamp (the floor has mu = 1)
    f_min: float = 10.0  # minimum normal force per stance contact point [N]
    w_tangent: float = 4.0  # cost of a tangential force component relative to a normal one
    reg_force: float = 1e-3  # Lambda: regulariser of the force rows [N^2 / N^2]
    reg_moment: float = 1e-2  # Lambda: regulariser of the moment rows (see PbcGains docstring)
    damping: tuple = (4.0, 4.0, 4.0, 4.0, 1.0)  # motor-side damping [N m s/rad], per leg joint
    swing_damping: tuple | None = None  # the swing leg's motor damping (None: ``damping``)
    hip_ori_kp: tuple = (150.0, 150.0, 50.0)  # pelvis-on-stance-hip spring [N m/rad] (world roll, pitch, yaw)
    hip_ori_kd: tuple = (15.0, 15.0, 5.0)  # pelvis-on-stance-hip damper [N m s/rad]
    hip_yaw_kp: float = 0.0  # optional weak posture spring on the swing hip yaw [N m/rad]


class PassivityController:
    """The passivity-based whole-body controller of the module docstring (closed form, 2 kHz).

    ``PassivityController(model, gains=None, qp_every=1, cmd_every=None, proj_every=8, compiled=True, **ignored)``:
    ``gains`` a :class:`PbcGains` (anything else, e.g. a :class:`~stlc.sim.wbc.WbcGains` meant for the QP, is
    ignored and the defaults are used); ``qp_every`` is accepted for drop-in compatibility and sets
    the default command-refresh period ``cmd_every``; ``compiled``: run the law and the walk's maps
    compiled to C (:func:`~stlc.sim.passivity_law.compile_functions`, the same numbers bit for bit;
    without a C compiler, or ``compiled=False``, the casadi virtual machine).
    """

    def __init__(self, model, gains=None, qp_every: int = 1, cmd_every: int | None = None,
                 proj_every: int = 8, compiled: bool = True, **ignored):
        import mujoco

        if model.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE:
            raise ValueError("the passivity controller reads dense constraint Jacobians: build the model "
                             "with stlc.sim.scene.build_model() (option jacobian = dense)")
        self._mj = mujoco
        self.m = model
        self.idx = idx = CassieIndex(model)
        self.g = g = gains if isinstance(gains, PbcGains) else PbcGains()
        self.qp_every = max(1, int(qp_every))
        self.cmd_every = max(1, int(cmd_every if cmd_every is not None else self.qp_every))
        self.proj_every = max(1, int(proj_every))
        nv = model.nv
        self.mass = idx.mass
        # the loop projection qdot = G v (motor columns Ga), as in wbc._projection
        spin = [int(model.jnt_dofadr[model.joint(f"{s}-achilles-rod").id]) for s in SIDE_NAME]
        self._dep_used = np.array([d_ for d_ in idx.dep_dof if d_ not in spin])
        self._M = np.zeros((nv, nv))
        self._Jraw = np.zeros((12, nv))  # point Jacobians: left heel, left toe, right heel, right toe
        self._Jeq = np.zeros((12, nv))  # the loop-closure rows of efc_J
        self._pts = np.zeros((4, 3))
        self._ax4 = np.zeros((4, 3))
        self.damping = np.tile(np.asarray(g.damping, dtype=float), 2)
        tau_max = idx.tau_max.copy()
        if np.any(model.actuator_forcelimited):  # forcerange where the model limits force
            fr = np.abs(model.actuator_forcerange).min(axis=1)
            lim = model.actuator_forcelimited.astype(bool)
            tau_max[lim] = np.minimum(tau_max[lim], fr[lim] * idx.gear[lim])
        self._tau_max = tau_max
        self._hip_jnt = [np.array([model.joint(f"{sn}-hip-{j}").id for j in ("roll", "yaw", "pitch")]) for sn in SIDE_NAME]
        # capsule half length, signed so that centre + half_len * axis is the heel (foot_points' order)
        half_len = []
        for s_ in (LEFT, RIGHT):
            gid = idx.foot_geom[s_]
            Rg = np.zeros(9)
            mujoco.mju_quat2Mat(Rg, model.geom_quat[gid])
            axis = Rg.reshape(3, 3)[:, 2] * model.geom_size[gid, 1]
            heel_is_plus = np.allclose(model.geom_pos[gid] + axis, idx.foot_ends_local[s_][0])
            half_len.append(float(model.geom_size[gid, 1]) * (1.0 if heel_is_plus else -1.0))
        self._half_len = half_len
        self._g4 = np.repeat(idx.foot_geom, 2)  # the geoms of the four end points (left heel, left toe, right ...)
        self._hl4 = np.array([[half_len[0]], [-half_len[0]], [half_len[1]], [-half_len[1]]])
        self._Ic = self._centroidal_inertia(model)
        # the per-tick law (stlc.sim.passivity_law) and the buffers it reads and writes in place
        self._consts = {"half_len": half_len, "Ic": self._Ic, "tau_max": tau_max, "dt": float(model.opt.timestep),
                        "dep": self._dep_used, "hip_jnt": self._hip_jnt}
        # what the built functions depend on besides the model's dimensions and names (a changed model
        # field that enters them gives another key)
        self._fkey = (astuple(g), tuple(half_len), self._Ic.tobytes(), tau_max.tobytes(), float(model.opt.timestep),
                      self._dep_used.tobytes(), tuple(h.tobytes() for h in self._hip_jnt), float(model.opt.gravity[2]),
                      idx.mass, idx.gear.tobytes())
        built = _BUILT.setdefault(model, {})
        fns = built.get(("compiled", compiled) + self._fkey)
        if fns is None:
            fns = {"law": self._built("law", lambda: build_law(model, idx, g, self._consts))}
            fns.update({mode: self._built(mode, lambda mode=mode: build_maps(model, idx, g, self._consts, *mode))
                        for mode in _WALK_MODES})
            so = None
            if compiled:
                c_fns, so = compile_functions(list(fns.values()), with_path=True)
                if c_fns is not None:
                    fns = dict(zip(fns, c_fns))
            built[("compiled", compiled) + self._fkey] = fns
            built[("library", compiled) + self._fkey] = so
        self._fns = fns
        # the compiled law's and maps' library (None: the virtual machine), for stlc.sim.fastloop's kernel
        self._fns_library = built.get(("library", compiled) + self._fkey)
        self._law_fn = fns["law"]
        self._maps = {}  # (stance, sw) -> [casadi function of the maps, its bound evaluator]
        self._ncol = 2 * nv + N_Z
        self._Mbig = np.zeros((10, self._ncol), order="F")
        self._B = np.zeros((12, 6), order="F")
        self._par = np.zeros(N_PAR)
        assert PAR["yaw_cs"].start == 27 and PAR["stance_pts"].stop == 38, "the latch in _take_cmd follows PAR"
        self._i_tc = PAR["tc"].start
        self._par_ref = self._par[:27]  # the 27 reference numbers (a view)
        self._st = np.zeros(4)
        self._st_out = np.zeros(4)
        self._tau = np.zeros(model.nu)
        self._check = np.zeros(1)
        self._forces = np.zeros(12)
        self._data = None
        self._feet = self._Jeq_flat = None  # views bound by _bind
        self._par_mv = self._check_mv = self._st_mv = self._st_out_mv = None
        self._eval = None
        self._key = None
        self._proj_key = None
        self._tick = 0
        self._tick_law = 0
        self._t_cmd = 0.0
        self._take_cmd(WbcCommand())
        self.n_fail = 0
        self.last_status = "ok"
        self.last_tau = self._tau
        self.solve_times = None  # set to [] to record the wall time of every control tick [s]

    def _built(self, what, make):
        """The casadi function ``what`` of this model, gains and constants, made by ``make()`` once (:data:`_BUILT`)."""
        built = _BUILT.setdefault(self.m, {})
        fn = built.get((what,) + self._fkey)
        if fn is None:
            fn = built[(what,) + self._fkey] = make()
        return fn

    @staticmethod
    def _centroidal_inertia(model) -> np.ndarray:
        """Diagonal of the composite rigid-body inertia about the CoM at the home pose (world axes)."""
        import mujoco

        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
        mujoco.mj_forward(model, d)
        c = d.subtree_com[1]
        I = np.zeros((3, 3))
        for b in range(1, model.nbody):
            mb = model.body_mass[b]
            R = d.ximat[b].reshape(3, 3)
            I += R @ np.diag(model.body_inertia[b]) @ R.T
            r = d.xipos[b] - c
            I += mb * (r @ r * np.eye(3) - np.outer(r, r))
        return np.diag(I).copy()

    # ------------------------------------------------------------------ API used by run.py
    @property
    def last_vcom(self) -> np.ndarray:
        """The CoM velocity of the last tick (zeros before the first)."""
        if self._data is None:
            return np.zeros(3)
        return self._data.subtree_linvel[self.idx.pelvis].copy()

    @property
    def last_forces(self) -> np.ndarray:
        """The clamped contact forces of the last tick (4 points x 3, zero off the stance feet)."""
        return self._forces.copy()

    @property
    def int_z(self) -> float:
        return float(self._st[0])

    def reset_integrators(self):
        self._st[:] = 0.0

    def _take_cmd(self, cmd: WbcCommand):
        """Latch the references of a fresh command (extrapolated until the next one) into ``par``
        (:data:`~stlc.sim.passivity_law.PAR`: one concatenation for the 27 references, one write for the
        switches; this runs at 500 Hz)."""
        p = self._par
        np.concatenate((cmd.com_pos, cmd.com_vel, cmd.com_acc, cmd.swing_pos, cmd.swing_vel, cmd.swing_acc),
                       axis=None, out=self._par_ref)
        sw = cmd.swing_side
        stance = (bool(cmd.contact[0]), bool(cmd.contact[1]))
        mx = cmd.max_normal
        p[27:38] = (math.cos(0.5 * cmd.yaw), math.sin(0.5 * cmd.yaw), mx[0], mx[1], 1.0 if cmd.com_xy_feedback else 0.0,
                    sw == LEFT, sw == RIGHT, stance[0], stance[0], stance[1], stance[1])
        self._key = (stance, sw)

    def will_solve(self) -> bool:
        """True on the ticks where the next :meth:`control` call wants a fresh :class:`WbcCommand`.

        There is nothing to solve; ``run.py`` uses this to decide whether to build the command, so it
        is True every ``cmd_every`` ticks (the references are extrapolated in between).
        """
        return self._tick % self.cmd_every == 0

    def _bind(self, data):
        """Bind the law's inputs and outputs to this ``MjData``'s arrays (read and written in place)."""
        buf, ev = self._law_fn.buffer()
        ins = (data.qfrc_bias, data.qfrc_passive, data.qvel, data.qpos, data.subtree_com, data.subtree_linvel,
               data.xquat, data.xmat, data.geom_xpos, data.geom_xmat, self._par, self._st,
               self._Mbig.reshape(-1, order="F"), self._B.reshape(-1, order="F"))
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate((data.ctrl, self._tau, self._check, self._st_out, self._forces)):
            buf.set_res(i, memoryview(a))
        self._buf, self._eval, self._data = buf, ev, data  # the buffer holds pointers: keep the owners
        # memoryviews of the per-tick scalars: an element read or write costs a third of numpy's
        self._par_mv, self._check_mv = memoryview(self._par), memoryview(self._check)
        self._st_mv, self._st_out_mv = memoryview(self._st), memoryview(self._st_out)
        for entry in self._maps.values():
            entry[1:] = [None, None]
        # the views _refresh reads and writes (an MjData field access costs ~1 us; these arrays live as
        # long as ``data``): per foot, the capsule centre, its axis column, the axis buffer, then per end
        # point (heel, toe) its position and the three rows of its Jacobian
        Jr, pts = self._Jraw, self._pts
        self._feet = [(Jr[3 * i:3 * i + 3], pts[i], self.idx.foot_body[i // 2]) for i in range(4)]
        self._Jeq_flat = self._Jeq.reshape(-1)

    def _maps_eval(self, stance: tuple, sw: int):
        """The bound evaluator of this contact mode's maps (:func:`~stlc.sim.passivity_law.build_maps`)."""
        entry = self._maps.get((stance, sw))
        if entry is None:
            fn = self._fns.get((stance, sw))
            if fn is None:  # a mode a walk does not meet (e.g. flight): the virtual machine, built once
                fn = self._built((stance, sw), lambda: build_maps(self.m, self.idx, self.g, self._consts, stance, sw))
            entry = self._maps[(stance, sw)] = [fn, None, None]
        if entry[2] is None:
            d = self._data
            buf, ev = entry[0].buffer()
            for i, a in enumerate((self._Jraw, self._Jeq, self._M, d.subtree_com, d.geom_xpos, d.geom_xmat, d.xaxis)):
                buf.set_arg(i, memoryview(a.reshape(-1)))
            buf.set_res(0, memoryview(self._Mbig.reshape(-1, order="F")))
            buf.set_res(1, memoryview(self._B.reshape(-1, order="F")))
            entry[1:] = [buf, ev]
        return entry[2]

    def __deepcopy__(self, memo):
        """A copy that continues this controller exactly (:class:`stlc.sim.fork.PushFork`): the casadi
        functions are shared (immutable), their buffers -- raw pointers into this controller's and its
        ``MjData``'s arrays -- are rebuilt for the copy's own arrays on its first tick."""
        import copy

        new = memo[id(self)] = object.__new__(type(self))
        for k, v in self.__dict__.items():
            if k in ("_buf", "_eval", "_data", "_feet", "_Jeq_flat", "_par_mv", "_check_mv", "_st_mv", "_st_out_mv",
                     "_par_ref"):
                # views of the old arrays: rebound by _bind on the copy's first tick (_par_ref below)
                v = None
            elif k == "_maps":
                v = {key: [entry[0], None, None] for key, entry in v.items()}
            elif k not in ("_law_fn", "_fns", "_fkey"):
                v = copy.deepcopy(v, memo)
            setattr(new, k, v)
        new._par_ref = new._par[:27]
        return new

    # ------------------------------------------------------------------ control
    def control(self, data, cmd: WbcCommand) -> np.ndarray:
        """Actuator torques (model.nu,) for this physics step; also writes ``data.ctrl``."""
        t0 = _perf_counter() if self.solve_times is not None else 0.0
        if self._tick % self.cmd_every == 0:
            self._t_cmd = data.time
            self._take_cmd(cmd)
        return self.control_latched(data, t0)

    def latch(self, data, cmd: WbcCommand) -> None:
        """The first part of :meth:`control`: latch ``cmd`` on the ticks that take a fresh command (the rest
        is :meth:`control_latched`, or the walking kernel of :mod:`stlc.sim.fastloop`)."""
        if self._tick % self.cmd_every == 0:
            self._t_cmd = data.time
            self._take_cmd(cmd)

    def control_latched(self, data, t0=None) -> np.ndarray:
        """:meth:`control` after its latch (:meth:`latch`)."""
        if t0 is None:
            t0 = _perf_counter() if self.solve_times is not None else 0.0
        self._tick += 1
        if data is not self._data:
            self._bind(data)
        ok = True
        try:
            if self._tick_law % self.proj_every == 0 or self._proj_key != self._key:
                self._refresh(data, *self._key)
            self._tick_law += 1
            self._par_mv[self._i_tc] = data.time - self._t_cmd
            self._mj.mj_subtreeVel(self.m, data)
            self._eval()  # the law: data.ctrl, tau, check, st_out, forces (stlc.sim.passivity_law)
            ok = math.isfinite(self._check_mv[0])  # a NaN or an infinity in any torque makes the sum non-finite
            if not ok:
                self.last_status = "non-finite torque"
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            ok = False
            self.last_status = f"{type(exc).__name__}: {exc}"
        if ok:
            self._st_mv[:] = self._st_out_mv
            self.last_status = "ok"
        else:  # safe fallback: motor damping only, counted like the QP's failures
            self.n_fail += 1
            qd = data.qvel[self.idx.act_dof]
            tau = -self.damping * np.where(np.isfinite(qd), qd, 0.0)
            np.clip(tau, -self._tau_max, self._tau_max, out=self._tau)
            np.divide(self._tau, self.idx.gear, out=data.ctrl)
            self._proj_key = None  # rebuild the maps on the next tick
        if self.solve_times is not None:
            self.solve_times.append(_perf_counter() - t0)
        return self._tau

    def _refresh(self, data, stance: tuple, sw: int):
        """The configuration-dependent maps, every ``proj_every`` ticks and at every change of the contact
        set (module docstring, "Rates"): the four foot points' Jacobians (``mj_jac``), the loop rows of
        ``efc_J`` and the mass matrix into the buffers of :func:`~stlc.sim.passivity_law.build_maps`,
        which writes ``Mbig`` and ``B`` of the law in place."""
        mj, m = self._mj, self.m
        # the four capsule end points, centre +- half_len * axis (heel, toe of each foot: a negated product
        # added is the subtraction, bit for bit), in two numpy operations on the rows of both feet
        g4 = self._g4
        np.multiply(data.geom_xmat[g4, 2::3], self._hl4, out=self._ax4)
        np.add(data.geom_xpos[g4], self._ax4, out=self._pts)
        for J, pt, body in self._feet:  # and their Jacobians
            mj.mj_jac(m, data, J, None, pt, body)
        np.copyto(self._Jeq_flat, data.efc_J[: self._Jeq_flat.size])
        if sw >= 0:
            mj.mj_fullM(m, data, self._M)
        self._maps_eval(stance, sw)()
        self._proj_key = (stance, sw)
