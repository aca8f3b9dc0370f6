"""Awkward Python API input gets a clear answer at the public call, naming the argument: a TypeError
for a wrong Python type, a coded SpecError/TraceError for a wrong value; never a raw AttributeError or
numpy error from deep inside, never a silent NaN."""

import math

import numpy as np
import pytest

import stlc
from stlc.semantics import as_semantics, parse_semantics

SRC = "signal x, b\nparam v_max = 1\nspec s = always[0, 1] (x < v_max)\nspec flag = b > 0.5\n"
SIG = {"x": [0.0, 0.5, 0.0, 0.25, 0.0]}


@pytest.fixture(scope="module")
def doc():
    return stlc.loads(SRC)


def calls(doc):
    """Every public entry point that takes (name, signals, dt, semantics, params), as callables."""
    return {
        "robustness": lambda **kw: doc.robustness(kw.pop("name", "s"), kw.pop("signals", SIG), kw.pop("dt", 0.5), **kw),
        "evaluate": lambda **kw: doc.evaluate(kw.pop("name", "s"), kw.pop("signals", SIG), kw.pop("dt", 0.5), **kw),
        "online": lambda **kw: (kw.pop("signals", None), doc.online(kw.pop("name", "s"), kw.pop("dt", 0.5), **kw))[1],
    }


# ---------------------------------------------------------------- semantics
@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
@pytest.mark.parametrize("text,expected", [("logsumexp", stlc.LogSumExp()), ("lse:5", stlc.LogSumExp(5.0)),
                                           ("standard", stlc.Standard()), (None, stlc.Standard())])
def test_semantics_accepts_the_cli_spelling(doc, entry, text, expected):
    got = calls(doc)[entry](semantics=text)
    if entry == "online":
        assert got.semantics == expected
    else:
        ref = calls(doc)[entry](semantics=expected)
        np.testing.assert_array_equal(got[1] if entry == "evaluate" else got, ref[1] if entry == "evaluate" else ref)


@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
def test_semantics_class_instead_of_instance_is_a_type_error(doc, entry):
    with pytest.raises(TypeError, match=r"semantics=LogSumExp is the class.*stlc\.LogSumExp\(10\)"):
        calls(doc)[entry](semantics=stlc.LogSumExp)
    with pytest.raises(TypeError, match=r"semantics=Standard is the class"):
        calls(doc)[entry](semantics=stlc.Standard)


@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
def test_semantics_unknown_string_or_object(doc, entry):
    with pytest.raises(ValueError, match=r"semantics: unknown semantics 'fuzzy'"):
        calls(doc)[entry](semantics="fuzzy")
    with pytest.raises(TypeError, match=r"semantics must be a stlc.Semantics"):
        calls(doc)[entry](semantics=3)


def test_semantics_is_checked_before_a_backend_is_asked(doc):
    with pytest.raises(TypeError, match="semantics=LogSumExp is the class"):
        doc.robustness("s", SIG, 0.5, semantics=stlc.LogSumExp, backend="numpy")


@pytest.mark.parametrize("k,exc,match", [
    ("a", TypeError, "sharpness k must be a number, got str 'a'"),
    (None, TypeError, "sharpness k must be a number"),
    (True, TypeError, "sharpness k must be a number, got bool"),
    ([1.0, 2.0], TypeError, "sharpness k must be a number"),
    (0, ValueError, "positive finite sharpness"),
    (-1.0, ValueError, "positive finite sharpness"),
    (float("nan"), ValueError, "positive finite sharpness"),
    (float("inf"), ValueError, "positive finite sharpness"),
])
def test_logsumexp_sharpness(k, exc, match):
    with pytest.raises(exc, match=match):
        stlc.LogSumExp(k)


def test_logsumexp_accepts_numpy_scalars():
    assert stlc.LogSumExp(np.float32(4.0)).k == 4.0
    assert stlc.LogSumExp(3).k == 3


@pytest.mark.parametrize("text,match", [("logsumexp:abc", "must be a number"), ("lse:0", "positive finite"),
                                        ("standard:3", "unknown semantics")])
def test_parse_semantics_errors_are_value_errors(text, match):
    with pytest.raises(ValueError, match=match):
        parse_semantics(text)


def test_parse_semantics_is_lenient_with_case_and_spaces():
    assert parse_semantics(" LogSumExp : 4 ") == stlc.LogSumExp(4.0)
    assert as_semantics("STD") == stlc.Standard()


# ---------------------------------------------------------------- dt
@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
@pytest.mark.parametrize("dt", ["0.1", None, [0.1], True])
def test_dt_of_the_wrong_type_is_a_type_error(doc, entry, dt):
    with pytest.raises(TypeError, match=r"dt must be the sampling period in seconds \(a number\)"):
        calls(doc)[entry](dt=dt)


@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
@pytest.mark.parametrize("dt", [0, -0.1, float("nan"), float("inf")])
def test_dt_not_positive_and_finite_is_E305(doc, entry, dt):
    with pytest.raises(stlc.SpecError) as exc:
        calls(doc)[entry](dt=dt)
    assert exc.value.codes == ["E305"]


