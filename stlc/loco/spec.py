"""The locomotion specs of ``specs/loco/``: where they are, their signal list, loading them.

The signal list is *read* from ``specs/loco/signals.stl`` (``stlc.load(...).signals``), never restated:
both simulators record exactly these columns and the STL-MPC computes them at its knots.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Callable

__all__ = ["SPEC_DIR", "SIGNALS_FILE", "signal_names", "default_spec_path", "resolve_spec_path", "spec_params",
           "load_loco_spec", "spec_robustness", "region_speed_warning"]

#: ``specs/loco`` of the repository.
SPEC_DIR = Path(__file__).resolve().parents[2] / "specs" / "loco"
SIGNALS_FILE = SPEC_DIR / "signals.stl"


@functools.lru_cache(maxsize=None)
def signal_names() -> tuple:
    """The signals declared in ``specs/loco/signals.stl``, in their declared order (loaded once)."""
    import stlc

    return tuple(stlc.load(str(SIGNALS_FILE)).signals)


def default_spec_path() -> Path:
    """``specs/loco/loco.stl`` of the repository (override with ``STLC_LOCO_SPEC``)."""
    env = os.environ.get("STLC_LOCO_SPEC")
    if env:
        return Path(env)
    return SPEC_DIR / "loco.stl"


def resolve_spec_path(spec_file: str | os.PathLike) -> str:
    """A relative spec path is tried as given, then against the repository root."""
    spec_file = str(spec_file)
    if not os.path.isabs(spec_file) and not os.path.exists(spec_file):
        cand = os.path.join(str(SPEC_DIR.parents[1]), spec_file)
        if os.path.exists(cand):
            return cand
    return spec_file


def spec_params(gait=None, w: float | None = None) -> dict:
    """The spec parameters that must agree with the plant's model (one source of truth for w):
    ``w`` given, else the gait's (default :class:`stlc.loco.lipm.Gait`)."""
    if w is None:
        from .lipm import Gait

        w = (gait or Gait()).w
    return {"w": float(w)}


def load_loco_spec(gait=None, path: str | os.PathLike | None = None, params: dict | None = None, *,
                   w: float | None = None):
    """Compile the locomotion specs with ``w`` from the gait (or ``w``) and the ``params`` overrides
    (raises :class:`stlc.SpecError` with diagnostics)."""
    import stlc

    merged = spec_params(gait, w)
    merged.update(params or {})
    return stlc.load(resolve_spec_path(path or default_spec_path()), params=merged)


def spec_robustness(doc, spec_name: str, semantics, signal: bool = False) -> Callable:
    """A builder signals -> casadi rho at the first sample (or, with ``signal``, at every sample),
    from the compiled ``.stl`` files. ``semantics``: a :class:`stlc.Semantics` (or its CLI spelling)."""
    from stlc.semantics import as_semantics

    sem = as_semantics(semantics)

    def build(signals: dict):
        rho = doc.robustness(spec_name, signals, 1.0, semantics=sem, backend="casadi")
        return rho if signal else rho[0]

    return build


def region_speed_warning(doc, gait) -> str | None:
    """Why the STL-MPC will not walk at ``gait``'s speed, or None. The nominal gait's apex speed is
    v_apex = |v_des| / cosh(w T / 2) (:func:`stlc.loco.lipm.apex_of_gait`); ``phi_loco`` asks for a
    keyframe in the Riemannian region, whose apex speeds are [v_lo, v_hi] (``doc``'s params, e.g.
    ``specs/loco/params.stl``). With v_apex outside it the spec cannot hold at the commanded speed,
    and a plan that must satisfy it walks at the region's edge instead (Cassie at a speed command of
    0: 0.23 m/s, bench/README.md). The region's sigma_x = v^2 - w^2 p^2 is blind to the direction of
    walking, hence |v_des|."""
    from .lipm import apex_of_gait

    lo, hi = (float(doc.params.get(k, float("nan"))) for k in ("v_lo", "v_hi"))
    v_apex = abs(apex_of_gait(gait)[0])
    if not (v_apex < lo or v_apex > hi):   # also None when the spec has no such params (nan)
        return None
    decl = doc.scope.params.get("v_lo" if v_apex < lo else "v_hi")
    where = f" at {decl.span.file}:{decl.span.line}:{decl.span.column}" if decl is not None and decl.span else ""
    edge, value = ("v_lo", lo) if v_apex < lo else ("v_hi", hi)
    return (f"a speed command of {gait.v_des:g} m/s has a nominal apex speed of {v_apex:.2f} m/s, outside the "
            f"Riemannian region's [{lo:g}, {hi:g}] m/s of the STL-MPC's spec (param {edge}{where}); the plan must "
            f"satisfy the spec, so its apex speed will stay near {edge} = {value:g} m/s instead")
