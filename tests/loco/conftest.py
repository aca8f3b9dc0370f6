import pytest

from stlc.loco.lipm import Gait
from stlc.loco.reduced_sim import load_loco_spec
from stlc.loco.spec import SPEC_DIR


@pytest.fixture(scope="module")
def gait():
    return Gait()


@pytest.fixture(scope="module")
def doc(gait):
    return load_loco_spec(gait)


@pytest.fixture(scope="module")
def verdict_doc(gait):
    """The push-recovery verdict's spec (the campaign's protocol.spec): phi_loco, staying upright and
    no leg contact by the learned leg clearance."""
    return load_loco_spec(gait, SPEC_DIR / "recovery.stl")
