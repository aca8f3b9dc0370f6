"""stlc sim: run Cassie in MuJoCo under the whole-body controller and a planner.

    stlc sim --planner alip|stl-mpc --speed V --push F,DIR_DEG,PHASE,DURATION --duration T
             [--video out.mp4] [--json] [--out DIR]

Prints the outcome (fall or not, steps, real-time factor, tracking errors) and the spec verdict
(``phi_loco`` of ``specs/loco/loco.stl`` with the numpy monitor); writes ``trace.csv``, ``com.png``,
``footholds.png`` and ``result.json`` into ``--out``, and an offscreen video on request.
Exit status: 0 no fall and the spec holds (or could not be checked), 1 a fall or a violated spec,
2 an error (bad arguments, no model, no renderer).  Heavy imports happen inside :func:`run`.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

EXIT_OK, EXIT_FAIL, EXIT_ERROR = 0, 1, 2


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``sim`` sub-command on an argparse ``subparsers`` object."""
    p = subparsers.add_parser("sim", help="simulate Cassie in MuJoCo (whole-body controller + planner)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--planner", choices=("alip", "stl-mpc"), default="alip", help="foot-placement planner")
    p.add_argument("--speed", type=float, default=0.3,
                   help="desired forward CoM velocity at the step switch [m/s] (0: stepping in place)")
    p.add_argument("--push", metavar="F,DIR_DEG,PHASE,DURATION", default=None,
                   help="force [N] on the pelvis, direction [deg] (0 forward, 90 left), stance phase in [0,1) "
                        "of a left-leg stance, duration [s]")
    p.add_argument("--push-after", type=float, default=3.0, metavar="S",
                   help="earliest walking time of the push [s] (default 3)")
    p.add_argument("--duration", type=float, default=10.0, metavar="T", help="walking time [s] (after about 2.2 s "
                   "of settling and weight shift)")
    p.add_argument("--video", metavar="PATH", default=None, help="write an offscreen video (.mp4 or .gif)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", metavar="DIR", default="sim_out", help="output directory (default sim_out)")
    p.add_argument("--qp-rate", type=float, default=500.0, metavar="HZ",
                   help="QP rate [Hz] under the 2 kHz damping layer (2000, 1000, 500, ...; default 500)")
    p.add_argument("--monitor", choices=("offline", "online"), default="offline",
                   help="online: also watch the spec sample by sample while running and stop at the first "
                        "sure violation (stlc.online); the offline check of the whole trace always runs")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def _error(msg: str) -> int:
    print(f"stlc sim: error: {msg}", file=sys.stderr)
    return EXIT_ERROR


