"""The protocol's "same gait" on Cassie, measured, not assumed (issue 15): unpushed, with the campaign's
settings, the STL-MPC and ALIP step at the same cadence to within 5 % and walk at the same speed to
within 10 %. Measured at b1d1064 (docs/results/campaign.md, session 13): steps 0.391 s against ALIP's
0.377 s (+3.7 %), 0.541 against 0.575 m/s. With the Cassie MPC's earlier w_T = 1 its steps were 0.450 s
(+19 %), with w_T = 5 0.408 s (+8 %): this test tells them apart."""
import pytest

from stlc.campaign.settings import load_settings, model_settings, series_hash

pytestmark = pytest.mark.slow


def test_the_cassie_mpc_walks_at_alips_cadence_unpushed(model):
    from stlc.campaign.trials import unpushed_run

    view = model_settings(load_settings(), "cassie")
    mpc, alip = (unpushed_run(view, series_hash(view, s), s) for s in ("stl-mpc", "alip"))
    assert mpc["step_time_s"] == pytest.approx(alip["step_time_s"], rel=0.05), (mpc["step_time_s"], alip["step_time_s"])
    assert mpc["speed_mps"] == pytest.approx(alip["speed_mps"], rel=0.10), (mpc["speed_mps"], alip["speed_mps"])
    # the nominal gait both are built with: T = 0.35 s; neither stretches its steps by more than 15 %
    for run in (mpc, alip):
        assert 0.35 <= run["step_time_s"] <= 0.35 * 1.15, run
