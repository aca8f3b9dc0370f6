"""Compiling the STL-MPC's NLP functions to C, cached on disk (:func:`compile_nlp`)."""

from __future__ import annotations

import time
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
    took): without that a first ``stlc walk --controller stl-mpc`` is silent for minutes.
    """
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile

    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        return None
    cache = os.path.expanduser(os.environ.get("STLC_CACHE_DIR", "~/.cache/stlc"))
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
        digest = hashlib.sha256(open(src, "rb").read() + " ".join(flags).encode()).hexdigest()[:16]
        so = os.path.join(cache, f"stl_mpc_{digest}.so")
        if os.path.exists(so):
            return so
        try:
            os.makedirs(cache, exist_ok=True)
        except OSError as exc:
            _say(f"cannot create the STL-MPC cache {cache} ({exc.strerror}); set STLC_CACHE_DIR to a writable "
                 "directory. Using the slower casadi virtual machine instead")
            return None
        tmp_so = os.path.join(tmp, "out.so")
        size_mb = os.path.getsize(src) / 1e6
        _say(f"compiling the STL-MPC's NLP ({getattr(solver, 'name', lambda: 'nlp')()}, {size_mb:.0f} MB of C) "
             f"with {os.path.basename(cc)} {' '.join(flags)}: first run only, about 0.5-2 min per solver "
             f"(2 solvers) on one core; cached in {cache} (STLC_CACHE_DIR)")
        t0 = time.perf_counter()
        proc = None
        try:
            proc = subprocess.Popen([cc, *flags, "-fPIC", "-shared", src, "-o", tmp_so, "-lm"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            while True:
                try:
                    _, err = proc.communicate(timeout=30.0)
                    break
                except subprocess.TimeoutExpired:
                    elapsed = time.perf_counter() - t0
                    if elapsed > 1200:
                        proc.kill()
                        proc.communicate()
                        raise subprocess.TimeoutExpired(cc, 1200) from None
                    _say(f"  ... still compiling ({elapsed:.0f} s)")
            if proc.returncode != 0:
                raise subprocess.CalledProcessError(proc.returncode, cc, stderr=err)
        except (OSError, subprocess.SubprocessError) as exc:
            _say(f"compiling the STL-MPC's NLP failed ({type(exc).__name__}); using the slower casadi "
                 "virtual machine instead")
            return None
        finally:
            if proc is not None and proc.poll() is None:  # interrupted: do not leave the compiler running
                proc.kill()
                proc.wait()
        _say(f"  compiled in {time.perf_counter() - t0:.0f} s: {so}")
        # atomic publish: concurrent workers may compile the same library
        part = so + f".{os.getpid()}.part"
        shutil.copyfile(tmp_so, part)
        os.replace(part, so)
        return so


def _say(message: str) -> None:
    """A progress line on stderr (never stdout: ``--json`` output stays clean)."""
    import sys

    print(f"stlc: {message}", file=sys.stderr, flush=True)

