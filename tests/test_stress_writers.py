"""Adversarial tests of the FRF writers: what ``save`` writes, ``load`` reads back as it was
(bit for bit where the format is binary), or ``save`` refuses with a documented error naming
the offending name, option or path. Each test pins a defect found by attacking the writers:
before its fix the file was written and then read back changed (or not at all), or the
writer escaped with an undocumented exception.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.io import atomic_path

F3 = np.array([0.0, 1.0, 2.5])


def _frf(inputs: list[str] | None = None, outputs: list[str] | None = None) -> FRF:
    n_in = len(inputs) if inputs else 1
    n_out = len(outputs) if outputs else 1
    H = (np.arange(n_out * n_in * 3).reshape(n_out, n_in, 3) + 1.0) * (1 - 0.5j)
    return FRF(F3, H, inputs=inputs, outputs=outputs)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


# -- CSV ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["a;b", "a\tb"])
def test_csv_name_with_a_delimiter_the_reader_detects_is_refused(tmp_path: Path,
                                                                  name: str) -> None:
    # was written, then load() took the ';' (or tab) of the name for the delimiter: no header
    with pytest.raises(ValueError, match=r"signal name .* delimiter"):
        fd.save(_frf([name]), tmp_path / "a.csv")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(("name", "delimiter"), [("a;b", ";"), ("a\tb", "\t"), ("a\tb", ";")])
def test_csv_name_with_the_chosen_delimiter_round_trips(tmp_path: Path, name: str,
                                                        delimiter: str) -> None:
    frf = _frf([name])
    fd.save(frf, tmp_path / "a.csv", delimiter=delimiter)
    assert fd.load(tmp_path / "a.csv") == frf


@pytest.mark.parametrize("name", ["a\x0bb", "a\x0cb", "a\x1cb", "a\x85b", "a\u2028b",
                                  "a\u2029b"])
def test_csv_name_with_a_line_break_is_refused(tmp_path: Path, name: str) -> None:
    # was written and read back with the name changed ('a\x0bb' -> 'a\nb'), or unreadable
    with pytest.raises(ValueError, match=r"signal name .* newlines"):
        fd.save(_frf([name]), tmp_path / "a.csv")


def test_csv_empty_name_is_refused(tmp_path: Path) -> None:
    # was written as 'Re H[y1,]', which load() refuses
    with pytest.raises(ValueError, match=r"signal name '' .*empty"):
        fd.save(_frf(["", "u"]), tmp_path / "a.csv")


def test_csv_keeps_the_sign_of_zero_parts(tmp_path: Path) -> None:
    # the reader built H as re + 1j * im, which turns an imaginary -0.0 into +0.0
    H = np.array([-0.0 - 0.0j, 0.0 - 0.0j, complex(-0.0, 0.0), 1e-320 - 1e308j])
    frf = FRF([0.0, 1.0, 2.0, 3.0], H.reshape(1, 1, 4))
    fd.save(frf, tmp_path / "a.csv")
    back = fd.load(tmp_path / "a.csv")
    assert _bits(back.H) == _bits(frf.H)


# -- MAT ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("version", ["5", "7.3"])
@pytest.mark.parametrize("name", ["a ", " ", "a\u3000", "a\x1c"])
def test_mat_name_with_trailing_blank_is_refused(tmp_path: Path, version: str,
                                                 name: str) -> None:
    # was written, and read back without its trailing blanks ('a ' -> 'a', ' ' -> '')
    with pytest.raises(ValueError, match=r"signal name .* trailing"):
        fd.save(_frf([name]), tmp_path / "a.mat", version=version)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["a\x00", "a\x00b", "\x00"])
def test_mat_v5_name_with_nul_is_refused(tmp_path: Path, name: str) -> None:
    # scipy writes NUL characters as spaces: 'a\x00b' came back 'a b'
    with pytest.raises(ValueError, match=r"signal name .* NUL"):
        fd.save(_frf([name]), tmp_path / "a.mat")


def test_mat_v73_name_with_nul_round_trips(tmp_path: Path) -> None:
    frf = _frf(["a\x00b", "\x00c"])
    fd.save(frf, tmp_path / "a.mat", version="7.3")
    assert fd.load(tmp_path / "a.mat") == frf


@pytest.mark.parametrize("version", ["5", "7.3"])
def test_mat_non_bmp_names_round_trip(tmp_path: Path, version: str) -> None:
    # v7.3 raised OverflowError (a code point above U+FFFF into MATLAB's 16-bit char)
    frf = _frf(["\U0001f600x", "\U00010348"], ["é", "\U0010fffd"])
    fd.save(frf, tmp_path / "a.mat", version=version)
    assert fd.load(tmp_path / "a.mat") == frf


def test_mat_v73_non_bmp_written_as_utf16_as_matlab_does(tmp_path: Path) -> None:
    import h5py

    fd.save(_frf(["\U0001f600"]), tmp_path / "a.mat", version="7.3")
    with h5py.File(tmp_path / "a.mat", "r") as f:
        ref = f["inputs"][0, 0]
        codes = f[ref][()].ravel()
    assert codes.dtype == np.dtype("<u2")
    assert codes.tolist() == [0xD83D, 0xDE00]


# -- NPZ ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("names", [["a\x00"], ["a", "a\x00"]])
def test_npz_name_with_trailing_nul_is_refused(tmp_path: Path, names: list[str]) -> None:
    # numpy's unicode arrays drop trailing NULs: 'a\x00' came back 'a' (and ['a', 'a\x00'] as
    # duplicates, which load() refuses)
    with pytest.raises(ValueError, match=r"signal name .* NUL"):
        fd.save(_frf(names), tmp_path / "a.npz")


@pytest.mark.parametrize("fmt", ["npz", "mat"])
def test_freq_first_layout_load_would_misread_is_refused(tmp_path: Path, fmt: str) -> None:
    # (n_freq, n_out, n_in) with n_in == n_freq: load() (layout='auto') read it as
    # (n_out, n_in, n_freq) without a word, H transposed
    rng = np.random.default_rng(1)
    frf = FRF([1.0, 2.0], rng.normal(size=(2, 2, 2)) + 0j)
    with pytest.raises(ValueError, match=r"layout='freq_out_in'.*n_in.*out_in_freq"):
        fd.save(frf, tmp_path / f"a.{fmt}", layout="freq_out_in")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fmt", ["npz", "mat"])
def test_freq_first_layout_unambiguous_round_trips(tmp_path: Path, fmt: str) -> None:
    rng = np.random.default_rng(2)
    frf = FRF([1.0, 2.0, 3.0], rng.normal(size=(2, 2, 3)) + 1j * rng.normal(size=(2, 2, 3)),
              std=np.full((2, 2, 3), 0.25), coherence=np.full((2, 3), 0.5))
    fd.save(frf, tmp_path / f"a.{fmt}", layout="freq_out_in")
    back = fd.load(tmp_path / f"a.{fmt}")
    assert back == frf and _bits(back.H) == _bits(frf.H)
    one = FRF([1.0], np.ones((1, 1, 1)))  # 1 x 1 x 1: the same either way
    fd.save(one, tmp_path / f"b.{fmt}", layout="freq_out_in")
    assert fd.load(tmp_path / f"b.{fmt}") == one


# -- UFF ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("name", ["a\rb", "a\x0bb", "a\x85b", "a\u2028b"])
def test_uff_name_with_a_line_break_is_refused(tmp_path: Path, binary: bool, name: str) -> None:
    # was written, and the file could not be read back ("record 1 is unreadable")
    with pytest.raises(ValueError, match=r"signal name .* newlines"):
        fd.save(_frf([name]), tmp_path / "a.uff", binary=binary)
    assert not list(tmp_path.iterdir())


def test_uff_empty_name_is_refused(tmp_path: Path) -> None:
    # 'H[y,]' failed the ID-line pattern, so every name came back as a node label ('1')
    with pytest.raises(ValueError, match=r"signal name '' .*empty"):
        fd.save(_frf(["", "u"], ["y"]), tmp_path / "a.uff")


def test_uff_node_wider_than_its_field_is_not_written_as_a_node(tmp_path: Path) -> None:
    import pyuff

    # node 12345678901 made record 6 81 columns wide: another reader saw node 1234567890 +X
    frf = FRF([1.0, 2.0], np.ones((1, 2, 2)), outputs=["12345678901:+Z"],
              inputs=["1:+X", "2:+X"])
    fd.save(frf, tmp_path / "a.uff")
    text = (tmp_path / "a.uff").read_text()
    assert max(len(line) for line in text.splitlines()) <= 80
    rec = pyuff.UFF(str(tmp_path / "a.uff")).read_sets(0)
    assert (int(rec["rsp_node"]), int(rec["rsp_dir"])) == (1, 0)
    assert fd.load(tmp_path / "a.uff") == frf
    ok = FRF([1.0, 2.0], np.ones((1, 1, 2)), outputs=["2147483647:-RZ"], inputs=["7:+X"])
    fd.save(ok, tmp_path / "b.uff")
    rec = pyuff.UFF(str(tmp_path / "b.uff")).read_sets(0)
    assert (int(rec["rsp_node"]), int(rec["rsp_dir"])) == (2147483647, -6)


@pytest.mark.parametrize("binary", [False, True])
def test_uff_36_character_names_fill_the_id_line(tmp_path: Path, binary: bool) -> None:
    frf = FRF(F3, np.ones((1, 2, 3)) * (1 + 2j), outputs=["o" * 36],
              inputs=["\U0001f600" * 36, "i" * 36])
    fd.save(frf, tmp_path / "a.uff", binary=binary)
    assert fd.load(tmp_path / "a.uff") == frf
    with pytest.raises(ValueError, match=r"at most 36 characters"):
        fd.save(FRF(F3, np.ones((1, 1, 3)), inputs=["x" * 37]), tmp_path / "b.uff")


# -- extreme values: bit for bit in the binary formats -----------------------------------------
@pytest.mark.parametrize(("name", "options"), [
    ("a.npz", {}), ("a.npz", {"layout": "freq_out_in"}), ("a.mat", {}),
    ("a.mat", {"version": "7.3"}), ("a.csv", {}),
])
def test_extreme_values_round_trip_exactly(tmp_path: Path, name: str,
                                           options: dict[str, str]) -> None:
    tiny = float(np.nextafter(0.0, 1.0))
    H = np.array([tiny - 0.0j, complex(-0.0, -tiny), 1.7976931348623157e308 - 1e308j,
                  -1e-308 + 2.2250738585072014e-308j]).reshape(1, 1, 4)
    frf = FRF([0.0, 1e-300, 1.0, 1e300], H, std=np.array([0.0, tiny, 1e308, 1.5]).reshape(H.shape),
              coherence=np.array([[0.0, 1.0, 1e-320, 0.5]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fd.save(frf, tmp_path / name, **options)
        back = fd.load(tmp_path / name)
    for attr in ("freq", "H", "std", "coherence"):
        assert _bits(getattr(back, attr)) == _bits(getattr(frf, attr)), attr


# -- paths and options --------------------------------------------------------------------------
def test_force_must_be_a_bool(tmp_path: Path) -> None:
    # force="no" was taken as true and overwrote the file
    fd.save(_frf(), tmp_path / "a.npz")
    before = (tmp_path / "a.npz").read_bytes()
    with pytest.raises(TypeError, match=r"force must be True or False, got 'no'"):
        fd.save(_frf(["v"]), tmp_path / "a.npz", force="no")  # type: ignore[arg-type]
    assert (tmp_path / "a.npz").read_bytes() == before
    fd.save(_frf(["v"]), tmp_path / "a.npz", force=np.bool_(True))  # type: ignore[arg-type]


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv", ".uff"])
def test_long_file_name_is_written(tmp_path: Path, suffix: str) -> None:
    # a 255-byte name is valid, but the temporary file's name (the name plus 18 characters)
    # was not: OSError 'File name too long'
    path = tmp_path / ("x" * (255 - len(suffix)) + suffix)
    fd.save(_frf(), path)
    assert fd.load(path) == _frf()
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    wide = tmp_path / ("é" * 60 + suffix)  # 120 characters, 120 + bytes
    fd.save(_frf(), wide)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, wide.name])


@pytest.mark.parametrize(("name", "options", "target"), [
    ("a.npz", {}, "numpy.savez"), ("a.mat", {}, "scipy.io.savemat"),
    ("a.mat", {"version": "7.3"}, "h5py.File"), ("a.uff", {}, "pyuff.UFF"),
])
def test_failing_writer_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       name: str, options: dict[str, str], target: str) -> None:
    module, attr = target.rsplit(".", 1)
    import importlib

    mod = importlib.import_module(module)

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    fd.save(_frf(), tmp_path / name, **options)
    before = (tmp_path / name).read_bytes()
    monkeypatch.setattr(mod, attr, broken)
    with pytest.raises((OSError, ValueError), match="disk full"):
        fd.save(_frf(["v"]), tmp_path / name, **options)
    assert [p.name for p in tmp_path.iterdir()] == [name]
    assert (tmp_path / name).read_bytes() == before


def test_atomic_path_interrupted_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "a.csv"
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise KeyboardInterrupt
    assert not os.listdir(tmp_path)


# -- tables -------------------------------------------------------------------------------------
def test_jsonable_non_finite_numpy_floats_are_strings(tmp_path: Path) -> None:
    from frfdecouple.io import jsonable, restore_floats, write_json

    # np.float64('nan') and NaN inside arrays were passed on as floats: write_json (strict)
    # raised "Out of range float values are not JSON compliant"
    value = {"s": np.float64("nan"), "f32": np.float32("-inf"), "a": np.array([[1.0, np.inf]]),
             "c": np.array([1 + 1j, complex(np.nan, 2.0)]), "o": np.array([np.nan, "x"], object),
             "ok": np.array([0.5, -0.0])}
    out = jsonable(value)
    assert out == {"s": "nan", "f32": "-inf", "a": [[1.0, "inf"]],
                   "c": {"real": [1.0, "nan"], "imag": [1.0, 2.0]}, "o": ["nan", "x"],
                   "ok": [0.5, -0.0]}
    write_json(out, tmp_path / "a.json")
    import json

    back = restore_floats(json.loads((tmp_path / "a.json").read_text()))
    assert np.isnan(back["s"]) and back["a"][0][1] == np.inf


@pytest.mark.parametrize("second", [{"a": 1}, {"a": 1, "b": 2, "c": 3}, {"a": 1, "c": 2}])
def test_write_csv_rows_refuses_rows_with_other_keys(tmp_path: Path,
                                                     second: dict[str, int]) -> None:
    from frfdecouple.io import write_csv_rows

    # a row without 'b' was written with an empty cell, without a word
    with pytest.raises(ValueError, match=r"a\.csv.*row 1 has the keys"):
        write_csv_rows([{"a": 0, "b": 0}, second], tmp_path / "a.csv")
    assert not list(tmp_path.iterdir())
    write_csv_rows([{"a": 0, "b": None}, {"b": "x,y\n", "a": float("nan")}], tmp_path / "b.csv")
    assert (tmp_path / "b.csv").read_text() == 'a,b\n0,\nnan,"x,y\n"\n'


def test_binary_uff_write_leaks_no_resource_warning(tmp_path: Path) -> None:
    # pyuff's binary writer reopens the file and never closes it: a ResourceWarning each write
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fd.save(_frf(), tmp_path / "a.uff", binary=True)
        fd.save(_frf(), tmp_path / "b.uff")
    assert [str(w.message) for w in caught] == []
    assert fd.load(tmp_path / "a.uff") == _frf()


@pytest.mark.parametrize(("name", "options"), [
    ("a.npz", {}), ("a.mat", {}), ("a.mat", {"version": "7.3"}), ("a.csv", {}), ("a.uff", {}),
])
def test_name_with_a_lone_surrogate_is_refused(tmp_path: Path, name: str,
                                               options: dict[str, str]) -> None:
    # os.fsdecode of undecodable bytes gives '\udc80': NPZ wrote a file load() calls corrupt,
    # MAT v5 and CSV escaped with UnicodeEncodeError, UFF with 'Error writing data-set #58'
    with pytest.raises(ValueError, match=r"signal name 'a\\udc80' is not valid Unicode"):
        fd.save(_frf(["a\udc80"]), tmp_path / name, **options)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["a.npz", "a.csv", "a.mat"])
def test_overwritten_file_keeps_its_permissions(tmp_path: Path, name: str) -> None:
    # the atomic rename replaced a private (0600) file by a new one with 0666 less the umask
    path = tmp_path / name
    fd.save(_frf(), path)
    os.chmod(path, 0o600)
    fd.save(_frf(["v"]), path)
    assert (path.stat().st_mode & 0o777) == 0o600
    assert fd.load(path).inputs == ("v",)
    fresh = tmp_path / ("new" + name)
    old_umask = os.umask(0o022)
    try:
        fd.save(_frf(), fresh)
    finally:
        os.umask(old_umask)
    assert (fresh.stat().st_mode & 0o777) == 0o644


def test_uff_binary_takes_a_numpy_bool(tmp_path: Path) -> None:
    # binary=np.bool_(True) (from a numpy mask or table) gave "binary must be True or False,
    # got True"
    fd.save(_frf(), tmp_path / "a.uff", binary=np.bool_(True))
    assert fd.load(tmp_path / "a.uff") == _frf()
    with pytest.raises(TypeError, match=r"binary must be True or False, got 1"):
        fd.save(_frf(), tmp_path / "b.uff", binary=1)


def test_csv_magphase_magnitude_beyond_float64_is_refused(tmp_path: Path) -> None:
    # |1.7e308 + 1.7e308j| overflows: the file held 'inf' and load() refused it
    frf = FRF([1.0, 2.0], np.array([[[1.0, 1.7e308 + 1.7e308j]]]))
    with pytest.raises(ValueError, match=r"form='magphase' cannot store \|H\[y1,u1\]\| at 2 Hz"):
        fd.save(frf, tmp_path / "a.csv", form="magphase")
    assert not list(tmp_path.iterdir())
    fd.save(frf, tmp_path / "a.csv")  # form="reim": exact
    assert _bits(fd.load(tmp_path / "a.csv").H) == _bits(frf.H)
    edge = FRF([1.0, 2.0], np.array([[[1.7e308 + 0j, -5e-324j]]]))
    fd.save(edge, tmp_path / "b.csv", form="magphase")
    assert fd.load(tmp_path / "b.csv").H[0, 0, 0] == 1.7e308


def test_read_only_folder_names_the_target(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the PermissionError named the hidden temporary file ('.a.npz.3f2a....tmp.npz'), not the
    # file asked for (simulated: the tests may run as root, for whom chmod does not bite)
    real_open = os.open

    def read_only(path: str | os.PathLike[str], flags: int, mode: int = 0o777) -> int:
        if Path(path).parent == tmp_path and flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, mode)

    monkeypatch.setattr(os, "open", read_only)
    target = tmp_path / "a.npz"
    with pytest.raises(PermissionError, match=r"cannot write '.*a\.npz': no file can be created "
                                              r"in its folder .*Permission denied"):
        fd.save(_frf(), target)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fmt, kw, what", [
    ("npz", {}, r"a zip archive \(an \.npz file\?\): load it with format='npz'"),
    ("mat", {"version": "5"}, r"a MAT-file \(v5 to v7\): load it with format='mat'"),
    ("mat", {"version": "7.3"}, r"an HDF5 file \(a MAT-file v7\.3\?\): load it with format='mat'"),
])
def test_a_binary_file_under_a_csv_name_says_what_it_is(tmp_path, fmt, kw, what):
    """save(frf, "b.csv", format="npz") writes a zip under a .csv name (format= overrides the
    extension); load("b.csv") said only "not a UTF-8 text (CSV) file". It names the format
    now, and format= reads it."""
    frf = fd.examples.paper_example(n_freq=20).frf
    path = tmp_path / "b.csv"
    fd.save(frf, path, format=fmt, **kw)
    with pytest.raises(ValueError, match=r"is not a UTF-8 text \(CSV\) file .*; it is " + what):
        fd.load(path)
    np.testing.assert_array_equal(fd.load(path, format=fmt).H, frf.H)
