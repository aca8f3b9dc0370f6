"""The closed loop's trace: its columns, the CSV file, and the check against the locomotion spec.

The columns are the signals of ``specs/loco/signals.stl`` (:data:`TRACE_SIGNALS`, read from that file
by :func:`stlc.loco.spec.signal_names`; README_sim.md documents units and meaning), then the
diagnostics :data:`EXTRA_SIGNALS`. :func:`check_trace` hands a trace to the language core's numpy
monitor; :func:`online_watch` is the sample-by-sample watch of ``--monitor online``.
"""

from __future__ import annotations

import csv
import os
from typing import Optional

import numpy as np

from stlc.loco.spec import resolve_spec_path, signal_names

__all__ = ["TRACE_SIGNALS", "EXTRA_SIGNALS", "DEFAULT_SPEC_FILE", "DEFAULT_SPEC_NAME", "write_trace_csv",
           "check_trace", "online_watch", "spec_file_and_name"]

#: Additional signals written to the CSV: diagnostics, and the two that the campaign's judge reads beside
#: signals.stl's -- ``pelvis_tilt`` (rad, the pelvis z axis against the vertical: ``phi_upright`` of
#: specs/loco/upright.stl) and ``swing_z`` (m, the swing foot's ankle pivot above the stance foot's: the
#: ``dz`` of specs/loco/collision.stl's learned leg clearance).
EXTRA_SIGNALS = ("com_z", "contact_left", "contact_right", "target_x", "target_y", "push_fx", "push_fy",
                 "pelvis_tilt", "swing_z")

DEFAULT_SPEC_FILE = os.path.join("specs", "loco", "loco.stl")
DEFAULT_SPEC_NAME = "phi_loco"


def __getattr__(name):
    # ``TRACE_SIGNALS``: the signals of specs/loco/signals.stl, read on first use
    if name == "TRACE_SIGNALS":
        return signal_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def spec_file_and_name() -> tuple:
    """The spec the runs are checked against: ``STLC_SIM_SPEC`` / ``STLC_SIM_SPEC_NAME`` or the defaults."""
    return (os.environ.get("STLC_SIM_SPEC", DEFAULT_SPEC_FILE), os.environ.get("STLC_SIM_SPEC_NAME", DEFAULT_SPEC_NAME))


def write_trace_csv(trace: dict, path: str) -> None:
    """Write a trace as CSV with a ``time`` column first; every value is finite (checked: a NaN would
    make the file unusable for ``stlc check``), so it can be checked against ``specs/loco/loco.stl``."""
    cols = ["time"] + [c for c in trace if c != "time"]
    n = len(trace["time"])
    bad = [c for c in cols if not np.isfinite(np.asarray(trace[c], dtype=float)).all()]
    if bad:
        raise ValueError(f"the trace has non-finite values in {', '.join(bad)}")
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(cols)
        for i in range(n):
            wr.writerow([f"{trace[c][i]:.6g}" for c in cols])


def online_watch(trace_dt: float, w: float):
    """The online early-stop watch of the locomotion spec (``stlc.online.early_stop``): every final
    value of an ``always`` part bounds rho(0) from above, so the first negative one is a sure violation."""
    import stlc
    from stlc.online import early_stop

    spec_file, spec_name = spec_file_and_name()
    spec_file = resolve_spec_path(spec_file)
    return early_stop(stlc.load(spec_file, params={"w": w}), spec_name, dt=trace_dt)


def check_trace(trace: dict, spec_file: Optional[str] = None, spec_name: Optional[str] = None,
                dt: Optional[float] = None, params: Optional[dict] = None) -> dict:
    """Check a trace against the locomotion spec with the language core's numpy monitor.

    Returns ``{"verdict": bool | None, "robustness": float | None, "note": str}``; ``robustness`` is
    rho[0] of ``stlc.load(spec_file, params).robustness(spec_name, signals, dt)`` and ``verdict`` is
    rho >= 0.  ``params`` overrides spec parameters; :func:`simulate` passes ``w = sqrt(g / H)`` so
    that the Riemannian region uses the same LIPM frequency as the recorded ``sigma_x, sigma_y``.
    When the spec file is missing or cannot be checked (a compile or monitor error) the verdict is
    ``None`` and ``note`` says why; the simulation itself never depends on it.
    """
    import stlc

    default_file, default_name = spec_file_and_name()
    spec_file = spec_file or default_file
    spec_name = spec_name or default_name
    if len(trace.get("time", ())) < 2:
        return {"verdict": None, "robustness": None, "note": "trace too short to check"}
    if dt is None:
        dt = float(np.median(np.diff(trace["time"])))
    spec_file = resolve_spec_path(spec_file)
    if not os.path.exists(spec_file):
        return {"verdict": None, "robustness": None, "note": f"spec file {spec_file} not found"}
    signals = {k: np.asarray(trace[k], dtype=float) for k in signal_names()}
    try:
        doc = stlc.load(spec_file, params=params) if params else stlc.load(spec_file)
        rho = np.asarray(doc.robustness(spec_name, signals, dt), dtype=float)
    except Exception as exc:  # report the language core's message, never crash the run
        return {"verdict": None, "robustness": None, "note": f"spec check failed: {type(exc).__name__}: {exc}"}
    r0 = float(np.ravel(rho)[0])
    return {"verdict": bool(r0 >= 0.0), "robustness": r0, "note": f"{os.path.basename(spec_file)}:{spec_name}"}
