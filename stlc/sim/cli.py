"""stlc sim: run Cassie in MuJoCo under the whole-body controller and a planner.

    stlc sim --planner alip|stl-mpc --speed V --push FORCE,DIR_DEG[,PHASE[,DURATION]] --duration T
             [--wbc qp|passivity] [--planner-latency measured|SECONDS|0] [--speed-ramp SECONDS]
             [--steps-after N] [--video out.mp4] [--snapshots strip.png] [--json] [--out DIR]

Prints the outcome (fall or not, steps, real-time factor, tracking errors) and the spec verdict
(``phi_loco`` of ``specs/loco/loco.stl`` with the numpy monitor); writes ``trace.csv``, ``com.png``,
``footholds.png`` and ``result.json`` into ``--out``, and on request an offscreen video and a strip of
snapshots seen from the front (``--snapshots``: from the push to 1 s after it).
Exit status: 0 no fall and the spec holds (or could not be checked), 1 a fall or a violated spec,
2 an error (bad arguments, an unwritable output, a push that would not happen inside the run, no
model, no renderer: a diagnostic E7xx of :mod:`stlc.loco.options`, checked before simulating).  Heavy imports happen inside :func:`run`.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

EXIT_OK, EXIT_FAIL, EXIT_ERROR = 0, 1, 2


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after every option that has a real default (not None / a flag's False)."""

    def _get_help_string(self, action):
        if action.default in (None, False) or "%(default)" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``sim`` sub-command on an argparse ``subparsers`` object."""
    from stlc.loco.options import PUSH_HELP, PUSH_METAVAR

    p = subparsers.add_parser("sim", help="simulate Cassie in MuJoCo (whole-body controller + planner)",
                              description=__doc__.split("\n\n")[0],
                              formatter_class=_Help)
    p.add_argument("--planner", choices=("alip", "stl-mpc"), default="alip", help="foot-placement planner")
    p.add_argument("--speed", type=float, default=0.3, metavar="V",
                   help=f"desired forward CoM velocity at the step switch [m/s], in [{-SPEED_MAX:g}, {SPEED_MAX:g}] "
                        "(0: ALIP steps in place, the STL-MPC walks at >= ~0.2 m/s, its spec's region; tested: -0.2 to 1.0, "
                        "ALIP above 0.7 with --speed-ramp)")
    p.add_argument("--speed-ramp", type=float, default=0.0, metavar="SECONDS",
                   help="raise the speed command linearly from 0 to --speed over this many seconds of walking "
                        "(0: the full --speed at once; ALIP at 1.0 m/s needs a ramp, e.g. 2); the ALIP planner only")
    p.add_argument("--push", metavar=PUSH_METAVAR, default=None,
                   help=PUSH_HELP + "; on the pelvis, in the first left stance that starts at least "
                        "--push-after s after walking started (the same form as stlc walk --push)")
    p.add_argument("--push-after", type=float, default=3.0, metavar="S",
                   help="earliest walking time of the push [s]")
    p.add_argument("--duration", type=float, default=10.0, metavar="T",
                   help=f"walking time [s], in (0, {DURATION_MAX:g}] (after about 2.2 s of settling and "
                        "weight shift); the same option as stlc walk --duration")
    p.add_argument("--steps-after", type=int, default=None, metavar="N",
                   help="with --push: stop N touchdowns after the push ends (unset: walk the whole "
                        "--duration); the same option as stlc walk --steps-after")
    p.add_argument("--video", metavar="PATH", default=None,
                   help="write an offscreen video (.mp4 or .gif); the push is drawn as a magenta arrow")
    p.add_argument("--snapshots", metavar="PATH", default=None,
                   help="with --push: write a strip of 6 snapshots (.png) of Cassie seen from the front, from the "
                        "push to 1 s after it (the swing leg moving around the stance leg in a crossed step)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", metavar="DIR", default="sim_out",
                   help="output directory (trace.csv, com.png, footholds.png, result.json)")
    p.add_argument("--qp-rate", type=float, default=500.0, metavar="HZ",
                   help="QP rate [Hz] under the 2 kHz damping layer (must divide 2000: 2000, 1000, 500, ...)")
    p.add_argument("--wbc", choices=("qp", "passivity"), default=DEFAULT_WBC,
                   help=WBC_HELP)
    p.add_argument("--planner-latency", default="0.033", metavar="measured|SECONDS|0",
                   help="when a plan takes effect: 0 at once (a free planner), SECONDS after the state it was "
                        "planned from (the default, 0.033, is the 30 Hz planner's whole budget), or 'measured': after the planner's measured "
                        "solve time; solves over the 1/30 s budget are counted (planner_overruns)")
    p.add_argument("--planner-process", choices=("auto", "on", "off"), default="auto",
                   help="with a fixed --planner-latency: solve in a child process while the loop simulates the "
                        "latency, as the robot's MPC runs on its own computer (the same plans, less wall time on a "
                        "machine with a free core); auto: on for stl-mpc, off for alip (whose solves cost less "
                        "than the hand-over)")
    p.add_argument("--monitor", choices=("offline", "online"), default="offline",
                   help="online: also watch the spec sample by sample while running and stop at the first "
                        "sure violation (stlc.online); the offline check of the whole trace always runs")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


#: The default whole-body controller and why (README_sim.md, "The passivity-based controller").
DEFAULT_WBC = "passivity"
WBC_HELP = ("whole-body controller: passivity (closed-form passivity-based law every 0.5 ms, compiled; --qp-rate is "
            "then its reference rate) or qp (inverse-dynamics QP at --qp-rate under a 2 kHz damping layer). passivity "
            "is the default (also SimConfig.wbc): in the same runs it is faster (1.5-2.1x the CPU-time speed of the QP at "
            "500 Hz, ~5x the QP at 2 kHz), tracks CoM height and footholds better with both planners at 0-1.0 m/s, "
            "and walks 1.0 m/s with ALIP (ramped) where the QP falls; numbers in stlc/sim/README_sim.md")
LATENCY_MAX = 1.0  # [s] largest fixed planner latency

SPEED_MAX = 1.5      # [m/s] hard limit of --speed (the tested range is -0.2 to 1.0)
DURATION_MAX = 600.0  # [s]
#: The latest start of a push, in walking time: the first left stance at or after --push-after starts
#: within two nominal steps, then PHASE of a step (the planner may stretch steps: a margin of 10 %).
_STEP = 0.35


def push_latest_start(push, step: float = _STEP) -> float:
    """Walking time [s] by which the push has surely started (nominal gait, 10 % margin)."""
    return push.after + 1.1 * (2.0 + push.phase) * step


def validate(args):
    """Check every option before anything is simulated; returns (push, qp_every) or raises OptionError."""
    from stlc.loco.options import integer, number, option_error, warn, writable_dir, writable_file

    from .run import Push

    number("--duration", args.duration, 0.0, DURATION_MAX, lo_open=True)
    number("--speed", args.speed, -SPEED_MAX, SPEED_MAX,
           help="the controllers are tested from -0.2 to 1.0 m/s (30 s walks; ALIP above 0.7 m/s with --speed-ramp)")
    if not -0.3 <= args.speed <= 1.0:
        warn(f"--speed {args.speed:g} m/s is outside the tested range -0.2 to 1.0 m/s")
    elif args.speed > 0.7 and args.planner == "alip" and args.speed_ramp == 0:
        warn(f"--speed {args.speed:g} m/s from a standstill at once: ALIP falls within a few seconds "
             "(30 s walks at 1.0 m/s were with --speed-ramp 2)")
    if args.planner == "stl-mpc":
        from dataclasses import replace

        from stlc.loco.lipm import Gait
        from stlc.loco.spec import load_loco_spec, region_speed_warning

        from .config import SimConfig

        # the gait StlMpcPlanner builds (stlc.sim.planner), and the spec its MPC is compiled from
        c = SimConfig()
        gait = replace(Gait(), H=c.com_height, T=c.period, width=c.width, v_des=args.speed)
        note = region_speed_warning(load_loco_spec(gait), gait)
        if note:
            warn(note)
    number("--speed-ramp", args.speed_ramp, 0.0, DURATION_MAX)
    if args.speed_ramp > args.duration:
        raise option_error("E701", f"--speed-ramp {args.speed_ramp:g} s is longer than --duration {args.duration:g} s: "
                           "the robot would never reach --speed", "use a shorter ramp or a longer --duration")
    if args.speed_ramp > 0 and args.planner != "alip":
        raise option_error("E701", "--speed-ramp applies to the ALIP planner only (the STL-MPC's gait speed is fixed "
                           "when its NLP is built)", "drop --speed-ramp, or use --planner alip")
    number("--push-after", args.push_after, 0.0, DURATION_MAX)
    push = None
    if args.push:
        push = Push.parse(args.push, after=args.push_after)
        latest = push_latest_start(push)
        if latest + push.duration > args.duration:
            raise option_error(
                "E703", f"the push would not fit in the run: it starts by about t = {latest:.2f} s of walking "
                f"(--push-after {args.push_after:g} s, then the next left stance, phase {push.phase:g}) and lasts "
                f"{push.duration:g} s, but --duration is {args.duration:g} s",
                f"use --duration {math.ceil(latest + push.duration + 2.0):g} or more (two steps to recover), "
                "or a smaller --push-after")
    if args.steps_after is not None:
        integer("--steps-after", args.steps_after, 1, 1000)
        if push is None:
            raise option_error("E701", "--steps-after counts touchdowns after the push: it needs --push")
    number("--qp-rate", args.qp_rate, 0.0, 2000.0, lo_open=True)
    qp_every = int(round(2000.0 / args.qp_rate))
    if qp_every < 1 or abs(2000.0 / qp_every - args.qp_rate) > 1e-6:
        raise option_error("E701", f"--qp-rate must divide 2000 Hz (2000, 1000, 500, 400, ...), got {args.qp_rate:g}")
    latency = parse_latency(args.planner_latency)
    if args.video:
        if os.path.splitext(args.video)[1].lower() not in (".mp4", ".m4v", ".mov", ".gif"):
            raise option_error("E704", f"--video must end in .mp4 or .gif, got {args.video}")
        writable_file(args.video, "--video")
        if os.path.splitext(args.video)[1].lower() != ".gif":
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise option_error("E706", "writing .mp4 needs the imageio-ffmpeg package",
                                   "pip install imageio-ffmpeg, or ask for a .gif") from None
    if args.snapshots:
        if push is None:
            raise option_error("E701", "--snapshots shows the push and the steps after it: it needs --push")
        if os.path.splitext(args.snapshots)[1].lower() not in (".png", ".pdf", ".svg"):
            raise option_error("E704", f"--snapshots must end in .png, .pdf or .svg, got {args.snapshots}")
        writable_file(args.snapshots, "--snapshots")
    writable_dir(args.out, "--out")
    args.planner_latency_value = latency
    return push, qp_every


def parse_latency(value):
    """``--planner-latency``: 'measured', or seconds in [0, LATENCY_MAX] (E701 otherwise)."""
    from stlc.loco.options import number, option_error

    if isinstance(value, str) and value.strip().lower() == "measured":
        return "measured"
    try:
        float(value)
    except (TypeError, ValueError):
        raise option_error("E701", f"--planner-latency expects 'measured' or a number of seconds, got {value!r}",
                           "e.g. --planner-latency 0.033 (the 30 Hz budget) or --planner-latency measured") from None
    return number("--planner-latency", value, 0.0, LATENCY_MAX,
                  help="0: plans take effect at once; 0.033: the 30 Hz planner's budget; measured: its solve time")


def run(args) -> int:
    """Execute ``stlc sim``; returns the exit status."""
    from stlc.diagnostics import StlcError
    from stlc.loco.options import option_error, report, warn, write_failed

    from .run import SimConfig

    try:
        push, qp_every = validate(args)
    except StlcError as exc:  # an unusable option (E70x) or output path (E704)
        return report(exc)

    from .render import FrameRecorder, VideoError, write_snapshots, write_video
    from .run import simulate, write_trace_csv
    from .scene import ModelUnavailable

    recorder = FrameRecorder() if args.video else None
    front = FrameRecorder(width=360, height=420, camera="front") if args.snapshots else None
    recorders = [r for r in (recorder, front) if r is not None]

    def record_frames(m, d):
        for r in recorders:
            r(m, d)

    cfg = SimConfig(planner=args.planner, speed=args.speed, duration=args.duration, push=push, qp_every=qp_every,
                    record_frames=record_frames if recorders else None, progress=not args.quiet,
                    monitor="online" if args.monitor == "online" else None, steps_after=args.steps_after,
                    wbc=args.wbc, planner_latency=args.planner_latency_value,
                    planner_process=args.planner_process == "on" or (args.planner_process == "auto"
                                                                     and args.planner == "stl-mpc"),
                    speed_ramp=abs(args.speed) / args.speed_ramp if args.speed_ramp > 0 else 0.0)
    if args.planner == "stl-mpc" and not args.quiet:
        print("stlc: building the STL-MPC planner (casadi; a first run also compiles it to C)", file=sys.stderr,
              flush=True)
    try:
        result = simulate(cfg)
    except StlcError as exc:  # e.g. an unavailable whole-body controller (E706)
        return report(exc)
    except (ModelUnavailable, VideoError) as exc:
        return report(option_error("E706", str(exc)))
    except ImportError as exc:
        return report(option_error("E706", f"a package is missing: {exc}"))
    except (RuntimeError, ValueError, FloatingPointError) as exc:
        return report(option_error("E707", f"the simulation failed: {type(exc).__name__}: {exc}"))

    files = {}
    render_s = 0.0
    try:
        trace_path = os.path.join(args.out, "trace.csv")
        try:
            write_trace_csv(result.trace, trace_path)
        except ValueError as exc:
            return report(option_error("E707", f"the simulation produced an unusable trace: {exc}"))
        files["trace"] = trace_path
        if not args.no_plots and len(result.trace["time"]) > 1:
            from .plots import plot_com, plot_footholds

            files["com_plot"] = plot_com(result, os.path.join(args.out, "com.png"))
            files["footholds_plot"] = plot_footholds(result, os.path.join(args.out, "footholds.png"))
        if recorder is not None:
            import time as _time

            t0 = _time.perf_counter()
            try:
                files["video"] = write_video(recorder.frames, args.video, fps=1.0 / cfg.frame_dt)
            except VideoError as exc:
                return report(option_error("E706", str(exc)))
            finally:
                recorder.close()
            render_s = recorder.render_time + (_time.perf_counter() - t0)
        if front is not None:   # (no push applied: no snapshots; the E705 / fall report below says why)
            try:
                if result.push_time is not None:
                    files["snapshots"] = write_snapshots(
                        front.frames, front.times, args.snapshots, result.push_time, result.push_time + 1.0,
                        title=f"{args.planner}: {push.force:g} N at {push.direction_deg:g} deg for {push.duration:g} s, "
                              "seen from the front (time after the push)")
            except VideoError as exc:
                return report(option_error("E706", str(exc)))
            finally:
                front.close()
            render_s += front.render_time
        summary = result.summary()
        summary["planner"] = args.planner
        summary["wbc"] = args.wbc
        summary["speed"] = args.speed
        summary["push"] = None if push is None else {"force_N": push.force, "direction_deg": push.direction_deg,
                                                      "phase": push.phase, "duration_s": push.duration,
                                                      "after_s": push.after, "impulse_Ns": push.impulse}
        summary["push_applied"] = None if push is None else result.push_time is not None
        summary["render_time"] = round(render_s, 3) if recorders else None
        summary["files"] = files
        if result.monitor:
            summary["online_monitor"] = {k: (None if isinstance(v, float) and math.isinf(v) else v)
                                         for k, v in result.monitor.items()}
        summary = _json_safe(summary)
        result_path = os.path.join(args.out, "result.json")
        with open(result_path, "w") as fh:
            json.dump(summary, fh, indent=2)
    except OSError as exc:
        return report(write_failed("the results to", args.out, exc))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_human(summary)
    if push is not None and result.push_time is None and not result.fell:
        return report(option_error(
            "E705", f"the push was never applied: the run ended after {result.sim_time:.2f} s without a left "
            f"stance at phase {push.phase:g} after --push-after {push.after:g} s", "lengthen --duration"))
    if push is not None and result.push_time is None:
        warn("the robot fell before the push was applied")
    failed = result.fell or summary.get("verdict") is False or bool(result.monitor.get("violated"))
    return EXIT_FAIL if failed else EXIT_OK


def _json_safe(x):
    """JSON has no NaN or infinity: such floats become null (never a silent NaN in result.json)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _print_human(s: dict) -> None:
    tr = s["tracking"]
    fmt = lambda v, f="{:.3f}": "n/a" if v is None else f.format(v)  # noqa: E731
    if s["push"]:
        p = s["push"]
        print(f"push: {p['force_N']:g} N at {p['direction_deg']:g} deg for {p['duration_s']:g} s "
              f"({p['impulse_Ns']:g} N s), phase {p['phase']:g} of a left stance, at t = "
              f"{fmt(s['push_time'], '{:.2f}') if s['push_time'] is not None else 'never (not applied)'}"
              + (" s" if s['push_time'] is not None else ""))
    outcome = f"FELL at t = {s['fall_time']:.2f} s ({s['fall_reason']})" if s["fell"] else "no fall"
    if s["push"] and not s["fell"]:
        outcome += " (recovered)" if s.get("push_applied") else " (the push was NOT applied)"
    print(f"outcome: {outcome}; {s['n_steps']} steps; leg-leg contacts: {s['leg_contacts']}")
    print(f"simulated {s['sim_time']:.2f} s in {s['wall_time']:.2f} s: real-time factor {s['rtf']:.2f}x"
          + ("" if s.get("render_time") is None else
             f" (simulation only; rendering and encoding the video took another {s['render_time']:.1f} s)"))
    print(f"tracking: CoM height rms {fmt(tr['com_height_rms_m'], '{:.4f}')} m, pelvis tilt rms "
          f"{fmt(tr['pelvis_tilt_rms_deg'], '{:.2f}')} deg, touchdown error mean {fmt(tr['touchdown_error_mean_m'], '{:.4f}')} m "
          f"(max {fmt(tr['touchdown_error_max_m'], '{:.4f}')}), walking speed {fmt(tr['walk_speed_mps'], '{:.2f}')} m/s")
    if s.get("planner_ms"):
        pm = s["planner_ms"]
        extra = ", ".join(f"{k} {v}" for k, v in (s.get("planner_stats") or {}).items())
        print(f"planner: {pm['n']} calls, {pm['median']:.2f} ms median, {pm['p95']:.2f} ms p95, {pm['max']:.1f} ms max"
              + (f" ({extra})" if extra else "")
              + f"; {s.get('planner_overruns', 0)} over the {1e3 * s.get('planner_budget_s', 1 / 30):.1f} ms budget"
              + f"; latency {s.get('planner_latency')}")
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
