"""Push-recovery campaign (brief section 6): directions x stance phases, bisection on the push force.

For each controller, direction and phase of a left-leg stance, the largest force F (fixed duration,
default 0.1 s) such that the walk recovers is found by :func:`stlc.loco.limits.push_limit` (bisection
on [0, f_max]) with the criterion of :func:`stlc.loco.limits.judge_recovery` and the protocol's spec
``specs/loco/recovery.stl`` (no fall, no leg contact -- the plant's feet and the learned leg
clearance --, staying upright, footholds on the treadmill, a keyframe back in the Riemannian region
within two steps, and walking on); the Cassie protocol (:mod:`stlc.sim.limits`) uses the same search and criterion.

The stance phase is measured in units of the nominal step duration from the touchdown that starts
the third stance (a left stance), for both controllers, even though the STL-MPC may shorten or
lengthen that step. Both controllers run with the same :class:`stlc.loco.lipm.Gait`.

The campaign itself (``stlc sweep``, an alias of ``stlc campaign --model reduced``) runs on the
distributed engine of :mod:`stlc.campaign` (bisection then a confirmation scan, resumable records);
this module keeps the one-cell search (:func:`max_recoverable_force`, :func:`trial`), the per-process
controller cache and the ``sweep.csv`` row format (:class:`SweepRow`, :func:`rows_from_campaign`).
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass
from typing import Iterable

from .mpc_config import MpcConfig

__all__ = ["SweepConfig", "SweepRow", "max_recoverable_force", "rows_from_campaign", "write_csv", "read_csv",
           "plot_spider", "spider_figure", "summarise"]

CONTROLLERS = ("stl-mpc", "alip")
RECOVERY_SPEC_FILE = "recovery.stl"     # in specs/loco/: the verdict's spec (= campaign.toml's protocol.spec)


@dataclass(frozen=True)
class SweepConfig:
    directions: tuple = tuple(range(0, 360, 30))   # degrees, 0 = forward, 90 = left
    phases: tuple = (0.0, 0.25, 0.5, 0.75)         # of a left-leg stance [P]
    duration: float = 0.1                         # push duration [s]
    f_max: float = 600.0                          # upper end of the bisection [N]
    iterations: int = 7                           # bisection steps: resolution f_max / 2^iterations
    controllers: tuple = CONTROLLERS
    workers: int = 2
    allow_cross: bool = True                      # STL-MPC may cross its legs
    collision: str = MpcConfig.collision          # STL-MPC leg self-collision constraint (its default)

    @classmethod
    def quick(cls, **kw) -> "SweepConfig":
        """A reduced campaign: 4 directions, one phase, 5 bisection steps."""
        base = dict(directions=(0, 90, 180, 270), phases=(0.25,), iterations=5)
        base.update(kw)
        return cls(**base)


@dataclass
class SweepRow:
    controller: str
    direction_deg: float
    phase: float
    max_force: float
    max_impulse: float
    capped: bool
    simulations: int
    reason_above: str      # why the smallest failing force failed


# ---------------------------------------------------------------------------------------------
# per-process controller cache

_CACHE: dict = {}


def make_controller(name: str, gait=None, allow_cross: bool = True, collision: str = MpcConfig.collision):
    """Build (once per process) the named controller with the shared gait."""
    from .alip import AlipFootPlacement
    from .lipm import Gait

    gait = gait or Gait()
    key = (name, gait, allow_cross) if name == "alip" else (name, gait, allow_cross, collision)
    if key not in _CACHE:
        if name == "alip":
            _CACHE[key] = AlipFootPlacement(gait)
        elif name == "stl-mpc":
            from .mpc import StlMpc

            _CACHE[key] = StlMpc(gait, MpcConfig(allow_cross=allow_cross, collision=collision))
        else:
            raise ValueError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLERS)}")
    return _CACHE[key]


def _spec(gait):
    """The protocol's verdict spec (``specs/loco/recovery.stl``, as ``stlc campaign``'s settings name it:
    phi_loco, staying upright, no leg contact by the learned clearance) with the gait's w."""
    key = ("spec", gait)
    if key not in _CACHE:
        from .spec import SPEC_DIR, load_loco_spec

        _CACHE[key] = load_loco_spec(gait, SPEC_DIR / RECOVERY_SPEC_FILE)
    return _CACHE[key]


def trial(controller_name: str, force: float, direction: float, phase: float, duration: float = 0.1,
          gait=None, allow_cross: bool = True, collision: str = MpcConfig.collision):
    """One pushed walk; returns the :class:`Recovery` verdict."""
    from .lipm import Gait
    from .reduced_sim import Push, evaluate_recovery, simulate

    gait = gait or Gait()
    ctrl = make_controller(controller_name, gait, allow_cross, collision)
    res = simulate(ctrl, gait, Push(force, direction, phase, duration))
    return evaluate_recovery(res, _spec(gait))


