"""Real-time factor of the Cassie closed loop at a true 2 kHz control rate: the passivity-based
controller (its law every 0.5 ms), the QP at 500 and 2000 Hz (under the 2 kHz damping layer) and a bare
``mj_step`` loop (the ceiling), in the same run; the planner at 30 Hz with the 33 ms latency budget.

    python bench/sim.py                                   # ALIP, 0.6 m/s, 3 runs of 5 s each
    python bench/sim.py --planners alip,stl-mpc --runs 2 --duration 5
    python bench/sim.py --profile                         # + where the time of a passivity tick goes

Real-time factor = simulated time / wall time of the loop (model compile, plots and video excluded);
median and p95 of the per-tick controller time (``ctrl us``; for the QP: per solve), per-call planner
time, and a breakdown of a tick (physics / controller / rest of the loop).  Prints the CPU model.
Needs the Cassie model (MENAGERIE_ROOT).  ``--json`` for machine-readable output.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from machine import cpu_model

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: (label, SimConfig.wbc, qp_every): the controllers of the table
CONTROLLERS = {"passivity": ("passivity", 4), "qp500": ("qp", 4), "qp2000": ("qp", 1)}


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def bare_step_rtf(model, seconds: float) -> tuple:
    """(real-time factor, median us per step) of mj_step1 + mj_step2 from the home keyframe, no control."""
    import mujoco

    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    n = int(round(seconds / model.opt.timestep))
    per = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        a = time.perf_counter()
        mujoco.mj_step1(model, d)
        mujoco.mj_step2(model, d)
        per[k] = time.perf_counter() - a
    wall = time.perf_counter() - t0
    return seconds / wall, float(np.median(per)) * 1e6, _pct(per * 1e6, 95)


def profile_tick(model, speed: float, duration: float, top: int = 18) -> None:
    """cProfile of one passivity run: the functions that take the time of a tick."""
    import cProfile
    import pstats

    from stlc.sim.run import SimConfig, simulate

    cfg = SimConfig(planner="alip", speed=speed, duration=duration, wbc="passivity", check_spec=False)
    pr = cProfile.Profile()
    pr.enable()
    simulate(cfg, model=model)
    pr.disable()
    print(f"\ncProfile of one passivity run (ALIP, {speed} m/s, {duration:g} s walking; profiler overhead inflates "
          "Python-heavy functions ~2x):")
    pstats.Stats(pr).sort_stats("tottime").print_stats(top)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per planner and controller")
    ap.add_argument("--duration", type=float, default=5.0, help="walking seconds per run")
    ap.add_argument("--speed", type=float, default=0.6, help="walking speed command [m/s]")
    ap.add_argument("--controllers", default="passivity,qp500,qp2000", help=f"comma-separated: {', '.join(CONTROLLERS)}")
    ap.add_argument("--planners", default="alip", help="comma-separated: alip, stl-mpc")
    ap.add_argument("--latency", default="0.033", help="planner latency: 0, seconds, or measured")
    ap.add_argument("--profile", action="store_true", help="also profile one passivity run (cProfile)")
    ap.add_argument("--json", action="store_true", help="print the table as JSON")
    args = ap.parse_args(argv)

    from stlc.sim.run import SimConfig, simulate
    from stlc.sim.scene import ModelUnavailable, build_model

    try:
        model = build_model()
    except ModelUnavailable as exc:
        print(f"bench/sim.py: {exc}", file=sys.stderr)
        return 2
    latency = args.latency if args.latency == "measured" else float(args.latency)
    rows = []
    bare = [bare_step_rtf(model, 2.0 + args.duration) for _ in range(args.runs)]
    rows.append({"planner": "-", "controller": "bare mj_step", "ctrl_hz": 0, "runs": len(bare), "falls": 0,
                 "rtf_median": float(np.median([b[0] for b in bare])), "rtf_min": float(min(b[0] for b in bare)),
                 "rtf_cpu_median": float("nan"), "ctrl_us_median": float("nan"), "ctrl_us_p95": float("nan"),
                 "step_us_median": float(np.median([b[1] for b in bare])), "step_us_p95": float(np.median([b[2] for b in bare])),
                 "plan_ms_median": float("nan"), "plan_ms_p95": float("nan"), "overruns": 0,
                 "h_rms_mm": float("nan"), "td_mean_mm": float("nan")})
    for planner in args.planners.split(","):
        planner = planner.strip()
        for label in args.controllers.split(","):
            wbc, qp_every = CONTROLLERS[label.strip()]
            rtf, rtf_cpu, ctrl, pl, falls, over, hs, tds = [], [], [], [], 0, 0, [], []
            for _ in range(args.runs):
                cfg = SimConfig(planner=planner, speed=args.speed, duration=args.duration, qp_every=qp_every, wbc=wbc,
                                record_timing=True, check_spec=False, planner_latency=latency)
                try:
                    r = simulate(cfg, model=model)
                except RuntimeError as exc:
                    print(f"skipping {planner}: {exc}", file=sys.stderr)
                    break
                rtf.append(r.rtf)
                rtf_cpu.append(r.timing["rtf_cpu"])
                ctrl.extend(r.timing["qp_s"] * 1e6)
                pl.extend(r.timing["planner_s"] * 1e3)
                falls += int(r.fell)
                over += r.planner_overruns
                hs.append(r.tracking["com_height_rms_m"] or np.nan)
                tds.append(r.tracking["touchdown_error_mean_m"] or np.nan)
            if not rtf:
                continue
            rows.append({"planner": planner, "controller": label, "ctrl_hz": 2000 // qp_every if wbc == "qp" else 2000,
                         "runs": len(rtf), "falls": falls,
                         "rtf_median": float(np.median(rtf)), "rtf_min": float(np.min(rtf)),
                         "rtf_cpu_median": float(np.median(rtf_cpu)),
                         "ctrl_us_median": _pct(ctrl, 50), "ctrl_us_p95": _pct(ctrl, 95),
                         "ctrl_us_mean": float(np.mean(ctrl)) if ctrl else float("nan"),
                         "step_us_median": float("nan"), "step_us_p95": float("nan"),
                         "plan_ms_median": _pct(pl, 50), "plan_ms_p95": _pct(pl, 95), "overruns": over,
                         "h_rms_mm": 1e3 * float(np.nanmedian(hs)), "td_mean_mm": 1e3 * float(np.nanmedian(tds))})
    if args.json:
        print(json.dumps({"cpu": cpu_model(), "rows": rows}, indent=2))
        return 0
    print(f"Cassie closed loop, {args.speed} m/s, {args.duration:g} s walking (+~2.2 s settle) x {args.runs} runs, "
          f"planner latency {args.latency} s; CPU: {cpu_model()}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("RTF = simulated / wall time (median and min over runs); RTF cpu = simulated / process CPU time;\n"
          "ctrl us = controller time per call (passivity: every 0.5 ms tick; QP: per solve), median / p95;\n"
          "bare mj_step: mj_step1 + mj_step2 alone (its 'ctrl' columns hold the step time)")
    hdr = (f"{'planner':<8} {'controller':<13} {'ctrl Hz':>7} {'falls':>5} {'RTF med':>8} {'RTF min':>7} {'RTF cpu':>7} "
           f"{'ctrl us med':>11} {'p95':>6} {'plan ms med':>11} {'p95':>6} {'overrun':>7} {'h rms mm':>8} {'td mm':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        cm = r["step_us_median"] if r["controller"] == "bare mj_step" else r["ctrl_us_median"]
        cp = r["step_us_p95"] if r["controller"] == "bare mj_step" else r["ctrl_us_p95"]
        print(f"{r['planner']:<8} {r['controller']:<13} {r['ctrl_hz']:>7d} {r['falls']:>5d} {r['rtf_median']:>8.2f} "
              f"{r['rtf_min']:>7.2f} {r['rtf_cpu_median']:>7.2f} {cm:>11.0f} {cp:>6.0f} {r['plan_ms_median']:>11.3f} "
              f"{r['plan_ms_p95']:>6.2f} {r['overruns']:>7d} {r['h_rms_mm']:>8.1f} {r['td_mean_mm']:>6.1f}")
    for r in rows:  # where a tick's time goes
        if r["controller"] == "passivity":
            tick = 1e6 / (2000.0 * r["rtf_median"])
            step = rows[0]["step_us_median"]
            print(f"\n{r['planner']} passivity tick: {tick:.0f} us wall = mj_step1+2 ~{step:.0f} us + controller "
                  f"{r['ctrl_us_mean']:.0f} us (mean, with the model refresh every 8 ticks) + the rest of the loop "
                  f"(references, touchdown and fall checks, trace) ~{tick - step - r['ctrl_us_mean']:.0f} us")
    if args.profile:
        profile_tick(model, args.speed, min(args.duration, 3.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
