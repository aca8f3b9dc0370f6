"""One record per simulation, on disk as it finishes: what makes a campaign resumable.

``OUT/records/<model>__<series>__d<direction>__p<phase>__f<force>__<hash>.json`` holds one pushed
walk's verdict (success, reason, the spec robustness values, wall time). The key is the file name:
model, series, cell, force (1e-3 N) and the series hash (:func:`stlc.campaign.settings.series_hash`: the
settings, the verdict spec's text and the trial code's source, :func:`~stlc.campaign.settings.code_digest`),
so a rerun finds what is done and simulates only what is missing, an interrupted run loses at most
the simulations in flight, and records made under other settings or by other code are never reused. A record is
written to a temporary name and renamed (atomic on POSIX): a killed run leaves no half record.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["RecordStore", "record_key"]


def record_key(model: str, series: str, direction: float, phase: float, force: float, digest: str) -> str:
    return f"{model}__{series}__d{float(direction):g}__p{float(phase):g}__f{float(force):.3f}__{digest}"


class RecordStore:
    """The records of one campaign directory (``root/records``)."""

    def __init__(self, root):
        self.dir = Path(root) / "records"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._index = {p.stem for p in self.dir.glob("*.json")}

    def __contains__(self, key: str) -> bool:
        return key in self._index

    def __len__(self) -> int:
        return len(self._index)

    def get(self, key: str):
        """The record under ``key``, or None (also for an unreadable one: it is simulated again)."""
        if key not in self._index:
            return None
        try:
            with open(self.dir / f"{key}.json") as fh:
                return json.load(fh)
        except (OSError, ValueError):
            self._index.discard(key)
            return None

    def put(self, key: str, record: dict) -> None:
        tmp = self.dir / f".{key}.{os.getpid()}.tmp"
        with open(tmp, "w") as fh:
            json.dump(record, fh, indent=1, sort_keys=True, default=_jsonable)
        os.replace(tmp, self.dir / f"{key}.json")
        self._index.add(key)


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)
