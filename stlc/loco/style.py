"""The one plotting convention of every figure (as in the paper); both ``stlc.loco`` and ``stlc.sim``
draw through it.

- Colours: the STL-MPC is blue (``tab:blue``), the baseline ALIP is red (``tab:red``), in every plot.
- Polar ("spider") plots of push directions: 0 deg = forward (+x) at the **top**; angles increase
  **counter-clockwise**, as in the world frame seen from above, so 90 deg = a push to the left is on
  the left and 270 deg (right) on the right. Direction ticks every 30 deg; the radial tick labels sit
  on a white box between two direction spokes so that they cross neither a spoke label nor a curve's
  text.
- Several stance phases in one panel: one line style per phase (solid, dashed, dotted, dash-dot).
- A push is magenta (``PUSH_COLOR``): the pushed stretch of a path, the push's time span, and the
  arrow drawn at the pelvis in a video (``stlc.sim.render``). Feet are black (left) and grey (right).

matplotlib is imported by the callers (Agg backend); this module only needs it for the helpers.
"""

from __future__ import annotations

__all__ = ["PUSH_COLOR", "PUSH_RGBA", "CONTROLLER_COLORS", "CONTROLLER_LABELS", "THETA_ZERO", "THETA_DIRECTION", "controller_color",
           "controller_label", "phase_linestyle", "style_polar_axes"]

CONTROLLER_COLORS = {"stl-mpc": "tab:blue", "alip": "tab:red"}
CONTROLLER_LABELS = {"stl-mpc": "STL-MPC", "alip": "ALIP (baseline)"}
_ALIASES = {"stl_mpc": "stl-mpc", "stlmpc": "stl-mpc", "mpc": "stl-mpc", "alip": "alip"}
PUSH_COLOR = "m"
PUSH_RGBA = (1.0, 0.0, 1.0, 1.0)
THETA_ZERO = "N"        # 0 deg (forward) at the top
THETA_DIRECTION = 1     # counter-clockwise: 90 deg (left) on the left
_LINESTYLES = ("-", "--", ":", "-.")


def _key(name: str) -> str:
    n = str(name).strip().lower()
    return _ALIASES.get(n, n)


def controller_color(name: str) -> str:
    """The colour of a controller/planner name (``stl-mpc`` blue, ``alip`` red; others grey)."""
    return CONTROLLER_COLORS.get(_key(name), "tab:gray")


def controller_label(name: str) -> str:
    return CONTROLLER_LABELS.get(_key(name), str(name))


def phase_linestyle(i: int) -> str:
    return _LINESTYLES[i % len(_LINESTYLES)]


def style_polar_axes(ax, step_deg: int = 30, rlabel_deg: float = 345.0, fontsize: float = 8) -> None:
    """Apply the polar convention to a matplotlib polar ``ax`` (call it after plotting the data):
    0 deg at the top, counter-clockwise, direction ticks every ``step_deg`` labelled ``0°, 30°, ...``,
    at most 4 radial ticks whose labels sit at ``rlabel_deg`` (between two spokes) on a white box."""
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    ax.set_theta_zero_location(THETA_ZERO)
    ax.set_theta_direction(THETA_DIRECTION)
    ticks = np.arange(0, 360, step_deg)
    ax.set_xticks(np.radians(ticks))
    ax.set_xticklabels([f"{t:d}°" for t in ticks], fontsize=fontsize + 1)
    ax.tick_params(axis="x", pad=1)
    rmax = float(ax.get_ylim()[1])
    ax.set_ylim(0, rmax)
    rt = MaxNLocator(nbins=4).tick_values(0, rmax)
    ax.set_yticks([r for r in rt if 0 < r < rmax * 0.999])
    ax.set_rlabel_position(rlabel_deg)
    ax.tick_params(axis="y", labelsize=fontsize)
    for lab in ax.get_yticklabels():
        lab.set_bbox(dict(facecolor="white", edgecolor="none", alpha=0.75, pad=0.5))
