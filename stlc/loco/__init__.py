"""Reduced-order locomotion: the enhanced LIPM, the ALIP baseline, the STL-MPC, a closed-loop
simulator and the push-recovery sweep (issue 4), and the locomotion vocabulary the Cassie simulator
(:mod:`stlc.sim`) shares: :class:`Push` (:mod:`.push`), :class:`ReducedState` (:mod:`.state`), the
plan interface and its adapter (:mod:`.planning`), the recovery criterion and the push-limit search
(:mod:`.limits`) and the spec signals (:mod:`.spec`, read from ``specs/loco/signals.stl``).

Heavy dependencies load lazily: ``import stlc.loco`` imports numpy only; casadi is imported when an
:class:`~stlc.loco.mpc.StlMpc` is built, matplotlib when a plot is drawn.
"""

from .alip import AlipFootPlacement, FootCommand, alip_foothold
from .limits import PushLimit, Recovery, judge_recovery, push_limit
from .lipm import Gait, flow, orbital_energy, reset
from .planning import LocoPlanner, Plan, Planner
from .push import Push
from .reduced_sim import Trace, evaluate_recovery, simulate
from .spec import load_loco_spec, signal_names
from .state import ReducedState

__all__ = ["Gait", "flow", "reset", "orbital_energy", "AlipFootPlacement", "FootCommand", "alip_foothold",
           "Push", "ReducedState", "Trace", "simulate", "evaluate_recovery", "load_loco_spec", "signal_names",
           "Recovery", "judge_recovery", "PushLimit", "push_limit", "Plan", "Planner", "LocoPlanner",
           "StlMpc", "MpcConfig"]


def __getattr__(name):
    # the MPC pulls in casadi: only on first use
    if name in ("StlMpc", "MpcConfig"):
        from . import mpc

        return getattr(mpc, name)
    raise AttributeError(name)
