"""The Cassie campaign's runs have the robot's planner latency (specs/loco/campaign.toml, [model.cassie]
planner_latency), the same for every series: a plan takes effect 33 ms after the state it was made from."""
import tomllib

from stlc.campaign.settings import DEFAULT_SETTINGS, load_settings, make_gait, model_settings


def test_every_cassie_series_runs_with_the_settings_latency():
    from stlc.campaign.cassie import _config

    view = model_settings(load_settings(), "cassie")
    with open(DEFAULT_SETTINGS, "rb") as fh:
        expected = tomllib.load(fh)["model"]["cassie"]["planner_latency"]
    assert expected == 0.033
    gait = make_gait(view)
    for name in view["series"]:
        assert _config(view, name, gait, None, 1.0).planner_latency == expected
