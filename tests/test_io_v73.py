"""MAT v7.3 reading in the child process: every kind of dataset arrives as it is on disk.

The child (``io/_h5child.py``, run by ``io/_sandbox.py``) reads the arrays into
one shared buffer the parent maps; these tests pin the values (bit for bit)
and dtypes for the element types, byte orders, storage layouts and shapes a
MAT v7.3 file can hold, the same result without the child, what the child
imports, and that the buffer file is gone after a load or a refusal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.io import _mat, _sandbox
from frfdecouple.io._mat import _Unsupported, read_mat_variables

RNG = np.random.default_rng(7)


def _write(path: Path, datasets: dict[str, tuple[Any, str, dict[str, Any]]]) -> None:
    """Datasets ``name: (data, MATLAB class, create_dataset options)`` as MATLAB lays them out."""
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, (data, cls, options) in datasets.items():
            ds = f.create_dataset(name, data=data, **options)
            ds.attrs["MATLAB_class"] = np.bytes_(cls)
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file".ljust(124, b" ") + b"\x00\x02IM")


def _pair(z: np.ndarray, part: str) -> np.ndarray:
    out = np.empty(z.shape, dtype=[("real", part), ("imag", part)])
    out["real"], out["imag"] = z.real, z.imag
    return out


def _cases() -> dict[str, tuple[Any, str, dict[str, Any], np.ndarray]]:
    """name: (data on disk, class, options, the variable expected: the transpose, as MATLAB)."""
    z = RNG.standard_normal((40, 3, 2)) + 1j * RNG.standard_normal((40, 3, 2))
    x = RNG.standard_normal((5, 7))
    ints = RNG.integers(-300, 300, (4, 6)).astype("<i2")
    swapped = np.empty(3, dtype=[("imag", "<f8"), ("real", "<f8")])  # fields in the other order
    swapped["real"], swapped["imag"] = [1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]
    return {
        "zc": (_pair(z, "<f8"), "double", {}, z.T),
        "zchunked": (_pair(z, "<f8"), "double", {"chunks": (8, 3, 2), "compression": "gzip"},
                     z.T),
        "z32": (_pair(z.astype(np.complex64), "<f4"), "single", {}, z.astype(np.complex64).T),
        "zbig": (_pair(z, ">f8"), "double", {}, z.T),
        "zint": (_pair(ints + 1j * ints[::-1], "<i2"), "int16", {},
                 (ints + 1j * ints[::-1]).astype(np.complex64).T),
        "zswapped": (swapped, "double", {}, np.array([1 - 1j, 2 - 2j, 3 - 3j])),
        "x": (x, "double", {}, x.T),
        "xbig": (x.astype(">f8"), "double", {"chunks": (2, 7)}, x.T),
        "i16": (ints, "int16", {}, ints.T),
        "u8": (np.arange(12, dtype=np.uint8).reshape(3, 4), "uint8", {},
               np.arange(12, dtype=np.uint8).reshape(3, 4).T),
        "logical": (np.array([[1, 0, 1]], np.uint8), "logical", {},
                    np.array([[1], [0], [1]], np.uint8)),
        "scalar": (np.float64(2.5), "double", {}, np.array(2.5)),
        "zscalar": (_pair(np.array(1.5 - 0.5j), "<f8"), "double", {}, np.array(1.5 - 0.5j)),
        "zerosize": (np.zeros((0, 4)), "double", {}, np.zeros((4, 0))),
    }


def test_every_kind_of_dataset_arrives_bit_for_bit(tmp_path: Path) -> None:
    cases = _cases()
    p = tmp_path / "kinds.mat"
    _write(p, {k: (d, c, o) for k, (d, c, o, _e) in cases.items()})
    got = read_mat_variables(p)
    assert set(got) == set(cases)
    for name, (_d, _c, _o, expected) in cases.items():
        value = got[name]
        assert value.shape == expected.shape, name
        assert value.dtype == expected.dtype.newbyteorder("="), (name, value.dtype)
        assert np.array_equal(value, expected), name


def test_in_process_reading_gives_the_same_variables(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Where no child can be forked (Windows), the same reader runs in the process."""
    cases = _cases()
    p = tmp_path / "kinds.mat"
    _write(p, {k: (d, c, o) for k, (d, c, o, _e) in cases.items()})
    child = read_mat_variables(p)
    monkeypatch.setattr(_mat, "run_isolated", _sandbox._in_process)
    here = read_mat_variables(p)
    assert set(here) == set(child)
    for name in child:
        assert here[name].dtype == child[name].dtype and np.array_equal(here[name], child[name])


