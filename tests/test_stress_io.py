"""Hostile files found by adversarial testing of the readers: each loads or gives the
documented error quickly, within bounded memory, without a warning.

Every file is built here, small, but shaped so that the reader before its fix
hung (quadratic or exponential work), allocated far more than the file holds,
escaped with an undocumented exception, or refused a valid file.
"""

from __future__ import annotations

import contextlib
import io
import json
import struct
import time
import tracemalloc
import warnings
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from numpy.lib import format as npy

import frfdecouple as fd
from frfdecouple.cli import main
from frfdecouple.io import load_transforms

# -- helpers ------------------------------------------------------------------------------------
#: CPU seconds (this process) a block may take: a guard against hangs (the defects these tests
#: pin took minutes, or never ended), not a speed measurement. Speed is measured by the
#: benchmarks (BENCHMARKS.md); a wall-clock bound of 1.5 s here failed on a loaded machine.
HANG_GUARD_S = 30.0


@contextlib.contextmanager
def bounded(megabytes: float | None = None) -> Iterator[None]:
    """The block must end within :data:`HANG_GUARD_S` of CPU time, issue no warning and, with
    ``megabytes``, peak below that much (traced by ``tracemalloc``: deterministic)."""
    if megabytes is not None:
        tracemalloc.start()
    t0 = time.process_time()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no NumPy / h5py warning may leak
            yield
        if megabytes is not None:
            peak = tracemalloc.get_traced_memory()[1] / 1e6
            assert peak < megabytes, f"peak {peak:.0f} MB"
    finally:
        if megabytes is not None:
            tracemalloc.stop()
    elapsed = time.process_time() - t0
    assert elapsed < HANG_GUARD_S, f"took {elapsed:.2f} s of CPU time"


def _tag(mdtype: int, data: bytes) -> bytes:
    return struct.pack("<II", mdtype, len(data)) + data + b"\0" * (-len(data) % 8)


def _mat5(*elements: bytes) -> bytes:
    head = b"MATLAB 5.0 MAT-file".ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100)
    return head + b"IM" + b"".join(elements)


def _matrix(cls: int, dims: list[int], name: bytes, *parts: bytes) -> bytes:
    body = (_tag(6, struct.pack("<II", cls, 0)) + _tag(5, struct.pack(f"<{len(dims)}i", *dims))
            + _tag(1, name) + b"".join(parts))
    return _tag(14, body)


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    npy.write_array(buf, arr, allow_pickle=False)
    return buf.getvalue()


F8 = np.linspace(1.0, 10.0, 8)
H22 = (np.arange(32.0).reshape(2, 2, 8) + 1j)


# -- special files ------------------------------------------------------------------------------
@pytest.mark.parametrize("make", ["fifo", "device"])
def test_pipes_and_devices_are_not_read(tmp_path: Path, make: str) -> None:
    """A pipe or /dev/zero was reported as 'is empty (0 bytes)'; they are not regular files."""
    import os

    p = tmp_path / "plant.npz"
    if make == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to("/dev/zero")
    with bounded(), pytest.raises(ValueError, match=r"plant.npz' is not a regular file"):
        fd.load(p)
    with pytest.raises(ValueError, match=r"plant.npz' is not a regular file"):
        fd.load_decoupling(p)


# -- MAT v5 -------------------------------------------------------------------------------------
def test_mat5_dimensions_element_of_50000_dimensions(tmp_path: Path) -> None:
    """The walk multiplied 50,000 dimensions of 2^31 - 1 as Python integers (13 s for
    100,000: a 400 kB file); now more than 64 dimensions are refused at once."""
    p = tmp_path / "dims.mat"
    p.write_bytes(_mat5(_matrix(6, [2**31 - 1] * 50_000, b"x", _tag(9, b""))))
    match = r"dims.mat' is not a readable MAT-file: variable 'x': 50,000 dimensions \(at most 64\)"
    with bounded(), pytest.raises(ValueError, match=match):
        fd.load(p)


