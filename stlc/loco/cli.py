"""``stlc walk`` and ``stlc sweep``: the reduced-order push-recovery experiments (and the registration of
``stlc campaign``, :mod:`stlc.campaign.cli`, of which ``sweep`` is the reduced-model alias).

    stlc walk --controller stl-mpc --push 150,90,0.25,0.1 --out walk_out
    stlc sweep --quick --out sweep_out

``walk`` writes ``trace.csv`` (the signals of ``specs/loco/signals.stl``), ``walk.png`` (footholds
and CoM path, orbital energies) and prints the spec verdict; it exits 0 when the walk recovered
(and ``phi_loco`` holds after the push), 1 when not, 2 on an error (every option is checked before the
walk: :mod:`stlc.loco.options`, diagnostics E7xx). ``sweep`` writes ``sweep.csv``
and the campaign's outputs. Heavy modules (casadi, matplotlib) are imported only when a command runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from .mpc_config import FALLBACKS, RELAXED, MpcConfig, count_of
from .options import choice, guarded, integer, number, option_error, report, writable_dir, write_failed

COLLISION_MODELS = ("mlp", "ellipse")   # = stlc.loco.nlp.COLLISION_MODELS (kept import-cheap here)

__all__ = ["add_walk_parser", "add_sweep_parser", "add_campaign_parser", "run_walk", "run_sweep_cmd"]

SWEEP_SERIES = ("stl-mpc", "alip", "alip-estimate")   # the series of specs/loco/campaign.toml

EXIT_OK, EXIT_VIOLATED, EXIT_ERROR = 0, 1, 2


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after every option that has a real default (not None / a flag's False)."""

    def _get_help_string(self, action):
        if action.default in (None, False) or "%(default)" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


WALK_DURATION_MAX = 60.0   # [s] of simulated walking
COLLISION_HELP = ("STL-MPC leg self-collision constraint of a crossing plan: mlp (the learned leg clearance of "
                  "stlc.collision >= 0.02 m along the swing) or ellipse (the analytic stand-in: the swing foot "
                  "outside a 0.14 x 0.12 m ellipse around the stance foot at the knots)")


