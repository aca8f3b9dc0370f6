"""The campaign's parts: settings hash, record store, the shared push estimate (ALIP + estimate),
the upright and leg-contact clauses of the verdict, the region fit and the spider plot's convention."""

import json
import math

import numpy as np
import pytest

from stlc.campaign.region import fit_region
from stlc.campaign.settings import (
    load_settings,
    make_gait,
    model_settings,
    settings_hash,
)
from stlc.campaign.store import RecordStore, record_key
from stlc.loco.alip import AlipFootPlacement
from stlc.loco.lipm import Gait
from stlc.loco.observer import PushEstimator
from stlc.loco.reduced_sim import Push, evaluate_recovery, load_loco_spec, simulate


def test_the_hash_ignores_comments_and_the_other_model_but_not_a_value(tmp_path):
    from stlc.campaign.settings import DEFAULT_SETTINGS

    text = DEFAULT_SETTINGS.read_text()
    base = settings_hash(model_settings(load_settings(), "reduced"))
    p = tmp_path / "c.toml"
    p.write_text("# a new comment\n" + text.replace("walk_after = 4.0", "walk_after = 5.0"))
    assert settings_hash(model_settings(load_settings(p), "reduced")) == base
    assert settings_hash(model_settings(load_settings(p), "cassie")) != settings_hash(
        model_settings(load_settings(), "cassie"))
    p.write_text(text.replace("T = 0.35", "T = 0.36"))
    assert settings_hash(model_settings(load_settings(p), "reduced")) != base


def test_the_settings_give_both_models_one_gait_and_step_box():
    data = load_settings()
    red, cas = (make_gait(model_settings(data, m)) for m in ("reduced", "cassie"))
    for g in (red, cas):
        assert (g.T, g.v_des, g.step_max_x, g.width_min) == (0.35, 0.6, 0.6, 0.1)
    assert (red.H, red.width, cas.H, cas.width) == (0.877, 0.3, 0.80, 0.32)


def test_store_round_trip_and_no_half_records(tmp_path):
    s = RecordStore(tmp_path)
    key = record_key("reduced", "alip", 90, 0.25, 123.4567, "abc")
    assert key == "reduced__alip__d90__p0.25__f123.457__abc" and key not in s
    s.put(key, {"success": True, "rho": math.inf})
    assert RecordStore(tmp_path).get(key) == {"success": True, "rho": math.inf}
    assert [p.name for p in (tmp_path / "records").iterdir()] == [f"{key}.json"]   # no temporary left
    (tmp_path / "records" / "broken.json").write_text("{")
    assert RecordStore(tmp_path).get("broken") is None


def test_the_push_estimate_recovers_the_push_acceleration():
    """A 100 N push at 30 deg on the 33.31 kg model: F / m = 3.0 m/s^2 along (cos 30, sin 30); the
    reduced plant is the estimator's own model, so the estimate is exact once a whole tick is pushed."""
    g = Gait()
    est = PushEstimator(g.w, threshold=2.0)
    seen = []
    inner = est.update

    def spy(state):
        seen.append(inner(state))
        return seen[-1]

    est.update = spy
    ctrl = AlipFootPlacement(g, estimator=est)
    simulate(ctrl, g, Push(100.0, 30.0, 0.25, 0.1))
    hits = [a for a in seen if a is not None]
    want = 100.0 / g.mass * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    assert 3 <= len(hits) <= 6 and ctrl.stats["disturbed"] == len(hits)
    assert any(np.allclose(a, want, atol=1e-6) for a in hits)
    assert all(np.hypot(*a) <= np.hypot(*want) + 1e-6 for a in hits)   # partly pushed ticks: a fraction


def test_predict_is_the_pushed_lipm_flow():
    w = Gait().w
    est = PushEstimator(w, persist=0.05)
    p, v, left = est.predict(np.array([0.01, -0.1]), np.array([0.5, 0.2]), np.array([3.0, 0.0]), 0.2)
    # x'' = w^2 x + a from x0 = 0.01, v0 = 0.5 over 0.05 s (closed form with the shifted pivot)
    c, s = math.cosh(w * 0.05), math.sinh(w * 0.05)
    x0 = 0.01 + 3.0 / w ** 2
    assert p[0] == pytest.approx(c * x0 + s / w * 0.5 - 3.0 / w ** 2)
    assert v[0] == pytest.approx(w * s * x0 + c * 0.5) and left == pytest.approx(0.15)


