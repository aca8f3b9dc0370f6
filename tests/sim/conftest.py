import pytest


@pytest.fixture(scope="module")
def model():
    """The Cassie scene; skipped with the reason when the menagerie model cannot be loaded.

    mujoco and quadprog are in requirements.txt: a missing one is an install bug, not a skip.
    """
    from stlc.sim.scene import ModelUnavailable, build_model

    try:
        return build_model()
    except ModelUnavailable as exc:
        pytest.skip(f"Cassie model unavailable: set MENAGERIE_ROOT to a MuJoCo Menagerie root ({exc})")
