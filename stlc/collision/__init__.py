"""Learned leg self-collision constraint of Agility's Cassie (issue 13).

* :mod:`.geometry`: the exact check: reduced-order query -> leg IK with the closed chains -> signed
  distance between the left and right legs' collision capsules (``mujoco.mj_geomDistance``);
* :mod:`.dataset`: seeded sampling (dense near crossed feet, whole swing path) and parallel labelling;
* :mod:`.model`: the small tanh MLP, evaluated in numpy, casadi and torch from one set of weights
  (shipped at ``stlc/data/leg_clearance.npz``), and ``register_leg_clearance(doc)`` for the specs;
* :mod:`.train`: the asymmetric-loss training, calibration and the held-out report (vs the ellipse);
* :mod:`.derivatives`: the network's closed-form gradient and 6 x 6 Hessian, as casadi Functions;
* :mod:`.swing`: the clearance as STL-MPC constraints along the swing (checked points, the margin
  argument, one soft-min row per knot interval, the NLP's derivatives assembled from the blocks);
* :mod:`.cli`: ``stlc collision data`` / ``stlc collision train``.

Input convention: see :mod:`stlc.collision.model` (left-stance frame, metres, mirror y for right stance).
"""
from .model import (N_INPUTS, WEIGHTS_PATH, clearance_casadi, clearance_numpy, clearance_torch, leg_clearance_casadi,
                    leg_clearance_numpy, leg_clearance_torch, load_weights, register_leg_clearance)

__all__ = ["N_INPUTS", "WEIGHTS_PATH", "clearance_casadi", "clearance_numpy", "clearance_torch", "leg_clearance_casadi",
           "leg_clearance_numpy", "leg_clearance_torch", "load_weights", "register_leg_clearance"]
