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


def test_reduced_model_trials_are_the_reduced_simulators_verdicts():
    """``--model reduced``: each row is the reduced simulator's own verdict on that push, with the
    campaign's settings (the gait, the push duration, the walk after it, the verdict spec), rebuilt
    here from the settings through the public API; ALIP recovers the smaller push and not the larger."""
    from stlc.campaign.settings import make_gait
    from stlc.loco.alip import AlipFootPlacement
    from stlc.loco.reduced_sim import Push, evaluate_recovery, simulate
    from stlc.loco.spec import load_loco_spec

    rows = run_tuning("alip", [0.1], [100.0, 400.0], [90.0], model="reduced", echo=lambda *_: None)
    view = model_settings(load_settings(), "reduced")
    gait, proto, ms = make_gait(view), view["protocol"], view["model_settings"]
    doc = load_loco_spec(path=proto["spec"], w=gait.w)
    direct = []
    for force in (100.0, 400.0):
        res = simulate(AlipFootPlacement(gait), gait, Push(force, 90.0, 0.1, proto["push_duration"]),
                       steps_after_push=int(ms["steps_after_push"]), max_time=float(ms["max_time"]))
        v = evaluate_recovery(res, doc, proto["recovery_steps"], proto["walk_on_keyframes"])
        direct.append((v.success, v.reason))
    assert [r["model"] for r in rows] == ["reduced", "reduced"]
    assert [(r["success"], r["reason"]) for r in rows] == direct
    assert [ok for ok, _ in direct] == [True, False]
    # the MPC's recovery window is the verdict's
    assert mpc_options(view, view["series"]["stl-mpc"])["recovery_steps"] == proto["recovery_steps"]
