"""``f wuntil[a, b] g``, the weak until, added as a surface operator (grammar, parser, IR class,
elaborator rewrite, docs: five files): every monitor, backend and the online stream get it through
the core it is rewritten into. Values here come from the definition, evaluated by a loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stlc
from stlc.online import stream_signal
from stlc.printer import format_source


def weak_until_by_loop(f, g, lo, hi):
    """max over k' in [k+lo, k+hi] of min(g(k'), min f[k, k'-1]), or min f over [k, k+hi]: the larger."""
    n, out = len(f), []
    for k in range(n):
        last = n - 1 if hi is None else min(n - 1, k + hi)
        strong = max((min([g[kp], *f[k:kp]]) for kp in range(k + lo, last + 1)), default=-np.inf)
        out.append(max(strong, min(f[k:last + 1], default=np.inf)))
    return np.array(out)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=12),
       st.integers(0, 3), st.one_of(st.none(), st.integers(0, 4)))
def test_weak_until_is_until_or_f_throughout(samples, lo, width):
    x, y = (np.array(v) for v in zip(*samples))
    hi = None if width is None else lo + width
    bounds = f"[{lo}, {'inf' if hi is None else hi}]"
    doc = stlc.loads(f"signal x, y\nspec w = (x > 0) wuntil{bounds} (y > 1)\n")
    got = doc.robustness("w", {"x": x, "y": y}, 1.0, check_horizon=False)
    np.testing.assert_array_equal(got, weak_until_by_loop(list(x), list(y - 1), lo, hi))


def test_weak_until_streams_online_as_offline():
    doc = stlc.loads("signal x, y\nspec w = (x > 0) wuntil[0.1, 0.3] (y > 1)\n")
    rng = np.random.default_rng(5)
    trace = {"x": rng.normal(size=40), "y": rng.normal(size=40)}
    np.testing.assert_array_equal(stream_signal(doc, "w", trace, 0.1), doc.robustness("w", trace, 0.1))


def test_weak_until_prints_back_and_binds_like_until():
    text = "signal x, y\nspec w = x > 0 and (x > 1) wuntil[0, 2] (y > 0)\n"
    assert format_source(text) == text
    doc = stlc.loads(text)
    # 'and' is looser: min(x, weak until)
    x, y = np.array([2.0, 3.0, 0.5]), np.array([-1.0, -1.0, -1.0])
    assert doc.robustness("w", {"x": x, "y": y}, 1.0, check_horizon=False)[0] == pytest.approx(min(2.0, -0.5))
