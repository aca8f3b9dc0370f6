"""``stlc campaign``: the push-recovery campaign on the distributed engine (and ``stlc sweep``, its
reduced-model alias, in :mod:`stlc.loco.cli`).

    stlc campaign --model reduced --out docs/results/reduced_campaign
    stlc campaign --model cassie --directions 90 --phases 0.25 --series alip --out cassie_try
    stlc campaign --model reduced --scheduler tcp://10.0.0.5:8786 --out runs/c1

Writes ``OUT/records/`` (one JSON per simulation: a rerun or an interrupted run does only what is
missing), ``OUT/campaign.csv`` (controller, direction_deg, phase, confirmed limit in N and N s, first
failure, ...), ``OUT/summary.txt`` (the table printed at the end, with the cost per simulation) and
``OUT/spider.png``. ``--unpushed`` instead walks each series unpushed and writes ``OUT/unpushed.json``
(measured speed and step time; on Cassie also the Riemannian region fitted to those keyframes,
:mod:`stlc.campaign.region`). Every option is checked before any work (diagnostics E70x of
:mod:`stlc.loco.options`; exit 2).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

from stlc.campaign.engine import TrialFailed
from stlc.loco.options import (
    guarded,
    integer,
    number,
    option_error,
    report,
    writable_dir,
    write_failed,
)

__all__ = ["CampaignOptions", "add_parser", "execute", "parse_options", "run_campaign_cmd"]


def add_parser(subparsers, formatter_class=argparse.ArgumentDefaultsHelpFormatter) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "campaign", help="push-recovery campaign (reduced model or Cassie) on Dask, resumable",
        description="Confirmed push limit per direction, stance phase and series (STL-MPC, ALIP, ALIP + estimate): "
                    "bisection, then a confirmation scan, one record per simulation.", formatter_class=formatter_class)
    p.add_argument("--model", default="reduced", help="reduced (point-mass LIPM) or cassie (MuJoCo)")
    p.add_argument("--phases", default=None, metavar="P,P,...", help="stance phases in [0, 1) (default: the settings')")
    p.add_argument("--directions", default=None, metavar="D,D,...",
                   help="push directions [deg] in [0, 360), 0 forward, 90 left (default: the settings')")
    p.add_argument("--series", default=None, metavar="S,S,...",
                   help="series of the settings file, e.g. stl-mpc,alip,alip-estimate (default: all)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://host:8786 (default: a local cluster of --workers processes)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                   help="worker processes of the local cluster")
    p.add_argument("--settings", default=None, metavar="FILE", help="frozen settings (default specs/loco/campaign.toml)")
    p.add_argument("--iterations", type=int, default=None, metavar="N",
                   help="override the settings' bisection steps, 1 to 30 (changes the settings hash)")
    p.add_argument("--f-max", type=float, default=None, metavar="N",
                   help="override the settings' upper force [N], in (0, 10000] (changes the settings hash)")
    p.add_argument("--unpushed", action="store_true",
                   help="walk each series unpushed: measured speed and step time (Cassie: the fitted region)")
    p.add_argument("--from-records", action="store_true",
                   help="simulate nothing: report the cells whose search the records in OUT complete")
    p.add_argument("--no-videos", action="store_true",
                   help="skip the video of each series' hardest recovered push (OUT/hardest_<series>.mp4: the cell "
                        "with the largest confirmed limit, simulated again with the push drawn as an arrow)")
    p.add_argument("--out", default="campaign_out", metavar="DIR", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run_campaign_cmd)
    return p


def _floats(option: str, text: str, lo: float, hi: float) -> tuple:
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise option_error("E701", f"{option} expects comma-separated numbers, got none")
    return tuple(number(option, t, lo, hi, hi_open=True) for t in items)


class CampaignOptions:
    """The checked options of one campaign: the model's settings view, the cells, where to run."""

    def __init__(self, view, cells, out, scheduler, workers, progress, unpushed=False, simulate=True, videos=False):
        self.view, self.cells, self.out = view, cells, out
        self.scheduler, self.workers, self.progress, self.unpushed = scheduler, workers, progress, unpushed
        self.simulate, self.videos = simulate, videos


def parse_options(args, series_overrides=None) -> CampaignOptions:
    """Check every option (E70x) and build the settings view and the cells; nothing runs."""
    from .engine import Cell
    from .settings import MODELS, load_settings, model_settings

    model = str(args.model).strip()
    if model not in MODELS:
        raise option_error("E701", f"--model must be one of {', '.join(MODELS)}, got {args.model!r}")
    workers = integer("--workers", args.workers, 1, 256)
    scheduler = args.scheduler
    if scheduler is not None and (":" not in scheduler or any(c.isspace() for c in scheduler)):
        raise option_error("E701", f"--scheduler expects a scheduler address such as tcp://host:8786, got {scheduler!r}")
    data = load_settings(args.settings)
    view = model_settings(data, model)
    if args.iterations is not None:
        view["protocol"]["iterations"] = integer("--iterations", args.iterations, 1, 30)
    if args.f_max is not None:
        view["protocol"]["f_max"] = number("--f-max", args.f_max, 0.0, 10000.0, lo_open=True)
    for name, changes in (series_overrides or {}).items():
        view["series"].setdefault(name, {}).update(changes)
    camp = data["campaign"]
    phases = _floats("--phases", args.phases, 0.0, 1.0) if args.phases is not None else tuple(camp["phases"])
    dirs = _floats("--directions", args.directions, 0.0, 360.0) if args.directions is not None \
        else tuple(camp["directions"])
    series = tuple(s.strip() for s in args.series.split(",") if s.strip()) if args.series is not None \
        else tuple(camp["series"])
    bad = [s for s in series if s not in view["series"]]
    if bad or not series:
        raise option_error("E701", f"unknown series {', '.join(bad) or '(none)'}: the settings have "
                           f"{', '.join(view['series'])}")
    view["series"] = {s: view["series"][s] for s in series}
    writable_dir(args.out, "--out")
    try:
        import dask.distributed  # noqa: F401
    except ImportError as exc:
        raise option_error("E706", f"the campaign engine needs Dask distributed ({exc})",
                           "pip install -e '.[loco]'") from None
    if model == "cassie":
        try:
            from stlc.sim.scene import build_model

            build_model()
        except (ImportError, OSError, ValueError, RuntimeError) as exc:   # no Menagerie / MuJoCo: say so first
            raise option_error("E706", f"the Cassie model is not available: {exc}",
                               "set MENAGERIE_ROOT to a mujoco_menagerie checkout") from None
    cells = [Cell(s, float(d), float(p)) for s in series for p in phases for d in dirs]
    simulate = not getattr(args, "from_records", False)
    return CampaignOptions(view, cells, args.out, scheduler, workers, not args.no_progress, bool(args.unpushed),
                           simulate, videos=simulate and not getattr(args, "no_videos", True))


