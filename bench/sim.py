"""Real-time factor of the Cassie closed loop (2 kHz physics + damping layer, QP at --qp-rates,
planner at 30 Hz), median / p95 over several runs, plus per-call QP and planner times.

    python bench/sim.py                       # ALIP, 0.6 m/s, QP at 500 and 1000 Hz, 3 runs of 5 s
    python bench/sim.py --runs 5 --duration 10 --qp-rates 500,1000,2000 --planners alip,stl-mpc

Real-time factor = simulated time / wall time of the loop (model compile, plots and video excluded).
Needs the Cassie model (MENAGERIE_ROOT).  Prints a table; ``--json`` for machine-readable output.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per planner and QP rate")
    ap.add_argument("--duration", type=float, default=5.0, help="walking seconds per run")
    ap.add_argument("--speed", type=float, default=0.6, help="walking speed command [m/s]")
    ap.add_argument("--qp-rates", default="500,1000", help="comma-separated QP rates [Hz] dividing 2000")
    ap.add_argument("--planners", default="alip", help="comma-separated: alip, stl-mpc")
    ap.add_argument("--json", action="store_true", help="print the table as JSON")
    args = ap.parse_args(argv)

    from stlc.sim.run import SimConfig, simulate
    from stlc.sim.scene import ModelUnavailable, build_model

    try:
        model = build_model()
    except ModelUnavailable as exc:
        print(f"bench/sim.py: {exc}", file=sys.stderr)
        return 2
    rows = []
    for planner in args.planners.split(","):
        for rate in (float(r) for r in args.qp_rates.split(",")):
            qp_every = int(round(2000.0 / rate))
            rtf, rtf_cpu, qp, pl, falls = [], [], [], [], 0
            for _ in range(args.runs):
                cfg = SimConfig(planner=planner.strip(), speed=args.speed, duration=args.duration, qp_every=qp_every,
                                record_timing=True, check_spec=False)
                try:
                    r = simulate(cfg, model=model)
                except RuntimeError as exc:
                    print(f"skipping {planner}: {exc}", file=sys.stderr)
                    break
                rtf.append(r.rtf)
                rtf_cpu.append(r.timing["rtf_cpu"])
                qp.extend(r.timing["qp_s"] * 1e6)
                pl.extend(r.timing["planner_s"] * 1e3)
                falls += int(r.fell)
            if not rtf:
                continue
            rows.append({"planner": planner, "qp_hz": rate, "runs": len(rtf), "falls": falls,
                         "rtf_median": float(np.median(rtf)), "rtf_p5": _pct(rtf, 5), "rtf_min": float(np.min(rtf)),
                         "rtf_cpu_median": float(np.median(rtf_cpu)),
                         "qp_us_median": _pct(qp, 50), "qp_us_p95": _pct(qp, 95), "qp_us_max": float(np.max(qp)),
                         "plan_ms_median": _pct(pl, 50), "plan_ms_p95": _pct(pl, 95), "plan_ms_max": float(np.max(pl))})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"Cassie closed loop, {args.speed} m/s, {args.duration:g} s walking (+~2.2 s settle) x {args.runs} runs; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print("real-time factor = simulated / wall time (higher is faster; the slowest run is the p5 of the factor);\n"
          "RTF cpu = simulated / process CPU time (insensitive to other processes on a shared machine)")
    hdr = (f"{'planner':<8} {'QP Hz':>6} {'falls':>5} {'RTF med':>8} {'RTF p5':>7} {'RTF min':>7} "
           f"{'RTF cpu':>7} {'QP us med':>9} {'p95':>6} {'max':>6} {'plan ms med':>11} {'p95':>6} {'max':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['planner']:<8} {r['qp_hz']:>6.0f} {r['falls']:>5d} {r['rtf_median']:>8.2f} {r['rtf_p5']:>7.2f} "
              f"{r['rtf_min']:>7.2f} {r['rtf_cpu_median']:>7.2f} {r['qp_us_median']:>9.0f} {r['qp_us_p95']:>6.0f} {r['qp_us_max']:>6.0f} "
              f"{r['plan_ms_median']:>11.3f} {r['plan_ms_p95']:>6.3f} {r['plan_ms_max']:>6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
