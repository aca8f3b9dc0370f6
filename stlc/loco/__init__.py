"""Reduced-order locomotion: the enhanced LIPM, the ALIP baseline, the STL-MPC, a closed-loop
simulator and the push-recovery sweep (issue 4).

Heavy dependencies load lazily: ``import stlc.loco`` imports numpy only; casadi is imported when an
:class:`~stlc.loco.mpc.StlMpc` is built, matplotlib when a plot is drawn.
"""

from .alip import AlipFootPlacement, FootCommand, alip_foothold
from .lipm import Gait, flow, orbital_energy, reset
from .reduced_sim import Push, ReducedState, Trace, evaluate_recovery, load_loco_spec, simulate

__all__ = ["Gait", "flow", "reset", "orbital_energy", "AlipFootPlacement", "FootCommand", "alip_foothold",
           "Push", "ReducedState", "Trace", "simulate", "evaluate_recovery", "load_loco_spec", "StlMpc", "MpcConfig"]


def __getattr__(name):
    # the MPC pulls in casadi: only on first use
    if name in ("StlMpc", "MpcConfig"):
        from . import mpc

        return getattr(mpc, name)
    raise AttributeError(name)
