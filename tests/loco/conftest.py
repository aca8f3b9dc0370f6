import pytest

from stlc.loco.lipm import Gait
from stlc.loco.reduced_sim import load_loco_spec


@pytest.fixture(scope="module")
def gait():
    return Gait()


@pytest.fixture(scope="module")
def doc(gait):
    return load_loco_spec(gait)
