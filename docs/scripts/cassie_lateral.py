"""The lateral picture of one tuning cell (not a campaign cell): STL-MPC and ALIP on Cassie with the
campaign's settings, 100 N for 0.1 s at 90 deg (left), phase 0.6 of a left stance. Writes
docs/img/cassie_lateral_tuning_cell.png:

    MENAGERIE_ROOT=... python docs/scripts/cassie_lateral.py [OUT.png]

Each panel: the CoM's lateral position, the stance foot (steps), each executed foothold (dots) and
the planner's target for the swing foot, the treadmill's edge, the push (shaded).
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from stlc.campaign.cassie import cassie_run  # noqa: E402
from stlc.campaign.settings import load_settings, model_settings, series_hash  # noqa: E402
from stlc.campaign.trials import loco_doc  # noqa: E402
from stlc.sim.limits import judge_run  # noqa: E402

DIRECTION, PHASE, FORCE = 90.0, 0.6, 100.0


def main(out="docs/img/cassie_lateral_tuning_cell.png"):
    view = model_settings(load_settings(), "cassie")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, series, colour in zip(axes, ("stl-mpc", "alip"), ("tab:blue", "tab:red")):
        r, gait = cassie_run(view, series_hash(view, series), series, DIRECTION, PHASE, FORCE)
        doc = loco_doc(view, gait.w, dict(view["model_settings"]["region"]))
        verdict = judge_run(r, doc, 0.1)
        tr = r.trace
        t = tr["time"]
        ax.axvspan(r.push_time, r.push_time + 0.1, color="magenta", alpha=0.25, label="push (100 N, left)")
        ax.plot(t, tr["com_y"], color=colour, lw=2, label="CoM y")
        ax.step(t, tr["foot_y"], where="post", color="k", lw=1, label="stance foot y")
        ax.plot(t, tr["target_y"], color=colour, lw=0.8, ls=":", label="planned swing foothold y")
        ax.plot([s["time"] for s in r.steps], [s["y"] for s in r.steps], "o", color="k", ms=4, label="touchdowns")
        edge = doc.params["tm_y_hi"]
        ax.axhline(edge, color="grey", ls="--", lw=1, label="treadmill edge")
        ax.axhline(-edge, color="grey", ls="--", lw=1)
        name = {"stl-mpc": "STL-MPC", "alip": "ALIP"}[series]
        ax.set_title(f"{name}: {'recovered' if verdict.success else verdict.reason.split(' (')[0]}")
        ax.set_xlim(r.push_time - 0.5, min(t[-1], r.push_time + 2.5))
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("lateral position y [m] (left +)")
    axes[0].set_ylim(-0.8, 1.6)
    axes[1].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Cassie, tuning cell {FORCE:.0f} N at {DIRECTION:.0f} deg, phase {PHASE} (not a campaign cell)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main(*sys.argv[1:])
