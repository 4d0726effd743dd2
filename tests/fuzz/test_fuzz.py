"""Untrusted files: no input may crash, hang or exhaust the process (issue 13).

The fuzz test runs a few hundred structure-aware mutants of every format in a
worker process (``fuzz_harness.py``) and fails on any crash, hang or undocumented
exception; the regression files under ``tests/data/fuzz/`` (minimised
crashers of SciPy's MAT reader) must each give a clean error; resource bombs
are refused before allocation; MAT v7.3 files may not reach other files.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io

import frfdecouple as fd
from frfdecouple.io._limits import DEFAULT_MAX_BYTES

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import fuzz_harness as harness  # noqa: E402

REGRESSIONS = sorted(p for p in (HERE.parent / "data" / "fuzz").iterdir()
                     if p.suffix in (".mat", ".npz", ".csv", ".uff", ".json"))


@pytest.fixture(scope="module")
def worker() -> harness.Worker:
    w = harness.Worker()
    yield w
    w.close()


# -- the fuzz suite ---------------------------------------------------------------------------
@pytest.mark.slow
def test_fuzz_every_format(tmp_path: Path) -> None:
    """300 mutants per format: no crash, hang or undocumented error; >= 30 % reach decoding."""
    tallies = harness.campaign(tmp_path, per_format=300, seed=0)
    failures = {k: t.failures[:3] for k, t in tallies.items() if t.failures}
    assert not failures, failures
    shares = {k: round(t.decoded_share, 3) for k, t in tallies.items()}
    assert all(s >= 0.30 for s in shares.values()), shares
    assert all(t.counts.get("refused", 0) > 0 for t in tallies.values())  # the mutators bite
    assert all(t.n == 300 for t in tallies.values())


def test_seeds_load(tmp_path: Path) -> None:
    """The seeds are valid files: the worker loads each one."""
    seeds = harness.write_seeds(tmp_path)
    w = harness.Worker()
    try:
        results = {k: w.load(p, k) for k, p in seeds.items()}
    finally:
        w.close()
    assert all(r["status"] == "ok" and r["decoded"] for r in results.values()), results


@pytest.mark.slow
def test_worker_survives_a_crash_and_a_hang(tmp_path: Path) -> None:
    seeds = harness.write_seeds(tmp_path)
    w = harness.Worker(hang_s=5.0)
    try:
        assert w.load(tmp_path, "_selftest_crash")["status"] == "crash"
        assert w.load(seeds["npz"], "npz")["status"] == "ok"  # a fresh worker took over
        assert w.load(tmp_path, "_selftest_hang")["status"] == "hang"
        assert w.load(seeds["csv"], "csv")["status"] == "ok"
        assert w.restarts == 2
    finally:
        w.close()


@pytest.mark.parametrize("path", REGRESSIONS, ids=[p.name for p in REGRESSIONS])
def test_regression_file_gives_a_clean_error(path: Path, worker: harness.Worker) -> None:
    """Each file crashed the process (``mat5-*``: signal 11 or 7 in ``scipy.io.loadmat``) or
    raised an undocumented error (``npz-*``: SystemError); now a ValueError naming it."""
    result = worker.load(path, "json" if path.suffix == ".json" else path.suffix[1:])
    assert result["status"] in ("refused", "ok"), result
    if result["status"] == "refused":
        assert "ValueError" in result["detail"] and path.name in result["detail"]


def test_regression_files_are_there() -> None:
    assert len(REGRESSIONS) >= 7


def test_regression_segfault_message() -> None:
    path = HERE.parent / "data" / "fuzz" / "mat5-real-part-type-0.mat"
    with pytest.raises(ValueError, match=r"mat5-real-part-type-0.mat' is not a readable "
                                         r"MAT-file: variable 'x': numeric data of type 0"):
        fd.load(path)


def test_dropped_variable_becomes_a_placeholder() -> None:
    """A variable of a class never read (here a corrupt one) is not handed to SciPy."""
    from frfdecouple.io._mat import _Unsupported, read_mat_variables

    v = read_mat_variables(HERE.parent / "data" / "fuzz" / "mat5-crash-in-dropped-variable.mat")
    assert isinstance(v["inputs"], _Unsupported) and v["H"].shape == (2, 2, 6)


# -- resource bombs -----------------------------------------------------------------------------
def _mat5_huge(tmp: Path, compressed: bool = False) -> Path:
    """A MAT v5 file whose double array declares 10^6 x 10^6 = 10^12 elements."""
    name = b"H"
    body = (struct.pack("<II", 6, 8) + struct.pack("<II", 6, 0)  # flags: double
            + struct.pack("<II", 5, 8) + struct.pack("<ii", 10**6, 10**6)
            + struct.pack("<HH", 1, len(name)) + name.ljust(4, b"\0")
            + struct.pack("<II", 9, 0))
    element = struct.pack("<II", 14, len(body)) + body
    if compressed:
        packed = zlib.compress(element)
        element = struct.pack("<II", 15, len(packed)) + packed
    header = b"MATLAB 5.0 MAT-file".ljust(116, b" ") + b"\0" * 8 + b"\x00\x01IM"
    p = tmp / "huge.mat"
    p.write_bytes(header + element)
    return p


def _refused_small(call, match: str) -> None:  # type: ignore[no-untyped-def]
    """``call`` raises ValueError matching ``match`` with < 100 MB allocated on the way."""
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=match):
            call()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100e6, peak


@pytest.mark.parametrize("compressed", [False, True])
def test_mat5_header_of_1e12_elements_is_refused(tmp_path: Path, compressed: bool) -> None:
    p = _mat5_huge(tmp_path, compressed)
    _refused_small(lambda: fd.load(p), r"huge.mat': a 1000000x1000000 array declares "
                                       r"8,000,000,000,000 bytes, more than max_bytes=")


def test_mat4_header_of_1e12_elements_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "huge4.mat"
    p.write_bytes(struct.pack("<5i", 0, 10**6, 10**6, 0, 2) + b"H\0" + b"\0" * 64)
    _refused_small(lambda: fd.load(p), r"huge4.mat': matrix 1 \(1000000x1000000\) declares")


def test_npz_member_claiming_terabytes_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "huge.npz"
    fd.save(harness._frf(), p)
    with zipfile.ZipFile(p) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1, complex))
    header["shape"] = (10**6, 10**6)
    buf = __import__("io").BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    members["H.npy"] = buf.getvalue() + b"\0" * 4096
    with zipfile.ZipFile(p, "w") as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    _refused_small(lambda: fd.load(p), r"huge.npz': member 'H' declares a \(1000000, 1000000\) "
                                       r"complex128 array \(16,000,000,000,000 bytes\)")


def test_npz_member_whose_zip_entry_claims_8_gb_is_refused(tmp_path: Path) -> None:
    """The zip directory's declared size counts before anything is read."""
    p = tmp_path / "bomb.npz"
    fd.save(harness._frf(), p)
    raw = bytearray(p.read_bytes())
    cd = raw.rfind(b"PK\x01\x02")  # the last central-directory entry: patch its size
    struct.pack_into("<I", raw, cd + 24, 0xFFFFFFF0)
    p.write_bytes(bytes(raw))
    _refused_small(lambda: fd.load(p, max_bytes=1 << 30), r"bomb.npz': the archive's 4 "
                                                          r"member\(s\) declares")


