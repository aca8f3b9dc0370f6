"""Value + gradient of a robustness on batched traces: stlc-torch against stlcg-style and stljax.

    python bench/torch_grad.py                    # N = 1e2, 1e3, 1e4, batch 16, float32, CPU
    python bench/torch_grad.py --sizes 100 1000 --batch 16 --reps 20

Two specs, sample period 1 (bounds in samples), Standard (min/max) semantics:

* ``window``: ``always[0, 50] ((x > 0) implies eventually[0, 20] (y < 1))``
* ``until``:  ``(x > 0) until[0, 20] ((x > 0) and (y > 1))``, which is what stlcg's and stljax's
  ``Until(x > 0, y > 1, [0, 20])`` compute (they require ``x > 0`` at the switching sample too).

Each implementation computes the robustness trace of a (batch, N) pair of signals and the gradient of
``sum_b rho_b(0)`` with respect to both signals. Timed: one forward + backward, repeated, median and
p95 (compile/warm-up runs excluded; a run that takes more than 15 s is timed once). One thread each
(torch and XLA), so that the numbers depend less on how busy the other cores are.

Peak memory: the peak resident set of a fresh worker process during its first forward + backward on
the trace (after jit compilation for stljax, after one run on a tiny trace for the torch ones, so that
one-time initialisation is not counted), above its resident set just before (``/proc/self/clear_refs``
resets the high-water mark); it counts torch's and XLA's buffers alike.

Peers:

* **stlcg-style**: a minimal re-implementation, in this file, of stlcg's algorithm (StanfordASL/stlcg,
  ``stlcg/stlcg.py``): signals time-reversed; ``always``/``eventually`` over ``[a, b]`` as a recurrent
  cell run once per time step in Python whose hidden state (the last ``b`` values) is shifted by a
  ``b x b`` matrix product; ``until`` over ``[a, b]`` as a Python loop over end times, each running an
  unbounded-``always`` cell over the whole prefix (``O(N^2)`` cell steps). Not the stlcg package.
* **stljax**: the ``stljax`` package (``stljax.formula``; ``pip install stljax`` needs jax) when it
  imports, jit-compiled, ``jax.vmap`` over the batch. Its windows build ``N x N`` masks (``O(N^2)``
  time and memory) and its bounded ``until`` ``w`` such masks. A configuration whose masks alone
  would exceed the memory budget (6 GiB) is skipped and says so. (``jax.lax.map`` over the batch does
  not help: the backward pass keeps every trace's masks; for the window spec at N = 1e4 it took 160 s
  and 14 GiB.)

A configuration that would take too long (extrapolated from the previous size) is skipped and says so.
``|drho(0)|`` is the largest difference from stlc-torch's robustness at t = 0 (all three agree there:
the windows lie inside the trace).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

from machine import machine_line

WINDOW_T, WINDOW_W, UNTIL_W = 50, 20, 20
SPECS = {
    "window": f"always[0, {WINDOW_T}] ((x > 0) implies eventually[0, {WINDOW_W}] (y < 1))",
    # stlcg's and stljax's until also require x > 0 at the sample where y > 1 (stlcg's overlap=True);
    # stlc's does not, so stlc-torch evaluates the equivalent formula with (x > 0 and y > 1).
    "until": f"(x > 0) until[0, {UNTIL_W}] ((x > 0) and (y > 1))",
}
IMPLS = ("stlc-torch", "stlcg-style", "stljax")
MEMORY_BUDGET = 6 * 2 ** 30  # bytes of O(N^2) masks we let stljax allocate for the whole batch
TIME_BUDGET = 60.0           # seconds one timed forward+backward may be extrapolated to take


# --------------------------------------------------------------------------- memory


def _rss_kib(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field):
                return int(line.split()[1])
    return 0


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


# --------------------------------------------------------------------------- inputs


def make_signals(n: int, batch: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    t = np.arange(n)[None, :]
    x = np.sin(t / 7.0 + rng.uniform(0, 6, (batch, 1))) + 0.3 * rng.standard_normal((batch, n))
    y = 1.2 * np.cos(t / 11.0 + rng.uniform(0, 6, (batch, 1))) + 0.3 * rng.standard_normal((batch, n))
    return x.astype("float32"), y.astype("float32")


# --------------------------------------------------------------------------- stlc-torch


def stlc_torch_runner(spec: str, x, y):
    import torch

    import stlc
    from stlc.backend import robustness
    from stlc_torch import TorchBackend

    doc = stlc.loads(f"signal x, y\nspec s = {SPECS[spec]}\n")
    backend = TorchBackend()
    tx, ty = torch.from_numpy(x), torch.from_numpy(y)

    def run():
        xs, ys = tx.clone().requires_grad_(), ty.clone().requires_grad_()
        rho = robustness(backend, doc, "s", {"x": xs, "y": ys}, 1.0, check_horizon=False)
        rho[:, 0].sum().backward()
        return rho[:, 0].detach().numpy(), xs.grad, ys.grad

    return run


# --------------------------------------------------------------------------- stlcg-style


def stlcg_runner(spec: str, x, y):
    """stlcg's algorithm (see the module docstring); inputs (batch, time, 1), TIME REVERSED."""
    import numpy as np
    import torch

    class Pred:
        def __init__(self, sign, c):
            self.sign, self.c = sign, c

        def __call__(self, trace):
            return (trace - self.c) if self.sign > 0 else (self.c - trace)

    class Identity:
        def __call__(self, trace):
            return trace

    class Temporal:
        """stlcg's Temporal_Operator: a recurrent cell over the reversed trace."""

        def __init__(self, sub, interval, op):
            self.sub, self.interval, self.op = sub, interval, op
            self.rnn_dim = 1 if not interval else interval[-1]
            self.steps = 1 if not interval else interval[-1] - interval[0] + 1
            self.M = torch.tensor(np.diag(np.ones(self.rnn_dim - 1), k=1)).float()
            self.b = torch.zeros(self.rnn_dim).unsqueeze(-1).float()
            self.b[-1] = 1.0

        def cell(self, x, h0):
            if self.interval is None:
                out = self.op(torch.cat([h0, x], dim=1), dim=1, keepdim=True)[0]
                return out, out
            state = torch.matmul(self.M, h0) + self.b * x
            out = self.op(torch.cat([h0, x], dim=1)[:, :self.steps, :], dim=1, keepdim=True)[0]
            return out, state

        def __call__(self, inputs):
            trace = self.sub(inputs)
            h = torch.ones([trace.shape[0], self.rnn_dim, trace.shape[2]]) * trace[:, :1, :]
            outputs = []
            for xi in torch.split(trace, 1, dim=1):
                o, h = self.cell(xi, h)
                outputs.append(o)
            return torch.cat(outputs, dim=1)

    class Implies:
        def __init__(self, a, b):
            self.a, self.b = a, b

        def __call__(self, inputs):
            x_, y_ = inputs
            return torch.stack([-self.a(x_), self.b(y_)], dim=-1).max(-1)[0]

    class Until:
        """stlcg's Until for a bounded [a, b]."""

        def __init__(self, s1, s2, interval):
            self.s1, self.s2, self.interval = s1, s2, interval

        def __call__(self, inputs):
            t1, t2 = self.s1(inputs[0]), self.s2(inputs[1])
            alw = Temporal(Identity(), None, torch.min)
            a, b = self.interval
            rhs = [torch.ones_like(t1)[:, :b, :] * -1e6]
            for i in range(b, t2.shape[1]):
                A = t2[:, i - b:i - a + 1, :].unsqueeze(-1)
                B = alw(t1[:, :i + 1, :].flip(1))[:, a:b + 1, :].flip(1).unsqueeze(-1)
                rhs.append(torch.cat([A, B], dim=-1).min(-1)[0].max(1, keepdim=True)[0])
            return torch.cat(rhs, dim=1)

    if spec == "window":
        formula = Temporal(Implies(Pred(1, 0.0), Temporal(Pred(-1, 1.0), [0, WINDOW_W], torch.max)),
                           [0, WINDOW_T], torch.min)
    else:
        formula = Until(Pred(1, 0.0), Pred(1, 1.0), [0, UNTIL_W])
    tx = torch.from_numpy(x).flip(1).unsqueeze(-1)
    ty = torch.from_numpy(y).flip(1).unsqueeze(-1)

    def run():
        xs, ys = tx.clone().requires_grad_(), ty.clone().requires_grad_()
        rho = formula((xs, ys))       # reversed: index -1 is t = 0
        rho[:, -1, 0].sum().backward()
        return rho[:, -1, 0].detach().numpy(), xs.grad, ys.grad

    return run


