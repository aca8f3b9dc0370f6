"""`stlc sim --monitor online`: the locomotion run watches its spec while it runs and stops early."""
from pathlib import Path

import pytest

from stlc.sim.run import SimConfig, simulate

pytestmark = pytest.mark.menagerie
ROOT = Path(__file__).resolve().parents[2]


def test_online_watch_stops_the_run_at_the_first_sure_violation(model, tmp_path, monkeypatch):
    # Walking forward at 0.3 m/s from x ~ 0, the stance foot passes x = 0.3 m after a couple of steps:
    # the watch must end the run there, long before the 6 s asked for, and the offline check of the
    # (shorter) trace must agree that the spec is violated.
    spec = tmp_path / "narrow.stl"
    spec.write_text(f'import "{ROOT / "specs/loco/loco.stl"}"\nspec narrow = always (foot_x <= 0.3)\n')
    monkeypatch.setenv("STLC_SIM_SPEC", str(spec))
    monkeypatch.setenv("STLC_SIM_SPEC_NAME", "narrow")
    r = simulate(SimConfig(speed=0.3, duration=6.0, monitor="online"), model=model)
    assert r.monitor["violated"] and r.monitor["stopped_at"] is not None
    walked = r.trace["time"][-1] - r.trace["time"][0]
    assert walked < 4.0
    assert r.trace["foot_x"][-1] > 0.3 >= r.trace["foot_x"][:-1].max()
    assert r.check["verdict"] is False


def test_online_watch_of_phi_loco_sees_no_violation_on_a_good_walk(model):
    r = simulate(SimConfig(speed=0.3, duration=3.0, monitor="online"), model=model)
    assert not r.fell
    assert r.monitor["violated"] is False and r.monitor["stopped_at"] is None
    # the eventually-part cannot be watched online (it can only fail at the end); it is listed
    assert r.monitor["skipped"]
    assert r.check["verdict"] is True