def test_dt_in_horizon_discretised_and_check_signals(doc):
    for call in (lambda dt: doc.horizon("s", dt), lambda dt: doc.discretised("s", dt),
                 lambda dt: doc.check_signals("s", SIG, dt)):
        with pytest.raises(TypeError, match="dt must be"):
            call("0.5")
        with pytest.raises(stlc.SpecError, match="E305"):
            call(float("nan"))
    assert doc.horizon("s", np.float64(0.5)) == 2 and doc.horizon("s", 1) == 1
    assert doc.horizon("s") == 1.0     # None: in seconds


def test_dt_as_numpy_scalar_or_int_is_fine(doc):
    np.testing.assert_array_equal(doc.robustness("s", SIG, np.float64(0.5)), doc.robustness("s", SIG, 0.5))
    doc.robustness("s", {"x": [0.0, 1.0]}, 1)


# ---------------------------------------------------------------- params
@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
def test_params_of_the_wrong_type(doc, entry):
    with pytest.raises(TypeError, match=r"params\['v_max'\] must be a number, got str 'fast'"):
        calls(doc)[entry](params={"v_max": "fast"})
    with pytest.raises(TypeError, match=r"params\['v_max'\] must be a number, got NoneType"):
        calls(doc)[entry](params={"v_max": None})
    with pytest.raises(TypeError, match=r"params must be a mapping"):
        calls(doc)[entry](params=[("v_max", 1.0)])
    with pytest.raises(TypeError, match=r"params\['v_max'\] must be a number, got ndarray of shape \(5,\); "
                                        r"a value that varies over time is a signal"):
        calls(doc)[entry](params={"v_max": np.ones(5)})


@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), np.float64("nan")])
def test_non_finite_param_is_E214_not_a_silent_nan(doc, entry, value):
    with pytest.raises(stlc.SpecError) as exc:
        calls(doc)[entry](params={"v_max": value})
    assert exc.value.codes == ["E214"] and "param 'v_max'" in str(exc.value)


@pytest.mark.parametrize("entry", ["robustness", "evaluate", "online"])
def test_params_none_means_no_overrides_and_unknown_is_E203(doc, entry):
    calls(doc)[entry](params=None)
    with pytest.raises(stlc.SpecError) as exc:
        calls(doc)[entry](params={"vmax": 1.0})
    assert exc.value.codes == ["E203"] and "v_max" in str(exc.value)


def test_params_at_load_loads_and_with_params(doc, tmp_path):
    path = tmp_path / "p.stl"
    path.write_text(SRC)
    loaders = {"loads": lambda p: stlc.loads(SRC, params=p), "load": lambda p: stlc.load(path, params=p),
               "with_params": lambda p: doc.with_params(**p)}
    for name, load in loaders.items():
        for bad in (float("nan"), float("-inf")):
            with pytest.raises(stlc.SpecError) as exc:
                load({"v_max": bad})
            assert exc.value.codes == ["E214"], name
        with pytest.raises(TypeError, match=r"params\['v_max'\] must be a number, got str"):
            load({"v_max": "fast"})
        with pytest.raises(TypeError, match=r"params\['v_max'\] must be a number, got ndarray of shape"):
            load({"v_max": np.array([1.0, 2.0])})
        with pytest.raises(stlc.SpecError, match="E203"):
            load({"vmax": 1.0})
        assert load({"v_max": 2}).params["v_max"] == 2.0
    for load in (lambda p: stlc.loads(SRC, params=p), lambda p: stlc.load(path, params=p)):
        assert load(None).params["v_max"] == 1.0
        with pytest.raises(TypeError, match="params must be a mapping"):
            load(["v_max"])


def test_a_nan_interval_bound_param_is_rejected_at_load():
    with pytest.raises(stlc.SpecError) as exc:
        stlc.loads("signal x\nparam w = 1\nspec a = always[0, w] (x > 0)\n", params={"w": float("nan")})
    assert exc.value.codes == ["E214"]


def test_backend_param_symbols_still_pass_param_env(doc):
    sym = object()
    assert doc.param_env({"v_max": sym})["v_max"] is sym
    with pytest.raises(stlc.SpecError, match="E214"):
        doc.param_env({"v_max": float("nan")})
    with pytest.raises(TypeError):
        doc.param_env({"v_max": "fast"})


# ---------------------------------------------------------------- signals
@pytest.mark.parametrize("value,match", [
    (np.array(["1", "2", "3", "4", "5"]), "is not numeric"),
    (["a", "b", "c", "d", "e"], "is not numeric"),
    (np.array([1j, 2, 3, 4, 5]), "is not numeric: it is complex"),
    (np.array([1.0, None, 3.0, 4.0, 5.0], dtype=object), r"is not numeric at sample 1: NoneType None"),
    ([1.0, "2", 3.0, 4.0, 5.0], "is not numeric"),
    ([[1.0], [2.0], [3.0], [4.0], [5.0]], r"must be one-dimensional.*\(5, 1\)"),  # a column, never a batch
    ([[1.0], [2.0, 3.0], [3.0], [4.0], [5.0]], "not a flat sequence of numbers"),
    (3.0, "is a single value"),
    (None, "is a single value"),
    ("12345", "is a str"),
    (np.array(["2024-01-01"] * 5, dtype="datetime64[D]"), "is not numeric"),
])
def test_bad_signal_values_are_E411(doc, value, match):
    for call in (lambda: doc.robustness("s", {"x": value}, 0.5), lambda: doc.check_signals("s", {"x": value}, 0.5)):
        with pytest.raises(stlc.TraceError, match=match) as exc:
            call()
        assert exc.value.codes == ["E411"] and "signal 'x'" in str(exc.value)


