"""The campaign's outputs: the CSV (one row per series and cell), a summary table, the spider plot.

The plot follows :mod:`stlc.loco.style`: one polar panel per stance phase, 0 deg (forward) at the
top, counter-clockwise; STL-MPC blue, ALIP red, ALIP + estimate red dashed; the radius is the
confirmed limit, labelled in N and (fixed push duration) in N s.
"""

from __future__ import annotations

import csv
import math
import statistics

__all__ = [
    "FIELDS",
    "SERIES_STYLE",
    "cost_table",
    "plot_spider",
    "read_csv",
    "spider_figure",
    "summary_table",
    "write_csv",
]

FIELDS = ["controller", "direction_deg", "phase", "confirmed_N", "confirmed_Ns", "first_failure_N", "first_failure_Ns",
          "bisection_N", "capped", "simulations", "reason_first_failure"]
#: series -> (colour key of stlc.loco.style, line style, label)
SERIES_STYLE = {"stl-mpc": ("stl-mpc", "-", "STL-MPC"), "alip": ("alip", "-", "ALIP"),
                "alip-estimate": ("alip", "--", "ALIP + estimate")}


def write_csv(rows, path) -> None:
    with open(path, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=FIELDS)
        wr.writeheader()
        for r in rows:
            wr.writerow({k: r[k] for k in FIELDS})


def read_csv(path) -> list:
    out = []
    with open(path) as fh:
        for d in csv.DictReader(fh):
            r = dict(d)
            for k in ("direction_deg", "phase", "confirmed_N", "confirmed_Ns", "first_failure_N", "first_failure_Ns",
                      "bisection_N"):
                r[k] = float(r[k])
            r["capped"], r["simulations"] = r["capped"] == "True", int(r["simulations"])
            out.append(r)
    return out


def _style(series: str):
    return SERIES_STYLE.get(series, (series, ":", series))


def spider_figure(rows, title: str = "", duration: float = 0.1):
    """One polar panel per phase (module docstring); the caller closes the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from stlc.loco.style import controller_color, style_polar_axes

    phases = sorted({r["phase"] for r in rows})
    series = [s for s in SERIES_STYLE if any(r["controller"] == s for r in rows)]
    series += sorted({r["controller"] for r in rows} - set(series))
    fig, axes = plt.subplots(1, len(phases), subplot_kw={"projection": "polar"},
                             figsize=(max(4.3 * len(phases), 5.5), 5.2), squeeze=False)
    rmax = 1.1 * max([r["confirmed_N"] for r in rows] + [1.0])   # one radial scale: panels compare
    handles = {}
    for ax, ph in zip(axes[0], phases):
        for s in series:
            rs = sorted((r for r in rows if r["controller"] == s and r["phase"] == ph), key=lambda r: r["direction_deg"])
            if not rs:
                continue
            colour_key, ls, label = _style(s)
            th = np.radians([r["direction_deg"] for r in rs] + [rs[0]["direction_deg"]])
            f = [r["confirmed_N"] for r in rs] + [rs[0]["confirmed_N"]]
            (line,) = ax.plot(th, f, ls, marker="o", color=controller_color(colour_key), label=label, ms=3, lw=1.4)
            handles.setdefault(label, line)
        ax.set_ylim(0, rmax)
        style_polar_axes(ax)
        ax.set_yticklabels([f"{v:g} N\n{v * duration:g} N s" for v in ax.get_yticks()])
        for lab in ax.get_yticklabels():
            lab.set_bbox({"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 0.5})
        ax.set_title(f"phase {ph:g}", fontsize=10, pad=14)
    labels = [lab for lab in (_style(x)[2] for x in series) if lab in handles]
    fig.legend([handles[lab] for lab in labels], labels, loc="lower left", fontsize=8, ncol=len(labels))
    fig.suptitle(title or f"confirmed push limit ({duration:g} s push during a left stance) [N, N s]\n"
                 "0° = forward (top), counter-clockwise: 90° = left", fontsize=10)
    fig.tight_layout()
    return fig


def plot_spider(rows, path, title: str = "", duration: float = 0.1) -> None:
    import matplotlib.pyplot as plt

    fig = spider_figure(rows, title, duration)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _cell(row) -> str:
    if row is None:
        return "-"
    return f"{row['confirmed_N']:.1f}" + ("+" if row["capped"] else "")


def summary_table(rows) -> str:
    """Per cell, each series' confirmed limit [N] (``+`` capped), STL-MPC / ALIP and STL-MPC /
    (ALIP + estimate); then how many cells the STL-MPC wins against each and the median ratios."""
    by = {(r["controller"], r["direction_deg"], r["phase"]): r for r in rows}
    series = [s for s in SERIES_STYLE if any(r["controller"] == s for r in rows)]
    cells = sorted({(r["direction_deg"], r["phase"]) for r in rows}, key=lambda c: (c[1], c[0]))
    head = f"{'dir':>5} {'phase':>5} " + " ".join(f"{_style(s)[2]:>16}" for s in series)
    others = [s for s in series if s != "stl-mpc"] if "stl-mpc" in series else []
    head += "".join(f" {'MPC/' + _style(s)[2]:>20}" for s in others)
    lines = [head]
    ratios = {s: [] for s in others}
    wins = {s: 0 for s in others}
    for d, p in cells:
        vals = [by.get((s, d, p)) for s in series]
        line = f"{d:5.0f} {p:5.2f} " + " ".join(f"{_cell(v):>16}" for v in vals)
        mpc = by.get(("stl-mpc", d, p))
        for s in others:
            o = by.get((s, d, p))
            if mpc and o and o["confirmed_N"] > 0:
                q = mpc["confirmed_N"] / o["confirmed_N"]
                ratios[s].append(q)
                wins[s] += q > 1
                line += f" {q:20.2f}"
            else:
                line += f" {'-':>20}"
        lines.append(line)
    for s in others:
        if ratios[s]:
            lines.append(f"STL-MPC above {_style(s)[2]} in {wins[s]} of {len(ratios[s])} cells, median ratio "
                         f"{statistics.median(ratios[s]):.2f}")
    return "\n".join(lines)


def cost_table(records) -> str:
    """Per series: the simulations' median and p95 wall time and median CPU time on the worker (the CPU
    time is what a simulation costs; the wall time also counts the other processes of a shared machine)."""
    import numpy as np

    lines = [f"{'series':>14} {'sims':>5} {'wall median s':>14} {'wall p95 s':>11} {'CPU median s':>13}"]
    for s in sorted({r["series"] for r in records}):
        rs = [r for r in records if r["series"] == s and math.isfinite(r.get("wall_s", math.nan))]
        if rs:
            w = [r["wall_s"] for r in rs]
            c = [r.get("cpu_s", math.nan) for r in rs]
            lines.append(f"{s:>14} {len(w):5d} {np.median(w):14.3f} {np.percentile(w, 95):11.3f} {np.median(c):13.3f}")
    return "\n".join(lines)