def test_alip_estimate_plans_further_out_under_a_push():
    g = Gait()
    a_plain, a_est = AlipFootPlacement(g), AlipFootPlacement(g, estimator=PushEstimator(g.w))
    cmds = {}
    for name, ctrl in (("plain", a_plain), ("est", a_est)):
        out = []
        simulate(ctrl, g, Push(150.0, 0.0, 0.25, 0.1), on_tick=lambda st, cmd, out=out: out.append(cmd.foothold[0]))
        cmds[name] = max(out)
    assert cmds["est"] > cmds["plain"]   # the forward push is predicted to go on: a longer step


@pytest.fixture(scope="module")
def recovery_doc():
    return load_loco_spec(Gait(), "specs/loco/recovery.stl")


def test_the_verdict_includes_staying_upright(recovery_doc):
    g = Gait()
    res = simulate(AlipFootPlacement(g), g, Push(50.0, 0.0, 0.25))
    ok = evaluate_recovery(res, recovery_doc)
    # pelvis at H + 0.129 = 1.006 m: margin min(1.006 - 0.70, 1.20 - 1.006, 0.5 - 0) = 0.194
    assert ok.success and ok.rho_upright == pytest.approx(0.194)
    sig = res.trace.signals
    sig["pelvis_z"] = sig["pelvis_z"].copy()
    sig["pelvis_z"][len(sig["pelvis_z"]) // 2] = 0.6           # sinks once: 0.6 - 0.7
    low = evaluate_recovery(res, recovery_doc)
    assert not low.success and low.rho_upright == pytest.approx(-0.1) and "upright" in low.reason
    sig["pelvis_z"][:] = 1.006
    sig["pelvis_tilt"] = np.full_like(sig["pelvis_z"], 0.65)    # tilted: 0.5 - 0.65
    tilt = evaluate_recovery(res, recovery_doc)
    assert not tilt.success and tilt.rho_upright == pytest.approx(-0.15)
    # the spec without the clause (loco.stl) does not judge it
    assert math.isnan(evaluate_recovery(res, load_loco_spec(g)).rho_upright)


def test_the_verdict_counts_leg_contact_by_the_learned_clearance(recovery_doc):
    """no_leg_contact (collision.stl, imported by recovery.stl) fails a walk whose legs cross into each
    other at one sample, although the plant's own checks (feet apart) pass: its robustness is the
    learned clearance (evaluated here directly on the network's inputs; the verdict's threshold is 0, not
    the plan's margin clearance_min), at the worst sample, and the reason names that sample's time."""
    from stlc.collision import clearance_numpy

    g = Gait()
    res = simulate(AlipFootPlacement(g), g, Push(50.0, 0.0, 0.25))
    sig = res.trace.signals

    def clearance():   # the model's left-stance query: y mirrored for a right stance
        st = sig["stance"]
        x = np.column_stack([sig["swing_x"] - sig["foot_x"], st * (sig["swing_y"] - sig["foot_y"]), sig["swing_z"],
                             sig["com_x"] - sig["foot_x"], st * (sig["com_y"] - sig["foot_y"]), sig["pelvis_z"]])
        return clearance_numpy(x)

    ok = evaluate_recovery(res, recovery_doc)
    assert ok.success and ok.rho_legs == pytest.approx(float(np.min(clearance())), abs=1e-9)
    assert ok.rho_legs > 0.05     # ordinary steps: the legs are far apart
    k = len(res.trace.time) // 2
    for name in ("swing_x", "swing_y", "swing_z"):
        sig[name] = sig[name].copy()
    # a crossed double support: the swing foot 15 cm ahead of and 18 cm across the stance foot, down
    sig["swing_x"][k] = sig["foot_x"][k] + 0.15
    sig["swing_y"][k] = sig["foot_y"][k] + sig["stance"][k] * 0.18
    sig["swing_z"][k] = 0.002
    c = clearance()
    assert np.argmin(c) == k and c[k] < 0 and math.hypot(0.15, 0.18) > 0.08   # > the plant's contact distance
    bad = evaluate_recovery(res, recovery_doc)
    assert not bad.success and bad.rho_legs == pytest.approx(c[k], abs=1e-9)
    assert bad.reason.startswith("leg contact (learned clearance)") and f"t={res.trace.time[k]:.3f} s" in bad.reason
    # the spec without the clause (loco.stl) does not judge it; an implementation already registered is kept
    assert math.isnan(evaluate_recovery(res, load_loco_spec(g)).rho_legs)
    own = load_loco_spec(g, "specs/loco/recovery.stl")
    own.register("leg_clearance", lambda *a: np.full(np.shape(a[0]), 0.5))
    assert evaluate_recovery(res, own).rho_legs == pytest.approx(0.5)   # the registered 0.5 m, threshold 0


def test_region_fit_recentres_the_reduced_extent_and_covers_every_keyframe():
    w = 3.5
    v = np.array([0.55, 0.60, 0.65])
    d = np.array([0.10, 0.12, 0.14])
    runs = [{"sigma_x": list(v[:2] ** 2), "sigma_y": list(-(w * d[:2]) ** 2)},
            {"sigma_x": [v[2] ** 2], "sigma_y": [-(w * d[2]) ** 2]}]
    r = fit_region(runs, w)
    # reduced extent about its nominal apex (0.5086 m/s, 0.1271 m): -0.3086 / +0.2914 m/s,
    # -0.0771 / +0.0729 m, moved to the medians 0.60 m/s and 0.12 m
    from stlc.loco.lipm import apex_of_gait

    v0, d0 = apex_of_gait(Gait())
    assert r["v_lo"] == pytest.approx(0.60 - (v0 - 0.2), abs=1e-4)
    assert r["v_hi"] == pytest.approx(0.60 + (0.8 - v0), abs=1e-4)
    assert r["d_lo"] == pytest.approx(max(0.12 - (d0 - 0.05), 0.01), abs=1e-4)
    assert r["d_hi"] == pytest.approx(0.12 + (0.2 - d0), abs=1e-4)
    # a keyframe far out widens the region to hold it with the margin
    runs.append({"sigma_x": [1.2 ** 2], "sigma_y": [-(w * 0.3) ** 2]})
    r = fit_region(runs, w)
    assert r["v_hi"] == pytest.approx(1.25) and r["d_hi"] == pytest.approx(0.31)


def test_spider_plot_convention_three_series():
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba

    from stlc.campaign.report import spider_figure

    rows = [{"controller": s, "direction_deg": float(d), "phase": ph, "confirmed_N": 100.0 + d / 3 + k * 40,
             "capped": False} for k, s in enumerate(("alip", "alip-estimate", "stl-mpc"))
            for ph in (0.25, 0.75) for d in range(0, 360, 30)]
    fig = spider_figure(rows, duration=0.1)
    try:
        fig.canvas.draw()
        polar = [a for a in fig.axes if a.name == "polar"]
        assert len(polar) == 2
        for ax in polar:
            assert ax.get_theta_offset() == pytest.approx(math.pi / 2) and ax.get_theta_direction() == 1
            lines = {ln.get_label(): ln for ln in ax.get_lines()}
            assert to_rgba(lines["STL-MPC"].get_color()) == to_rgba("tab:blue")
            assert to_rgba(lines["ALIP"].get_color()) == to_rgba("tab:red") == to_rgba(lines["ALIP + estimate"].get_color())
            assert lines["ALIP + estimate"].get_linestyle() == "--" and lines["ALIP"].get_linestyle() == "-"
            labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
            assert labels and all(" N\n" in t and t.endswith(" N s") for t in labels)
            n, ns = labels[0].split("\n")
            assert float(ns.split()[0]) == pytest.approx(0.1 * float(n.split()[0]))
    finally:
        plt.close(fig)


def test_settings_view_is_json():
    view = model_settings(load_settings(), "cassie")
    assert json.loads(json.dumps(view)) == view


def test_region_fitted_to_the_reduced_alip_gait_is_the_spec_region():
    """The reduced ALIP walk's keyframes sit at the nominal apex, so the fit gives params.stl's region
    back (it was fitted to that gait): v in [0.2, 0.8] m/s, d in [0.05, 0.2] m."""
    from stlc.campaign.trials import unpushed_run

    view = model_settings(load_settings(), "reduced")
    run = unpushed_run(view, "test", "alip")
    assert run["step_time_s"] == pytest.approx(0.35, abs=1e-6) and len(run["sigma_x"]) >= 5
    r = fit_region([run], make_gait(view).w)
    assert r == pytest.approx({"v_lo": 0.2, "v_hi": 0.8, "d_lo": 0.05, "d_hi": 0.2}, abs=2e-4)


def test_the_series_hash_covers_the_verdict_specs_text(tmp_path):
    # a record judged by an older recovery spec (or a file it imports) must not be reused
    import shutil

    from stlc.campaign.settings import series_hash, spec_sources_digest
    from stlc.loco.spec import SPEC_DIR

    for f in SPEC_DIR.glob("*.stl"):
        shutil.copy(f, tmp_path / f.name)
    copy = str(tmp_path / "recovery.stl")
    assert spec_sources_digest(copy) == spec_sources_digest("specs/loco/recovery.stl")  # same text, same key
    view = model_settings(load_settings(), "reduced")
    moved = {**view, "protocol": {**view["protocol"], "spec": copy}}
    before = series_hash(moved, "alip")
    upright = tmp_path / "upright.stl"     # imported by recovery.stl
    upright.write_text(upright.read_text() + "\n# edited\n")
    assert series_hash(moved, "alip") != before
