"""stlc.ccache: the one compile-and-cache mechanism of the NLP, the passivity law and native monitors."""

import os

import pytest

from stlc.ccache import CompileError, c_compiler, cached_library

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler")


def test_a_library_is_compiled_once_then_taken_from_the_cache(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("STLC_CACHE_DIR", str(tmp_path / "cache"))
    src = tmp_path / "f.c"
    src.write_text("double twice(double x) { return 2 * x; }\n")
    path = cached_library(str(src), "f", ("-O1",), announce="compiling f")
    assert os.path.exists(path) and path.startswith(str(tmp_path / "cache"))
    assert "compiling f" in capsys.readouterr().err
    assert cached_library(str(src), "f", ("-O1",), announce="compiling f") == path
    assert capsys.readouterr().err == ""                       # cached: silent
    assert cached_library(str(src), "f", ("-O2",)) != path     # other arguments, another library


def test_a_compiler_error_is_reported_with_its_first_error_line(tmp_path, monkeypatch):
    monkeypatch.setenv("STLC_CACHE_DIR", str(tmp_path / "cache"))
    src = tmp_path / "bad.c"
    src.write_text("double f(double x) { return x +; }\n")
    with pytest.raises(CompileError, match="the C compiler failed: .*error"):
        cached_library(str(src), "bad")
    assert not any(p.suffix == ".so" for p in (tmp_path / "cache").iterdir())
