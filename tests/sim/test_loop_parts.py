"""The closed loop's parts chosen by config: the whole-body controller class (``SimConfig.wbc``) and
the planner latency (``SimConfig.planner_latency``). No MuJoCo model needed."""

import pytest

from stlc.loco.options import OptionError
from stlc.sim import components
from stlc.sim.components import WBC_CLASSES, make_wbc, planner_delay
from stlc.sim.config import SimConfig


def test_config_defaults_are_the_passivity_controller_and_no_latency():
    from stlc.sim.cli import DEFAULT_WBC

    cfg = SimConfig()
    assert cfg.wbc == "passivity" == DEFAULT_WBC and cfg.planner_latency == 0  # the library and stlc sim agree
    assert WBC_CLASSES["qp"] == ("stlc.sim.wbc", "WholeBodyController")
    assert WBC_CLASSES["passivity"] == ("stlc.sim.passivity", "PassivityController")


def test_unknown_wbc_is_E701():
    with pytest.raises(OptionError) as exc:
        make_wbc("lqr", model=None)
    assert exc.value.diagnostics[0].code == "E701"


def test_missing_wbc_module_is_E706(monkeypatch):
    monkeypatch.setitem(components.WBC_CLASSES, "passivity", ("stlc.sim.no_such_controller", "PassivityController"))
    with pytest.raises(OptionError) as exc:
        make_wbc("passivity", model=None)
    assert exc.value.diagnostics[0].code == "E706" and "stlc.sim.no_such_controller" in str(exc.value.diagnostics[0].message)


def test_wbc_class_is_built_with_model_and_gains(monkeypatch):
    import types

    built = {}

    class Fake:
        def __init__(self, model, gains=None, **kw):
            built.update(model=model, gains=gains, kw=kw)

        def control(self, data, cmd):
            return None

    mod = types.ModuleType("fake_wbc_mod")
    mod.Fake = Fake
    monkeypatch.setitem(__import__("sys").modules, "fake_wbc_mod", mod)
    monkeypatch.setitem(components.WBC_CLASSES, "fake", ("fake_wbc_mod", "Fake"))
    make_wbc("fake", "MODEL", gains="G", qp_every=2)
    assert built == {"model": "MODEL", "gains": "G", "kw": {"qp_every": 2}}


def test_planner_delay():
    assert planner_delay(0, 0.004) == 0.0
    assert planner_delay(0.02, 0.004) == 0.02
    assert planner_delay("measured", 0.004) == 0.004
    for bad in ("later", -1.0, float("nan")):
        with pytest.raises(ValueError):
            planner_delay(bad, 0.0)
