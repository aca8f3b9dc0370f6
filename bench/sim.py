"""Real-time factor of the Cassie closed loop at a true 2 kHz control rate: the passivity-based
controller (its law every 0.5 ms), the QP at 500 and 2000 Hz (under the 2 kHz damping layer) and a bare
``mj_step`` loop (the ceiling), in the same run; the planner at 30 Hz with the 33 ms latency budget.

    python bench/sim.py                                   # ALIP, 0.6 m/s, 3 runs of 5 s each
    python bench/sim.py --planners alip,stl-mpc --runs 2 --duration 5
    python bench/sim.py --profile                         # + where the time of a passivity tick goes
    python bench/sim.py --planners alip,stl-mpc --controllers passivity,qp500 --speeds 0,0.3,0.6,1.0 \
        --duration 30 --runs 1 --speed-ramp 2 --no-bare    # the 30 s walks: falls, CoM height, touchdown error
    python bench/sim.py --push-limits --controllers passivity,qp500   # ALIP push limits, 12 directions, side by side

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

#: label -> (SimConfig.wbc, qp_every, planner_process): the controllers of the table; "passivity-proc" is
#: passivity with the planner solving in its own process (stlc.sim.planner_process: the same plans)
CONTROLLERS = {"passivity": ("passivity", 4, False), "passivity-proc": ("passivity", 4, True),
               "qp500": ("qp", 4, False), "qp2000": ("qp", 1, False)}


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


def _controller_row(model, planner: str, speed: float, label: str, args, latency):
    """``args.runs`` runs of one planner x speed x controller: real-time factors, controller and planner
    times, falls and tracking (medians over the runs)."""
    from stlc.sim.run import SimConfig, simulate

    wbc, qp_every, process = CONTROLLERS[label]
    ramp = abs(speed) / args.speed_ramp if args.speed_ramp > 0 else 0.0
    rtf, rtf_cpu, ctrl, pl, falls, fall_t, over, hs, tds, vs = [], [], [], [], 0, [], 0, [], [], []
    for _ in range(args.runs):
        cfg = SimConfig(planner=planner, speed=speed, duration=args.duration, qp_every=qp_every, wbc=wbc,
                        record_timing=True, check_spec=False, planner_latency=latency, speed_ramp=ramp,
                        planner_process=process)
        try:
            r = simulate(cfg, model=model)
        except RuntimeError as exc:
            print(f"skipping {planner}: {exc}", file=sys.stderr)
            return None
        rtf.append(r.rtf)
        rtf_cpu.append(r.timing["rtf_cpu"])
        ctrl.extend(r.timing["qp_s"] * 1e6)
        pl.extend(r.timing["planner_s"] * 1e3)
        falls += int(r.fell)
        if r.fell:
            fall_t.append(round(r.fall_time, 2))
        over += r.planner_overruns
        hs.append(r.tracking["com_height_rms_m"] or np.nan)
        tds.append(r.tracking["touchdown_error_mean_m"] or np.nan)
        vs.append(r.tracking["walk_speed_mps"] if r.tracking["walk_speed_mps"] is not None else np.nan)
    return {"planner": planner, "controller": label, "speed": speed, "ctrl_hz": 2000 // qp_every if wbc == "qp" else 2000,
            "runs": len(rtf), "falls": falls, "fall_times": fall_t,
            "rtf_median": float(np.median(rtf)), "rtf_min": float(np.min(rtf)),
            "rtf_cpu_median": float(np.median(rtf_cpu)),
            "ctrl_us_median": _pct(ctrl, 50), "ctrl_us_p95": _pct(ctrl, 95),
            "ctrl_us_mean": float(np.mean(ctrl)) if ctrl else float("nan"),
            "step_us_median": float("nan"), "step_us_p95": float("nan"),
            "plan_ms_median": _pct(pl, 50), "plan_ms_p95": _pct(pl, 95), "overruns": over,
            "h_rms_mm": 1e3 * float(np.nanmedian(hs)), "td_mean_mm": 1e3 * float(np.nanmedian(tds)),
            "walk_speed_mps": float(np.nanmedian(vs))}


def push_limit_table(model, speed: float, controllers: list, iterations: int, latency, as_json: bool) -> int:
    """Largest recovered push [N] per direction (0, 30, ..., 330 deg), ALIP, phase 0.25, 0.1 s pushes,
    for each controller, side by side: :func:`stlc.sim.limits.push_sweep` with the physical criterion (no
    fall, no leg contact, 2 s of walking after the push), ``iterations`` bisection steps on [0, 400] N."""
    from stlc.sim.limits import push_sweep

    dirs = tuple(range(0, 360, 30))
    table = {}
    for label in controllers:
        wbc, qp_every, _ = CONTROLLERS[label]
        t0 = time.perf_counter()
        res = push_sweep(directions=dirs, phases=(0.25,), planners=("alip",), speed=speed, iterations=iterations,
                         model=model, criterion="physical", wbc=wbc, qp_every=qp_every, planner_latency=latency,
                         progress=lambda r, label=label: print(f"{label} {r['direction_deg']:g} deg: {r['max_force_N']:g} N",
                                                               file=sys.stderr, flush=True))
        table[label] = {"limits_N": [r["max_force_N"] for r in res], "capped": [r["capped"] for r in res],
                        "simulations": sum(r["simulations"] for r in res), "wall_s": time.perf_counter() - t0}
    step = 400.0 / 2 ** iterations
    if as_json:
        print(json.dumps({"cpu": cpu_model(), "speed": speed, "resolution_N": step, "directions_deg": dirs,
                          "controllers": table}, indent=2))
        return 0
    print(f"Push limits [N], ALIP {speed:g} m/s, phase 0.25, 0.1 s pushes, physical criterion, bisection on "
          f"[0, 400] N in {iterations} steps ({step:g} N resolution; 0: {step:g} N already fails; * capped at 400 N); "
          f"CPU: {cpu_model()}")
    print(f"{'controller':<11} " + " ".join(f"{d:>5d}" for d in dirs) + f" {'sum':>6} {'runs':>5}")
    for label, row in table.items():
        cells = " ".join(f"{f:>4.0f}{'*' if c else ' '}" for f, c in zip(row["limits_N"], row["capped"]))
        print(f"{label:<11} {cells} {sum(row['limits_N']):>6.0f} {row['simulations']:>5d}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per planner and controller")
    ap.add_argument("--duration", type=float, default=5.0, help="walking seconds per run")
    ap.add_argument("--speeds", "--speed", default="0.6", help="walking speed commands [m/s], comma-separated")
    ap.add_argument("--speed-ramp", type=float, default=0.0, metavar="SECONDS",
                    help="ALIP: raise the speed command from 0 over this many seconds (stlc sim --speed-ramp)")
    ap.add_argument("--no-bare", action="store_true", help="skip the bare mj_step row")
    ap.add_argument("--controllers", default="passivity,qp500,qp2000", help=f"comma-separated: {', '.join(CONTROLLERS)}")
    ap.add_argument("--planners", default="alip", help="comma-separated: alip, stl-mpc")
    ap.add_argument("--latency", default="0.033", help="planner latency: 0, seconds, or measured")
    ap.add_argument("--profile", action="store_true", help="also profile one passivity run (cProfile)")
    ap.add_argument("--push-limits", action="store_true",
                    help="instead: ALIP push limits at the first --speeds value, phase 0.25, 12 directions, per controller "
                         "(stlc.sim.limits.push_sweep, physical criterion, bisection on [0, 400] N)")
    ap.add_argument("--push-iterations", type=int, default=3,
                    help="bisection steps of --push-limits (3: 50 N resolution on [0, 400] N)")
    ap.add_argument("--json", action="store_true", help="print the table as JSON")
    args = ap.parse_args(argv)

    from stlc.sim.scene import ModelUnavailable, build_model

    try:
        model = build_model()
    except ModelUnavailable as exc:
        print(f"bench/sim.py: {exc}", file=sys.stderr)
        return 2
    latency = args.latency if args.latency == "measured" else float(args.latency)
    speeds = [float(v) for v in args.speeds.split(",")]
    if args.push_limits:
        return push_limit_table(model, speeds[0], [c.strip() for c in args.controllers.split(",")],
                                args.push_iterations, latency, args.json)
    rows = []
    if not args.no_bare:
        bare = [bare_step_rtf(model, 2.0 + args.duration) for _ in range(args.runs)]
        rows.append({"planner": "-", "controller": "bare mj_step", "speed": float("nan"), "ctrl_hz": 0, "runs": len(bare),
                     "falls": 0, "fall_times": [],
                     "rtf_median": float(np.median([b[0] for b in bare])), "rtf_min": float(min(b[0] for b in bare)),
                     "rtf_cpu_median": float("nan"), "ctrl_us_median": float("nan"), "ctrl_us_p95": float("nan"),
                     "step_us_median": float(np.median([b[1] for b in bare])),
                     "step_us_p95": float(np.median([b[2] for b in bare])),
                     "plan_ms_median": float("nan"), "plan_ms_p95": float("nan"), "overruns": 0,
                     "h_rms_mm": float("nan"), "td_mean_mm": float("nan"), "walk_speed_mps": float("nan")})
    for planner in args.planners.split(","):
        planner = planner.strip()
        for speed in speeds:
            for label in args.controllers.split(","):
                row = _controller_row(model, planner, speed, label.strip(), args, latency)
                if row is not None:
                    rows.append(row)
    if args.json:
        print(json.dumps({"cpu": cpu_model(), "rows": rows}, indent=2))
        return 0
    print(f"Cassie closed loop, {args.speeds} m/s, {args.duration:g} s walking (+~2.2 s settle) x {args.runs} runs, "
          f"planner latency {args.latency} s, speed ramp {args.speed_ramp:g} s; CPU: {cpu_model()}, {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("RTF = simulated / wall time (median and min over runs); RTF cpu = simulated / process CPU time;\n"
          "ctrl us = controller time per call (passivity: every 0.5 ms tick; QP: per solve), median / p95;\n"
          "bare mj_step: mj_step1 + mj_step2 alone (its 'ctrl' columns hold the step time);\n"
          "h rms = CoM height error rms, td = mean touchdown error (foothold vs plan), medians over the runs")
    hdr = (f"{'planner':<8} {'v m/s':>5} {'controller':<13} {'ctrl Hz':>7} {'falls':>5} {'RTF med':>8} {'RTF min':>7} "
           f"{'RTF cpu':>7} {'ctrl us med':>11} {'p95':>6} {'plan ms med':>11} {'p95':>6} {'overrun':>7} {'h rms mm':>8} "
           f"{'td mm':>6} {'v avg':>5}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        cm = r["step_us_median"] if r["controller"] == "bare mj_step" else r["ctrl_us_median"]
        cp = r["step_us_p95"] if r["controller"] == "bare mj_step" else r["ctrl_us_p95"]
        falls = f"{r['falls']}" + (f" ({', '.join(f'{t:g}' for t in r['fall_times'])} s)" if r["fall_times"] else "")
        print(f"{r['planner']:<8} {r['speed']:>5.2g} {r['controller']:<13} {r['ctrl_hz']:>7d} {falls:>5} "
              f"{r['rtf_median']:>8.2f} {r['rtf_min']:>7.2f} {r['rtf_cpu_median']:>7.2f} {cm:>11.0f} {cp:>6.0f} "
              f"{r['plan_ms_median']:>11.3f} {r['plan_ms_p95']:>6.2f} {r['overruns']:>7d} {r['h_rms_mm']:>8.1f} "
              f"{r['td_mean_mm']:>6.1f} {r['walk_speed_mps']:>5.2f}")
    bare = [r for r in rows if r["controller"] == "bare mj_step"]
    for r in rows:  # where a tick's time goes
        if r["controller"] == "passivity" and bare:
            tick = 1e6 / (2000.0 * r["rtf_median"])
            step = bare[0]["step_us_median"]
            print(f"\n{r['planner']} {r['speed']:g} m/s passivity tick: {tick:.0f} us wall = mj_step1+2 ~{step:.0f} us "
                  f"(bare) + controller {r['ctrl_us_mean']:.0f} us (mean, with the map refresh every 8 ticks) + the rest "
                  f"of the loop (references, touchdown and fall checks, trace, contact-rich physics) "
                  f"~{tick - step - r['ctrl_us_mean']:.0f} us")
    if args.profile:
        profile_tick(model, speeds[0], min(args.duration, 3.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
