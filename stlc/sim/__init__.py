"""Cassie in MuJoCo: scene, whole-body controller, planners, closed-loop runs (``stlc sim``).

Heavy libraries (mujoco, matplotlib, quadprog) are imported lazily inside the submodules' functions,
so ``import stlc.sim`` is cheap.  Entry points:

- :func:`stlc.sim.run.simulate` runs a closed loop (:class:`stlc.sim.loop.ClosedLoop`) and returns a
  :class:`stlc.sim.config.RunResult`; :mod:`stlc.sim.limits` is the push protocol.
- The locomotion vocabulary is :mod:`stlc.loco`'s (one ``Push``, one ``ReducedState``, the plan
  interface and adapter, the recovery criterion and push-limit search, the spec signals);
  :mod:`stlc.sim.planner` re-exports the plan interface and holds the Cassie ALIP and STL-MPC planners.
"""