def run(args) -> int:
    """Execute ``stlc sim``; returns the exit status."""
    from .run import Push, SimConfig

    if not (args.duration > 0):
        return _error(f"--duration must be > 0, got {args.duration}")
    if args.duration > 600:
        return _error("--duration above 600 s is not supported")
    if abs(args.speed) > 1.5:
        return _error(f"--speed {args.speed} m/s is far outside what the controller supports (tested: -0.2 to 0.7 m/s)")
    if not -0.3 <= args.speed <= 0.7:
        print(f"stlc sim: warning: --speed {args.speed} m/s is outside the tested range -0.2 to 0.7 m/s "
              "(0.8 m/s falls within 6 s with the ALIP planner)", file=sys.stderr)
    push = None
    if args.push:
        try:
            push = Push.parse(args.push)
        except ValueError as exc:
            return _error(str(exc))
        push = Push(push.force, push.direction_deg, push.phase, push.duration, after=args.push_after)
    qp_every = int(round(2000.0 / args.qp_rate)) if args.qp_rate > 0 else 0
    if qp_every < 1 or abs(2000.0 / qp_every - args.qp_rate) > 1e-6:
        return _error(f"--qp-rate must divide 2000 Hz (2000, 1000, 500, 400, ...), got {args.qp_rate}")
    if args.video and os.path.splitext(args.video)[1].lower() not in (".mp4", ".m4v", ".mov", ".gif"):
        return _error(f"--video must end in .mp4 or .gif, got {args.video}")
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        return _error(f"cannot create --out {args.out}: {exc}")

    from .render import FrameRecorder, VideoError, write_video
    from .run import simulate, write_trace_csv
    from .scene import ModelUnavailable

    recorder = FrameRecorder() if args.video else None
    cfg = SimConfig(planner=args.planner, speed=args.speed, duration=args.duration, push=push, qp_every=qp_every,
                    record_frames=recorder, progress=not args.quiet,
                    monitor="online" if args.monitor == "online" else None)
    try:
        result = simulate(cfg)
    except ModelUnavailable as exc:
        return _error(str(exc))
    except VideoError as exc:
        return _error(str(exc))
    except (RuntimeError, ValueError, ImportError) as exc:
        return _error(f"{type(exc).__name__}: {exc}")

    files = {}
    trace_path = os.path.join(args.out, "trace.csv")
    write_trace_csv(result.trace, trace_path)
    files["trace"] = trace_path
    if not args.no_plots and len(result.trace["time"]) > 1:
        from .plots import plot_com, plot_footholds

        files["com_plot"] = plot_com(result, os.path.join(args.out, "com.png"))
        files["footholds_plot"] = plot_footholds(result, os.path.join(args.out, "footholds.png"))
    if recorder is not None:
        try:
            files["video"] = write_video(recorder.frames, args.video, fps=1.0 / cfg.frame_dt)
        except VideoError as exc:
            return _error(str(exc))
        finally:
            recorder.close()
    summary = result.summary()
    summary["planner"] = args.planner
    summary["speed"] = args.speed
    summary["push"] = None if push is None else {"force_N": push.force, "direction_deg": push.direction_deg,
                                                  "phase": push.phase, "duration_s": push.duration,
                                                  "impulse_Ns": push.impulse}
    summary["files"] = files
    if result.monitor:
        summary["online_monitor"] = {k: (None if isinstance(v, float) and math.isinf(v) else v)
                                     for k, v in result.monitor.items()}
    with open(os.path.join(args.out, "result.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_human(summary)
    failed = result.fell or summary.get("verdict") is False or bool(result.monitor.get("violated"))
    return EXIT_FAIL if failed else EXIT_OK


def _print_human(s: dict) -> None:
    tr = s["tracking"]
    fmt = lambda v, f="{:.3f}": "n/a" if v is None else f.format(v)  # noqa: E731
    if s["push"]:
        p = s["push"]
        print(f"push: {p['force_N']:g} N at {p['direction_deg']:g} deg for {p['duration_s']:g} s "
              f"({p['impulse_Ns']:g} N s), phase {p['phase']:g} of a left stance, at t = {fmt(s['push_time'], '{:.2f}')} s")
    outcome = f"FELL at t = {s['fall_time']:.2f} s ({s['fall_reason']})" if s["fell"] else "no fall"
    if s["push"]:
        outcome += "" if s["fell"] else " (recovered)"
    print(f"outcome: {outcome}; {s['n_steps']} steps; leg-leg contacts: {s['leg_contacts']}")
    print(f"simulated {s['sim_time']:.2f} s in {s['wall_time']:.2f} s: real-time factor {s['rtf']:.2f}x")
    print(f"tracking: CoM height rms {fmt(tr['com_height_rms_m'], '{:.4f}')} m, pelvis tilt rms "
          f"{fmt(tr['pelvis_tilt_rms_deg'], '{:.2f}')} deg, touchdown error mean {fmt(tr['touchdown_error_mean_m'], '{:.4f}')} m "
          f"(max {fmt(tr['touchdown_error_max_m'], '{:.4f}')}), walking speed {fmt(tr['walk_speed_mps'], '{:.2f}')} m/s")
    if s.get("planner_ms"):
        pm = s["planner_ms"]
        extra = ", ".join(f"{k} {v}" for k, v in (s.get("planner_stats") or {}).items())
        print(f"planner: {pm['n']} calls, {pm['median']:.2f} ms median, {pm['p95']:.2f} ms p95, {pm['max']:.1f} ms max"
              + (f" ({extra})" if extra else ""))
    if s["verdict"] is None:
        print(f"spec: not checked ({s['check_note']})")
    else:
        print(f"spec {s['check_note']}: {'satisfied' if s['verdict'] else 'VIOLATED'} (robustness {s['robustness']:.4f})")
    mon = s.get("online_monitor")
    if mon:
        if mon["violated"]:
            print(f"online monitor: VIOLATED, run stopped at t = {mon['stopped_at']:.2f} s ({mon['reason']})")
        else:
            skipped = f"; not watchable online: {', '.join(mon['skipped'])}" if mon["skipped"] else ""
            print(f"online monitor: no violation seen{skipped}")
    for k, v in s["files"].items():
        print(f"wrote {k}: {v}")


def main(argv=None) -> int:  # pragma: no cover - convenience for ``python -m stlc.sim.cli``
    parser = argparse.ArgumentParser(prog="stlc")
    sub = parser.add_subparsers(dest="command")
    add_parser(sub)
    args = parser.parse_args(["sim", *(sys.argv[1:] if argv is None else argv)])
    return args.run(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