def test_bool_and_integer_signals_read_as_0_and_1(doc):
    rho = doc.robustness("flag", {"b": np.array([True, False, True])}, 0.5)
    np.testing.assert_array_equal(rho, [0.5, -0.5, 0.5])
    np.testing.assert_array_equal(doc.robustness("flag", {"b": [1, 0, 1]}, 0.5), rho)
    np.testing.assert_array_equal(doc.robustness("flag", {"b": np.array([1, 0, 1], dtype=object)}, 0.5), rho)


def test_float32_signals_become_float64(doc):
    checked = doc.check_signals("s", {"x": np.zeros(5, dtype=np.float32)}, 0.5)
    assert checked["x"].dtype == np.float64


def test_signals_not_a_mapping_is_a_type_error(doc):
    for bad in ([1.0, 2.0], None, np.zeros(3), "x"):
        with pytest.raises(TypeError, match="signals must be a mapping of signal name to samples"):
            doc.robustness("s", bad, 0.5)
        with pytest.raises(TypeError, match="signals must be a mapping"):
            doc.check_signals("s", bad, 0.5)


def test_signals_a_duck_typed_mapping_is_read_by_its_keys(doc):
    class Frame:     # what a pandas DataFrame looks like to stlc: keys() and [] (but not a Mapping)
        def __init__(self, cols):
            self.cols = cols

        def keys(self):
            return list(self.cols)

        def __getitem__(self, k):
            return self.cols[k]

    np.testing.assert_array_equal(doc.robustness("s", Frame(SIG), 0.5), doc.robustness("s", SIG, 0.5))


def test_a_junk_signal_the_spec_does_not_read_is_ignored(doc):
    # only its length would count; a ragged or textual one has none
    doc.robustness("s", {**SIG, "b": [[1], [1, 2]], "note": "hello"}, 0.5)
    with pytest.raises(stlc.TraceError, match="E413"):
        doc.robustness("s", {**SIG, "b": [1.0, 2.0]}, 0.5)


# ---------------------------------------------------------------- names, texts, paths, online options
def test_spec_name_not_a_str(doc):
    for call in (lambda: doc.robustness(3, SIG, 0.5), lambda: doc.online(None, 0.5), lambda: doc.formula(["s"]),
                 lambda: doc.horizon(1.0)):
        with pytest.raises(TypeError, match="name must be the name of a spec"):
            call()


def test_loads_and_load_argument_types(tmp_path):
    with pytest.raises(TypeError, match="text must be the spec's source as a str, got bytes.*decode"):
        stlc.loads(b"signal x")
    with pytest.raises(TypeError, match="text must be the spec's source as a str, got NoneType"):
        stlc.loads(None)
    with pytest.raises(TypeError, match="file must be a str"):
        stlc.loads("signal x", 3)
    with pytest.raises(TypeError, match=r"path must be a file path \(str or os.PathLike\), got int"):
        stlc.load(3)
    assert stlc.loads("signal x", tmp_path / "a.stl").file == str(tmp_path / "a.stl")


def test_online_option_types(doc):
    with pytest.raises(TypeError, match="functions must be a mapping"):
        doc.online("s", 0.5, functions=[abs])
    with pytest.raises(TypeError, match=r"functions\['f'\] must be callable"):
        doc.online("s", 0.5, functions={"f": 3})
    with pytest.raises(TypeError, match="realtime must be True or False"):
        doc.online("s", 0.5, realtime="yes")
    mon = doc.online("s", np.float64(0.5), semantics="lse:3", params={"v_max": 2})
    assert mon.dt == 0.5 and mon.semantics == stlc.LogSumExp(3.0)


def test_valid_calls_still_give_the_same_numbers(doc):
    rho = doc.robustness("s", SIG, 0.5)
    assert rho.tolist() == [0.5, 0.5, 0.75, 0.75, 1.0]
    assert not any(math.isnan(v) for v in rho)


def test_register_argument_types():
    doc = stlc.loads("signal x\nextern def f(a)\nspec s = f(x) > 0\n")
    with pytest.raises(TypeError, match="implementation must be callable, got int 3"):
        doc.register("f", 3)
    with pytest.raises(TypeError, match="backend must be a backend's name"):
        doc.register("f", abs, backend=None)
    doc.register("f", lambda a: a)
    assert doc.robustness("s", {"x": [1.0, 2.0]}, 1.0).tolist() == [1.0, 2.0]
