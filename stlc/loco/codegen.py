"""Compiling the STL-MPC's NLP functions to C, cached on disk (:func:`compile_nlp`)."""

from __future__ import annotations

from typing import Optional

__all__ = ["compile_nlp"]


def compile_nlp(solver, flags: tuple = ("-O1",), given_functions: bool = False) -> Optional[str]:
    """Generate C for the solver's NLP functions and compile it to a shared library, cached by the
    hash of the source under ``$STLC_CACHE_DIR`` (default ``~/.cache/stlc``). Returns the library's
    path, or None when no C compiler works (the caller then keeps the SX virtual machine).
    ``given_functions``: the solver was given some of its functions as options (``jac_g``,
    ``hess_lag``); they are generated too, under the names the solver loads them by.

    Why: the exact Hessian of the robustness dominates a tick in the SX VM (~0.7 ms per evaluation in
    a probe, ~0.03 ms compiled); compiling costs minutes on a cold cache, hence the cache.
    A cold compile says so on stderr (what, where the cache is, a heartbeat every 30 s, the time it
    took; :func:`stlc.ccache.cached_library`): without that a first ``stlc walk --controller stl-mpc``
    is silent for minutes.
    """
    import os
    import tempfile

    from ..ccache import CompileError, cached_library, say

    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # the code generator writes into the working directory
            if given_functions:
                # the oracle and every function the solver evaluates, by name: what
                # generate_dependencies writes (byte for byte), and also the functions given as
                # options (the learned clearance's nlp_jac_g / nlp_hess_l), which it leaves out
                import casadi as ca

                cg = ca.CodeGenerator("stl_mpc_nlp.c")
                cg.add(solver.oracle())
                for name in solver.get_function():
                    cg.add(solver.get_function(name))
                cg.generate()
            else:
                solver.generate_dependencies("stl_mpc_nlp.c")
        finally:
            os.chdir(cwd)
        src = os.path.join(tmp, "stl_mpc_nlp.c")
        size_mb = os.path.getsize(src) / 1e6
        name = getattr(solver, "name", lambda: "nlp")()
        try:
            return cached_library(src, "stl_mpc", flags, announce=(
                f"compiling the STL-MPC's NLP ({name}, {size_mb:.0f} MB of C) with {' '.join(flags)}: first run "
                f"only, about 0.5-2 min per solver (2 solvers) on one core"))
        except CompileError as exc:
            say(f"compiling the STL-MPC's NLP failed ({exc}); using the slower casadi virtual machine instead")
            return None
