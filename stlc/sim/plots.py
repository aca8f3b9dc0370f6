"""Plots of a run: CoM trajectory and velocity, footholds on the treadmill, orbital energies.

matplotlib is imported inside the functions (it costs ~1 s) with the non-interactive Agg backend.
"""
from __future__ import annotations

import numpy as np

__all__ = ["plot_com", "plot_footholds", "plot_push_limits", "push_limits_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_com(result, path: str) -> str:
    """Four panels against time: CoM x, CoM y with the stance foot, CoM velocity, pelvis height."""
    plt = _plt()
    tr = result.trace
    t = tr["time"]
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, tr["com_x"], label="CoM x")
    ax[0].plot(t, tr["foot_x"], ".", ms=2, label="stance foot x")
    ax[0].set_ylabel("x [m]")
    ax[1].plot(t, tr["com_y"], label="CoM y")
    ax[1].plot(t, tr["foot_y"], ".", ms=2, label="stance foot y")
    ax[1].set_ylabel("y [m]")
    ax[2].plot(t, tr["com_vx"], label="v_x")
    ax[2].plot(t, tr["com_vy"], label="v_y")
    ax[2].set_ylabel("CoM velocity [m/s]")
    ax[3].plot(t, tr["pelvis_z"], label="pelvis z")
    ax[3].plot(t, tr["com_z"], label="CoM z")
    ax[3].set_ylabel("height [m]")
    ax[3].set_xlabel("time [s]")
    push = np.abs(tr["push_fx"]) + np.abs(tr["push_fy"]) > 0
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
        if push.any():
            a.axvspan(t[push][0], t[push][-1], color="m", alpha=0.2)
    title = "fell: " + result.fall_reason if result.fell else "no fall"
    fig.suptitle(f"Cassie closed loop ({title})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_footholds(result, path: str, treadmill=None) -> str:
    """Top view: CoM path, footholds (left/right) and their planned targets, the treadmill rectangle."""
    plt = _plt()
    from matplotlib.patches import Rectangle

    from .scene import TREADMILL

    tm = treadmill or TREADMILL
    tr = result.trace
    fig, ax = plt.subplots(figsize=(10, 4))
    xs = np.concatenate([tr["com_x"], [s["x"] for s in result.steps]]) if result.steps else tr["com_x"]
    x_lo, x_hi = float(np.min(xs)) - 0.5, float(np.max(xs)) + 0.5
    ax.add_patch(Rectangle((tm.x_min, tm.y_min), tm.x_max - tm.x_min, tm.y_max - tm.y_min, color="0.85",
                           label="treadmill"))
    from stlc.loco.style import controller_color

    planner = getattr(getattr(result, "config", None), "planner", "alip")
    ax.plot(tr["com_x"], tr["com_y"], "-", color=controller_color(planner), lw=1, label=f"CoM ({planner})")
    # feet in black / grey: blue and red are the planners' colours (stlc.loco.style)
    for side, col in (("left", "k"), ("right", "0.5")):
        st = [s for s in result.steps if s["side"] == side]
        if st:
            ax.plot([s["x"] for s in st], [s["y"] for s in st], "o", color=col, ms=5, label=f"{side} foothold")
            ax.plot([s["target_x"] for s in st], [s["target_y"] for s in st], "x", color=col, ms=5,
                    label=f"{side} target")
    push = np.abs(tr["push_fx"]) + np.abs(tr["push_fy"]) > 0
    if push.any():
        i = int(np.flatnonzero(push)[0])
        f = np.array([tr["push_fx"][i], tr["push_fy"][i]])
        f = 0.3 * f / max(np.linalg.norm(f), 1e-9)
        ax.annotate("", xy=(tr["com_x"][i] + f[0], tr["com_y"][i] + f[1]), xytext=(tr["com_x"][i], tr["com_y"][i]),
                    arrowprops=dict(color="m", arrowstyle="->", lw=2))
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(min(tm.y_min, float(np.min(tr["com_y"]))) - 0.2, max(tm.y_max, float(np.max(tr["com_y"]))) + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def push_limits_figure(results, impulse: bool = True):
    """The figure of :func:`plot_push_limits` (for tests); the caller closes it."""
    from stlc.loco.style import controller_color, controller_label, phase_linestyle, style_polar_axes

    plt = _plt()
    fig = plt.figure(figsize=(6, 6.4))
    ax = fig.add_subplot(projection="polar")
    planners = sorted({r.get("planner", "?") for r in results}, key=lambda p: (p != "stl-mpc", p))
    phases = sorted({r["phase"] for r in results})
    for pl in planners:
        for i, ph in enumerate(phases):
            rs = sorted((r for r in results if r.get("planner", "?") == pl and r["phase"] == ph),
                        key=lambda r: r["direction_deg"])
            if not rs:
                continue
            th = np.radians([r["direction_deg"] for r in rs] + [rs[0]["direction_deg"]])
            val = [r["impulse_Ns"] if impulse else r["max_force_N"] for r in rs]
            label = controller_label(pl) + (f", phase {ph:g}" if len(phases) > 1 else "")
            ax.plot(th, val + val[:1], "o", ls=phase_linestyle(i), ms=3, color=controller_color(pl), label=label)
            ax.fill(th, val + val[:1], color=controller_color(pl), alpha=0.12)
    style_polar_axes(ax)
    ph_txt = f", phase {phases[0]:g} of a left stance" if len(phases) == 1 else ""
    ax.set_title("Cassie: recoverable push " + ("impulse [N s]" if impulse else "force [N]") + ph_txt +
                 "\n0° = forward (top), counter-clockwise: 90° = left", fontsize=10, pad=16)
    ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.12))
    fig.tight_layout()
    return fig


def plot_push_limits(results, path: str, impulse: bool = True) -> str:
    """Spider (polar) plot of the recoverable push per direction, one curve per (planner, phase), in
    the convention of :mod:`stlc.loco.style` (STL-MPC blue, ALIP red, 0 deg = forward at the top,
    counter-clockwise: 90 deg = left on the left).

    ``results``: dicts from :func:`stlc.sim.run.push_sweep` (direction_deg, phase, planner,
    max_force_N, impulse_Ns).
    """
    plt = _plt()
    fig = push_limits_figure(results, impulse)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