def test_in_process_refusals_are_the_documented_errors(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "huge.mat"
    _write(p, {"H": (None, "double", {"shape": (10**6, 10**6), "dtype": "<f8",
                                      "chunks": (64, 64)})})
    monkeypatch.setattr(_mat, "run_isolated", _sandbox._in_process)
    with pytest.raises(ValueError, match=r"huge.mat': dataset '/H' \(shape \(1000000, 1000000\)\) "
                                         r"declares 8,000,000,000,000 bytes, more than"):
        read_mat_variables(p)
    whole = tmp_path / "whole.mat"
    fd.save(fd.FRF(np.arange(1.0, 9.0), np.ones((2, 2, 8))), whole, version="7.3")
    bad = tmp_path / "bad.mat"
    bad.write_bytes(whole.read_bytes()[:whole.stat().st_size // 2])
    with pytest.raises(ValueError, match=r"bad.mat' is not a readable MAT-file v7.3 / HDF5 file "
                                         r"\(corrupt or truncated\? "):
        read_mat_variables(bad)


def test_unconverted_kinds_are_placeholders(tmp_path: Path) -> None:
    p = tmp_path / "odd.mat"
    other = np.zeros(3, dtype=[("a", "<f8"), ("b", "<f8")])
    _write(p, {"fh": (np.zeros((1, 4), np.uint32), "function_handle", {}),
               "rec": (other, "double", {}),
               "freq": (np.arange(1.0, 4.0)[None, :], "double", {})})
    got = read_mat_variables(p)
    assert isinstance(got["fh"], _Unsupported) and got["fh"].kind == "function_handle"
    assert isinstance(got["rec"], _Unsupported) and got["rec"].kind == "compound"
    assert np.array_equal(got["freq"], np.arange(1.0, 4.0)[:, None])


def test_the_child_imports_neither_scipy_nor_frfdecouple(tmp_path: Path) -> None:
    p = tmp_path / "x.mat"
    p.write_bytes(b"x")
    modules, _buffer = _sandbox.run_isolated(eval, ("sorted(__import__('sys').modules)",), p,
                                             "thing", 1 << 20)
    assert "h5py" in modules and "numpy" in modules
    assert not [m for m in modules if m.split(".")[0] in ("scipy", "frfdecouple", "matplotlib")]


@pytest.mark.parametrize("case", ["loaded", "refused"])
def test_the_buffer_file_is_removed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    case: str) -> None:
    names: list[str] = []

    def name_here() -> str:
        names.append(str(tmp_path / f"buffer-{len(names)}"))
        return names[-1]

    monkeypatch.setattr(_sandbox, "_shared_name", name_here)
    p = tmp_path / "plant.mat"
    frf = fd.FRF(np.arange(1.0, 9.0), RNG.standard_normal((2, 2, 8)) + 0j)
    fd.save(frf, p, version="7.3")
    if case == "loaded":
        assert fd.load(p) == frf
    else:  # the first dataset is booked, the second over the bound: refused in the child
        _write(p, {"a": (np.ones((4, 4)), "double", {}),
                   "b": (None, "double", {"shape": (10**6, 10**6), "dtype": "<f8",
                                          "chunks": (64, 64)})})
        with pytest.raises(ValueError, match="declares 8,000,000,000,128 bytes, more than "):
            fd.load(p)
    assert len(names) == 1 and not Path(names[0]).exists()


# -- the server and its spare children -------------------------------------------------------
def _plant(tmp_path: Path, name: str = "plant.mat") -> tuple[Path, fd.FRF]:
    p = tmp_path / name
    frf = fd.FRF(np.arange(1.0, 9.0), RNG.standard_normal((2, 2, 8)) + 0j)
    fd.save(frf, p, version="7.3")
    return p, frf


def test_a_crash_leaves_the_next_load_working(tmp_path: Path) -> None:
    import os

    p, frf = _plant(tmp_path)
    with pytest.raises(ValueError, match=r"plant.mat' is not a readable thing: its parser "
                                         r"crashed \(signal 6; corrupt file\?\)"):
        _sandbox.run_isolated(os.abort, (), p, "thing", 1 << 20)
    assert fd.load(p) == frf


def test_a_hang_is_stopped_and_the_next_load_works(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    p, frf = _plant(tmp_path)
    fd.load(p)
    server = _sandbox._server
    assert server is not None
    monkeypatch.setattr(_sandbox, "TIME_LIMIT_S", 0.5)
    with pytest.raises(ValueError, match=r"plant.mat' is not a readable thing: reading it took "
                                         r"more than \d+ s \(corrupt\?\)"):
        _sandbox.run_isolated(time.sleep, (60,), p, "thing", 1 << 20)
    assert server.proc.poll() is not None  # that server (and its hung child) were stopped
    monkeypatch.undo()
    assert fd.load(p) == frf


def test_threads_share_the_server(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    plants = [_plant(tmp_path, f"p{k}.mat") for k in range(4)]
    with ThreadPoolExecutor(4) as pool:
        loaded = list(pool.map(lambda pf: fd.load(pf[0]), plants * 3))
    assert loaded == [frf for _p, frf in plants * 3]


def _load_n_freq(path: str) -> int:
    return fd.load(path).n_freq


def test_a_forked_process_starts_its_own_server(tmp_path: Path) -> None:
    import multiprocessing

    p, frf = _plant(tmp_path)
    fd.load(p)  # this process's server exists before the fork
    with multiprocessing.get_context("fork").Pool(2) as pool:
        assert pool.map(_load_n_freq, [str(p)] * 4) == [8] * 4
    assert fd.load(p) == frf  # and is still this process's


def test_the_server_ends_with_its_process(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys
    import time

    p, _frf = _plant(tmp_path)
    code = ("import sys, frfdecouple as fd; from frfdecouple.io import _sandbox; "
            "fd.load(sys.argv[1]); print(_sandbox._server.proc.pid)")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True,
                         check=True)
    pid = int(out.stdout)
    for _ in range(200):  # it sees the socket close and exits: wait for it, at most 20 s
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_the_child_has_an_alarm_of_its_own(tmp_path: Path) -> None:
    """Should this process die while a child hangs, the child's alarm still ends it."""
    import signal

    p, _frf = _plant(tmp_path)
    remaining, _buffer = _sandbox.run_isolated(signal.alarm, (0,), p, "thing", 1 << 20)
    assert 0 < remaining <= int(_sandbox.TIME_LIMIT_S) + 5