@pytest.mark.slow
def test_decompression_bombs_are_refused(tmp_path: Path) -> None:
    """300 MB of zeros, deflated to about 300 kB, in a compressed MAT and an NPZ member."""
    zeros = np.zeros((1, 1, 300 << 17))  # 300 MiB / 8 bytes, as doubles
    mat = tmp_path / "bomb.mat"
    scipy.io.savemat(mat, {"H": zeros, "freq": np.arange(1.0, 2.0)}, do_compression=True)
    assert mat.stat().st_size < 2 << 20
    _refused_small(lambda: fd.load(mat, max_bytes=64 << 20),
                   r"bomb.mat': a compressed variable declares \d")
    npz = tmp_path / "bomb.npz"
    np.savez_compressed(npz, H=zeros, freq=np.arange(1.0, 2.0))
    _refused_small(lambda: fd.load(npz, max_bytes=64 << 20),
                   r"bomb.npz': the archive's 2 member\(s\) declares")


def test_hdf5_dataset_of_1e12_elements_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "huge73.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        ds = f.create_dataset("H", shape=(10**6, 10**6), dtype="<f8", chunks=(64, 64))
        ds.attrs["MATLAB_class"] = np.bytes_("double")
    with open(p, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file".ljust(124, b" ") + b"\x00\x02IM")
    _refused_small(lambda: fd.load(p), r"huge73.mat': dataset '/H' \(shape \(1000000, 1000000\)\)"
                                       r" declares 8,000,000,000,000 bytes")


def test_max_bytes_admits_the_largest_benchmark_plant() -> None:
    plant = 64 * 64 * 10**4 * 16  # complex H
    assert DEFAULT_MAX_BYTES >= plant + plant // 2 + 64 * 64 * 8  # with std and coherence


def test_max_bytes_bounds_are_exact(tmp_path: Path) -> None:
    p = tmp_path / "plant.mat"
    frf = harness._frf()
    scipy.io.savemat(p, {"H": frf.H, "freq": frf.freq}, do_compression=False)
    size = p.stat().st_size
    assert fd.load(p, max_bytes=size) == fd.FRF(frf.freq, frf.H)
    with pytest.raises(ValueError, match=rf"plant.mat': the file declares {size:,} bytes, more "
                                         rf"than max_bytes={size - 1:,} "):
        fd.load(p, max_bytes=size - 1)
    z = tmp_path / "plantz.mat"
    scipy.io.savemat(z, {"H": np.ones((2, 2, 600), complex), "freq": np.arange(1.0, 601.0)},
                     do_compression=True)
    zsize = z.stat().st_size
    assert zsize < 4000
    with pytest.raises(ValueError, match=rf"plantz.mat': a compressed variable declares [\d,]+ "
                                         rf"bytes, more than max_bytes={zsize:,} "):
        fd.load(z, max_bytes=zsize)  # the file passes, its inflated data does not
    assert fd.load(z, max_bytes=1 << 20).n_freq == 600


@pytest.mark.parametrize("value, exc, match", [
    (0, ValueError, r"max_bytes must be >= 1 \(bytes\), got 0"),
    (1.5, TypeError, r"max_bytes must be an integer number of bytes, got 1.5"),
    (True, TypeError, r"max_bytes must be an integer number of bytes, got True"),
])
def test_bad_max_bytes(tmp_path: Path, value: object, exc: type, match: str) -> None:
    p = tmp_path / "plant.npz"
    fd.save(harness._frf(), p)
    with pytest.raises(exc, match=match):
        fd.load(p, max_bytes=value)


def test_cli_max_bytes(tmp_path: Path) -> None:
    p = tmp_path / "plant.npz"
    fd.save(harness._frf(), p)
    proc = subprocess.run([sys.executable, "-m", "frfdecouple", "analyze", str(p),
                           "--max-bytes", "1K"], capture_output=True, text=True, check=False)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "more than max_bytes=1,024" in lines[0] and lines[0].startswith("error: ")
    ok = subprocess.run([sys.executable, "-m", "frfdecouple", "analyze", str(p),
                         "--max-bytes", "2G"], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr


def test_cli_max_bytes_rejects_nonsense() -> None:
    from frfdecouple.cli import main

    assert main(["analyze", "x.npz", "--max-bytes", "lots"]) == 2


# -- MAT v7.3 reach -------------------------------------------------------------------------------
def _v73(p: Path) -> None:
    with open(p, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file".ljust(124, b" ") + b"\x00\x02IM")


def test_hdf5_external_link_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "secret.h5"
    with h5py.File(other, "w") as f:
        f["H"] = np.ones((2, 2, 3))
    p = tmp_path / "link.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        f["freq"] = np.arange(1.0, 4.0)
        f["H"] = h5py.ExternalLink(str(other), "/H")
    _v73(p)
    with pytest.raises(ValueError, match=r"link.mat': 'H' is an external link to .*secret.h5"):
        fd.load(p)


def test_hdf5_external_storage_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "raw.bin"
    other.write_bytes(np.ones(12).tobytes())
    p = tmp_path / "ext.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        f["freq"] = np.arange(1.0, 4.0)
        f.create_dataset("H", shape=(3, 2, 2), dtype="<f8", external=[(str(other), 0, 96)])
    _v73(p)
    with pytest.raises(ValueError, match=r"ext.mat': dataset '/H' keeps its data in external "
                                         r"file\(s\)"):
        fd.load(p)


def test_hdf5_virtual_dataset_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "src.h5"
    with h5py.File(other, "w") as f:
        f["data"] = np.ones((3, 2, 2))
    p = tmp_path / "vds.mat"
    layout = h5py.VirtualLayout(shape=(3, 2, 2), dtype="<f8")
    layout[:] = h5py.VirtualSource(str(other), "data", shape=(3, 2, 2))
    with h5py.File(p, "w", userblock_size=512) as f:
        f["freq"] = np.arange(1.0, 4.0)
        f.create_virtual_dataset("H", layout)
    _v73(p)
    with pytest.raises(ValueError, match=r"vds.mat': dataset '/H' is a virtual dataset"):
        fd.load(p)


# -- exceptions of the parsers, mapped -------------------------------------------------------------
def test_npz_unknown_compression_method(tmp_path: Path) -> None:
    p = tmp_path / "method.npz"
    fd.save(harness._frf(), p)
    raw = bytearray(p.read_bytes())
    cd = raw.rfind(b"PK\x01\x02")
    struct.pack_into("<H", raw, cd + 10, 99)  # compression method 99 (AES): NotImplementedError
    p.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"method.npz.*(compression method 99|not a readable "
                                         r"\.npz file)"):
        fd.load(p)


def test_npy_header_token_error(tmp_path: Path) -> None:
    p = tmp_path / "token.npz"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("H.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': '''\n")
        zf.writestr("freq.npy", b"")
    with pytest.raises(ValueError, match=r"token.npz' is not a readable \.npz file"):
        fd.load(p)


@pytest.mark.parametrize("text, match", [
    ("[" * 100_000 + "]" * 100_000, r"nested (too deeply|deeper than 64)"),
    ("[" * 70 + "]" * 70, r"nested deeper than 64 levels"),
    ("1" * 5000, r"is not usable JSON \(Exceeds the limit"),
    ("\udcff", r"is not UTF-8 JSON"),
])
def test_result_json_faults(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "result.json"
    p.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(ValueError, match=match):
        fd.load_decoupling(p)


def test_result_json_wrong_types_name_the_file(tmp_path: Path) -> None:
    p = tmp_path / "result.json"
    fd.apply(harness._frf(), np.eye(2), np.eye(2)).save(p)
    doc = json.loads(p.read_text())
    doc["band"] = [{"a": 1}, 2]
    p.write_text(json.dumps(doc))
    with pytest.raises((ValueError, TypeError), match=r"result.json"):
        fd.load_decoupling(p)


def test_time_record_npz_bomb_is_refused(tmp_path: Path) -> None:
    from frfdecouple.io._records import read_time_record

    p = tmp_path / "rec.npz"
    np.savez_compressed(p, u=np.zeros(1 << 22), y=np.zeros(1 << 22))
    with pytest.raises(ValueError, match=r"rec.npz': the archive's 2 member\(s\) declares"):
        read_time_record(p, u="u", y="y", max_bytes=1 << 20)


def test_errors_doc_has_the_untrusted_sections() -> None:
    """docs/errors.md carries report.py's sections with campaign.json's counts (regenerate it)."""
    import fuzz_report as report

    doc = (HERE.parents[1] / "docs" / "errors.md").read_text(encoding="utf-8")
    assert report.render() in doc


# -- the v7.3 child process -----------------------------------------------------------------------
def _n_freq(path: str) -> int:
    return int(fd.load(path).n_freq)


def test_v73_child_from_an_unguarded_script(tmp_path: Path) -> None:
    """A script without ``if __name__ == "__main__"`` is not run again by the child."""
    p = tmp_path / "plant.mat"
    fd.save(harness._frf(), p, version="7.3")
    script = tmp_path / "script.py"
    script.write_text(f"import frfdecouple as fd\nprint('ran', fd.load({str(p)!r}).n_freq)\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["ran 6"]


def test_v73_in_a_daemonic_pool_worker(tmp_path: Path) -> None:
    """Pool workers may not start children: the file is parsed in the worker itself."""
    import multiprocessing

    p = tmp_path / "plant.mat"
    fd.save(harness._frf(), p, version="7.3")
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        assert pool.map(_n_freq, [str(p)]) == [6]


def test_v73_child_crash_is_an_error(tmp_path: Path) -> None:
    """A child that dies (here: os.abort, signal 6) becomes a ValueError naming the file."""
    import os

    from frfdecouple.io._sandbox import run_isolated

    p = tmp_path / "x.mat"
    p.write_bytes(b"x")
    with pytest.raises(ValueError, match=r"x.mat' is not a readable thing: its parser crashed "
                                         r"\(signal 6"):
        run_isolated(os.abort, (), p, "thing", 1 << 20)