def add_walk_parser(subparsers) -> argparse.ArgumentParser:
    from .options import PUSH_HELP, PUSH_METAVAR

    p = subparsers.add_parser("walk", help="walk the reduced-order LIPM model under a push (STL-MPC or ALIP)",
                              description="Simulate point-mass LIPM walking with a push and check the trace "
                                          "against the push-recovery verdict, specs/loco/recovery.stl.", formatter_class=_Help)
    p.add_argument("--controller", choices=("stl-mpc", "alip"), default="stl-mpc",
                   help="foot-placement controller (stl-mpc: a first run compiles its NLP to C, ~1 min)")
    p.add_argument("--push", metavar=PUSH_METAVAR, default=None,
                   help=PUSH_HELP + "; on the CoM, in the third stance (the same form as stlc sim --push)")
    p.add_argument("--no-cross", action="store_true", help="STL-MPC: forbid crossed-leg steps")
    p.add_argument("--collision", default=MpcConfig.collision, metavar="MODEL", help=COLLISION_HELP)
    p.add_argument("--steps-after", type=int, default=5, metavar="N",
                   help="stop N touchdowns after the push ends (without a push: N touchdowns after the "
                        "third stance); the same option as stlc sim --steps-after")
    p.add_argument("--duration", type=float, default=6.0, metavar="T",
                   help=f"longest walking time [s], in (0, {WALK_DURATION_MAX:g}]; the same option as "
                        "stlc sim --duration")
    p.add_argument("--spec", default=None, metavar="FILE",
                   help="verdict spec file (default specs/loco/recovery.stl, the campaign's: phi_loco, staying "
                        "upright, no leg contact by the learned clearance; specs/loco/loco.stl judges phi_loco alone)")
    p.add_argument("--param", action="append", default=[], metavar="K=V", help="override a spec param (repeatable)")
    p.add_argument("--out", default="walk_out", metavar="DIR", help="output directory (trace.csv, walk.png)")
    p.add_argument("--no-plots", action="store_true", help="skip walk.png")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p.set_defaults(run=run_walk)
    return p


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="push-recovery campaign on the reduced model (= stlc campaign --model reduced)",
                              description="Confirmed push limit per direction and stance phase for the STL-MPC "
                                          "and the ALIP baseline (same gait): stlc campaign --model reduced with "
                                          "these options; writes sweep.csv, campaign.csv, summary.txt, spider.png "
                                          "and records/ (a rerun resumes).",
                              formatter_class=_Help)
    p.add_argument("--quick", action="store_true", help="reduced campaign: 4 directions, phase 0.25, 5 bisection steps")
    p.add_argument("--directions", type=int, default=None, metavar="N",
                   help="number of equally spaced directions, 1 to 360 (default 12)")
    p.add_argument("--phases", default=None, metavar="P,P,...",
                   help="comma-separated stance phases in [0, 1) (default 0,0.25,0.5,0.75)")
    p.add_argument("--iterations", type=int, default=None, metavar="N", help="bisection steps, 1 to 30 (default 7)")
    p.add_argument("--f-max", type=float, default=None, metavar="N",
                   help="upper force of the bisection [N], in (0, 10000] (default 600)")
    p.add_argument("--push-duration", "--duration", dest="duration", type=float, default=0.1, metavar="S",
                   help="push duration [s], in (0, 5] (--duration is the old name of this option)")
    p.add_argument("--controllers", default="stl-mpc,alip",
                   help="comma-separated series: stl-mpc, alip, alip-estimate (ALIP with the MPC's push estimate)")
    p.add_argument("--no-cross", action="store_true", help="STL-MPC without crossed-leg steps")
    p.add_argument("--collision", default=MpcConfig.collision, metavar="MODEL", help=COLLISION_HELP)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                   help="worker processes of the local Dask cluster")
    p.add_argument("--out", default="sweep_out", metavar="DIR", help="output directory (sweep.csv, spider.png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run_sweep_cmd)
    return p


def _parse_params(items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise option_error("E701", f"--param expects K=V, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = number(f"--param {k.strip()}", v.strip())
    return out


def _mpc_note(name: str) -> None:
    if name == "stl-mpc":
        print("stlc: building the STL-MPC (casadi; a first run also compiles its NLP to C)", file=sys.stderr,
              flush=True)


@guarded
def run_walk(args) -> int:
    from .reduced_sim import Push

    push = Push.parse(args.push) if args.push else None
    params = _parse_params(args.param)
    steps_after = integer("--steps-after", args.steps_after, 2, 1000,
                          help="recovery is judged on two steps (and two more to walk on)")
    duration = number("--duration", args.duration, 0.0, WALK_DURATION_MAX, lo_open=True)
    collision = choice("--collision", args.collision, COLLISION_MODELS)
    writable_dir(args.out, "--out")
    try:
        import numpy as np

        from .lipm import Gait
        from .reduced_sim import evaluate_recovery, load_loco_spec, simulate
        from .sweep import make_controller

        gait = Gait()
        if push is not None:
            start = (push.step + push.phase) * gait.T
            if start + push.duration >= duration:
                raise option_error(
                    "E703", f"the push would not fit in the walk: it starts at about t = {start:.2f} s (phase "
                    f"{push.phase:g} of the third stance) and lasts {push.duration:g} s, but --duration is "
                    f"{duration:g} s", f"use --duration {math.ceil(start + push.duration + 2.0):g} or more")
        from .spec import SPEC_DIR
        from .sweep import RECOVERY_SPEC_FILE

        # SpecError: rendered by the main CLI, exit 2
        doc = load_loco_spec(gait, args.spec or SPEC_DIR / RECOVERY_SPEC_FILE, params)
        _mpc_note(args.controller)
        ctrl = make_controller(args.controller, gait, allow_cross=not args.no_cross, collision=collision)
    except ImportError as exc:
        return report(option_error("E706", f"{exc}", "install the locomotion extras: pip install -e '.[loco]' "
                                   "(and backends/casadi)"))
    res = simulate(ctrl, gait, push, steps_after_push=steps_after, max_time=duration)
    verdict = evaluate_recovery(res, doc)
    trace_path = os.path.join(args.out, "trace.csv")
    plot_path = None
    try:
        res.trace.write_csv(trace_path)
        if not args.no_plots:
            plot_path = os.path.join(args.out, "walk.png")
            plot_walk(res, plot_path, title=f"{args.controller}, push {args.push or 'none'}",
                      controller=args.controller)
    except OSError as exc:
        raise write_failed("the results to", args.out, exc) from None
    stats = {k: v for k, v in res.controller_stats.items() if not isinstance(v, list)}
    st = res.controller_stats.get("solve_times")
    if st:
        stats["solve_ms_median"] = float(np.median(st) * 1e3)
        stats["solve_ms_p95"] = float(np.percentile(st, 95) * 1e3)
    report_ = {
        "controller": args.controller, "push": args.push, "recovered": verdict.success, "reason": verdict.reason,
        "phi_loco_after_push": verdict.rho_loco_after_push, "phi_foot": verdict.rho_foot,
        "phi_upright": None if math.isnan(verdict.rho_upright) else verdict.rho_upright,
        "no_leg_contact": None if math.isnan(verdict.rho_legs) else verdict.rho_legs,
        "phi_step_at_keyframes": verdict.riem_at_keyframes, "steps": len(res.touchdown_times),
        "trace": trace_path, "plot": plot_path, "controller_stats": stats,
    }
    if args.json:
        print(json.dumps(report_, indent=2))
    else:
        mark = "recovered" if verdict.success else "NOT recovered"
        print(f"{args.controller}: {mark}" + ("" if verdict.reason == "recovered" else f": {verdict.reason}"))
        print(f"  phi_loco at the end of the push: {verdict.rho_loco_after_push:+.4f} "
              f"({'satisfied' if verdict.rho_loco_after_push >= 0 else 'violated'})")
        print(f"  always phi_foot: {verdict.rho_foot:+.4f}")
        if not math.isnan(verdict.rho_upright):
            print(f"  phi_upright: {verdict.rho_upright:+.4f}")
        if not math.isnan(verdict.rho_legs):
            print(f"  no_leg_contact (learned leg clearance, m): {verdict.rho_legs:+.4f}")
        print("  phi_step at the push's steps (touchdowns after its start, read from its end on): " + ", ".join(f"{v:+.3f}" for v in verdict.riem_at_keyframes))
        if stats.get("solve_ms_median") is not None:
            print(f"  MPC: {stats['ticks']} ticks, solved {stats['solved'] + stats.get('solved_backup', 0)}, "
                  f"relaxed {count_of(stats, RELAXED)}, fallbacks {count_of(stats, FALLBACKS)}, "
                  f"NaN evaluations {stats.get('nan_evals', 0)} (backtracked); solve median "
                  f"{stats['solve_ms_median']:.2f} ms, p95 {stats['solve_ms_p95']:.2f} ms")
        print(f"  wrote {trace_path}" + (f", {plot_path}" if plot_path else ""))
    return EXIT_OK if verdict.success else EXIT_VIOLATED


def plot_walk(res, path, title: str = "", controller: str = "stl-mpc") -> None:
    """Footholds and CoM path from above; orbital energies and keyframes over time. The controller's
    colour (:mod:`stlc.loco.style`: STL-MPC blue, ALIP red) draws the CoM path and the energies; the
    feet are black (left, filled) and grey (right, open), the push magenta."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .style import controller_color, controller_label

    col = controller_color(controller)
    s = res.trace.signals
    t = res.trace.time
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7))
    a1.plot(s["com_x"], s["com_y"], "-", color=col, lw=1.2, label=f"CoM ({controller_label(controller)})")
    kf = res.trace.keyframe_indices()
    left = kf[s["stance"][kf] > 0]
    right = kf[s["stance"][kf] < 0]
    a1.plot(s["foot_x"][left], s["foot_y"][left], "s", color="k", label="left foot")
    a1.plot(s["foot_x"][right], s["foot_y"][right], "s", mfc="none", mec="0.4", mew=1.5, label="right foot")
    t0, t1 = res.push_window
    if np.isfinite(t0):
        on = (t >= t0) & (t <= t1)
        a1.plot(s["com_x"][on], s["com_y"][on], "m-", lw=3, label="push")
    a1.set_aspect("equal", adjustable="datalim")
    a1.set_xlabel("x [m]"); a1.set_ylabel("y [m]"); a1.legend(fontsize=8); a1.set_title(title, fontsize=10)
    a2.plot(t, s["sigma_x"], "-", color=col, label="sigma_x")
    a2.plot(t, s["sigma_y"], "--", color=col, label="sigma_y")
    a2.plot(t[kf], s["sigma_x"][kf], "k.", label="keyframes")
    a2.plot(t[kf], s["sigma_y"][kf], "k.")
    if np.isfinite(t0):
        a2.axvspan(t0, t1, color="m", alpha=0.2)
    a2.set_xlabel("t [s]"); a2.set_ylabel("orbital energy [m^2/s^2]"); a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@guarded
def run_sweep_cmd(args) -> int:
    """``stlc sweep``: ``stlc campaign --model reduced`` with the sweep's options mapped onto it (the
    cells, the bisection, the push duration, the STL-MPC's crossing and collision model); writes the
    campaign's outputs and ``sweep.csv`` (the old columns; ``max_force`` = the confirmed limit)."""
    from stlc.campaign.cli import execute, parse_options

    from .sweep import SweepConfig, rows_from_campaign, write_csv

    kw = {}
    if args.directions is not None:
        n = integer("--directions", args.directions, 1, 360)
        kw["directions"] = tuple(round(i * 360.0 / n, 6) for i in range(n))
    if args.phases is not None:
        items = [p.strip() for p in args.phases.split(",") if p.strip()]
        if not items:
            raise option_error("E701", "--phases must be numbers in [0, 1), got none")
        kw["phases"] = tuple(number("--phases", p, 0.0, 1.0, hi_open=True) for p in items)
    if args.iterations is not None:
        kw["iterations"] = integer("--iterations", args.iterations, 1, 30)
    if args.f_max is not None:
        kw["f_max"] = number("--f-max", args.f_max, 0.0, 10000.0, lo_open=True)
    duration = number("--push-duration", args.duration, 0.0, 5.0, lo_open=True)
    workers = integer("--workers", args.workers, 1, 256)
    ctrls = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    bad = [c for c in ctrls if c not in SWEEP_SERIES]
    if bad or not ctrls:
        raise option_error("E701", f"unknown controller(s) {', '.join(bad) or '(none)'}: use {', '.join(SWEEP_SERIES)}")
    collision = choice("--collision", args.collision, COLLISION_MODELS)
    cfg = SweepConfig.quick(**kw) if args.quick else SweepConfig(**kw)
    ns = argparse.Namespace(model="reduced", phases=",".join(f"{p:g}" for p in cfg.phases),
                            directions=",".join(f"{d:g}" for d in cfg.directions), series=",".join(ctrls),
                            scheduler=None, workers=workers, settings=None, iterations=cfg.iterations, f_max=cfg.f_max,
                            out=args.out, no_progress=args.no_progress, unpushed=False)
    opts = parse_options(ns, {"stl-mpc": {"allow_cross": not args.no_cross, "collision": collision}}
                         if "stl-mpc" in ctrls else None)
    opts.view["protocol"]["push_duration"] = duration
    _mpc_note("stl-mpc" if "stl-mpc" in ctrls else "")
    rows, _ = execute(opts)
    csv_path = os.path.join(args.out, "sweep.csv")
    try:
        write_csv(rows_from_campaign(rows), csv_path)
    except OSError as exc:
        raise write_failed("the results to", args.out, exc) from None
    print(f"wrote {csv_path}, {os.path.join(args.out, 'spider.png')}, {os.path.join(args.out, 'campaign.csv')}")
    return EXIT_OK


def add_campaign_parser(subparsers) -> argparse.ArgumentParser:
    """``stlc campaign`` (:mod:`stlc.campaign.cli`)."""
    from stlc.campaign.cli import add_parser

    return add_parser(subparsers, formatter_class=_Help)
