"""``stlc walk`` and ``stlc sweep``: the reduced-order push-recovery experiments.

    stlc walk --controller stl-mpc --push 150,90,0.25,0.1 --out walk_out
    stlc sweep --quick --out sweep_out

``walk`` writes ``trace.csv`` (the signals of ``specs/loco/signals.stl``), ``walk.png`` (footholds
and CoM path, orbital energies) and prints the spec verdict; it exits 0 when the walk recovered
(and ``phi_loco`` holds after the push), 1 when not, 2 on an error. ``sweep`` writes ``sweep.csv``
and ``spider.png``. Heavy modules (casadi, matplotlib) are imported only when a command runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

__all__ = ["add_walk_parser", "add_sweep_parser", "run_walk", "run_sweep_cmd"]

EXIT_OK, EXIT_VIOLATED, EXIT_ERROR = 0, 1, 2


def _error(msg: str) -> int:
    print(f"stlc: error: {msg}", file=sys.stderr)
    return EXIT_ERROR


def add_walk_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("walk", help="walk the reduced-order LIPM model under a push (STL-MPC or ALIP)",
                              description="Simulate point-mass LIPM walking with a push and check the trace "
                                          "against specs/loco/loco.stl.")
    p.add_argument("--controller", choices=("stl-mpc", "alip"), default="stl-mpc")
    p.add_argument("--push", metavar="FORCE,DIRECTION_DEG,PHASE,DURATION", default=None,
                   help="force [N] on the CoM towards DIRECTION_DEG (0 forward, 90 left), starting at PHASE in "
                        "[0,1) of the third stance (a left stance), for DURATION s (default 0.1)")
    p.add_argument("--no-cross", action="store_true", help="STL-MPC: forbid crossed-leg steps")
    p.add_argument("--steps-after", type=int, default=5, help="touchdowns to simulate after the push (default 5)")
    p.add_argument("--spec", default=None, help="spec file (default specs/loco/loco.stl)")
    p.add_argument("--param", action="append", default=[], metavar="K=V", help="override a spec param")
    p.add_argument("--out", default="walk_out", help="output directory (default walk_out)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p.set_defaults(run=run_walk)
    return p


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="push-recovery campaign: directions x phases, bisection on the force",
                              description="Max recoverable push per direction and stance phase for the STL-MPC "
                                          "and the ALIP baseline (same gait); writes sweep.csv and spider.png.")
    p.add_argument("--quick", action="store_true", help="reduced campaign: 4 directions, phase 0.25, 5 bisection steps")
    p.add_argument("--directions", type=int, default=None, help="number of equally spaced directions (default 12)")
    p.add_argument("--phases", default=None, help="comma-separated stance phases (default 0,0.25,0.5,0.75)")
    p.add_argument("--iterations", type=int, default=None, help="bisection steps (default 7)")
    p.add_argument("--f-max", type=float, default=None, help="upper force of the bisection [N] (default 600)")
    p.add_argument("--duration", type=float, default=0.1, help="push duration [s] (default 0.1)")
    p.add_argument("--controllers", default="stl-mpc,alip", help="comma-separated (default stl-mpc,alip)")
    p.add_argument("--no-cross", action="store_true", help="STL-MPC without crossed-leg steps")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--out", default="sweep_out", help="output directory (default sweep_out)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(run=run_sweep_cmd)
    return p


def _parse_params(items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--param expects K=V, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"--param {k.strip()}: {v!r} is not a number") from None
    return out


def run_walk(args) -> int:
    from .reduced_sim import Push

    try:
        push = Push.parse(args.push) if args.push else None
        params = _parse_params(args.param)
    except ValueError as exc:
        return _error(str(exc))
    if args.steps_after < 2:
        return _error("--steps-after must be at least 2 (recovery is judged on two steps)")
    try:
        import numpy as np

        from .lipm import Gait
        from .reduced_sim import evaluate_recovery, load_loco_spec, simulate
        from .sweep import make_controller

        gait = Gait()
        doc = load_loco_spec(gait, args.spec, params)   # SpecError: rendered by the main CLI, exit 2
        ctrl = make_controller(args.controller, gait, allow_cross=not args.no_cross)
    except ImportError as exc:
        return _error(f"{exc}; install the locomotion extras: pip install -e '.[loco]' (and backends/casadi)")
    res = simulate(ctrl, gait, push, steps_after_push=args.steps_after)
    verdict = evaluate_recovery(res, doc)
    os.makedirs(args.out, exist_ok=True)
    trace_path = os.path.join(args.out, "trace.csv")
    res.trace.write_csv(trace_path)
    plot_path = None
    if not args.no_plots:
        plot_path = os.path.join(args.out, "walk.png")
        plot_walk(res, plot_path, title=f"{args.controller}, push {args.push or 'none'}")
    stats = {k: v for k, v in res.controller_stats.items() if not isinstance(v, list)}
    st = res.controller_stats.get("solve_times")
    if st:
        stats["solve_ms_median"] = float(np.median(st) * 1e3)
        stats["solve_ms_p95"] = float(np.percentile(st, 95) * 1e3)
    report = {
        "controller": args.controller, "push": args.push, "recovered": verdict.success, "reason": verdict.reason,
        "phi_loco_after_push": verdict.rho_loco_after_push, "phi_foot": verdict.rho_foot,
        "phi_step_at_keyframes": verdict.riem_at_keyframes, "steps": len(res.touchdown_times),
        "trace": trace_path, "plot": plot_path, "controller_stats": stats,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        mark = "recovered" if verdict.success else "NOT recovered"
        print(f"{args.controller}: {mark}: {verdict.reason}")
        print(f"  phi_loco at the end of the push: {verdict.rho_loco_after_push:+.4f} "
              f"({'satisfied' if verdict.rho_loco_after_push >= 0 else 'violated'})")
        print(f"  always phi_foot: {verdict.rho_foot:+.4f}")
        print("  phi_step at the keyframes after the push: " + ", ".join(f"{v:+.3f}" for v in verdict.riem_at_keyframes))
        if stats.get("solve_ms_median") is not None:
            print(f"  MPC: {stats['ticks']} ticks, solved {stats['solved'] + stats.get('solved_backup', 0)}, "
                  f"relaxed {stats['relaxed']}, "
                  f"fallbacks {stats['fallback_shift'] + stats['fallback_alip']}, "
                  f"NaN evaluations {stats.get('nan_evals', 0)} (backtracked); solve median "
                  f"{stats['solve_ms_median']:.2f} ms, p95 {stats['solve_ms_p95']:.2f} ms")
        print(f"  wrote {trace_path}" + (f", {plot_path}" if plot_path else ""))
    return EXIT_OK if verdict.success else EXIT_VIOLATED


def plot_walk(res, path, title: str = "") -> None:
    """Footholds and CoM path from above; orbital energies and keyframes over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = res.trace.signals
    t = res.trace.time
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7))
    a1.plot(s["com_x"], s["com_y"], "k-", lw=1, label="CoM")
    kf = res.trace.keyframe_indices()
    left = kf[s["stance"][kf] > 0]
    right = kf[s["stance"][kf] < 0]
    a1.plot(s["foot_x"][left], s["foot_y"][left], "bs", label="left foot")
    a1.plot(s["foot_x"][right], s["foot_y"][right], "rs", label="right foot")
    t0, t1 = res.push_window
    if np.isfinite(t0):
        on = (t >= t0) & (t <= t1)
        a1.plot(s["com_x"][on], s["com_y"][on], "m-", lw=3, label="push")
    a1.set_aspect("equal", adjustable="datalim")
    a1.set_xlabel("x [m]"); a1.set_ylabel("y [m]"); a1.legend(fontsize=8); a1.set_title(title, fontsize=10)
    a2.plot(t, s["sigma_x"], label="sigma_x")
    a2.plot(t, s["sigma_y"], label="sigma_y")
    a2.plot(t[kf], s["sigma_x"][kf], "k.", label="keyframes")
    a2.plot(t[kf], s["sigma_y"][kf], "k.")
    if np.isfinite(t0):
        a2.axvspan(t0, t1, color="m", alpha=0.2)
    a2.set_xlabel("t [s]"); a2.set_ylabel("orbital energy [m^2/s^2]"); a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sweep_cmd(args) -> int:
    from .sweep import CONTROLLERS, SweepConfig, plot_spider, run_sweep, summarise, write_csv

    try:
        kw = {}
        if args.directions is not None:
            if args.directions < 1:
                raise ValueError("--directions must be >= 1")
            kw["directions"] = tuple(round(i * 360.0 / args.directions, 6) for i in range(args.directions))
        if args.phases is not None:
            kw["phases"] = tuple(float(p) for p in args.phases.split(",") if p.strip())
            if not kw["phases"] or any(not 0 <= p < 1 for p in kw["phases"]):
                raise ValueError("--phases must be numbers in [0, 1)")
        if args.iterations is not None:
            if args.iterations < 1:
                raise ValueError("--iterations must be >= 1")
            kw["iterations"] = args.iterations
        if args.f_max is not None:
            if args.f_max <= 0:
                raise ValueError("--f-max must be positive")
            kw["f_max"] = args.f_max
        if args.duration <= 0:
            raise ValueError("--duration must be positive")
        ctrls = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        bad = [c for c in ctrls if c not in CONTROLLERS]
        if bad or not ctrls:
            raise ValueError(f"unknown controller(s) {', '.join(bad) or '(none)'}: use {', '.join(CONTROLLERS)}")
        kw.update(duration=args.duration, controllers=ctrls, workers=max(1, args.workers),
                  allow_cross=not args.no_cross)
        cfg = SweepConfig.quick(**kw) if args.quick else SweepConfig(**kw)
    except ValueError as exc:
        return _error(str(exc))
    try:
        rows = run_sweep(cfg, progress=not args.no_progress)
    except ImportError as exc:
        return _error(f"{exc}; install the locomotion extras: pip install -e '.[loco]' (and backends/casadi)")
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "sweep.csv")
    png_path = os.path.join(args.out, "spider.png")
    write_csv(rows, csv_path)
    plot_spider(rows, png_path)
    print(summarise(rows))
    print(f"wrote {csv_path}, {png_path}")
    return EXIT_OK
