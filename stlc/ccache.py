"""C sources compiled to shared libraries, cached on disk by the hash of what went into them.

Three parts of stlc compile generated C at run time: the STL-MPC's NLP functions
(:mod:`stlc.loco.codegen`), the passivity controller's law and maps (:mod:`stlc.sim.passivity_law`) and
the native online monitors (:mod:`stlc.online.native`). They share this one mechanism: find the C
compiler (``$CC``, else ``gcc``, else ``cc``), look for ``<stem>_<digest><suffix>`` under
``$STLC_CACHE_DIR`` (default ``~/.cache/stlc``; the digest covers the source, the compiler arguments,
the machine type and a caller's salt), else compile into a temporary directory and publish the result
atomically (concurrent workers may compile the same library). A cold compile says so on stderr (never
stdout: ``--json`` output stays clean); long ones say it again every 30 s.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Optional, Sequence

__all__ = ["CompileError", "c_compiler", "cache_dir", "cached_library", "say"]


class CompileError(RuntimeError):
    """No library: no compiler, an unwritable cache, or the compiler failed (the message says which)."""


def c_compiler() -> Optional[str]:
    """The C compiler to use, or None."""
    return shutil.which(os.environ.get("CC", "") or "gcc") or shutil.which("cc")


def cache_dir(sub: str = "") -> str:
    return os.path.join(os.path.expanduser(os.environ.get("STLC_CACHE_DIR", "~/.cache/stlc")), sub)


def say(message: str) -> None:
    """A progress line on stderr."""
    print(f"stlc: {message}", file=sys.stderr, flush=True)


def cached_library(c_file: str, stem: str, args: Sequence[str] = (), *, sub: str = "", suffix: str = ".so",
                   salt: str = "", announce: Optional[str] = None, timeout: float = 1200.0) -> str:
    """The path of the shared library compiled from ``c_file`` with ``cc args -fPIC -shared ... -lm``,
    from the cache when it is there. ``announce``: the stderr line of a cold compile (with the cache
    directory appended). Raises :class:`CompileError`."""
    cc = c_compiler()
    if cc is None:
        raise CompileError("no C compiler (set CC)")
    with open(c_file, "rb") as fh:
        digest = hashlib.sha256(fh.read() + " ".join(args).encode() + platform.machine().encode()
                                + salt.encode()).hexdigest()[:16]
    cache = cache_dir(sub)
    path = os.path.join(cache, f"{stem}_{digest}{suffix}")
    if os.path.exists(path):
        return path
    try:
        os.makedirs(cache, exist_ok=True)
    except OSError as exc:
        raise CompileError(f"cannot create the cache {cache} ({exc.strerror}); set STLC_CACHE_DIR to a "
                           "writable directory") from None
    if announce:
        say(f"{announce}; cached in {cache} (STLC_CACHE_DIR)")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out" + suffix)
        proc = None
        try:
            proc = subprocess.Popen([cc, *args, "-fPIC", "-shared", c_file, "-o", out, "-lm"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            while True:
                try:
                    _, err = proc.communicate(timeout=30.0)
                    break
                except subprocess.TimeoutExpired:
                    if time.perf_counter() - t0 > timeout:
                        raise CompileError(f"the C compiler ran past {timeout:.0f} s") from None
                    say(f"  ... still compiling ({time.perf_counter() - t0:.0f} s)")
        except OSError as exc:
            raise CompileError(f"the C compiler could not run ({exc})") from None
        finally:
            if proc is not None and proc.poll() is None:   # interrupted: do not leave it running
                proc.kill()
                proc.wait()
        if proc.returncode != 0:
            first = next((ln for ln in err.splitlines() if "error" in ln), err[-300:])
            raise CompileError(f"the C compiler failed: {first.strip()}")
        part = f"{path}.{os.getpid()}.part"
        shutil.copyfile(out, part)
        os.replace(part, path)
    if time.perf_counter() - t0 > 10:
        say(f"  compiled in {time.perf_counter() - t0:.0f} s: {path}")
    return path
