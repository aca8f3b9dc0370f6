"""How imports resolve, and that an error never echoes the content of a file that is not a spec."""

import os

import pytest

import stlc

SECRET = "root:x:0:0:root:/root:/bin/bash"


def load_error(path) -> stlc.SpecError:
    with pytest.raises(stlc.SpecError) as exc:
        stlc.load(path)
    return exc.value


# ---------------------------------------------------------------- resolution
def test_relative_to_the_importing_file_not_the_cwd(tmp_path, monkeypatch):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "a.stl").write_text('import "b.stl"\n')            # lib/b.stl, next to lib/a.stl
    (tmp_path / "lib" / "b.stl").write_text("signal x\n")
    (tmp_path / "main.stl").write_text('import "lib/a.stl"\nspec s = x > 0\n')
    monkeypatch.chdir(tmp_path / "lib")
    assert stlc.load(tmp_path / "main.stl").signals == ["x"]


def test_dotdot_and_absolute_paths_are_allowed(tmp_path):
    (tmp_path / "common.stl").write_text("signal x\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.stl").write_text('import "../common.stl"\nspec s = x > 0\n')
    assert stlc.load(tmp_path / "sub" / "a.stl").signals == ["x"]
    doc = stlc.loads(f'import "{tmp_path / "common.stl"}"\nspec s = x > 0\n')
    assert doc.signals == ["x"]


def test_loads_without_a_file_resolves_against_the_cwd(tmp_path, monkeypatch):
    (tmp_path / "common.stl").write_text("signal x\n")
    monkeypatch.chdir(tmp_path)
    assert stlc.loads('import "common.stl"\nspec s = x > 0\n').signals == ["x"]


def test_loads_with_a_file_resolves_against_its_folder(tmp_path, monkeypatch):
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "common.stl").write_text("signal x\n")
    monkeypatch.chdir(tmp_path)
    doc = stlc.loads('import "common.stl"\nspec s = x > 0\n', str(tmp_path / "specs" / "main.stl"))
    assert doc.signals == ["x"]
    with pytest.raises(stlc.SpecError, match="E221"):          # not found in the cwd's folder instead
        stlc.loads('import "common.stl"\nspec s = x > 0\n', "elsewhere/main.stl")


def test_no_search_path(tmp_path, monkeypatch):
    # a file next to the cwd is not found from a file in another folder
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "common.stl").write_text("signal x\n")
    (tmp_path / "a" / "main.stl").write_text('import "common.stl"\n')
    monkeypatch.chdir(tmp_path / "b")
    assert load_error(tmp_path / "a" / "main.stl").codes == ["E221"]


# ---------------------------------------------------------------- only .stl files are imported
def test_import_of_a_non_spec_file_is_E222_and_never_reads_it(tmp_path):
    secret = tmp_path / "passwd"
    secret.write_text(SECRET + "\n")
    (tmp_path / "main.stl").write_text(f'import "{secret}"\nsignal x\n')
    err = load_error(tmp_path / "main.stl")
    assert err.codes == ["E222"]
    assert "root:" not in str(err) and "only spec files (*.stl)" in str(err)


def test_import_etc_passwd_does_not_echo_it():
    err = stlc.SpecError
    with pytest.raises(err) as exc:
        stlc.loads('import "/etc/passwd"\nsignal x\n')
    assert exc.value.codes == ["E222"] and "root:" not in str(exc.value)


def test_import_of_a_directory_is_E221(tmp_path):
    (tmp_path / "d.stl").mkdir()
    (tmp_path / "main.stl").write_text('import "d.stl"\n')
    assert load_error(tmp_path / "main.stl").codes == ["E221"]


def test_a_syntax_error_in_an_imported_spec_still_shows_its_line(tmp_path):
    (tmp_path / "lib.stl").write_text("signal x\ndef p = x >> 0\n")
    (tmp_path / "main.stl").write_text('import "lib.stl"\n')
    err = load_error(tmp_path / "main.stl")
    assert err.codes == ["E101"] and "def p = x >> 0" in str(err)


