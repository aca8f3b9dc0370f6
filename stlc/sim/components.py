"""The closed loop's parts, built by name from a :class:`~stlc.sim.config.SimConfig`: the planner
(``cfg.planner``), the whole-body controller (``cfg.wbc``) and when a plan takes effect
(``cfg.planner_latency``)."""

from __future__ import annotations

import importlib
import math

from .planner import ALIPPlanner

__all__ = ["make_planner", "make_wbc", "WBC_CLASSES", "planner_delay"]

#: ``SimConfig.wbc`` -> (module, class) of the whole-body controller; the class is built as
#: ``cls(model, gains=cfg.gains, **options)`` and must offer ``control(data, cmd)``.
WBC_CLASSES = {"qp": ("stlc.sim.wbc", "WholeBodyController"), "passivity": ("stlc.sim.passivity", "PassivityController")}



def make_planner(name: str, speed: float, cfg):
    """Build a planner by name: ``alip`` here; ``stl-mpc`` from ``stlc.loco`` (same interface)."""
    if name == "alip":
        return ALIPPlanner(speed=(speed, 0.0), com_height=cfg.com_height, period=cfg.period, width=cfg.width,
                           rate_hz=cfg.planner_rate)
    if name in ("stl-mpc", "stl_mpc", "stlmpc"):
        from .planner import StlMpcPlanner

        try:
            return StlMpcPlanner(speed=speed, com_height=cfg.com_height, period=cfg.period, width=cfg.width,
                                 rate_hz=cfg.planner_rate)
        except ImportError as exc:
            raise RuntimeError(f"the STL-MPC planner is not available ({exc}); use --planner alip") from exc
    raise ValueError(f"unknown planner {name!r}: choose alip or stl-mpc")


def make_wbc(name: str, model, gains=None, **options):
    """The whole-body controller ``name`` (:data:`WBC_CLASSES`), imported on demand: a missing
    module is an E706 diagnostic (:class:`stlc.loco.options.OptionError`), an unknown name E701."""
    from stlc.loco.options import option_error

    if name not in WBC_CLASSES:
        raise option_error("E701", f"unknown whole-body controller {name!r}: use {' or '.join(WBC_CLASSES)}")
    module_name, class_name = WBC_CLASSES[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        raise option_error("E706", f"the {name!r} whole-body controller is not available: {module_name} is missing",
                           "use wbc='qp' (stlc.sim.wbc.WholeBodyController)") from None
    return getattr(module, class_name)(model, gains=gains, **options)


def planner_delay(latency, measured: float) -> float:
    """Seconds from a planner call to its plan taking effect (``SimConfig.planner_latency``)."""
    if latency == "measured":
        return float(measured)
    if isinstance(latency, str):
        raise ValueError(f"planner_latency must be 'measured' or a number of seconds, got {latency!r}")
    if not (math.isfinite(latency) and latency >= 0):
        raise ValueError(f"planner_latency must be >= 0 s, got {latency!r}")
    return float(latency)
