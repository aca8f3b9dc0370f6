"""The tuning probe (stlc.campaign.tuning): it refuses the campaign's scored phases and checks its
overrides before any trial."""

import pytest

from stlc.campaign.settings import load_settings, model_settings, series_hash
from stlc.campaign.trials import mpc_options
from stlc.campaign.tuning import _overrides, main, run_tuning


def test_campaign_phases_are_refused(capsys):
    scored = [float(p) for p in load_settings()["campaign"]["phases"]]
    with pytest.raises(ValueError, match="campaign cells"):
        run_tuning("alip", [0.1, scored[1]], [75.0], [90.0])
    assert main(["--phases", str(scored[0])]) == 2
    assert "campaign cells" in capsys.readouterr().err


def test_overrides_are_mpc_config_fields_of_their_type():
    assert _overrides(["w_ref=6", "allow_cross=false", "knots=4"]) == {"w_ref": 6.0, "allow_cross": False, "knots": 4}
    for bad in ("no_such_field=1", "w_ref", "allow_cross=maybe"):
        with pytest.raises(SystemExit):
            _overrides([bad])


def test_a_series_mpc_table_reaches_the_mpc_and_its_hash():
    view = model_settings(load_settings(), "cassie")
    base, h0 = mpc_options(view, view["series"]["stl-mpc"]), series_hash(view, "stl-mpc")
    view["series"]["stl-mpc"]["mpc"] = {"w_step": 0.3}
    opts = mpc_options(view, view["series"]["stl-mpc"])
    assert opts == {**base, "w_step": 0.3} and series_hash(view, "stl-mpc") != h0