def max_recoverable_force(controller_name: str, direction: float, phase: float, cfg: SweepConfig,
                          gait=None) -> SweepRow:
    """:func:`stlc.loco.limits.push_limit` on the reduced model (see the module docstring)."""
    from .limits import push_limit

    lim = push_limit(lambda f: trial(controller_name, f, direction, phase, cfg.duration, gait, cfg.allow_cross,
                                     cfg.collision),
                     cfg.f_max, cfg.iterations)
    return SweepRow(controller_name, direction, phase, lim.max_force, lim.max_force * cfg.duration, lim.capped,
                    lim.simulations, lim.reason_above)


def rows_from_campaign(rows: Iterable[dict]) -> list:
    """The campaign's rows (:func:`stlc.campaign.engine.limit_row`) as :class:`SweepRow` (``sweep.csv``):
    ``max_force`` is the confirmed limit, ``reason_above`` why the first failure failed."""
    return [SweepRow(r["controller"], float(r["direction_deg"]), float(r["phase"]), float(r["confirmed_N"]),
                     float(r["confirmed_Ns"]), bool(r["capped"]), int(r["simulations"]), r["reason_first_failure"])
            for r in rows]


FIELDS = ["controller", "direction_deg", "phase", "max_force", "max_impulse", "capped", "simulations", "reason_above"]


def write_csv(rows: Iterable[SweepRow], path) -> None:
    with open(path, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=FIELDS)
        wr.writeheader()
        for r in rows:
            wr.writerow(asdict(r))


def read_csv(path) -> list:
    out = []
    with open(path) as fh:
        for d in csv.DictReader(fh):
            out.append(SweepRow(d["controller"], float(d["direction_deg"]), float(d["phase"]), float(d["max_force"]),
                                float(d["max_impulse"]), d["capped"] == "True", int(d["simulations"]), d["reason_above"]))
    return out


def plot_spider(rows: list, path, title: str = "") -> None:
    """Polar plot of the max recoverable force per direction, one panel per phase, both controllers,
    in the convention of :mod:`stlc.loco.style` (STL-MPC blue, ALIP red, 0 deg = forward at the top,
    counter-clockwise: 90 deg = left on the left, as seen from above), saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = spider_figure(rows, title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def spider_figure(rows: list, title: str = ""):
    """The figure of :func:`plot_spider` (for tests and notebooks); the caller closes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .style import controller_color, controller_label, style_polar_axes

    phases = sorted({r.phase for r in rows})
    ctrls = [c for c in CONTROLLERS if any(r.controller == c for r in rows)]
    fig, axes = plt.subplots(1, len(phases), subplot_kw={"projection": "polar"},
                             figsize=(max(4.2 * len(phases), 5.5), 5.0), squeeze=False)
    durations = sorted({round(r.max_impulse / r.max_force, 4) for r in rows if r.max_force > 0})
    for ax, ph in zip(axes[0], phases):
        for c in ctrls:
            rs = sorted((r for r in rows if r.controller == c and r.phase == ph), key=lambda r: r.direction_deg)
            if not rs:
                continue
            th = np.radians([r.direction_deg for r in rs] + [rs[0].direction_deg])
            f = [r.max_force for r in rs] + [rs[0].max_force]
            ax.plot(th, f, "-o", color=controller_color(c), label=controller_label(c), ms=3)
            ax.fill(th, f, color=controller_color(c), alpha=0.15)
        style_polar_axes(ax)
        ax.set_title(f"phase s = {ph:g}", fontsize=10, pad=14)
    axes[0][0].legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
    dur = f" ({durations[0]:g} s)" if len(durations) == 1 else ""
    fig.suptitle(title or f"max recoverable push force [N]{dur}, during a left stance\n"
                 "0° = forward (top), counter-clockwise: 90° = left (inward: needs a crossed or a late wide step)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def summarise(rows: list) -> str:
    """A text table: per direction and phase, the max force of each controller and the ratio."""
    by = {(r.controller, r.direction_deg, r.phase): r for r in rows}
    dirs = sorted({r.direction_deg for r in rows})
    phases = sorted({r.phase for r in rows})
    lines = [f"{'dir':>5} {'phase':>5} {'STL-MPC [N]':>12} {'ALIP [N]':>10} {'ratio':>6}"]
    for d in dirs:
        for p in phases:
            a = by.get(("stl-mpc", d, p))
            b = by.get(("alip", d, p))
            fa = f"{a.max_force:.0f}{'+' if a.capped else ''}" if a else "-"
            fb = f"{b.max_force:.0f}{'+' if b.capped else ''}" if b else "-"
            ratio = f"{a.max_force / b.max_force:.2f}" if a and b and b.max_force > 0 else "-"
            lines.append(f"{d:5.0f} {p:5.2f} {fa:>12} {fb:>10} {ratio:>6}")
    return "\n".join(lines)
