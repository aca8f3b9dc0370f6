"""The campaign's frozen settings (``specs/loco/campaign.toml``): reading, checking, hashing.

One file holds everything a push trial depends on besides the code: the protocol (push duration,
bisection range and steps, the confirmation fractions, the recovery rule, the spec file), one gait
and one step box for both controllers, the push estimate that "STL-MPC" and "ALIP + estimate" share,
the series, and each model's own constants. :func:`model_settings` cuts out what one model's trials
read (a plain, JSON-able dict: it travels to the workers) and :func:`settings_hash` is the SHA-256 of
that dict in canonical JSON (sorted keys, no whitespace), first 12 hex digits. A record carries
:func:`series_hash`, the hash of the view cut down to its own series, so that runs which select
different series share their records. Comments, the other model's values and the other series do not
change it; any value that series' trials read does.

A bad file is a diagnostic (E701, or E706 when it is missing), never a traceback.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from stlc.loco.options import option_error
from stlc.loco.spec import SPEC_DIR

__all__ = ["DEFAULT_SETTINGS", "MODELS", "load_settings", "make_gait", "model_settings", "series_hash", "settings_hash"]

DEFAULT_SETTINGS = SPEC_DIR / "campaign.toml"
MODELS = ("reduced", "cassie")
CONTROLLERS = ("stl-mpc", "alip")
_GAIT_KEYS = ("T", "v_des", "step_max_x", "width_max", "width_min", "cross_max")
_NUMBERS = {  # table -> key -> (lo, hi), both inclusive
    "protocol": {"push_duration": (1e-3, 5.0), "f_max": (1e-3, 1e4), "iterations": (1, 30),
                 "recovery_steps": (1, 20), "walk_on_keyframes": (1, 20)},
    "gait": {"T": (0.1, 2.0), "v_des": (-3.0, 3.0), "step_max_x": (0.05, 2.0), "width_max": (0.05, 2.0),
             "width_min": (0.0, 1.0), "cross_max": (0.0, 1.0)},
}


def _toml(path: Path) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise option_error("E706", "reading the campaign settings needs tomllib (Python >= 3.11) or tomli",
                               "pip install tomli") from None
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise option_error("E706", f"--settings: no such file {str(path)!r}") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise option_error("E701", f"--settings {str(path)!r} is not a readable TOML file: {exc}") from None


def _bad(path, where: str, why: str):
    return option_error("E701", f"--settings {str(path)!r}: {where} {why}")


def load_settings(path=None) -> dict:
    """Read and check the settings file (default :data:`DEFAULT_SETTINGS`)."""
    path = Path(path) if path is not None else DEFAULT_SETTINGS
    data = _toml(path)
    for table in ("protocol", "campaign", "gait", "estimate", "series", "model"):
        if not isinstance(data.get(table), dict):
            raise _bad(path, f"[{table}]", "is missing")
    for table, keys in _NUMBERS.items():
        for key, (lo, hi) in keys.items():
            v = data[table].get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise _bad(path, f"{table}.{key}", f"must be a number in [{lo:g}, {hi:g}], got {v!r}")
    fr = data["protocol"].get("confirm_below")
    if not isinstance(fr, list) or not fr or not all(isinstance(x, (int, float)) and 0 < x < 1 for x in fr):
        raise _bad(path, "protocol.confirm_below", f"must be a list of fractions in (0, 1), got {fr!r}")
    if not isinstance(data["protocol"].get("spec"), str):
        raise _bad(path, "protocol.spec", "must be a spec file path")
    for name, s in data["series"].items():
        if not isinstance(s, dict) or s.get("controller") not in CONTROLLERS:
            raise _bad(path, f"[series.{name}]", f"needs controller = one of {', '.join(CONTROLLERS)}")
    for m in MODELS:
        if not isinstance(data["model"].get(m), dict) or not isinstance(data["estimate"].get(m), dict):
            raise _bad(path, f"[model.{m}] / [estimate.{m}]", "is missing")
    data["_path"] = str(path)
    return data


def model_settings(data: dict, model: str) -> dict:
    """What one model's trials read (see the module docstring), as a plain dict."""
    return {
        "model": model,
        "protocol": dict(data["protocol"]),
        "gait": {k: data["gait"][k] for k in _GAIT_KEYS},
        "estimate": dict(data["estimate"][model]),
        "series": {k: dict(v) for k, v in data["series"].items()},
        "model_settings": json.loads(json.dumps(data["model"][model])),
    }


def settings_hash(view: dict) -> str:
    """First 12 hex digits of the SHA-256 of ``view`` in canonical JSON."""
    text = json.dumps(view, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def series_hash(view: dict, series: str) -> str:
    """:func:`settings_hash` of ``view`` with only ``series`` in its series table, and the text of the
    verdict spec and every file it imports: editing ``recovery.stl`` or ``params.stl`` invalidates the
    records judged by the old text, as editing the settings does."""
    return settings_hash({**view, "series": {series: view["series"][series]},
                          "spec_sources": spec_sources_digest(view["protocol"]["spec"]), "code": code_digest()})


#: The packages whose code decides a trial's outcome (the planners, the plants, the learned model, the
#: judge, the monitor that evaluates the verdict spec): a change in any of them invalidates the records.
_TRIAL_CODE = ("loco", "sim", "collision", "campaign", "online")


def code_digest() -> str:
    """SHA-256 (12 hex digits) of the source of the stlc code a trial runs (:data:`_TRIAL_CODE`, the
    language core's top-level modules, the shipped weights), keyed by relative path: a record made by
    other code is not reused. Docstring edits count too -- conservative: the hash cannot tell them from
    a change of behaviour."""
    import os

    import stlc

    root = os.path.dirname(os.path.abspath(stlc.__file__))
    files = sorted(f for f in os.listdir(root) if f.endswith((".py", ".lark")))
    for pkg in _TRIAL_CODE + ("data",):
        for base, _, names in os.walk(os.path.join(root, pkg)):
            files += sorted(os.path.relpath(os.path.join(base, n), root) for n in names
                            if n.endswith((".py", ".npz", ".json", ".stl", ".lark")))
    h = hashlib.sha256()
    for rel in files:
        h.update(rel.encode() + b"\0")
        with open(os.path.join(root, rel), "rb") as fh:
            h.update(hashlib.sha256(fh.read()).digest())
    return h.hexdigest()[:12]


def spec_sources_digest(spec_file: str) -> str:
    """SHA-256 (12 hex digits) of the sources of ``spec_file`` and its imports, keyed by file name
    (not by absolute path, so that two checkouts of the same files give the same records)."""
    import os

    import stlc
    from stlc.loco.spec import resolve_spec_path

    doc = stlc.load(resolve_spec_path(spec_file))
    text = json.dumps({os.path.basename(k): v for k, v in sorted(doc.sources.items())}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def make_gait(view: dict):
    """The one :class:`stlc.loco.lipm.Gait` of both controllers of a model."""
    from stlc.loco.lipm import Gait

    ms = view["model_settings"]
    return Gait(H=float(ms["H"]), width=float(ms["width"]), **{k: float(v) for k, v in view["gait"].items()})
