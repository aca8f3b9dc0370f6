"""Would a compiled per-sample kernel (numba) make ``OnlineMonitor.update`` cheaper? A measurement.

    /work/peers-venv-online/bin/python bench/online_kernel.py      # needs numba (and sentil) in that venv

issue 16's f2 = ``always[0,1000] (x > 0.5 implies eventually[0,100] x < 0)`` at dt = 1, written by hand
as one numba ``@njit`` kernel over preallocated float64/int64 state arrays -- the same van Herk blocks
and delay ring as stlc's generated code (:mod:`stlc.online.codegen`), so the formula work per sample is
compiled -- called from a Python ``update(t, vals)`` that keeps the generated code's per-call work (time
grid check, dict read, finiteness check, the returned ``[(t_k, value)]``). Its values are checked equal
to stlc's first. Printed: numba's import time, the first call's latency (the JIT compile), the install
size of numba + llvmlite, and per-sample CPU time (min and median of 7 interleaved runs over a 20,000
sample chirp) of this kernel, stlc's pure-Python ``update`` and sentil's ``update``.

The question is only whether the per-call dispatch into compiled code costs less than the formula work
it removes; numba is not a dependency of stlc (never add it to requirements).
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import stlc  # noqa: E402
from machine import machine_line  # noqa: E402
from online import PEER_SPECS, SENTIL, chirp  # noqa: E402

INF = math.inf
# state layout in F (float64): running extrema r3, r5; window 3 (max, L = 101): cur, prev, suffix (+1);
# the delay ring of 100; window 5 (min, L = 1001): cur, prev, suffix (+1). I (int64): j, p3, p5.
L3, L5, D = 101, 1001, 100
C3 = 2
Q3, S3 = C3 + L3, C3 + 2 * L3
R = S3 + L3 + 1
C5 = R + D
Q5, S5 = C5 + L5, C5 + 2 * L5
SIZE = S5 + L5 + 1


def build_kernel():
    from numba import njit

    @njit(cache=False)
    def suffix(src, dst, is_min):
        m = INF if is_min else -INF
        for i in range(src.shape[0] - 1, -1, -1):
            v = src[i]
            if (v < m) if is_min else (v > m):
                m = v
            dst[i] = m

    @njit(cache=False)
    def kernel(F, I, x):
        j = I[0]
        t3 = -x
        v2 = 0.5 - x            # not (x > 0.5)
        p = I[1]                # eventually[0, 100] (x < 0): max over L3
        F[C3 + p] = t3
        if t3 > F[0]:
            F[0] = t3
        p += 1
        if p == L3:
            p = 0
            F[0] = -INF
            F[Q3:Q3 + L3] = F[C3:C3 + L3]
            suffix(F[Q3:Q3 + L3], F[S3:S3 + L3], False)
            v4 = F[S3]
        else:
            v4 = F[S3 + p]
            if F[0] > v4:
                v4 = F[0]
        I[1] = p
        m = j % D               # v2 waits D samples to align with the window
        d = F[R + m]
        F[R + m] = v2
        v5 = d if d > v4 else v4
        p = I[2]                # always[0, 1000]: min over L5
        F[C5 + p] = v5
        if v5 < F[1]:
            F[1] = v5
        p += 1
        if p == L5:
            p = 0
            F[1] = INF
            F[Q5:Q5 + L5] = F[C5:C5 + L5]
            suffix(F[Q5:Q5 + L5], F[S5:S5 + L5], True)
            v6 = F[S5]
        else:
            v6 = F[S5 + p]
            if F[1] < v6:
                v6 = F[1]
        I[2] = p
        I[0] = j + 1
        return v6

    return kernel


def make_update(kernel):
    """``update(t, vals)`` around the kernel, with the generated code's per-call work."""
    F = np.full(SIZE, INF)
    F[0] = -INF
    F[C3:R] = -INF          # window 3 is a max: its lists start at -inf
    I = np.zeros(3, np.int64)
    j, t0, tz, latency = 0, 0.0, math.nan, L5 - 1 + D

    def update(t, vals):
        nonlocal j, t0, tz
        if t is not None and not -0.01 <= t - tz - j * 1.0 <= 0.01:
            t0 = tz = t - j * 1.0   # the first stamp (a real monitor raises E602 on a later one)
        s0 = vals["x"]
        if s0 - s0 != 0.0:
            raise ValueError("not finite")
        v = kernel(F, I, s0)
        j += 1
        if j > latency:
            return [(t0 + (j - latency - 1) * 1.0, v)]
        return []
    return update


def site_size(*packages) -> str:
    import importlib.util

    paths = [os.path.dirname(importlib.util.find_spec(p).origin) for p in packages]
    out = subprocess.run(["du", "-sm", *paths], capture_output=True, text=True, check=False).stdout
    return " + ".join(f"{line.split()[0]} MB {os.path.basename(line.split()[1])}" for line in out.splitlines())


def main() -> int:
    try:
        t = time.perf_counter()
        import numba
        imported = time.perf_counter() - t
    except ImportError:
        print("numba is not importable in this venv: nothing to measure")
        return 0
    print(machine_line())
    kernel = build_kernel()
    n = 20000
    rows = [{"x": v} for v in chirp(n)["x"].tolist()]
    times = [float(i) for i in range(n)]
    t = time.perf_counter()
    make_update(kernel)(0.0, rows[0])
    first = time.perf_counter() - t
    doc = stlc.loads(PEER_SPECS)
    mon, upd = doc.online("f2", 1.0), make_update(kernel)
    ours = [v for t, r in zip(times, rows) for _, v in mon.update(t, r)]
    theirs = [v for t, r in zip(times, rows) for _, v in upd(t, r)]
    print(f"numba {numba.__version__}: import {imported:.2f} s, first call (JIT compile) {first:.2f} s, installed "
          f"{site_size('numba', 'llvmlite')}; values equal to stlc's: {ours == theirs} ({len(ours)} values)")
    makers = {"numba kernel update": lambda: make_update(kernel),
              "stlc update (pure Python)": lambda: doc.online("f2", 1.0).update}
    try:
        import sentil
        makers["sentil update"] = lambda: sentil.OnlineMonitor(SENTIL["f2"]).update
    except ImportError:
        pass
    res: dict[str, list] = {k: [] for k in makers}
    for _ in range(7):
        for k, make in makers.items():
            update = make()
            c = time.process_time()
            for t, r in zip(times, rows):
                update(t, r)
            res[k].append((time.process_time() - c) / n * 1e6)
    print("\n| f2, us per sample (CPU) | min | median |\n|---|---:|---:|")
    for k, v in res.items():
        print(f"| {k} | {min(v):.2f} | {statistics.median(v):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