# --------------------------------------------------------------------------- stljax


def stljax_mask_bytes(spec: str, n: int) -> int:
    """float32 bytes of the masks stljax materialises for one trace (a few per operator)."""
    if spec == "window":
        return 4 * 4 * ((n + WINDOW_T + 1) * n + (n + WINDOW_W + 1) * n)
    return 4 * 4 * (UNTIL_W + 1) * (n + UNTIL_W + 1) * n


def stljax_runner(spec: str, x, y, mode: str):
    import jax
    import jax.numpy as jnp
    from stljax import formula as F

    px = F.Predicate("x", lambda s: s[..., 0])
    py = F.Predicate("y", lambda s: s[..., 1])
    if spec == "window":
        phi = F.Always(F.Implies(F.GreaterThan(px, 0.0), F.Eventually(F.LessThan(py, 1.0), interval=[0, WINDOW_W])),
                       interval=[0, WINDOW_T])
    else:
        phi = F.Until(F.GreaterThan(px, 0.0), F.GreaterThan(py, 1.0), interval=[0, UNTIL_W])

    def rho0(signal):  # signal: (time, 2)
        return phi.robustness(signal)

    if mode == "vmap":
        batched = jax.vmap(rho0)
    else:
        def batched(s):
            return jax.lax.map(rho0, s)

    def loss(s):
        r = batched(s)
        return jnp.sum(r), r

    step = jax.jit(jax.value_and_grad(loss, has_aux=True))
    signals = jnp.asarray(__import__("numpy").stack([x, y], -1))
    step = step.lower(signals).compile()

    def run():
        (_, r), grad = step(signals)
        grad.block_until_ready()
        return __import__("numpy").asarray(r), grad, None

    return run


