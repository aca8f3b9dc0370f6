"""A Riemannian region fitted to a model's own unpushed walking (``phi_riem``'s v_lo, v_hi, d_lo, d_hi).

``specs/loco/params.stl``'s region was fitted to the reduced gait: Cassie's ALIP keyframes lie just
outside it, so under the spec's criterion ALIP on Cassie failed even a 1 N push. The fit, from the
settled keyframes of unpushed walks of *both* controllers (pooled, so neither is favoured):

* each keyframe's apex speed v = sqrt(max(sigma_x, 0)) and apex lateral offset
  d = sqrt(max(-sigma_y, 0)) / w (the orbital energies of ``specs/loco/riem.stl``);
* centre c = the median over the pooled keyframes, for v and for d;
* the region keeps params.stl's extent about the reduced gait's nominal apex (its apex speed and
  offset, :func:`stlc.loco.lipm.apex_of_gait`: v_lo = 0.2 is 0.31 m/s below 0.51, v_hi 0.29 above;
  d_lo = 0.05 is 0.077 m below 0.127, d_hi 0.073 above), moved to c;
* widened where needed so that every unpushed keyframe lies inside by ``margin_v`` (0.05 m/s) and
  ``margin_d`` (0.01 m), and kept v_lo >= 0.05 m/s, d_lo >= 0.01 m.

The result goes into ``[model.cassie] region`` of the campaign settings (spec params), by hand,
before the campaign: ``stlc campaign --model cassie --unpushed`` prints it.
"""

from __future__ import annotations

import math

__all__ = ["REGION_KEYS", "fit_region"]

REGION_KEYS = ("v_lo", "v_hi", "d_lo", "d_hi")


def fit_region(runs, w: float, margin_v: float = 0.05, margin_d: float = 0.01) -> dict:
    """The fitted region (module docstring) from ``runs``: dicts with the keyframes' ``sigma_x`` and
    ``sigma_y`` lists (:func:`stlc.campaign.trials.unpushed_run`)."""
    import numpy as np

    from stlc.loco.lipm import Gait, apex_of_gait
    from stlc.loco.spec import load_loco_spec

    sx = np.concatenate([np.asarray(r["sigma_x"], float) for r in runs]) if runs else np.zeros(0)
    sy = np.concatenate([np.asarray(r["sigma_y"], float) for r in runs]) if runs else np.zeros(0)
    if len(sx) == 0:
        return {}
    v = np.sqrt(np.maximum(sx, 0.0))
    d = np.sqrt(np.maximum(-sy, 0.0)) / w
    ref = load_loco_spec().params
    v0, d0 = apex_of_gait(Gait())
    cv, cd = float(np.median(v)), float(np.median(d))
    out = {
        "v_lo": max(min(cv - (v0 - ref["v_lo"]), float(v.min()) - margin_v), 0.05),
        "v_hi": max(cv + (ref["v_hi"] - v0), float(v.max()) + margin_v),
        "d_lo": max(min(cd - (d0 - ref["d_lo"]), float(d.min()) - margin_d), 0.01),
        "d_hi": max(cd + (ref["d_hi"] - d0), float(d.max()) + margin_d),
    }
    return {k: round(x, 4) for k, x in out.items() if math.isfinite(x)}
