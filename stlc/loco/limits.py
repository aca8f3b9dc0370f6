"""Push recovery: the one success criterion and the one push-limit search, for both simulators.

Success (:func:`judge_recovery`, the reduced sweep's protocol, applied to the reduced model and to
Cassie alike): no fall, no leg-leg contact, every foothold on the treadmill (``always phi_foot``),
one of the first ``recovery_steps`` (2) steps of the push a proper apex keyframe inside the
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

The steps of a push (:func:`recovery_keyframes`) are the touchdowns after the push *starts*. A keyframe
(the first sample after a touchdown) is read where it is, or at the push's end when the touchdown came
while the push still acted: the orbital energies sigma_x, sigma_y that ``phi_riem`` reads are invariant
within a step only without the push. Counting from the push's end instead (until session 16) made a
touchdown 1 ms before the end a step the verdict did not count, and one 1 ms after the end the first
of the two: on Cassie at phase 0.75, where both controllers' touchdowns fall near the end of the
0.1 s push, ALIP (touchdowns ~5 ms before it) was granted a third step that the STL-MPC (~1-30 ms
after it) was not (docs/results/campaign.md, session 17). Counted from the start, the verdict changes
continuously with the touchdown time; its one jump is at the push's start, where no controller has
reacted yet (a push at phase 0 starts at the touchdown itself, which is not a step of it: the
touchdown time is the keyframe sample's time less its ``t_step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Recovery", "judge_recovery", "recovery_keyframes", "FailureWatch", "PushLimit", "push_limit",
           "UPRIGHT_SPEC", "LEG_CONTACT_SPEC"]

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


def recovery_keyframes(time, signals: dict, push: tuple, pending: bool = False) -> tuple:
    """(indices, pending): the samples of ``time`` at which the push's steps are judged (module
    docstring). A step is a touchdown after the push's start ``push[0]``: its keyframe sample k
    (``keyframe`` > 0.5, the first sample after it) with a touchdown time ``time[k] - t_step[k]``
    later than the start -- so at phase 0, where the push starts at the touchdown, that touchdown is
    not one. It is read at k when k is at or after the push's end ``push[1]``, else at the first
    sample at or after the end (two touchdowns under one push read there once). ``pending``: a
    touchdown under the push came before ``time`` begins (a trace fed in pieces,
    :class:`FailureWatch`); the returned flag says whether one still waits for the push's end at the
    last sample. A push ``(nan, nan)``: every keyframe is a step, read where it is."""
    time = np.asarray(time, dtype=float)
    keys = np.flatnonzero(np.asarray(signals["keyframe"]) > 0.5)
    t0, t1 = float(push[0]), float(push[1])
    if not math.isfinite(t0):
        return [int(k) for k in keys], False
    touchdown = time[keys] - np.asarray(signals["t_step"], dtype=float)[keys]
    after_end = np.flatnonzero(time >= t1 - 1e-9)
    out = []
    for k, t_td in zip(keys, touchdown):
        if t_td <= t0 + 1e-9:
            continue
        if time[k] >= t1 - 1e-9:
            out.append(int(k))
        else:
            pending = True
    if pending and after_end.size:
        out.append(int(after_end[0]))
        pending = False
    return sorted(set(out)), pending


def _read_at(signals: dict, idx) -> dict:
    """``signals`` with the keyframe flag raised at the samples ``idx`` (a step read at the push's end
    is a keyframe there: ``phi_keyframe``'s ``at_touchdown``)."""
    mark = np.array(signals["keyframe"], dtype=float, copy=True)
    mark[list(idx)] = 1.0
    return {**signals, "keyframe": mark}


def judge_recovery(time, signals: dict, dt: float, doc, push: tuple, *, failed: bool = False,
                   reason: str = "", recovery_steps: int = 2, walk_on_keyframes: int = 2) -> Recovery:
    """Judge a pushed walk from its trace (``time`` and the ``signals`` at a uniform ``dt``) with the
    numpy reference monitor of the compiled locomotion specs ``doc``; ``push`` = (start, end) [s],
    (nan, nan) for none.

    ``phi_step`` is evaluated at every sample and read at the push's steps
    (:func:`recovery_keyframes`: the touchdowns after the push's start, read at the push's end when
    they came under it); ``phi_loco`` is reported at the end of the push (its ``eventually`` then
    ranges over the rest of the trace); ``phi_upright`` and ``no_leg_contact`` (when ``doc`` has
    them) over the whole trace, at its first sample. ``failed``/``reason``: the simulator's own
    verdict (a fall or a leg contact), which fails the walk whatever the trace says.
    ``leg_clearance`` is given the shipped learned model
    (:func:`stlc.collision.register_leg_clearance`) unless ``doc`` already has a numpy implementation.
    """
    time = np.asarray(time, dtype=float)
    kf = recovery_keyframes(time, signals, push)[0]
    signals = _read_at(signals, kf)
    riem = np.asarray(doc.robustness("phi_step", signals, dt), dtype=float)
    foot = np.asarray(doc.robustness("phi_foot", signals, dt), dtype=float)
    loco = np.asarray(doc.robustness("phi_loco", signals, dt), dtype=float)
    rho_foot = float(np.min(foot))
    t1 = float(push[1]) if math.isfinite(push[1]) else float(time[0])
    k1 = min(int(math.ceil((t1 - time[0]) / dt - 1e-9)), len(time) - 1)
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
    pieces -- and ``phi_step`` at each new step of the push (:func:`recovery_keyframes`; ``push`` =
    (start, end) once the push has started, None before: no keyframe counts)."""

    def __init__(self, doc, dt: float, recovery_steps: int = 2):
        self.doc, self.dt, self.recovery_steps = doc, dt, recovery_steps
        self.specs = [n for n in (UPRIGHT_SPEC, LEG_CONTACT_SPEC) if n in doc.all_specs]
        if LEG_CONTACT_SPEC in self.specs:
            _with_leg_clearance(doc)
        self.riem_kf: list = []
        self._pending = False   # a touchdown under the push, read at its end in a later piece

    def update(self, time, signals: dict, push: tuple | None) -> str:
        if len(time) == 0:
            return ""
        for name in self.specs:
            rho = float(np.asarray(self.doc.robustness(name, signals, self.dt), dtype=float)[0])
            if rho < 0:
                return f"{name} violated at t <= {float(time[-1]):.3f} s (robustness {rho:.4f})"
        foot = float(np.min(np.asarray(self.doc.robustness("phi_foot", signals, self.dt), dtype=float)))
        if foot < 0:
            return f"a foothold left the treadmill (phi_foot robustness {foot:.3f})"
        if push is not None and len(self.riem_kf) < self.recovery_steps:
            kf, self._pending = recovery_keyframes(time, signals, push, self._pending)
            if kf:   # most pieces (one 0.25 s poll) hold no step of the push
                riem = np.asarray(self.doc.robustness("phi_step", _read_at(signals, kf), self.dt), dtype=float)
                self.riem_kf += [float(riem[k]) for k in kf]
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