def test_mat5_struct_array_without_fields_counts_its_elements(tmp_path: Path) -> None:
    """A 208-byte struct array of 10^10 elements and no fields passed the walk (0 fields x
    10^10 = 0 bytes) and SciPy allocated a 10^10-element object array for it."""
    body = (_tag(6, struct.pack("<II", 2, 0)) + _tag(5, struct.pack("<2i", 100_000, 100_000))
            + _tag(1, b"s") + _tag(5, struct.pack("<i", 1)) + _tag(1, b""))
    p = tmp_path / "struct.mat"
    p.write_bytes(_mat5(_tag(14, body)))
    with bounded(), pytest.raises(ValueError, match=r"struct.mat': a struct array declares "
                                                    r"80,000,000,000 bytes, more than max_bytes"):
        fd.load(p)


@pytest.mark.parametrize("where", ["cell", "top level"])
def test_mat5_more_than_100000_matrices(tmp_path: Path, where: str) -> None:
    """Each matrix is a Python object in SciPy's reader (a 0x0 double of 8 bytes in the file
    became some 200 bytes of memory: 8 MB -> 211 MB and 3 s); a file holds at most 100,000."""
    n = 100_001
    empty = struct.pack("<II", 14, 0)
    if where == "cell":
        cell = (_tag(6, struct.pack("<II", 1, 0)) + _tag(5, struct.pack("<2i", 1, n))
                + _tag(1, b"c") + empty * n)
        data = _mat5(_tag(14, cell))
    else:
        data = _mat5(empty * n)
    p = tmp_path / "many.mat"
    p.write_bytes(data)
    with bounded(), pytest.raises(ValueError, match=r"many.mat' is not a readable MAT-file: .*"
                                                    r"more than 100,000 matrices"):
        fd.load(p)


def test_mat5_valid_file_with_cells_still_loads(tmp_path: Path) -> None:
    p = tmp_path / "ok.mat"
    fd.save(fd.FRF(F8, H22, inputs=["a", "b"], outputs=["c", "d"]), p)
    assert fd.load(p).inputs == ("a", "b")


# -- NPZ ----------------------------------------------------------------------------------------
def test_npz_of_10001_members_is_refused(tmp_path: Path) -> None:
    """Every member was parsed and read (200,000 empty ones: 17 s); at most 10,000 now."""
    p = tmp_path / "many.npz"
    empty = _npy(np.zeros(0))
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("freq.npy", _npy(F8))
        zf.writestr("H.npy", _npy(H22))
        for k in range(9_999):
            zf.writestr(f"a{k}.npy", empty)
    match = r"many.npz': the archive holds 10,001 members, more than 10,000"
    with bounded(megabytes=60), pytest.raises(ValueError, match=match):
        fd.load(p)


def test_npz_directory_is_measured_before_zipfile_parses_it(tmp_path: Path) -> None:
    """zipfile makes an object of every directory entry (17 MB of them: 110 MB): a directory
    over 4 MB is refused from the end record, before it is parsed."""
    p = tmp_path / "dir.npz"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("freq.npy", _npy(F8))
        zf.writestr("H.npy", _npy(H22))
        for k in range(70):
            zf.writestr(f"{k:05d}" + "x" * 60_000, b"")
    with bounded(), pytest.raises(ValueError, match=r"dir.npz': the archive's directory declares "
                                                    r"[\d,]+ bytes, more than 4,000,000"):
        fd.load(p)


def test_npz_big_endian_signal_names_load(tmp_path: Path) -> None:
    """Names saved big-endian were read as code points beyond Unicode and refused."""
    p = tmp_path / "be.npz"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("freq.npy", _npy(F8.astype(">f8")))
        zf.writestr("H.npy", _npy(H22.astype(">c16")))
        zf.writestr("inputs.npy", _npy(np.array(["a", "bé"], dtype=">U2")))
        zf.writestr("outputs.npy", _npy(np.array(["c", "d"], dtype=">U1")))
    frf = fd.load(p)
    assert frf.inputs == ("a", "bé") and frf.outputs == ("c", "d")
    assert frf == fd.FRF(F8, H22, inputs=["a", "bé"], outputs=["c", "d"])


