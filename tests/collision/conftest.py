"""Shared fixtures of the collision tests."""
import numpy as np
import pytest

from stlc.collision.model import init_weights


@pytest.fixture(params=["shipped", "random"])
def weights(request):
    """The shipped network (None) and a small random one with a non-trivial normalisation and biases."""
    if request.param == "shipped":
        return None
    w = init_weights((16, 8), seed=7, mean=np.full(6, 0.1), scale=np.full(6, 0.3))
    w["b1"] = np.random.default_rng(1).normal(size=16)
    return w
