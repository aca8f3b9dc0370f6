"""The push-recovery campaign (issue 15): one protocol for every controller and model, on Dask.

- :mod:`.settings`: the frozen settings (``specs/loco/campaign.toml``) and their hash;
- :mod:`.protocol`: the search, bisection then a confirmation scan (a generator of forces);
- :mod:`.trials`: one pushed walk on the reduced model (:mod:`.cassie`: on Cassie) -> a record;
- :mod:`.store`: one record per simulation on disk (resumable);
- :mod:`.engine`: all cells' searches in flight on a Dask cluster (why Dask: its docstring);
- :mod:`.report`: the CSV, the summary table, the spider plot; :mod:`.region`: a Riemannian region
  fitted to a model's unpushed walking; :mod:`.cli`: ``stlc campaign``.

Importing the package is cheap: Dask, casadi and MuJoCo load when a campaign runs.
"""

from .protocol import LimitResult, limit_search, run_search

__all__ = ["LimitResult", "limit_search", "run_search"]
