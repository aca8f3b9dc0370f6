"""docs/language.md's semantics section is rendered from the code (:mod:`stlc.semantics_table`): the
operator rows from :mod:`stlc.semantics`' docstrings, the backend rows from what each backend declares.
``STLC_UPDATE_GOLDEN=1`` rewrites the block in docs/language.md (check the diff by eye)."""

from __future__ import annotations

import os
import re

import pytest

from stlc import ir, semantics_table
from stlc.backend import IN_TREE, REGISTRY
from stlc.diagnostics import BackendError
from stlc.semantics import LogSumExp, Semantics, Standard

IN_TREE_BACKENDS = ["numpy", *IN_TREE]


def rendered() -> str:
    try:
        return semantics_table.render(IN_TREE_BACKENDS)
    except BackendError as exc:   # an in-tree backend is not installed here: its row cannot be read
        pytest.skip(str(exc))


def test_docs_hold_exactly_the_rendered_block():
    block = rendered()
    text = semantics_table.DOC.read_text(encoding="utf-8")
    if os.environ.get("STLC_UPDATE_GOLDEN") == "1":
        semantics_table.DOC.write_text(semantics_table.splice(text, block), encoding="utf-8")
        return
    assert semantics_table.current(text) == block, \
        "docs/language.md's semantics table is stale: run `python -m stlc.semantics_table --write`"


def first_column(table: str) -> list[str]:
    return [line.split(" | ")[0].lstrip("| ") for line in table.splitlines()[2:]]


def test_every_operator_of_the_language_has_a_row():
    labels = " ".join(first_column(semantics_table.render_operators()))
    temporal = {c.keyword for c in _subclasses(ir.Temporal) if "keyword" in c.__dict__}
    assert {"always", "eventually", "historically", "once", "until", "since", "wuntil"} <= temporal
    for word in temporal | {"not", "and", "or", "implies", "iff", "true", "false"}:
        assert re.search(rf"`[^`]*\b{word}\b[^`]*`", labels), f"no row of the semantics table defines '{word}'"
    for op in (">=", ">", "<=", "<"):
        assert f"`a {op} b`" in labels


def _subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _subclasses(sub)


def test_each_semantics_has_a_column_and_names_its_aggregations():
    assert semantics_table.semantics_classes() == [Standard, LogSumExp]
    for cls in semantics_table.semantics_classes():
        for operator in semantics_table.rows(Semantics):
            text = semantics_table.definition(cls, operator)
            assert text and not re.search(r"\b(conj|disj)\b", text), (cls.__name__, operator, text)
    # the base's rows in each semantics' own words
    assert semantics_table.definition(Standard, "``f implies g``") == "``max(-rho(f, k), rho(g, k))``"
    assert semantics_table.definition(LogSumExp, "``f and g``, ``f or g``") == \
        "``min_K(rho(f, k), rho(g, k))``, ``max_K(rho(f, k), rho(g, k))``"


def test_the_backend_rows_are_the_declared_capabilities():
    table = semantics_table.render_backends(["numpy"], [Standard, LogSumExp])
    assert table.splitlines()[2] == ("| `numpy` | reference monitor: robustness at every sample, O(n) windows | yes | "
                                     "yes | `signal` | - |")
    declared = {name: REGISTRY.declared(name) for name in REGISTRY.names()}
    for line in semantics_table.render_backends(list(declared)).splitlines()[2:]:
        cells = line.strip("| ").split(" | ")
        b = declared[cells[0].strip("`")]
        assert cells[2:4] == ["yes" if s in b.semantics else "no" for s in ("standard", "logsumexp")]