def execute(opts: CampaignOptions):
    """Run the campaign and write its outputs; returns (rows, CampaignResult)."""
    from .engine import limit_row, run_campaign
    from .report import cost_table, plot_spider, summary_table, write_csv
    from .settings import series_hash

    res = run_campaign(opts.view, opts.cells, opts.out, scheduler=opts.scheduler, workers=opts.workers,
                       progress=opts.progress and opts.simulate, simulate=opts.simulate)
    done = sorted((c for c in opts.cells if c in res.limits),
                  key=lambda c: (list(opts.view["series"]).index(c.series), c.phase, c.direction))
    rows = [limit_row(c, res.limits[c], opts.view) for c in done]
    missing = len(opts.cells) - len(done)
    dur = opts.view["protocol"]["push_duration"]
    hashes = ", ".join(f"{s} {series_hash(opts.view, s)}" for s in opts.view["series"])
    tally = (f"simulations run now {res.simulated}, reused {res.reused}; wall {res.wall_s:.1f} s; "
             + (f"{missing} cells not in the records (left out); " if missing else "")
             + f"settings hash per series: {hashes}")
    text = "\n".join([summary_table(rows), "", "cost per simulation (wall, on the worker):", cost_table(res.records),
                      tally])
    try:
        write_csv(rows, os.path.join(opts.out, "campaign.csv"))
        if rows:   # (no complete cell: nothing to draw)
            plot_spider(rows, os.path.join(opts.out, "spider.png"), duration=dur,
                        title=f"{opts.view['model']} model: confirmed push limit ({dur:g} s push, left stance)\n"
                              "0° = forward (top), counter-clockwise: 90° = left")
        with open(os.path.join(opts.out, "summary.txt"), "w") as fh:
            fh.write(text + "\n")
    except OSError as exc:
        raise write_failed("the results to", opts.out, exc) from None
    print(text)
    if opts.videos and rows:
        from stlc.sim.render import VideoError

        from .video import write_hardest_videos

        try:
            for path in write_hardest_videos(opts.view, rows, opts.out):
                print(f"video of the hardest recovered push: {path}")
        except (VideoError, OSError) as exc:   # the results above are written: say why there is no video
            print(f"stlc: no video ({exc})", file=sys.stderr)
    return rows, res


def unpushed(opts: CampaignOptions) -> dict:
    """Each series walked unpushed (the same gait, measured), and on Cassie the fitted region."""
    from .region import fit_region
    from .settings import make_gait, series_hash
    from .trials import unpushed_run

    names = list(dict.fromkeys(c.series for c in opts.cells))
    runs = [unpushed_run(opts.view, series_hash(opts.view, s), s) for s in names]
    out = {"model": opts.view["model"], "settings_hash": {s: series_hash(opts.view, s) for s in names}, "runs": runs,
           "region": fit_region(runs, make_gait(opts.view).w)}
    try:
        with open(os.path.join(opts.out, "unpushed.json"), "w") as fh:
            json.dump(out, fh, indent=1)
    except OSError as exc:
        raise write_failed("the results to", opts.out, exc) from None
    for r in runs:
        print(f"{r['series']:>14}: unpushed speed {r['speed_mps']:.3f} m/s, step time {r['step_time_s']:.3f} s")
    print("region fitted to these keyframes: " + ", ".join(f"{k} = {v:.3f}" for k, v in out["region"].items()))
    return out


def _terminate(signum, frame):
    raise KeyboardInterrupt   # SIGTERM: the same orderly stop as Ctrl-C (the cluster is shut down)


@guarded
def run_campaign_cmd(args) -> int:
    opts = parse_options(args)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        if opts.unpushed:
            unpushed(opts)
        else:
            execute(opts)
    except KeyboardInterrupt:
        print(f"stlc: interrupted; the finished simulations are in {opts.out}/records (rerun to resume)",
              file=sys.stderr)
        return 130
    except ImportError as exc:
        return report(option_error("E706", f"{exc}", "install the locomotion extras: pip install -e '.[loco]'"))
    except TrialFailed as exc:
        return report(option_error("E707", str(exc), f"the finished simulations are in {opts.out}/records; "
                                   "rerun to resume"))
    return 0
