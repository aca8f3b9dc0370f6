"""Cassie in MuJoCo: scene, whole-body controller, planners, closed-loop runs (``stlc sim``).

Heavy libraries (mujoco, matplotlib, quadprog) are imported lazily inside the submodules' functions,
so ``import stlc.sim`` is cheap.  Entry points:

- :func:`stlc.sim.run.simulate` runs a closed loop and returns a :class:`stlc.sim.run.RunResult`.
- :mod:`stlc.sim.planner` holds the plan interface (:class:`Plan`, :class:`ReducedState`,
  :class:`Planner`) shared with the STL-MPC in ``stlc.loco``, and the ALIP baseline.
"""
