"""The geometric check (leg IK with the closed chains + mj_geomDistance) and the MLP against it on a
small held-out set regenerated from a seed (a few seconds). Skipped without the Cassie model."""
import math

import numpy as np
import pytest

from stlc.collision.model import clearance_numpy, load_weights
from stlc.collision.train import ellipse_clear


@pytest.fixture(scope="module")
def ik():
    from stlc.sim.scene import ModelUnavailable

    from stlc.collision.geometry import LegIK

    try:
        return LegIK()
    except ModelUnavailable as exc:
        pytest.skip(f"Cassie model unavailable: set MENAGERIE_ROOT to a MuJoCo Menagerie root ({exc})")


def test_ik_closes_the_chains_and_places_the_feet(ik):
    x = (0.15, -0.25, 0.08, 0.05, -0.12, 0.98)
    q, res = ik.solve(x)
    assert q is not None and res < 1e-9
    assert ik.chain_residual() < 1e-9
    # springs at rest, pelvis upright at the query
    np.testing.assert_allclose(q[0:7], [0.05, -0.12, 0.98, 1, 0, 0, 0], atol=1e-12)
    for s in ("left", "right"):
        for j in ("shin", "heel-spring"):
            assert q[ik.m.jnt_qposadr[ik.m.joint(f"{s}-{j}").id]] == 0.0


def test_labels_make_sense(ik):
    wide, _ = ik.label((0.0, -0.27, 0.0, 0.0, -0.135, 1.0))
    same, _ = ik.label((0.0, 0.0, 0.0, 0.0, -0.1, 1.0))
    assert wide > 0.1                      # nominal stance: legs far apart
    assert same < 0                        # both feet on one spot: capsules overlap
    assert math.isnan(ik.label((0.0, -0.27, 0.0, 0.0, -0.135, 1.5))[0])  # out of reach


def test_collision_geoms_are_the_left_right_classes(ik):
    assert len(ik.left_geoms) == len(ik.right_geoms) == 7
    assert len(ik.pairs) == 49


def test_mlp_is_safe_on_a_fresh_held_out_set(ik):
    from stlc.collision.dataset import sample_queries

    x = sample_queries(160, seed=12345, near=0.8)   # a seed the training data never used
    d = np.array([ik.label(xi)[0] for xi in x])
    keep = np.isfinite(d)
    x, d = x[keep], d[keep]
    assert len(x) > 60
    p = clearance_numpy(x, load_weights())
    contact = d <= 0
    assert contact.sum() >= 5
    assert not np.any((p >= 0.02) & contact), "false-safe at the spec's clearance_min"
    assert np.sum((p >= 0.0) & contact) <= 1
    # and it is not vacuous: most clearly free queries are allowed
    free = d > 0.08
    assert free.sum() > 10 and np.mean(p[free] >= 0.02) > 0.7
    # the ellipse, for the record, ignores height and pelvis: it is a function of (dx, dy) only
    assert ellipse_clear(np.array([0.0, -0.12, 0, 0, 0, 1])) == pytest.approx(0.0)