# -- CSV ----------------------------------------------------------------------------------------
def _csv(tmp_path: Path, text: str, name: str = "h.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_csv_header_of_sparse_pairs_does_not_list_every_missing_one(tmp_path: Path) -> None:
    """1,500 diagonal pairs in a 60 kB header: the 2.25 million missing pairs were formatted
    into a list (N = 3,000: 622 MB) to show six of them."""
    n = 1500
    head = ",".join(f'"Re H[y{k},u{k}]","Im H[y{k},u{k}]"' for k in range(n))
    p = _csv(tmp_path, f"freq_hz,{head}\n1,{','.join(['1'] * 2 * n)}\n")
    with bounded(megabytes=20), pytest.raises(ValueError, match=r"h.csv': the FRF matrix is "
                                                                r"incomplete: no columns for "
                                                                r"\['H\[y0,u1\]', .*\] \.\.\.$"):
        fd.load(p)


@pytest.mark.parametrize("header", [
    "freq_hz,Re H[y1" + ",x" * 100_000,  # an unclosed '[': every cell re-joined, quadratically
    'freq_hz,"x' + " " * 30_000 + 'x"',  # a blank run: the header pattern backtracked (9 s)
    'freq_hz,"Re H[a' + " " * 30_000 + 'b,c]"',
    'freq_hz,"coh[a' + " " * 30_000 + 'b]"',
    "freq_hz," + ",".join(f'"Re H[y{k},u1]","Im H[y{k},u1]"' for k in range(30_000)),
])
def test_csv_header_checks_are_linear(tmp_path: Path, header: str) -> None:
    """Header cells of 30,000 blanks or 100,000 re-joined pieces, 30,000 outputs (looked up
    in a list): each took seconds to minutes before."""
    p = _csv(tmp_path, header + "\n")
    with bounded(), pytest.raises(ValueError, match=r"h.csv'(:| has a header but no data rows)"):
        fd.load(p)


def test_csv_long_header_cell_is_cut_in_the_message(tmp_path: Path) -> None:
    p = _csv(tmp_path, 'freq_hz,"speed' + "x" * 100_000 + '"\n1,2\n')
    with pytest.raises(ValueError, match=r"header 'speedx+' is not") as info:
        fd.load(p)
    assert len(str(info.value)) < 500


def test_csv_memory_stays_near_the_file_size(tmp_path: Path) -> None:
    """Every line, row and cell was a Python object at once: a 13 MB file took 533 MB."""
    n = 20_000
    rows = "".join(f"{k + 1},1{k % 7}.5,-{k % 3}.25\n" for k in range(n))
    p = _csv(tmp_path, "# analyser export\n" + 'freq_hz,"Re H[y1,u1]","Im H[y1,u1]"\n' + rows)
    size_mb = p.stat().st_size / 1e6
    with bounded(megabytes=10 * size_mb):  # it was 31 x the file
        frf = fd.load(p)
    assert frf.n_freq == n
    assert frf.H[0, 0, 3] == complex(13.5, -0.25) and frf.freq[-1] == n


def test_csv_without_a_header_is_scanned_in_bounded_memory(tmp_path: Path) -> None:
    p = _csv(tmp_path, "a\n" * 200_000)
    with bounded(megabytes=5), pytest.raises(ValueError, match=r"h.csv': no header row .* first "
                                                               r"row 'a'"):
        fd.load(p)


@pytest.mark.parametrize("body", ["1,1,inf\n2,1,0\n", "1,1e400,-1e400\n2,1,0\n"])
def test_csv_non_finite_cells_give_the_error_and_no_warning(tmp_path: Path, body: str) -> None:
    """inf in an Im column made NumPy warn 'invalid value encountered in multiply'."""
    p = _csv(tmp_path, 'freq_hz,"Re H[y1,u1]","Im H[y1,u1]"\n' + body)
    with bounded(), pytest.raises(ValueError, match=r"h.csv': H contains \d non-finite"):
        fd.load(p)


def test_csv_magnitude_overflow_gives_the_error_and_no_warning(tmp_path: Path) -> None:
    p = _csv(tmp_path, 'freq_hz,"Mag_dB H[y1,u1]","Phase_deg H[y1,u1]"\n1,1e10,0\n2,1,0\n')
    with bounded(), pytest.raises(ValueError, match=r"h.csv': H contains 1 non-finite"):
        fd.load(p)


def test_csv_line_breaks_and_line_numbers_are_kept(tmp_path: Path) -> None:
    """The line-at-a-time reader splits and numbers lines as str.splitlines did."""
    p = _csv(tmp_path, '# c\r\n\r\nfreq_hz,"Re H[y1,u1]","Im H[y1,u1]"\r1,1,0\x0b\n2,1,0\n'
                       "3,x,0\n")
    with pytest.raises(ValueError, match=r"h.csv' line 7, column 'Re H\[y1,u1\]': 'x' is not"):
        fd.load(p)
    q = _csv(tmp_path, 'freq_hz,Re H[y1,u1],Im H[y1,u1]\n1,1,-0.0\n2,-0.0,1', "q.csv")
    frf = fd.load(q)
    assert frf.H[0, 0].tolist() == [1 + 0j, 1j]


def test_time_record_csv_memory_stays_near_the_file_size(tmp_path: Path) -> None:
    """The time-record reader held every line, then every row of cells (11 MB -> 428 MB)."""
    from frfdecouple.io import read_time_record

    n = 20_000
    p = _csv(tmp_path, "# rig 1\nt,u,y\n" + "".join(f"{k / 1000},{k % 5}.5,-{k % 3}\n"
                                                     for k in range(n)), "rec.csv")
    with bounded(megabytes=10 * p.stat().st_size / 1e6):
        rec = read_time_record(p, u="u", y="y", time="t")
    assert rec.u.shape == (n, 1) and rec.y[4, 0] == -1.0 and rec.time is not None
    assert rec.time[-1] == (n - 1) / 1000
    bad = _csv(tmp_path, "t,u,y\n0,1,2\n\n1,1,x\n", "bad.csv")
    with pytest.raises(ValueError, match=r"bad.csv' line 4, column 'y': 'x' is not a number"):
        read_time_record(bad, u="u", y="y")


# -- UFF ----------------------------------------------------------------------------------------
def _uff58(rsp: int, ref: int) -> str:
    head = ["    -1", "    58", f"H[y{rsp},u{ref}]", "x", "NONE", "NONE", "NONE",
            f"    4         1    0         0       NONE{rsp:10d}   3       NONE{ref:10d}   3",
            "         6         2         0  0.00000e+00  0.00000e+00  0.00000e+00",
            "        18    0    0    0 NONE                 Hz                  "]
    head += ["         0    0    0    0 NONE                 NONE                "] * 3
    pts = ["  1.00000e+00   1.00000000000e+00   0.00000000000e+00",
           "  2.00000e+00   1.00000000000e+00   0.00000000000e+00"]
    return "\n".join(head + pts + ["    -1"]) + "\n"


def test_uff_sparse_pairs_do_not_list_every_missing_one(tmp_path: Path) -> None:
    """2,000 diagonal records (1.7 MB): the 4 million missing pairs were formatted (326 MB)."""
    p = tmp_path / "diag.uff"
    p.write_text("".join(_uff58(k + 1, k + 1) for k in range(600)))
    with bounded(megabytes=25), pytest.raises(
            ValueError, match=r"diag.uff': the FRF matrix is incomplete: .*\['1:\+Z / 2:\+Z', "
                              r".*\] \.\.\. \(359400 missing\)"):
        fd.load(p)


# -- result files -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from frfdecouple.decoupling._blocks import apply_blocks
    from frfdecouple.examples import planted_block_system

    folder = tmp_path_factory.mktemp("results")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the quality warnings of an arbitrary decoupling
        fd.apply(fd.FRF(F8, H22), np.eye(2), [[1.0, 0.5], [0.0, 1.0]]).save(folder / "res.json")
        plant = planted_block_system(3, blocks=(2, 1), n_freq=40, seed=0)
        apply_blocks(plant.frf, np.eye(3), np.eye(3), (2, 1)).save(folder / "blk.json")
    return {"folder": folder,
            "res": json.loads((folder / "res.json").read_text()),
            "blk": json.loads((folder / "blk.json").read_text())}


def _variant(results: dict[str, Any], kind: str, name: str, **changes: Any) -> Path:
    meta = dict(results[kind], **changes)
    p = Path(results["folder"]) / f"{name}.json"
    p.write_text(json.dumps(meta))
    return p


BLOCK_FAULTS = [
    ({"Ty": [[10**400, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"is not a readable block result file "
                                                      r"\(corrupt or truncated\? OverflowError"),
    ({"blocks": [1e400]}, r"blocks must be a list of integers, got '\[inf\]'"),
    ({"blocks": "21"}, r"blocks must be a list of integers, got '21'"),
    ({"blocks": [1.5, 1.5]}, r"blocks must be a list of integers"),
    ({"rel_error": "abc"}, r"rel_error must be a number, got 'abc'"),
    ({"rel_error": None}, r"rel_error must be a number"),
    ({"band": ["a", 1]}, r"band must be \[low, high\] or null"),
    ({"band": [[1], 2]}, r"band must be \[low, high\] or null"),
    ({"options": [1, 2]}, r"'options' must be a JSON object, got list"),
    ({"diagnostics": "ab"}, r"'diagnostics' must be a JSON object, got str"),
    ({"frf": [1]}, r"'frf' must be a JSON object, got list"),
]


@pytest.mark.parametrize("changes, match", BLOCK_FAULTS)
def test_block_result_faults_name_the_file(results: dict[str, Any], changes: dict[str, Any],
                                           match: str) -> None:
    """OverflowError escaped load_block_decoupling; other faults raised bare messages
    ("could not convert string to float: 'abc'") or were read wrongly ("21" as (2, 1))."""
    p = _variant(results, "blk", "bad", **changes)
    with pytest.raises(ValueError, match=rf"bad.json'.*{match}"):
        fd.load_block_decoupling(p)


RESULT_FAULTS = [
    ({"diagnostics": {"warnings": 5}}, r"diagnostics 'warnings' must be a list, got '5'"),
    ({"frf": {"inputs": 5}}, r"frf 'inputs' must be a list of 2 names, got '5'"),
    ({"frf": {"outputs": ["only"]}}, r"frf 'outputs' must be a list of 2 names"),
    ({"band": [[1], 2]}, r"band must be \[low, high\] or null"),
]


@pytest.mark.parametrize("changes, match", RESULT_FAULTS)
def test_result_faults_are_refused_when_read(results: dict[str, Any], changes: dict[str, Any],
                                             match: str) -> None:
    """These loaded, then .summary(), .inputs or export failed with "'int' object is not
    iterable" or "zip() argument 2 is longer than argument 1", naming no file."""
    p = _variant(results, "res", "bad", **changes)
    with pytest.raises(ValueError, match=rf"bad.json': {match}"):
        fd.load_decoupling(p)


def test_valid_results_still_load(results: dict[str, Any]) -> None:
    rec = fd.load_decoupling(_variant(results, "res", "ok", rel_error="nan"))
    assert np.isnan(rec.rel_error) and rec.inputs == ("u1", "u2")
    blk = fd.load_block_decoupling(_variant(results, "blk", "okb"))
    assert blk.blocks == (2, 1)


def test_cli_export_of_a_result_with_bad_names(results: dict[str, Any], tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    p = _variant(results, "res", "names", frf={"outputs": ["only"]})
    assert main(["export", str(p), str(tmp_path / "ax")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "names.json" in err and "\n" not in err
    assert not list(tmp_path.iterdir())


# -- transform CSVs -----------------------------------------------------------------------------
@pytest.mark.parametrize("content, match", [
    (b"\xff\xfe,c1\n", r"Ty.csv' is not a UTF-8 text \(CSV\) file"),
    (b",c1\ny1," + b"1" * 200_000 + b"\n", r"Ty.csv' is not a readable matrix file \(CSV\) "
                                         r"\(corrupt or truncated\? Error: field larger"),
    (b",c1,c2\ny1,nan,1\ny2,1,inf\n", r"Ty.csv': the matrix contains NaN or Inf"),
])
def test_transform_csv_faults_name_the_file(tmp_path: Path, content: bytes, match: str) -> None:
    """A bare UnicodeDecodeError, an escaping csv.Error, or NaN transforms loaded."""
    (tmp_path / "ax_Ty.csv").write_bytes(content)
    (tmp_path / "ax_Tu.csv").write_text(",u1,u2\nc1,1.0,0.0\nc2,0.0,1.0\n")
    with pytest.raises(ValueError, match=match):
        load_transforms(tmp_path / "ax")


# -- MAT v7.3 -----------------------------------------------------------------------------------
def _v73(path: Path, extra: Callable[[Any], None]) -> Path:
    with h5py.File(path, "w") as f:
        H = np.zeros((8, 2, 2), dtype=[("real", "<f8"), ("imag", "<f8")])
        H["real"] = 1.0
        f.create_dataset("H", data=H).attrs["MATLAB_class"] = np.bytes_("double")
        freq = f.create_dataset("freq", data=F8.reshape(1, 8))
        freq.attrs["MATLAB_class"] = np.bytes_("double")
        extra(f)
    return path


def test_v73_object_bound_keeps_a_load_short(tmp_path: Path) -> None:
    """Each object visited costs libhdf5 lookups: a cell of 200,000 references (1.6 MB) ran
    into the 20 s time limit before the 100,000-object bound; the bound is 10,000 now."""
    def links(f: Any) -> None:
        g = f.create_group("g")
        for k in range(5_001):  # each is visited twice (as a struct field, then its value)
            g[f"l{k}"] = h5py.SoftLink("/freq")

    p = _v73(tmp_path / "links.mat", links)
    with bounded(), pytest.raises(ValueError, match=r"links.mat': is not a readable "
                                                               r".* more than 10,000 objects"):
        fd.load(p)


def test_v73_null_dataspace_is_left_out(tmp_path: Path) -> None:
    """A dataset without a dataspace (h5py.Empty) beside H made the whole file unreadable."""
    p = _v73(tmp_path / "null.mat", lambda f: f.create_dataset("x", data=h5py.Empty("f8")))
    assert fd.load(p).n_freq == 8


def test_result_json_with_millions_of_values_is_refused_before_parsing(tmp_path: Path) -> None:
    # 42 MB of '{}' took 2 GB and 20 s in json.loads; the count of values bounds it first
    from frfdecouple.io._safejson import MAX_JSON_VALUES

    p = tmp_path / "junk.json"
    p.write_text("[" + ",".join(["{}"] * (MAX_JSON_VALUES // 2 + 1)) + "]")
    with pytest.raises(ValueError, match=r"junk\.json' holds about [\d,]+ JSON values, more than"):
        fd.load_decoupling(p)
    ok = tmp_path / "ok.json"  # a legitimate document far below the bound still parses
    ok.write_text('{"format": "x", "Ty": ' + str([[1.0] * 100] * 100) + "}")
    with pytest.raises(ValueError, match="is not a frfdecouple result file"):
        fd.load_decoupling(ok)
