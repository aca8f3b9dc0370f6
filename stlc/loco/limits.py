"""Push recovery: the one success criterion and the one push-limit search, for both simulators.

Success (:func:`judge_recovery`, the reduced sweep's protocol, applied to the reduced model and to
Cassie alike): no fall, no leg-leg contact, every foothold on the treadmill (``always phi_foot``),
one of the first ``recovery_steps`` (2) keyframes after the push a proper apex keyframe inside the
Riemannian region (``phi_step = phi_keyframe and phi_riem``), and the last ``walk_on_keyframes`` (2)
keyframes of the trace too (walking on), and -- when the compiled specs have them, as
``specs/loco/recovery.stl`` does -- staying upright throughout (``phi_upright``: pelvis height band and
tilt bound, ``specs/loco/upright.stl``) and no leg-leg contact by the learned leg clearance
(``no_leg_contact`` of ``specs/loco/collision.stl``: the signed distance between the legs' collision
capsules that :mod:`stlc.collision` learned from Cassie's geometry stays >= 0 at every sample; the
plan's margin ``clearance_min`` is the planner's, not the judge's: a plan that keeps 2 cm and executes
1.5 cm did not touch). The latter is the leg contact of a model that has no legs (the reduced plant checks
only the feet's distance), and the same for every controller. It reads only the recorded signals
(``specs/loco/signals.stl``, ``pelvis_tilt`` for the upright clause and ``swing_z``, the swing foot's
height, for the leg clearance), so any simulator whose trace has them can be judged.

A trial can end as soon as its verdict is sure to be a failure (:class:`FailureWatch`, used by the
Cassie campaign): each ``always`` clause above has a pointwise body, so one violating sample fails the
walk whatever follows, and so do ``recovery_steps`` keyframes after the push all outside the region.
The verdict of the shortened trace is then the same failure (:func:`judge_recovery` checks the
clauses in the order that makes it so); what the remaining seconds would have added (a fall after
the foothold that left the treadmill, more leg contacts) is not simulated, so the reason is the first
sure one in time.

Limit (:func:`push_limit`): the largest force F (fixed duration) such that a trial succeeds, by
bisection on [0, f_max], assuming success is monotone in F. ``f_max`` itself is tried first, so a
controller that survives it is reported as ">= f_max" (``capped``); otherwise the result is the
largest force *seen* to succeed (``lo`` of the final bracket, within f_max / 2^iterations of the
threshold). The simulator is a parameter: ``trial(force) -> Recovery``
(:func:`stlc.loco.sweep.trial` on the reduced model, :func:`stlc.sim.limits.cassie_trial` on Cassie).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Recovery", "judge_recovery", "FailureWatch", "PushLimit", "push_limit", "UPRIGHT_SPEC",
           "LEG_CONTACT_SPEC"]

UPRIGHT_SPEC = "phi_upright"        # specs/loco/upright.stl
LEG_CONTACT_SPEC = "no_leg_contact"  # specs/loco/collision.stl
LEG_CLEARANCE_EXTERN = "leg_clearance"


@dataclass
class Recovery:
    """Verdict of one pushed walk (see the module docstring)."""

    success: bool
    reason: str
    rho_loco_after_push: float
    rho_foot: float
    riem_at_keyframes: list
    rho_upright: float = math.nan    # robustness of phi_upright over the whole trace (nan: not judged)
    rho_legs: float = math.nan       # robustness of no_leg_contact over the whole trace [m] (nan: not judged)


def _with_leg_clearance(doc) -> None:
    """Give ``doc`` the shipped learned leg clearance as its numpy ``leg_clearance`` unless it has one."""
    if LEG_CLEARANCE_EXTERN not in doc.functions("numpy"):
        from ..collision import register_leg_clearance

        register_leg_clearance(doc)


def _always_robustness(doc, name: str, signals: dict, dt: float, time) -> tuple:
    """(rho, t): the robustness of ``always phi`` spec ``name`` at the first sample, and the time of
    its worst sample. rho_k = min_{j >= k} r_j is non-decreasing in k, so the worst sample is the
    last k with rho_k = rho_0."""
    rho = np.asarray(doc.robustness(name, signals, dt), dtype=float)
    k = int(np.flatnonzero(rho <= rho[0])[-1])
    return float(rho[0]), float(time[k])


def judge_recovery(time, signals: dict, dt: float, doc, push_end: float, *, failed: bool = False,
                   reason: str = "", recovery_steps: int = 2, walk_on_keyframes: int = 2) -> Recovery:
    """Judge a pushed walk from its trace (``time`` and the ``signals`` at a uniform ``dt``) with the
    numpy reference monitor of the compiled locomotion specs ``doc``.

    ``phi_step`` is evaluated at every sample and read at the keyframe samples (first sample after
    each touchdown) from ``push_end`` on; ``phi_loco`` is reported at the end of the push (its
    ``eventually`` then ranges over the rest of the trace); ``phi_upright`` and ``no_leg_contact``
    (when ``doc`` has them) over the whole trace, at its first sample. ``failed``/``reason``: the
    simulator's own verdict (a fall or a leg contact), which fails the walk whatever the trace says.
    ``leg_clearance`` is given the shipped learned model
    (:func:`stlc.collision.register_leg_clearance`) unless ``doc`` already has a numpy implementation.
    """
    time = np.asarray(time, dtype=float)
    riem = np.asarray(doc.robustness("phi_step", signals, dt), dtype=float)
    foot = np.asarray(doc.robustness("phi_foot", signals, dt), dtype=float)
    loco = np.asarray(doc.robustness("phi_loco", signals, dt), dtype=float)
    rho_foot = float(np.min(foot))
    t1 = push_end if math.isfinite(push_end) else float(time[0])
    k1 = min(int(math.ceil((t1 - time[0]) / dt - 1e-9)), len(time) - 1)
    kf = [k for k in np.flatnonzero(np.asarray(signals["keyframe"]) > 0.5) if time[k] >= t1 - 1e-9]
    riem_kf = [float(riem[k]) for k in kf]
    rho_loco = float(loco[max(k1, 0)])
    rho_up = rho_legs = t_legs = math.nan
    if UPRIGHT_SPEC in doc.all_specs:
        rho_up = float(np.asarray(doc.robustness(UPRIGHT_SPEC, signals, dt), dtype=float)[0])
    if LEG_CONTACT_SPEC in doc.all_specs:
        _with_leg_clearance(doc)
        rho_legs, t_legs = _always_robustness(doc, LEG_CONTACT_SPEC, signals, dt, time)

    def verdict(ok: bool, why: str) -> Recovery:
        return Recovery(ok, why, rho_loco, rho_foot, riem_kf, rho_up, rho_legs)

    if failed:
        return verdict(False, reason)
    if rho_up < 0:
        return verdict(False, f"did not stay upright (phi_upright robustness {rho_up:.3f})")
    if rho_legs < 0:
        return verdict(False, f"leg contact (learned clearance): no_leg_contact robustness {rho_legs:.4f} m "
                       f"at t={t_legs:.3f} s")
    if rho_foot < 0:
        return verdict(False, f"a foothold left the treadmill (phi_foot robustness {rho_foot:.3f})")
    # the recovery is judged as soon as its keyframes exist (a trace that FailureWatch ended there
    # fails for that reason, not for its length)
    if len(riem_kf) >= recovery_steps and max(riem_kf[:recovery_steps]) < 0:
        return verdict(False, f"keyframe not back in the region within {recovery_steps} steps "
                       f"(phi_step {max(riem_kf[:recovery_steps]):.3f})")
    if len(riem_kf) < recovery_steps + walk_on_keyframes:
        return verdict(False, f"only {len(riem_kf)} steps after the push")
    if min(riem_kf[-walk_on_keyframes:]) < 0:
        return verdict(False, "did not walk on inside the region")
    return verdict(True, "recovered")


class FailureWatch:
    """Whether a growing trace's verdict (:func:`judge_recovery` with the same ``doc``) is already
    sure to fail: :meth:`update` takes the samples recorded since its last call and returns the reason,
    or "" while the walk can still succeed. The ``always`` clauses (``phi_upright``,
    ``no_leg_contact`` when ``doc`` has them, ``phi_foot``) are evaluated on the new samples alone --
    their bodies are pointwise, so the clause's value on the whole trace is the minimum over its
    pieces -- and ``phi_step`` at each new keyframe from ``push_end`` on (None: the push has not
    ended yet, no keyframe counts)."""

    def __init__(self, doc, dt: float, recovery_steps: int = 2):
        self.doc, self.dt, self.recovery_steps = doc, dt, recovery_steps
        self.specs = [n for n in (UPRIGHT_SPEC, LEG_CONTACT_SPEC) if n in doc.all_specs]
        if LEG_CONTACT_SPEC in self.specs:
            _with_leg_clearance(doc)
        self.riem_kf: list = []

    def update(self, time, signals: dict, push_end: float | None) -> str:
        if len(time) == 0:
            return ""
        for name in self.specs:
            rho = float(np.asarray(self.doc.robustness(name, signals, self.dt), dtype=float)[0])
            if rho < 0:
                return f"{name} violated at t <= {float(time[-1]):.3f} s (robustness {rho:.4f})"
        foot = float(np.min(np.asarray(self.doc.robustness("phi_foot", signals, self.dt), dtype=float)))
        if foot < 0:
            return f"a foothold left the treadmill (phi_foot robustness {foot:.3f})"
        if push_end is not None and len(self.riem_kf) < self.recovery_steps:
            riem = np.asarray(self.doc.robustness("phi_step", signals, self.dt), dtype=float)
            t = np.asarray(time, dtype=float)
            for k in np.flatnonzero(np.asarray(signals["keyframe"]) > 0.5):
                if t[k] >= push_end - 1e-9:
                    self.riem_kf.append(float(riem[k]))
            first = self.riem_kf[:self.recovery_steps]
            if len(first) == self.recovery_steps and max(first) < 0:
                return f"keyframe not back in the region within {self.recovery_steps} steps"
        return ""


@dataclass
class PushLimit:
    """The result of :func:`push_limit`: ``max_force`` the largest force seen to succeed (f_max when
    ``capped``), ``first_fail`` the smallest force seen to fail (inf when capped), the number of
    trials, and why the smallest failing force failed."""

    max_force: float
    first_fail: float
    capped: bool
    simulations: int
    reason_above: str


def push_limit(trial: Callable[[float], Recovery], f_max: float, iterations: int) -> PushLimit:
    """Bisection on the push force (module docstring); ``trial(force)`` runs one pushed walk."""
    n = 0

    def ok(f):
        nonlocal n
        n += 1
        return trial(f)

    top = ok(float(f_max))
    if top.success:
        return PushLimit(float(f_max), math.inf, True, n, "")
    lo, hi, why = 0.0, float(f_max), top.reason
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        r = ok(mid)
        if r.success:
            lo = mid
        else:
            hi, why = mid, r.reason
    return PushLimit(lo, hi, False, n, why)
