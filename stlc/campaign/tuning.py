"""Fixed-force trials on tuning cells: how a change to a controller is tried before a campaign.

    python -m stlc.campaign.tuning --series stl-mpc --phases 0.1,0.6 --forces 75,100,150 \\
        --directions 0,60,90,120,180,240,270,300 --set w_ref=6 --out T.json
    python -m stlc.campaign.tuning --model reduced --forces 150,250,350 --out R.json

The protocol (``specs/loco/campaign.toml``, ``[tuning]``) allows tuning only on cells that the
campaign does not score, so a phase of the campaign's ``phases`` is refused. Each trial is the
campaign's own (:func:`stlc.campaign.trials.run_trial`, on Cassie or the reduced model: the frozen
settings, the verdict spec, on Cassie one warm-up per series); ``--set NAME=VALUE`` overrides an
:class:`stlc.loco.mpc_config.MpcConfig` field of the STL-MPC for this run only, as the series' ``mpc``
table (:func:`stlc.campaign.trials.mpc_options`; the settings file is not touched). A push limit is
not searched: the same forces in every cell make two variants comparable trial by trial (success count, first
failure, how often the MPC's spec was infeasible), at a fraction of a campaign's cost.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

__all__ = ["run_tuning", "main"]


def _floats(text: str) -> list:
    return [float(v) for v in text.split(",") if v.strip()]


def _overrides(pairs) -> dict:
    from stlc.loco.mpc_config import MpcConfig

    fields = {f.name for f in dataclasses.fields(MpcConfig)}
    out = {}
    for pair in pairs or ():
        name, _, value = pair.partition("=")
        if name not in fields or not value:
            raise SystemExit(f"stlc.campaign.tuning: --set {pair!r}: expected NAME=VALUE with NAME a MpcConfig field")
        kind = type(getattr(MpcConfig, name))
        if kind is bool and value.lower() not in ("true", "false"):
            raise SystemExit(f"stlc.campaign.tuning: --set {pair!r}: true or false")
        out[name] = value.lower() == "true" if kind is bool else kind(value)
    return out


def run_tuning(series: str, phases, forces, directions, overrides: dict | None = None, echo=print,
               model: str = "cassie") -> list:
    """One row per (phase, direction, force): the campaign trial's verdict, its reason and the
    planner's counts. Raises ValueError on a campaign phase."""
    from .settings import load_settings, model_settings, series_hash
    from .trials import run_trial

    data = load_settings()
    scored = set(float(p) for p in data["campaign"]["phases"])
    bad = [p for p in phases if float(p) in scored]
    if bad:
        raise ValueError(f"phase(s) {bad} are campaign cells ({sorted(scored)}): tune on others (campaign.toml [tuning])")
    view = model_settings(data, model)
    if overrides:
        view["series"][series]["mpc"] = {**view["series"][series].get("mpc", {}), **overrides}
    digest = series_hash(view, series)   # one planner per digest and worker: the variant's own
    rows = []
    for phase in phases:
        for d in directions:
            for f in forces:
                rec = run_trial(view, digest, series, float(d), float(phase), float(f))
                row = {"model": model, "series": series, "phase": phase, "direction_deg": d, "force_N": f,
                       "success": rec["success"], "reason": rec["reason"], "wall_s": round(rec["wall_s"], 1),
                       **{k: v for k, v in rec.items() if k.startswith("planner_")}}
                rows.append(row)
                echo(f"phase {phase:<5g} {d:>5g} deg {f:>6g} N  {'ok  ' if row['success'] else 'FAIL'}  {row['reason'][:60]}"
                     f"  relaxed {row.get('planner_relaxed', 0)}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m stlc.campaign.tuning", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=("cassie", "reduced"), default="cassie")
    ap.add_argument("--series", default="stl-mpc")
    ap.add_argument("--phases", default="0.1,0.6")
    ap.add_argument("--forces", default="75,100,150")
    ap.add_argument("--directions", default="0,60,90,120,180,240,270,300")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE", help="an MpcConfig field for this run")
    ap.add_argument("--out", help="write the rows as JSON")
    a = ap.parse_args(argv)
    try:
        rows = run_tuning(a.series, _floats(a.phases), _floats(a.forces), _floats(a.directions), _overrides(a.set),
                          model=a.model)
    except ValueError as exc:
        print(f"stlc.campaign.tuning: {exc}", file=sys.stderr)
        return 2
    print(f"{sum(r['success'] for r in rows)} of {len(rows)} recovered")
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