# ---------------------------------------------------------------- non-spec files given to load
def test_load_of_a_text_file_that_is_not_a_spec_does_not_echo_it(tmp_path):
    secret = tmp_path / "passwd"
    secret.write_text(SECRET + "\nmore secrets\n")
    err = load_error(secret)
    text = str(err)
    assert err.codes == ["E101"]
    assert "is not a spec file" in text and text.startswith(f"{secret}:1:1: error[E101]")
    assert "root" not in text.replace(str(tmp_path), "") and "secret" not in text.replace(str(tmp_path), "")
    assert err.diagnostics[0].span.line == 1


@pytest.mark.skipif(not os.path.exists("/etc/passwd"), reason="no /etc/passwd")
def test_load_etc_passwd():
    err = load_error("/etc/passwd")
    assert "is not a spec file" in str(err)
    first = open("/etc/passwd", encoding="utf-8", errors="replace").readline().strip()
    assert first not in str(err)


def test_a_stl_file_with_a_syntax_error_shows_its_line(tmp_path):
    (tmp_path / "bad.stl").write_text("signal x\nspec s = x >> 0\n")
    err = load_error(tmp_path / "bad.stl")
    assert "spec s = x >> 0" in str(err)


def test_a_non_stl_file_that_parses_is_a_spec(tmp_path):
    (tmp_path / "spec.txt").write_text("signal x\nspec s = x > 0\n")
    assert stlc.load(tmp_path / "spec.txt").specs == ["s"]


# ---------------------------------------------------------------- encodings and binary files
def test_a_latin1_byte_in_a_comment_is_a_located_E104(tmp_path):
    path = tmp_path / "x.stl"
    path.write_bytes(b"signal x\n# caf\xe9 au lait\nspec s = x > 0\n")
    err = load_error(path)
    assert err.codes == ["E104"]
    d = err.diagnostics[0]
    assert (d.span.file, d.span.line, d.span.column) == (str(path), 2, 6)
    assert "0xe9" in d.message and "UTF-8" in d.message
    assert str(err).startswith(f"{path}:2:6: error[E104]")


def test_the_column_counts_characters_not_bytes(tmp_path):
    path = tmp_path / "x.stl"
    path.write_bytes("signal x # é ü\n".encode() + b"# \xff\n")
    assert (load_error(path).diagnostics[0].span.line, load_error(path).diagnostics[0].span.column) == (2, 3)
    path.write_bytes("# é \xff".encode("utf-8").replace(b"\xc3\xbf", b"\xff"))
    d = load_error(path).diagnostics[0]
    assert (d.span.line, d.span.column) == (1, 5)


def test_a_binary_file_is_not_a_spec_file(tmp_path):
    path = tmp_path / "model.stl"
    path.write_bytes(b"\x7fELF\x02\x01\x01\x00\x00\x00secret")
    err = load_error(path)
    assert err.codes == ["E104"] and "is not a spec file" in str(err) and "secret" not in str(err)
    assert err.diagnostics[0].span.line == 1


def test_a_utf8_bom_is_fine(tmp_path):
    path = tmp_path / "bom.stl"
    path.write_bytes(b"\xef\xbb\xbfsignal x\nspec s = x > 0\n")
    assert stlc.load(path).specs == ["s"]


def test_import_of_a_non_utf8_spec_is_E104_at_that_file(tmp_path):
    lib = tmp_path / "lib.stl"
    lib.write_bytes(b"signal x\n\n  # \xe9\n")
    (tmp_path / "main.stl").write_text('import "lib.stl"\nspec s = x > 0\n')
    err = load_error(tmp_path / "main.stl")
    assert "E104" in err.codes
    d = err.diagnostics[err.codes.index("E104")]
    assert (d.span.file, d.span.line, d.span.column) == (str(lib), 3, 5)


def test_a_missing_file_is_still_E221(tmp_path):
    assert load_error(tmp_path / "nope.stl").codes == ["E221"]