# --------------------------------------------------------------------------- worker / driver


def worker(impl: str, spec: str, n: int, batch: int, reps: int, mode: str) -> dict:
    import numpy as np

    x, y = make_signals(n, batch)
    if impl == "stljax":
        run = stljax_runner(spec, x, y, mode)  # compiled ahead of time for these shapes
    else:
        import torch

        torch.set_num_threads(1)
        factory = stlc_torch_runner if impl == "stlc-torch" else stlcg_runner
        factory(spec, *make_signals(64, 2))()  # torch's lazy initialisation, on a tiny trace
        run = factory(spec, x, y)
    import gc

    gc.collect()
    ok = _reset_peak()
    before = _rss_kib("VmRSS:")
    start = time.perf_counter()
    rho0, *_ = run()  # warm-up (for a very slow implementation, also the one timed run)
    first = time.perf_counter() - start
    # Peak memory from the first run of a fresh process: its heap is clean, so every buffer it needs
    # raises the resident set (a later run would reuse the heap that glibc kept and look almost free).
    peak = max(0, _rss_kib("VmHWM:") - before) / 1024 if ok else float("nan")
    if first > TIME_BUDGET / 4:
        times = [first]
    else:
        reps = reps if first * reps < TIME_BUDGET else max(3, int(TIME_BUDGET // max(first, 1e-9)))
        times = []
        for _ in range(reps):
            start = time.perf_counter()
            run()
            times.append(time.perf_counter() - start)
    times.sort()
    p95 = times[min(len(times) - 1, math.ceil(0.95 * len(times)) - 1)]
    return {"median_s": statistics.median(times), "p95_s": p95, "reps": len(times), "peak_mib": peak,
            "rho0": np.asarray(rho0, dtype=float).reshape(-1).tolist()}


def run_worker(args_list, timeout) -> dict:
    cmd = [sys.executable, __file__, "--worker", *map(str, args_list)]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"skip": f"timed out after {timeout:.0f} s"}
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"skip": f"failed: {tail[:120]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def have_stljax() -> bool:
    try:
        import stljax.formula  # noqa: F401
        return True
    except Exception:  # ImportError, or jax failing to start
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--specs", nargs="+", default=list(SPECS), choices=list(SPECS))
    ap.add_argument("--worker", nargs=6, metavar=("IMPL", "SPEC", "N", "BATCH", "REPS", "MODE"))
    args = ap.parse_args()
    if args.worker:
        impl, spec, n, batch, reps, mode = args.worker
        print(json.dumps(worker(impl, spec, int(n), int(batch), int(reps), mode)))
        return

    import torch

    jax_ok = have_stljax()
    versions = f"torch {torch.__version__}"
    if jax_ok:
        import jax

        versions += f", jax {jax.__version__}, stljax {_version('stljax')}"
    print(f"# {machine_line()}")
    print(f"# value + gradient of sum_b rho_b(0), batch {args.batch}, float32, CPU, one thread; {versions}")
    if not jax_ok:
        print("# stljax: not importable (pip install stljax jax), its rows are skipped")
    for spec in args.specs:
        print(f"\n## `{SPECS[spec]}`\n")
        print("| N | implementation | median (ms) | p95 (ms) | runs | x stlc-torch | peak memory (MiB) | |drho(0)| |")
        print("|---:|---|---:|---:|---:|---:|---:|---:|")
        last_time: dict[str, tuple[int, float]] = {}
        for n in args.sizes:
            base = None
            for impl in IMPLS:
                mode = "plain"
                if impl == "stljax":
                    if not jax_ok:
                        continue
                    need = stljax_mask_bytes(spec, n) * args.batch
                    mode = "vmap"
                    if need > MEMORY_BUDGET:
                        row = {"skip": f"skipped: its O(N^2) masks need ~{need / 2 ** 30:.0f} GiB for the batch"}
                        _print_row(n, impl, row, base)
                        continue
                if impl in last_time:
                    n0, t0 = last_time[impl]
                    power = 2 if (impl == "stlcg-style" and spec == "until") or impl == "stljax" else 1
                    guess = t0 * (n / n0) ** power
                    if guess > 2 * TIME_BUDGET:
                        _print_row(n, impl, {"skip": f"skipped: ~{guess:.0f} s per run extrapolated "
                                                     f"(O(N^{power}) from N={n0})"}, base)
                        continue
                row = run_worker([impl, spec, n, args.batch, args.reps, mode], timeout=20 * TIME_BUDGET)
                if "skip" not in row:
                    last_time[impl] = (n, row["median_s"])
                    if impl == "stlc-torch":
                        base = row
                _print_row(n, impl, row, base)


def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "?"


def _print_row(n, impl, row, base) -> None:
    if "skip" in row:
        print(f"| {n} | {impl} | {row['skip']} | | | | | |", flush=True)
        return
    ratio = row["median_s"] / base["median_s"] if base else float("nan")
    diff = max(abs(a - b) for a, b in zip(row["rho0"], base["rho0"])) if base else float("nan")
    print(f"| {n} | {impl} | {row['median_s'] * 1e3:.2f} | {row['p95_s'] * 1e3:.2f} | {row['reps']} | {ratio:.1f} | "
          f"{row['peak_mib']:.1f} | {diff:.1e} |", flush=True)


if __name__ == "__main__":
    main()
