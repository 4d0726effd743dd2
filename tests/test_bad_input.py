"""The bad-input catalogue: one row per bad input, across the API and the CLI.

Each row is ``Bad(id, doc, setup, expect, match)``:

* API rows: ``setup(tmp)`` builds whatever files it needs in the temporary
  folder and returns a zero-argument callable; ``expect`` is the exception
  type and ``match`` a regex searched in its message.
* CLI rows: ``setup(tmp)`` returns the argument list after ``frfdecouple``;
  the command runs as ``[sys.executable, "-m", "frfdecouple", ...]`` and must
  exit with status 2, print exactly one stderr line ``error: ...`` matching
  ``match``, and no traceback (``expect`` is ``None``).

Every row also checks that the call leaves the folder exactly as ``setup``
made it: no partial output file, no input modified, and nothing a pickle
payload might have created.

To extend the catalogue, add a row to ``API`` or ``CLI``;
``python tests/test_bad_input.py > docs/errors.md`` regenerates the listing
(``test_docs_list_every_row`` keeps the two in sync).
"""

from __future__ import annotations

import hashlib
import pickle
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io

import frfdecouple as fd
from frfdecouple import FRF, Butterworth, analysis, control, preprocessing, solver

ROOT = Path(__file__).resolve().parents[1]
F = np.linspace(1.0, 100.0, 60)  # Hz; no bin in (10.1, 11.7): spacing 99/59 = 1.678 Hz


# -- building blocks --------------------------------------------------------------------
#: A 2 x 2 plant on four frequencies 1..4 Hz (the FRF type's rows).
F4 = np.array([1.0, 2.0, 3.0, 4.0])
H4 = np.ones((2, 2, 4), complex) + np.eye(2)[:, :, None]


def _factors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Factors of an exact rank-2 3 x 4 x 50 tensor (seed 0)."""
    rng = np.random.default_rng(0)
    return rng.standard_normal((3, 2)), rng.standard_normal((4, 2)), rng.standard_normal((50, 2))


def _X() -> np.ndarray:
    return solver.reconstruct(_factors())


def plant(freq: np.ndarray = F) -> FRF:
    """A 2x2 planted system: two resonances mixed by real transforms."""
    s = 2j * np.pi * freq
    S = np.stack([1 / (s**2 + 2 * 0.05 * w * s + w**2) for w in 2 * np.pi * np.array([5.0, 30.0])])
    H = np.einsum("ik,kf,kj->ijf", np.array([[1.0, 0.3], [0.2, 1.0]]), S,
                  np.array([[1.0, -0.4], [0.1, 1.0]]))
    return FRF(freq, H)


def npz(tmp: Path, name: str = "in.npz", **arrays: Any) -> Path:
    p = tmp / name
    if not arrays:
        fd.save(plant(), p)
    else:
        np.savez(p, **arrays)
    return p


def empty(tmp: Path, name: str) -> Path:
    p = tmp / name
    p.write_bytes(b"")
    return p


def truncated(p: Path, frac: float = 0.6) -> Path:
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * frac)])
    return p


def garbage(tmp: Path, name: str) -> Path:
    p = tmp / name
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    return p


class _Payload:
    """Unpickling this would create the file ``marker``: proof of code execution."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple:
        return (open, (self.marker, "w"))


def pickle_as_npz(tmp: Path) -> Path:
    p = tmp / "in.npz"
    p.write_bytes(pickle.dumps({"freq": F, "H": _Payload(tmp / "PWNED")}))
    return p


def object_array_npz(tmp: Path) -> Path:
    p = tmp / "in.npz"
    obj = np.empty(1, dtype=object)
    obj[0] = _Payload(tmp / "PWNED")
    np.savez(p, freq=F, H=obj)  # np.savez pickles object arrays inside the archive
    return p


def mat(tmp: Path, name: str = "in.mat", **variables: Any) -> Path:
    p = tmp / name
    scipy.io.savemat(p, variables or {"H": plant().H, "freq": F})
    return p


def uff(tmp: Path, name: str = "in.uff", frf: FRF | None = None) -> Path:
    p = tmp / name
    fd.save(frf if frf is not None else plant(), p)
    return p


def uff_records(tmp: Path, xs: list[np.ndarray], pairs: list[tuple[int, int]],
                func_type: int = 4, value: complex = 1 + 1j, x_type: int = 18) -> Path:
    import pyuff

    sets = [pyuff.prepare_58(binary=0, func_type=func_type, rsp_node=o, rsp_dir=3, ref_node=i,
                             ref_dir=3, data=np.ones(x.size) * value, x=x, id1="rec",
                             abscissa_spacing=0, abscissa_spec_data_type=x_type,
                             ordinate_spec_data_type=0, orddenom_spec_data_type=0)
            for x, (o, i) in zip(xs, pairs, strict=True)]
    p = tmp / "in.uff"
    pyuff.UFF(str(p)).write_sets(sets, mode="add")
    return p


def csv_file(tmp: Path, text: str) -> Path:
    p = tmp / "in.csv"
    p.write_text(text)
    return p


GOOD_CSV_HEADER = 'freq_hz,"Re H[y1,u1]","Im H[y1,u1]"\n'


def result_json(tmp: Path) -> Path:
    p = tmp / "r.json"
    fd.apply(plant(), np.eye(2), np.eye(2)).save(p)
    return p


def block_result_json(tmp: Path) -> Path:
    p = tmp / "b.json"
    fd.apply_blocks(plant(), np.eye(2), np.eye(2), (1, 1)).save(p)
    return p


def edited_json(path: Path, **changes: Any) -> Path:
    """A result JSON with some keys overwritten (a hand edit)."""
    import json

    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))
    return path


def existing(tmp: Path, name: str) -> Path:
    p = tmp / name
    p.write_text("precious\n")
    return p


FUZZ = ROOT / "tests" / "data" / "fuzz"


def _copy(src: Path, tmp: Path) -> Path:
    p = tmp / "in.mat"
    p.write_bytes(src.read_bytes())
    return p


def with_zero_hz() -> FRF:
    return plant(np.concatenate([[0.0], F]))


# -- the catalogue ----------------------------------------------------------------------
@dataclass(frozen=True)
class Bad:
    id: str
    doc: str
    setup: Callable[[Path], Any]
    expect: type[BaseException] | None
    match: str


def _with(build: Callable[[Path], Any], use: Callable[[Any, Path], Any]
          ) -> Callable[[Path], Callable[[], Any]]:
    """Setup ``build(tmp)`` now; the call under test is ``use(built, tmp)``."""
    def setup(tmp: Path) -> Callable[[], Any]:
        made = build(tmp)
        return lambda: use(made, tmp)
    return setup


def _load(build: Callable[[Path], Path], **options: Any) -> Callable[[Path], Any]:
    return _with(build, lambda p, _: fd.load(p, **options))


def _call(fn: Callable[[], Any]) -> Callable[[Path], Any]:
    return lambda tmp: fn


def _dec(**options: Any) -> Callable[[Path], Any]:
    return lambda tmp: (lambda: fd.decouple(plant(), **options))


def _saved_mat(path: Path, arrays: dict[str, Any]) -> Path:
    scipy.io.savemat(path, arrays)
    return path


def _written(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


API = [
    # -- files ------------------------------------------------------------------------------
    Bad("missing-file", "FRF file that does not exist",
        lambda tmp: (lambda: fd.load(tmp / "nope.npz")), FileNotFoundError, "does not exist"),
    Bad("empty-npz", "empty (0-byte) .npz", _load(lambda t: empty(t, "in.npz")),
        ValueError, r"is empty \(0 bytes\)"),
    Bad("empty-mat", "empty .mat", _load(lambda t: empty(t, "in.mat")), ValueError, "is empty"),
    Bad("empty-uff", "empty .uff", _load(lambda t: empty(t, "in.uff")), ValueError, "is empty"),
    Bad("empty-csv", "empty .csv", _load(lambda t: empty(t, "in.csv")), ValueError, "is empty"),
    Bad("folder-as-input", "a folder named like an FRF file",
        _load(lambda t: (t / "d.npz").mkdir() or t / "d.npz"), IsADirectoryError, "is a folder"),
    Bad("unknown-extension", "file extension of no known format",
        _load(lambda t: existing(t, "in.xlsx")), ValueError, "cannot tell the format"),
    Bad("unknown-format-option", "format= naming no known format",
        _load(npz, format="xls"), ValueError, "format must be one of"),
    Bad("unknown-load-option", "an option the format does not have",
        _load(npz, bogus=1), TypeError, r"unknown option\(s\) \['bogus'\] for the 'npz' format"),
    Bad("bad-layout", "layout= other than auto / out_in_freq / freq_out_in",
        _load(npz, layout="in_out_freq"), ValueError, "layout must be one of"),
    Bad("auto-2d-frequency-first", "a 2-D H with its frequencies on the first axis under "
        "layout='auto' (a frequency-first response of one input, as MATLAB writes it)",
        _load(lambda t: _saved_mat(t / "c.mat", {"frf": np.ones((5, 2)),
                                                 "Hz": np.arange(1.0, 6.0)})),
        ValueError, r"frequencies on its first axis, which 'auto' does not guess; .* pass "
                    r"layout='freq_out_in'"),
    Bad("truncated-npz", ".npz cut short", _load(lambda t: truncated(npz(t))),
        ValueError, "not a readable .npz file"),
    Bad("corrupt-npz", ".npz holding random bytes", _load(lambda t: garbage(t, "in.npz")),
        ValueError, "not a readable .npz file"),
    Bad("npy-as-npz", "a single .npy array named .npz",
        _load(lambda t: (np.save(t / "a.npy", F), (t / "a.npy").rename(t / "in.npz"))[1]),
        ValueError, "single .npy array"),
    Bad("pickle-as-npz", "a pickle disguised as .npz (its payload would create a file)",
        _load(pickle_as_npz), ValueError, "pickled Python objects; frfdecouple never unpickles"),
    Bad("object-array-npz", "an .npz whose H is a pickled object array",
        _load(object_array_npz), ValueError, "pickled Python objects"),
    Bad("npz-missing-H", ".npz without an array named H",
        _load(lambda t: npz(t, freq=F, resp=plant().H)), ValueError,
        r"has no array 'H' for H; it holds \['freq', 'resp'\]"),
    Bad("npz-wrong-name-option", "H= naming an array the .npz does not have",
        _load(npz, H="G"), ValueError, "has no array 'G'"),
    Bad("truncated-mat", "MAT v5 file cut short", _load(lambda t: truncated(mat(t), 0.5)),
        ValueError, "not a readable MAT-file"),
    Bad("corrupt-mat", ".mat holding random bytes", _load(lambda t: garbage(t, "in.mat")),
        ValueError, "not a MAT-file"),
    Bad("mat-non-numeric-data-type", "MAT v5 numeric array whose data tag has type 0 (crashed "
        "scipy.io.loadmat)", _load(lambda t: _copy(FUZZ / "mat5-real-part-type-0.mat", t)),
        ValueError, r"variable 'x': numeric data of type 0, which is not a numeric type"),
    Bad("npz-over-max-bytes", ".npz larger than max_bytes", _load(npz, max_bytes=100),
        ValueError, r"declares [\d,]+ bytes, more than max_bytes=100 "),
    Bad("truncated-mat-v73", "MAT v7.3 (HDF5) file cut short",
        _load(lambda t: truncated((fd.save(plant(), t / "in.mat", version="7.3"),
                                   t / "in.mat")[1], 0.5)),
        ValueError, "not a readable MAT-file v7.3"),
    Bad("mat-wrong-variable", "H= naming a variable the .mat does not have",
        _load(mat, H="X"), ValueError, r"has no variable 'X' \(H\); it holds H \(2x2x60"),
    Bad("mat-no-frequency", ".mat without a recognisable frequency vector",
        _load(lambda t: mat(t, H=plant().H, grid=F)), ValueError,
        "cannot tell which variable holds the frequencies.*grid"),
    Bad("mat-omega-units", ".mat with only w (rad/s or Hz?)",
        _load(lambda t: mat(t, H=plant().H, w=2 * np.pi * F)), ValueError,
        "looks like angular frequency; pass omega='w'"),
    Bad("mat-ambiguous-H", ".mat with two candidate 3-D arrays and no H name",
        _load(lambda t: mat(t, freq=F, A=plant().H, B=plant().H)), ValueError,
        r"cannot tell which variable holds H: several \(\['A', 'B'\]\)"),
    Bad("mat-layout-mismatch", "layout='out_in_freq' for an H stored (n_freq, n_out, n_in)",
        _load(lambda t: mat(t, f=F, H=np.transpose(plant().H, (2, 0, 1))), layout="out_in_freq"),
        ValueError, "60 frequencies are on its first axis.*pass layout='freq_out_in'"),
    Bad("mat-struct-ambiguous", "a frequency vector both at the top level and in a struct",
        _load(lambda t: mat(t, H=plant().H, f=F, raw={"f": F})), ValueError,
        r"several variables could be the frequency vector: \['f', 'raw.f'\]"),
    Bad("mat-freq-not-vector", ".mat whose frequency variable is a matrix",
        _load(lambda t: mat(t, H=plant().H, freq=np.ones((3, 20)))), ValueError,
        "'freq' must be a vector"),
    Bad("truncated-uff", "universal file cut short", _load(lambda t: truncated(uff(t))),
        ValueError, r"does not end with the '    -1' delimiter \(truncated\?\)"),
    Bad("corrupt-uff-record", "dataset 58 record with missing data lines",
        _load(lambda t: (lambda p: (p.write_bytes(p.read_bytes()[:int(p.stat().st_size * 0.6)]
                                                  + b"\n    -1\n"), p)[1])(uff(t))),
        ValueError, "record 3 announces 60 points but holds"),
    Bad("not-a-uff", "text that holds no universal-file dataset",
        _load(lambda t: csv_file(t, "hello\n    -1\n").rename(t / "in.uff")), ValueError,
        "holds no universal-file datasets"),
    Bad("uff-mixed-abscissae", "UFF records on different frequency grids",
        _load(lambda t: uff_records(t, [F, F[:-1]], [(1, 1), (1, 2)])), ValueError,
        "records do not share one abscissa"),
    Bad("uff-incomplete", "UFF missing one output/input pair",
        _load(lambda t: uff_records(t, [F, F, F], [(1, 1), (1, 2), (2, 1)])), ValueError,
        r"incomplete: no record for the response / reference pair\(s\) \['2:\+Z / 2:\+Z'\]"),
    Bad("uff-duplicate-pair", "UFF holding one pair twice",
        _load(lambda t: uff_records(t, [F, F], [(1, 1), (1, 1)])), ValueError,
        "records 1 and 2 both hold the pair"),
    Bad("uff-no-frf", "UFF with coherence records only",
        _load(lambda t: uff_records(t, [F], [(1, 1)], func_type=6)), ValueError,
        r"no dataset 58 record of function type 4 .* present: \['6 \(coherence\)'\]"),
    Bad("uff-real-ordinate", "UFF FRF record of real values (magnitude without phase)",
        _load(lambda t: uff_records(t, [F], [(1, 1)], value=1.0)), ValueError,
        r"record 1 \(1:\+Z / 1:\+Z\) holds real ordinates"),
    Bad("uff-time-abscissa", "UFF FRF record whose abscissa is time",
        _load(lambda t: uff_records(t, [F], [(1, 1)], x_type=17)), ValueError,
        r"has abscissa data type 17 \(time\); an FRF needs frequency in Hz"),
    Bad("csv-bad-first-column", "CSV whose first column is not the frequency",
        _load(lambda t: csv_file(t, 'time,"Re H[y1,u1]","Im H[y1,u1]"\n1,2,3\n')), ValueError,
        "no header row whose first column is the frequency in Hz headed 'freq_hz'"),
    Bad("csv-non-numeric", "CSV cell that is not a number",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER + "1,0.5,abc\n")), ValueError,
        r"line 2, column 'Im H\[y1,u1\]': 'abc' is not a number"),
    Bad("csv-decimal-comma", "CSV with a decimal comma",
        _load(lambda t: csv_file(t, 'freq_hz;"Re H[y1,u1]";"Im H[y1,u1]"\n1;0,5;1\n')),
        ValueError, r"'0,5' is not a number \(the decimal mark is '.'; pass decimal=','"),
    Bad("csv-phase-no-unit", "CSV phase column without its unit (degrees or radians?)",
        _load(lambda t: csv_file(t, "freq_hz,Magnitude,Phase\n1,2,30\n")), ValueError,
        "header 'Phase' is not .*a phase column must give its unit"),
    Bad("csv-bad-decimal", "decimal= other than '.' or ','",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER + "1,0.5,1\n"), decimal=";"), ValueError,
        "decimal must be '.' or ','"),
    Bad("csv-decimal-comma-comma-delimited", "decimal=',' on a comma-separated file",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER + "1,0.5,1\n"), decimal=","), ValueError,
        "decimal=',' needs a delimiter other than ','"),
    Bad("csv-mixed-bare-and-matrix", "CSV mixing bare 'Real' columns with H[out,in] columns",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER.strip() + ",Real,Imag\n1,2,3,4,5\n")),
        ValueError, "name no H.out,in. entry but other columns do"),
    Bad("csv-ragged-row", "CSV row with a missing value",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER + "1,0.5,1\n2,0.5\n")), ValueError,
        "line 3: 2 values, the header has 3 columns"),
    Bad("csv-missing-part", "CSV with Re but no Im column",
        _load(lambda t: csv_file(t, 'freq_hz,"Re H[y1,u1]"\n1,2\n')), ValueError,
        r"H\[y1,u1\] has columns \['re'\]; it needs Re and Im"),
    Bad("csv-unknown-column", "CSV column header of no known kind",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER.strip() + ",speed\n1,2,3,4\n")), ValueError,
        r"header 'speed' is not '<part> H\[out,in\]'"),
    Bad("csv-header-only", "CSV with a header but no rows",
        _load(lambda t: csv_file(t, GOOD_CSV_HEADER)), ValueError, "header but no data rows"),
    # -- data -------------------------------------------------------------------------------
    Bad("H-1d", "1-D H", _call(lambda: FRF(F, np.ones(60))), ValueError,
        r"H must be 3-D with shape \(n_out, n_in, n_freq\), got 1-D"),
    Bad("H-2d", "2-D H", _call(lambda: FRF(F, np.ones((2, 60)))), ValueError,
        "a 2-D array is ambiguous"),
    Bad("H-2d-in-file", "2-D H in an .npz (the message names the file)",
        _load(lambda t: npz(t, freq=F, H=np.ones((2, 60)))), ValueError,
        r"in\.npz': H must be 3-D"),
    Bad("length-mismatch", "H and freq of different lengths",
        _call(lambda: FRF(F[:-1], plant().H)), ValueError,
        "H has 60 frequencies on its last axis but freq has 59"),
    Bad("nan-in-H", "NaN in H", _call(lambda: FRF(F, np.where(F > 50, np.nan, 1.0)[None, None])),
        ValueError, r"H contains 30 non-finite value\(s\)"),
    Bad("inf-in-freq", "Inf frequency", _call(lambda: FRF(np.r_[F[:-1], np.inf], plant().H)),
        ValueError, r"freq contains 1 non-finite value\(s\)"),
    Bad("nan-in-file", "NaN in the H of a MAT-file",
        _load(lambda t: mat(t, freq=F, H=np.where(F > 99, np.nan, 1.0)[None, None])), ValueError,
        r"in\.mat': H contains 1 non-finite"),
    Bad("negative-freq", "negative frequency", _call(lambda: FRF(F - 2.0, plant().H)),
        ValueError, "freq must be non-negative"),
    Bad("duplicate-freq", "repeated frequency", _call(lambda: FRF(np.r_[F[:1], F[:-1]],
                                                                plant().H)),
        ValueError, "duplicate frequencies at indices 0 and 1"),
    Bad("decreasing-freq", "frequencies not increasing", _call(lambda: FRF(F[::-1], plant().H)),
        ValueError, "decreasing frequencies"),
    Bad("non-numeric-H", "H of strings", _call(lambda: FRF([1.0], [[["a"]]])), TypeError,
        "H must be numeric"),
    Bad("all-zero-data", "H identically zero", _call(lambda: fd.decouple(
        plant().replace(H=np.zeros((2, 2, 60))))), ValueError, "H is all zero"),
    Bad("report-bandwidth-outside", "report loops section beyond the grid",
        lambda tmp: (lambda: fd.report(plant(), tmp / "r.html", bandwidth=1e6)), ValueError,
        "Hz lies outside the grid's trusted positive frequencies"),
    Bad("all-zero-search", "H identically zero, robust search", _call(
        lambda: fd.robust_decouple(plant().replace(H=np.zeros((2, 2, 60))))), ValueError,
        "H is all zero over the band: there is nothing to decouple"),
    # -- decoupling options ----------------------------------------------------------------
    Bad("rank-too-large", "rank > min(n_out, n_in)", _dec(rank=3), ValueError,
        r"rank must be <= 2 = min\(n_out, n_in\) for a 2 x 2 FRF, got 3"),
    Bad("rank-zero", "rank < 1", _dec(rank=0), ValueError, "rank must be >= 1, got 0"),
    Bad("rank-not-integer", "rank 1.5", _dec(rank=1.5), TypeError, "rank must be an integer"),
    Bad("rank-string", "rank as text (non-numeric option)", _dec(rank="2"), TypeError,
        "rank must be an integer, got '2'"),
    Bad("integrator-string", "integrator as text (non-numeric option)", _dec(integrator="one"),
        TypeError, "integrator must be an integer"),
    Bad("band-too-few", "band holding fewer frequencies than the fit needs",
        _dec(band=(10.0, 12.0)), ValueError,
        r"contains 1 frequencies; the fit needs at least 2"),
    Bad("band-outside", "band beyond the data", _dec(band=(200.0, 300.0)), ValueError,
        r"band \(200, 300\) Hz lies outside the data, which spans 1-100 Hz"),
    Bad("band-reversed", "band with low > high", _dec(band=(50.0, 10.0)), ValueError,
        "band must satisfy low < high"),
    Bad("band-not-pair", "band that is not a pair", _dec(band=5.0), TypeError,
        r"band must be a pair \(low, high\)"),
    Bad("butter-reversed", "Butterworth edges reversed",
        _call(lambda: Butterworth(order=4, low=50.0, high=10.0)), ValueError,
        "0 < low < high"),
    Bad("butter-zero-edge", "Butterworth edge at 0 Hz",
        _call(lambda: Butterworth(order=4, low=0.0, high=10.0)), ValueError,
        "edges must be positive"),
    Bad("butter-negative-edge", "Butterworth negative edge",
        _call(lambda: Butterworth(order=4, low=-1.0, high=10.0)), ValueError,
        "edges must be positive"),
    Bad("butter-order-zero", "Butterworth order 0",
        _call(lambda: Butterworth(order=0, low=1.0, high=10.0)), ValueError,
        "Butterworth order must be >= 1"),
    Bad("butter-no-data", "Butterworth pass band that weights no data (far above the data)",
        _dec(weighting=Butterworth(order=4, low=1e5, high=2e5)), ValueError,
        "weights no data"),
    Bad("weighting-not-callable", "weighting=5", _dec(weighting=5), TypeError,
        "weighting must be a Butterworth"),
    Bad("integrator-at-0hz", "integrator=-1 with a 0 Hz bin (division by zero)",
        _call(lambda: fd.decouple(with_zero_hz(), integrator=-1)), ValueError,
        "undefined at the 0 Hz bin"),
    Bad("robust-no-candidate", "robust search of a non-square plant with no candidate at all",
        _call(lambda: fd.robust_decouple(fd.FRF(F, np.ones((3, 2, F.size))), strategies=(),
                                         classical=False)),
        ValueError, r"no candidate to choose from: the identity is not one for a 3 x 2 plant "
        r"decoupled to 2 channels, strategies=\(\)"),
    Bad("robust-max-iter", "robust search with decouple_options={'max_iter': 0}",
        _call(lambda: fd.robust_decouple(plant(), decouple_options={"max_iter": 0})),
        ValueError, r"decouple_options\['max_iter'\] must be >= 1, got 0"),
    Bad("robust-tol", "robust search with decouple_options={'tol': -1}",
        _call(lambda: fd.robust_decouple(plant(), decouple_options={"tol": -1})),
        ValueError, r"decouple_options\['tol'\] must be >= 0, got -1.0"),
    Bad("robust-bad-weighting", "robust search with a weighting that returns negative weights",
        _call(lambda: fd.robust_decouple(
            plant(), decouple_options={"weighting": lambda f: -np.ones_like(f)})),
        ValueError, "weighting must return non-negative weights"),
    Bad("compare-at-outside", "compare(at=) beyond the data",
        _call(lambda: fd.compare(plant(), at=1e6)), ValueError,
        r"at = 1e\+06 Hz lies outside the data, which spans"),
    Bad("compare-methods-type", "compare(methods=5)", _call(lambda: fd.compare(plant(), methods=5)),
        TypeError, "methods must be a sequence of method names, got 5"),
    Bad("compare-options-type", "compare(decouple_options=[1])",
        _call(lambda: fd.compare(plant(), decouple_options=[1])), TypeError,
        r"decouple_options must be a mapping \(dict\), got list"),
    Bad("compare-unknown-option", "compare(decouple_options=) with a key decouple does not take",
        _call(lambda: fd.compare(plant(), decouple_options={"rankk": 2})), ValueError,
        r"unknown decouple_options \['rankk'\] \(passed to tensor\); allowed:"),
    Bad("register-bad-name", "register_method with a name holding a line break",
        _call(lambda: analysis.register_method("a\nb", lambda frf, **kw: None)), ValueError,
        "method name must be printable text"),
    Bad("register-bad-signature", "register_method of a function compare cannot call",
        _call(lambda: analysis.register_method("one", lambda frf: None)), TypeError,
        r"func must accept \(frf, \*, band, at, options\)"),
    Bad("weighting-returns-none", "decouple(weighting=) that returns None",
        _call(lambda: fd.decouple(plant(), weighting=lambda f: None)), TypeError,
        "weighting must return real numbers, one weight per frequency, got NoneType"),
    Bad("frequency-weight-empty", "frequency_weight of an empty grid",
        _call(lambda: preprocessing.frequency_weight(np.array([]), Butterworth(2, 1.0, 10.0))),
        ValueError, "freq must not be empty"),
    Bad("integrator-out-of-range", "integrator=4 on a grid where (j 2 pi f)^4 overflows",
        _call(lambda: fd.robust_decouple(FRF(np.geomspace(1e70, 1e80, F.size), plant().H),
                                         decouple_options={"integrator": 4})),
        ValueError, r"integrator=4: \(j 2 pi f\)\^4 leaves the float range at f = "),
    Bad("search-options-mixed-keys", "robust search, unknown option keys of mixed types",
        _call(lambda: fd.robust_decouple(plant(), decouple_options={1: 2, "x": 3})),
        ValueError, r"unknown decouple_options \['x', 1\]; allowed:"),
    Bad("equilibrate-range", "equilibrate of entries about 630 decades apart",
        _call(lambda: preprocessing.equilibrate(np.array([[[5e-324]], [[1.7e308]]]) * np.ones(
            (2, 2, 3)))), ValueError,
        "equilibrate: the scalings that balance H lie beyond the float range"),
    Bad("strategy-span", "weighting strategy 'slice' of slices 400 decades apart",
        _call(lambda: preprocessing.strategy_weights(FRF(F[:2], np.stack(
            [np.full((2, 2), 1e-200), np.full((2, 2), 1e200)], axis=2) + 0j), "slice")),
        ValueError, r"weighting strategy 'slice': \|H\| spans too many decades for its weights"),
    Bad("strategy-floor-overflow", "weighting strategy 'std' with floor=1e300",
        _call(lambda: preprocessing.strategy_weights(
            FRF(F, plant().H, std=np.full((2, 2, F.size), 1e10)), "std", floor=1e300)),
        ValueError, r"floor = 1e\+300 times the median std overflows the float range"),
    Bad("svd-units", "svd_decouple of channels 1e150 apart",
        _call(lambda: fd.svd_decouple(FRF(F, np.diag([1.0, 1e150]) @ np.array(
            [[1.0, 0.3], [0.2, 1.0]])[:, :, None] / (1 + 1j * F)), at=10.0)),
        ValueError, "rank deficient in the units of its channels"),
    Bad("real-approx-overflow", "real_approximation of entries near 1.7e308 in both parts",
        _call(lambda: fd.real_approximation(np.array([[1.7e308 + 1.7e308j]]))), ValueError,
        "the real approximation of M overflows the float range"),
    Bad("transform-inverse-range", "static_decouple of an input channel in units of 1e-310",
        _call(lambda: fd.static_decouple(
            FRF(F, plant().H * np.array([1.0, 1e-310])[None, :, None]))),
        ValueError, "the inverse of a 2 x 2 transform leaves the float range"),
    Bad("loops-score-bandwidth", "control.loops_score with bandwidth 0",
        _call(lambda: control.loops_score(F, plant().H, 0.0)), ValueError,
        r"bandwidth must be > 0, got 0\.0"),
    Bad("loops-score-trusted", "control.loops_score with a trusted mask that is not boolean",
        _call(lambda: control.loops_score(F, plant().H, 5.0, trusted=np.ones(F.size))),
        ValueError, r"trusted must be a boolean mask of shape \(60,\), got float64"),
    Bad("loops-score-grid", "control.loops_score of a plant on another grid",
        _call(lambda: control.loops_score(F[:10], plant().H, 5.0)), ValueError,
        r"G must have one matrix per frequency: shape \(r, r, 10\)"),
    Bad("certificate-radius-shape", "control.certificate_radius of a 2-D G",
        _call(lambda: control.certificate_radius(plant().H[:, :, 0], np.ones((2, F.size)))),
        ValueError, r"G must be a square plant of shape \(r, r, n_freq\)"),
    Bad("certificate-radius-k", "control.certificate_radius with k of another length",
        _call(lambda: control.certificate_radius(plant().H, np.ones((2, 5)))), ValueError,
        r"k must have shape \(r, n_freq\) = \(2, 60\)"),
    Bad("mu-bound-nan", "control.mu_upper_bound of matrices holding NaN",
        _call(lambda: control.mu_upper_bound(np.full((3, 2, 2), np.nan))), ValueError,
        r"E contains 12 non-finite value\(s\)"),
    Bad("scan-bandwidths-bool", "max_certified_bandwidth of boolean bandwidths",
        _call(lambda: fd.max_certified_bandwidth(plant(), fd.decouple(plant()), [True])),
        TypeError, r"bandwidths must be frequencies \(Hz\), got booleans"),
    Bad("scan-progress-type", "max_certified_bandwidth(progress=3)",
        _call(lambda: fd.max_certified_bandwidth(plant(), fd.decouple(plant()), [5.0],
                                                 progress=3)),
        TypeError, r"progress must be a callable progress\(done, total, name\) or None"),
    Bad("scan-bandwidths-2d", "max_certified_bandwidth of a 2-D array of bandwidths",
        _call(lambda: fd.max_certified_bandwidth(plant(), fd.decouple(plant()), np.ones((2, 2)))),
        ValueError, r"bandwidths must be one sequence of frequencies \(Hz\), got shape"),
    Bad("search-integrator-at-0hz", "robust search, integrator=-1 with a 0 Hz bin",
        _call(lambda: fd.robust_decouple(with_zero_hz(), decouple_options={"integrator": -1})),
        ValueError, "undefined at the 0 Hz bin"),
    Bad("sets-search-integrator-at-0hz", "sets search, integrator=-1 with a 0 Hz bin",
        _call(lambda: fd.robust_decouple_sets([with_zero_hz(), with_zero_hz()],
                                              decouple_options={"integrator": -1})),
        ValueError, "undefined at the 0 Hz bin"),
    # -- estimation from time records ---------------------------------------------------------
    Bad("estimate-nan-sample", "NaN samples in one channel of a time record",
        _call(lambda: fd.estimate_frf([(np.ones((512, 2)), np.ones(512)),
                                       (np.where(np.arange(512)[:, None] == [[9, -1]], np.nan,
                                                 1.0), np.ones(512))], 100.0, nperseg=64)),
        ValueError, r"u of experiment 1 contains NaN or Inf: channel 0 \(u1\): 1 sample\(s\), "
        "first at sample 9"),
    Bad("estimate-constant-input", "an input channel that is constant in every experiment",
        _call(lambda: fd.estimate_frf((np.column_stack([np.sin(np.arange(512.0)),
                                                        np.full(512, 3.0)]), np.ones(512)),
                                      100.0, nperseg=64)),
        ValueError, r"input\(s\) u2 \(column 1 of u\) are constant in every experiment"),
    Bad("estimate-bad-detrend", "detrend= of no known kind",
        _call(lambda: fd.estimate_frf((np.sin(np.arange(512.0)), np.ones(512)), 100.0,
                                      detrend="poly")),
        ValueError, r"detrend must be one of \['mean', 'constant', 'linear', 'none'\]"),
    Bad("estimate-fs-underflow", "fs so small that the lines fs / nperseg underflow",
        _call(lambda: fd.estimate_frf((np.sin(np.arange(512.0)), np.sin(np.arange(512.0))),
                                      5e-324, nperseg=64)),
        ValueError, r"fs=\S+ Hz with nperseg=64 gives lines fs / nperseg = 0 Hz apart: they "
        "underflow"),
    Bad("record-time-count", "time stamps that do not number the samples",
        _with(lambda t: _saved_mat(t / "rec.mat", {"t50": np.arange(50) / 1e3,
                                                   "u": np.ones(100), "y": np.ones(100)}),
              lambda p, _: fd.io.read_time_record(p, u="u", y="y", time="t50")),
        ValueError, r"--time 't50' has 50 time stamps but the record has 100 samples"),
    Bad("record-csv-not-utf8", "a time-record CSV that is not UTF-8 text",
        _with(lambda t: _written(t / "rec.csv", "t,u,y [\u00b5m]\n0,1,2\n1,2,3\n"
                                 .encode("latin-1")),
              lambda p, _: fd.io.read_time_record(p, u="u", y="y [\u00b5m]")),
        ValueError, r"is not a UTF-8 text \(CSV\) file .*; save it as UTF-8"),
    Bad("coupling-zero-diagonal", "coupling_experiment with a diagonal entry zero over the band",
        _call(lambda: fd.coupling_experiment(fd.FRF(F, np.einsum(
            "f,kl->klf", 1.0 / (1.0 + 1j * F), np.diag([1.0, 0.0]), optimize=True)))),
        ValueError, r"the diagonal entry \(y2, u2\) of G is zero over all frequencies"),
    # -- outputs -----------------------------------------------------------------------------
    Bad("save-missing-folder", "output in a folder that does not exist",
        lambda tmp: (lambda: fd.save(plant(), tmp / "nodir" / "x.npz")), FileNotFoundError,
        "output folder .*nodir' does not exist"),
    Bad("save-csv-delimiter-name", "CSV output of a signal name holding ';'",
        lambda tmp: (lambda: fd.save(FRF(F, plant().H, inputs=["a;b", "u2"]), tmp / "x.csv")),
        ValueError, "signal name 'a;b' holds ';', which load\\(\\) would take for the delimiter"),
    Bad("save-csv-empty-name", "CSV output of an empty signal name",
        lambda tmp: (lambda: fd.save(FRF(F, plant().H, inputs=["", "u2"]), tmp / "x.csv")),
        ValueError, "signal name '' cannot appear in a CSV header"),
    Bad("save-mat-trailing-blank", "MAT output of a signal name with a trailing blank",
        lambda tmp: (lambda: fd.save(FRF(F, plant().H, inputs=["a ", "u2"]), tmp / "x.mat")),
        ValueError, "its trailing blanks would be dropped on reading"),
    Bad("save-npz-trailing-nul", "NPZ output of a signal name ending in NUL",
        lambda tmp: (lambda: fd.save(FRF(F, plant().H, inputs=["a\x00", "u2"]), tmp / "x.npz")),
        ValueError, "it ends in a NUL character, which numpy drops"),
    Bad("save-freq-first-ambiguous", "layout='freq_out_in' with n_in == n_freq",
        lambda tmp: (lambda: fd.save(FRF(F[:2], plant().H[:, :, :2]), tmp / "x.npz",
                                     layout="freq_out_in")),
        ValueError, r"layout='freq_out_in' writes H as \(n_freq, n_out, n_in\)"),
    Bad("save-force-type", "save(force='no')",
        lambda tmp: (lambda: fd.save(plant(), tmp / "x.npz", force="no")), TypeError,
        "force must be True or False, got 'no'"),
    Bad("save-lone-surrogate", "a signal name holding a lone surrogate",
        lambda tmp: (lambda: fd.save(FRF(F, plant().H, inputs=["a\ud800", "u2"]),
                                     tmp / "x.npz")),
        ValueError, "is not valid Unicode text \\(it holds a lone surrogate"),
    Bad("load-zip-as-csv", "a zip (.npz) file under a .csv name",
        _with(lambda t: (fd.save(plant(), t / "b.csv", format="npz"), t / "b.csv")[1],
              lambda p, _: fd.load(p)),
        ValueError, r"is not a UTF-8 text \(CSV\) file .*; it is a zip archive \(an \.npz file"),
    Bad("save-no-force", "existing output without force",
        _with(lambda t: existing(t, "x.npz"), lambda p, _: fd.save(plant(), p, force=False)),
        FileExistsError, "exists; pass --force"),
    Bad("output-equals-input", "output path naming the input file",
        _with(npz, lambda p, t: fd.io._atomic.check_output_path(
            t / "." / "in.npz", force=True, inputs=(p,))), ValueError,
        "is the same file as the input"),
    Bad("save-not-frf", "save() given an array", _call(lambda: fd.save(np.ones(3), "x.npz")),
        TypeError, "frf must be an FRF, got ndarray"),
    Bad("save-uff-ascii-collision", "frequencies ASCII UFF cannot tell apart",
        lambda tmp: (lambda: fd.save(plant(np.r_[1.0, 1.000001, F[2:]]), tmp / "x.uff")),
        ValueError, r": 1\.0 and 1\.000001 Hz would merge; save with binary=True"),
    Bad("save-path-not-a-path", "Decoupling.save (or report, save) given a path of another type",
        _call(lambda: fd.apply(plant(), np.eye(2), np.eye(2)).save(3)), TypeError,
        "path must be a str or os.PathLike, got int"),
    Bad("transforms-prefix-not-a-path", "load_transforms / export_transforms given a prefix of "
        "another type", _call(lambda: fd.load_transforms(3)), TypeError,
        "prefix must be a str or os.PathLike, got int"),
    Bad("save-csv-bad-name", "signal name with a comma in a CSV header",
        lambda tmp: (lambda: fd.save(plant().replace(inputs=["a,b", "c"]), tmp / "x.csv")),
        ValueError, "signal name 'a,b' cannot appear in a CSV header"),
    Bad("save-mat-bad-name", "invalid MATLAB variable name",
        lambda tmp: (lambda: fd.save(plant(), tmp / "x.mat", H="1H")), ValueError,
        "H must be a valid MATLAB variable name"),
    Bad("save-unknown-option", "save() option the format does not have",
        lambda tmp: (lambda: fd.save(plant(), tmp / "x.csv", binary=True)), TypeError,
        r"save\(\) got unknown option\(s\) \['binary'\] for the 'csv' format"),
    # -- results -----------------------------------------------------------------------------
    Bad("result-truncated-json", "result JSON cut short",
        _with(lambda t: truncated(result_json(t), 0.5), lambda p, _: fd.load_decoupling(p)),
        ValueError, r"is not valid JSON \(line \d+"),
    Bad("result-not-ours", "JSON that is not a frfdecouple result",
        _with(lambda t: csv_file(t, '{"format": "other"}').rename(t / "r.json"),
              lambda p, _: fd.load_decoupling(p)), ValueError,
        "is not a frfdecouple result file"),
    Bad("result-wrong-frf", "re-evaluating a result on an FRF of another shape",
        _with(result_json, lambda p, _: fd.load_decoupling(p).apply(FRF(F, np.ones((3, 2, 60))))),
        ValueError,
        "frf has 3 outputs x 2 inputs but the result"),
    Bad("result-edited-band", "result JSON whose band was edited to [5, 1]",
        _with(lambda t: edited_json(result_json(t), band=[5, 1]),
              lambda p, _: fd.load_decoupling(p)), ValueError,
        r"band must be \[low, high\] in Hz with 0 <= low < high, both finite"),
    Bad("result-edited-method", "result JSON whose method is a number",
        _with(lambda t: edited_json(result_json(t), method=3),
              lambda p, _: fd.load_decoupling(p)), ValueError, "'method' must be a string"),
    Bad("result-bool-matrix", "result JSON with true in Ty",
        _with(lambda t: edited_json(result_json(t), Ty=[[True, 0.0], [0.0, 1.0]]),
              lambda p, _: fd.load_decoupling(p)), ValueError,
        "Ty must hold real numbers, got booleans"),
    Bad("block-result-edited-band", "block result JSON whose band was edited to [-5, 5]",
        _with(lambda t: edited_json(block_result_json(t), band=[-5, 5]),
              lambda p, _: fd.load_block_decoupling(p)), ValueError,
        r"band must be \[low, high\] in Hz with 0 <= low < high"),
    Bad("block-result-edited-frf", "block result JSON whose frf n_out disagrees with Ty",
        _with(lambda t: edited_json(block_result_json(t), frf={"n_out": 9, "n_in": 2}),
              lambda p, _: fd.load_block_decoupling(p)), ValueError,
        r"frf 'n_out' is '9', but Ty \(2, 2\) and Tu \(2, 2\) are for 2 x 2"),
    Bad("result-is-block-result", "load_decoupling() of a block result file",
        _with(block_result_json, lambda p, _: fd.load_decoupling(p)), ValueError,
        "is a block result .* read it with load_block_decoupling"),
    Bad("apply-blocks-method", "apply_blocks() with a number as method",
        _call(lambda: fd.apply_blocks(plant(), np.eye(2), np.eye(2), (1, 1), method=3)),
        TypeError, "method must be a string naming where the transforms came from, got 3"),
    Bad("result-bad-extension", "result file of unknown extension",
        _with(lambda t: existing(t, "r.txt"), lambda p, _: fd.load_decoupling(p)), ValueError,
        "use .json or .npz"),
    Bad("export-existing", "transform CSVs that exist, without force",
        _with(lambda t: (existing(t, "ax_Tu.csv"), fd.apply(plant(), np.eye(2), np.eye(2)))[1],
              lambda d, t: fd.export_transforms(d, t / "ax")), FileExistsError,
        "ax_Tu.csv' exists"),
    Bad("from-control-not-frd", "from_control given a number",
        _call(lambda: FRF.from_control(5)), TypeError,
        "expects a python-control FrequencyResponseData"),
    # -- the solver and the preprocessing ---------------------------------------------------
    Bad("cpd-init-array", "cpd(init=) given an array", _call(lambda: fd.cpd(_X(), 2,
        init=np.zeros((3, 2)))), ValueError,
        r"init must be 'gevd', 'svd', 'random' or a tuple of factors \(A, B\[, C\]\), got an "
        r"array of shape \(3, 2\)"),
    Bad("cpd-callback-not-callable", "cpd(callback=5)",
        _call(lambda: fd.cpd(_X(), 2, callback=5)), TypeError,
        r"callback must be callable \(iteration, rel_error\), got int"),
    Bad("cpd-init-C-shape", "cpd(init=(A, B, C)) with a C of the wrong shape",
        _call(lambda: fd.cpd(_X(), 2, init=(*_factors()[:2], _factors()[2][:49]))), ValueError,
        r"init C must have shape \(50, 2\), got \(49, 2\)"),
    Bad("btd-init-array", "btd(init=) given an array",
        _call(lambda: fd.btd(_X(), [1, 1], init=np.zeros((3, 2)))), ValueError,
        r"init must be 'auto', 'gevd', 'cpd' or a pair of factors \(A, B\), got an array"),
    Bad("reconstruct-rank-mismatch", "reconstruct() of factors with different column counts",
        _call(lambda: solver.reconstruct((_factors()[0], _factors()[1][:, :1], _factors()[2]))),
        ValueError, r"the factors must have the same number of columns \(the rank\)"),
    Bad("core-consistency-shape", "core_consistency() of factors whose rows do not match X",
        _call(lambda: solver.core_consistency(_X(), (_factors()[0][:2], *_factors()[1:]))),
        ValueError, r"the factors' rows 2, 4, 50 must match X's shape \(3, 4, 50\)"),
    Bad("core-consistency-nan", "core_consistency() of X holding NaN",
        _call(lambda: solver.core_consistency(np.where(np.arange(600).reshape(3, 4, 50) < 5,
                                                       np.nan, _X()), _factors())),
        ValueError, r"X contains 5 non-finite value\(s\)"),
    Bad("congruence-zero-column", "congruence() with an all-zero estimated column",
        _call(lambda: solver.congruence(_factors()[0], np.column_stack(
            [_factors()[0][:, 0], np.zeros(3)]))), ValueError,
        "estimate has an all-zero column 1"),
    Bad("congruence-too-few-columns", "congruence() with fewer estimated columns than true",
        _call(lambda: solver.congruence(_factors()[0], _factors()[0][:, :1])), ValueError,
        r"estimate has 1 column\(s\), fewer than the 2 of true"),
    Bad("equilibrate-nan", "equilibrate() of H holding NaN",
        _call(lambda: preprocessing.equilibrate(np.full((2, 2, 5), np.nan))), ValueError,
        r"H contains 20 non-finite value\(s\)"),
    Bad("equilibrate-not-3d", "equilibrate() of a 2-D H",
        _call(lambda: preprocessing.equilibrate(np.ones((2, 2)))), ValueError,
        r"H must be 3-D with shape \(n_out, n_in, n_freq\)"),
    Bad("unstack-length", "unstack_real_imag() of a C not 2 n_freq long",
        _call(lambda: preprocessing.unstack_real_imag(np.ones((5, 2)), 3)), ValueError,
        "C must have 2 n_freq = 6 rows"),
    Bad("strategy-not-frf", "strategy_weights() of an array",
        _call(lambda: preprocessing.strategy_weights(np.ones((2, 2, 3)), "relative")),
        TypeError, "frf must be an FRF, got ndarray"),
    Bad("sweep-bytes-size", "weighted_sweep_bytes() of a negative size",
        _call(lambda: solver.weighted_sweep_bytes(-1, 2, 3, 4)), ValueError,
        "I must be >= 1, got -1"),
    Bad("blas-threads-size", "blas_threads_for() of a string",
        _call(lambda: solver.blas_threads_for("x")), TypeError,
        "size must be an integer, got 'x'"),
    # -- the FRF type and the interaction measures -------------------------------------------
    Bad("frf-names-int", "FRF(inputs=) an integer",
        _call(lambda: FRF(F4, H4, inputs=5)), TypeError,
        r"inputs must be a sequence of 2 strings, got 5 \(int\)"),
    Bad("frf-select-mask", "FRF.select() with a mask of the wrong length",
        _call(lambda: FRF(F4, H4).select(np.ones(3, bool))), IndexError,
        "index: a boolean mask must have one entry per frequency"),
    Bad("frf-select-float", "FRF.select() with a float",
        _call(lambda: FRF(F4, H4).select(1.5)), TypeError,
        "index must be a boolean mask or a 1-D array of integer positions"),
    Bad("frf-select-position", "FRF.select() with a position past the grid",
        _call(lambda: FRF(F4, H4).select(np.array([0, 7]))), IndexError,
        "index: position 7 is outside the 4 frequencies"),
    Bad("band-between-frequencies", "interaction_summary() over a band between two frequencies",
        _call(lambda: fd.interaction_summary(FRF(F4, H4), band=(1.2, 1.8))), ValueError,
        r"band \(1.2, 1.8\) Hz holds no frequency of the data: it lies between 1 Hz and 2 Hz"),
    Bad("criterion-not-frf", "criterion_values() of an array",
        _call(lambda: fd.interaction.criterion_values(np.ones((2, 2, 3)), "interaction_bound")),
        TypeError, "frf must be an FRF"),
    # -- example generators, the coupling experiment, the plots -------------------------------
    Bad("example-pair", "planted_system(damping=) a scalar, not a pair",
        _call(lambda: fd.examples.planted_system(2, damping=0.05)), TypeError,
        r"damping must be a pair \(low, high\) of real numbers, got 0.05"),
    Bad("example-overflow", "planted_system() whose grid overflows float64",
        _call(lambda: fd.examples.planted_system(2, f_range=(1.0, 1e308))), ValueError,
        r"the parameters f_range=\(1.0, 1e\+308\).* give a plant with non-finite"),
    Bad("example-too-large", "planted_system() of more than 2 GiB",
        _call(lambda: fd.examples.planted_system(2, n_freq=10**10)), ValueError,
        r"n_out=2, n_in=2, n_freq=10000000000 ask for .* more than the 2,147,483,648"),
    Bad("example-snr", "planted_sets() with snr_db below -5000 dB",
        _call(lambda: fd.examples.planted_sets(snr_db=-1e4)), ValueError,
        "snr_db must be >= -5000 dB"),
    Bad("example-kind-list", "realistic_plant() of a list, not a kind",
        _call(lambda: fd.examples.realistic_plant(["coupled"])), ValueError,
        r"kind must be one of \['nearly_decoupled'"),
    Bad("example-runs", "beam_tank(runs=) an integer",
        _call(lambda: fd.examples.beam_tank(runs=3)), TypeError,
        "runs must be a sequence of run names, got 3"),
    Bad("congruence-not-sequence", "factor_congruence() of an array, not a list of factors",
        _call(lambda: fd.examples.factor_congruence(np.ones((3, 2)), [np.ones((3, 2))])),
        TypeError, r"true must be a sequence \(list or tuple\) of factor matrices, got ndarray"),
    Bad("congruence-no-columns", "factor_congruence() of a factor without columns",
        _call(lambda: fd.examples.factor_congruence([np.ones((3, 0))], [np.ones((3, 2))])),
        ValueError, r"factor 0: true has no columns \(r = 0\)"),
    Bad("block-angle-pair", "largest_block_angle() of a pair, not (Ty, Tu, blocks)",
        _call(lambda: fd.examples.largest_block_angle((np.eye(2), np.eye(2)),
                                                      (np.eye(2), np.eye(2), (2,)))),
        TypeError, r"true must be a triple \(Ty, Tu, blocks\), got a tuple of length 2"),
    Bad("planted-congruence-complex", "PlantedSystem.congruence() of a complex Ty",
        _call(lambda: fd.examples.planted_system(2, n_freq=10).congruence(
            np.eye(2) * 1j, np.eye(2))), TypeError, "Ty must be real, got a complex array"),
    Bad("experiment-rank-array", "coupling_experiment() with an array rank",
        _call(lambda: fd.coupling_experiment(plant(), decouple_options={"rank": np.array([2])})),
        TypeError, r"decouple_options rank must be an integer \(n = 2\)"),
    Bad("plot-not-frf", "plot_bode_matrix() of an integer",
        _call(lambda: fd.plot_bode_matrix(5)), TypeError,
        "frfs must be an FRF or a sequence of FRF, got int"),
    Bad("plot-fig", "plot_interaction() with fig= an integer",
        _call(lambda: fd.plot_interaction(plant(), fig=5)), TypeError,
        r"fig must be a matplotlib Figure \(or None\), got int"),
    Bad("render-report-bandwidth", "render_report() with a text bandwidth",
        _call(lambda: fd.render_report(fd.compare(plant()), bandwidth="x")), TypeError,
        r"bandwidth must be a real number, got 'x' \(str\)"),
]


def _cli(*args: str, build: Callable[[Path], Any] | None = None) -> Callable[[Path], list[str]]:
    def setup(tmp: Path) -> list[str]:
        if build is not None:
            build(tmp)
        return [a.replace("{tmp}", str(tmp)) for a in args]
    return setup


IN = "{tmp}/in.npz"
CLI = [
    Bad("cli-missing-input", "input file that does not exist",
        _cli("decouple", "{tmp}/nope.npz"), None, "does not exist"),
    Bad("cli-truncated-npz", "truncated .npz",
        _cli("decouple", IN, build=lambda t: truncated(npz(t))), None, "not a readable .npz"),
    Bad("cli-pickle-npz", "pickle disguised as .npz (payload must not run)",
        _cli("decouple", IN, build=pickle_as_npz), None, "pickled Python objects"),
    Bad("cli-max-bytes", "--max-bytes below the file's data",
        _cli("decouple", IN, "--max-bytes", "1K", build=npz), None,
        r"more than max_bytes=1,024 .*--max-bytes"),
    Bad("cli-loops-without-bandwidth", "--criterion loops without --bandwidth",
        _cli("decouple", IN, "--criterion", "loops", build=npz), None,
        "--criterion loops needs --bandwidth HZ"),
    Bad("cli-bad-max-bytes", "--max-bytes that is not a byte count",
        _cli("decouple", IN, "--max-bytes", "lots", build=npz), None, "invalid byte count"),
    Bad("cli-truncated-uff", "truncated universal file",
        _cli("decouple", "{tmp}/in.uff", build=lambda t: truncated(uff(t))), None,
        "truncated"),
    Bad("cli-mixed-uff", "UFF records on different grids",
        _cli("decouple", "{tmp}/in.uff",
             build=lambda t: uff_records(t, [F, F[:-1]], [(1, 1), (1, 2)])), None,
        "do not share one abscissa"),
    Bad("cli-unknown-extension", "input of no known format",
        _cli("decouple", "{tmp}/in.xyz", build=lambda t: existing(t, "in.xyz")), None,
        "cannot tell the format"),
    Bad("cli-rank-too-large", "--rank 3 on a 2x2 plant",
        _cli("decouple", IN, "--rank", "3", build=npz), None, "rank must be <= 2"),
    Bad("cli-rank-non-numeric", "--rank two",
        _cli("decouple", IN, "--rank", "two", build=npz), None,
        "argument --rank: invalid int value: 'two'"),
    Bad("cli-band-outside", "--band beyond the data",
        _cli("decouple", IN, "--band", "200", "300", build=npz), None, "lies outside the data"),
    Bad("cli-band-too-few", "--band holding one frequency",
        _cli("decouple", IN, "--band", "10", "12", build=npz), None, "the fit needs at least"),
    Bad("cli-butter-reversed", "--butter edges reversed",
        _cli("decouple", IN, "--butter", "4", "50", "10", build=npz), None, "0 < low < high"),
    Bad("cli-butter-fractional-order", "--butter order 2.5",
        _cli("decouple", IN, "--butter", "2.5", "1", "10", build=npz), None,
        "ORDER must be a whole number"),
    Bad("cli-json-missing-folder", "--json into a missing folder",
        _cli("decouple", IN, "--json", "{tmp}/nodir/out.json", build=npz), None,
        "output folder .* does not exist"),
    Bad("cli-output-exists", "--json onto an existing file without --force",
        _cli("decouple", IN, "--json", "{tmp}/out.json",
             build=lambda t: (npz(t), existing(t, "out.json"))), None, "exists; pass --force"),
    Bad("cli-output-equals-input", "--json naming the input, even with --force",
        _cli("decouple", IN, "--json", "{tmp}/./in.npz", "--force", build=npz), None,
        "same file as the input"),
    # the other commands follow the same output rules
    Bad("cli-analyze-output-equals-input", "analyze --json naming the input",
        _cli("analyze", IN, "--json", IN, "--force", build=npz), None, "same file as the input"),
    Bad("cli-compare-missing-folder", "compare --csv into a missing folder",
        _cli("compare", IN, "--csv", "{tmp}/nodir/t.csv", build=npz), None,
        "output folder .* does not exist"),
    Bad("cli-compare-same-outputs", "compare --csv and --json naming one file",
        _cli("compare", IN, "--csv", "{tmp}/t.txt", "--json", "{tmp}/t.txt", build=npz), None,
        "name the same file"),
    Bad("cli-report-exists", "report onto an existing file without --force",
        _cli("report", IN, "-o", "{tmp}/r.html",
             build=lambda t: (npz(t), existing(t, "r.html"))), None, "exists; pass --force"),
    Bad("cli-experiment-output-equals-input", "experiment --json naming the input",
        _cli("experiment", IN, "--json", IN, "--force", build=npz), None,
        "same file as the input"),
    Bad("cli-estimate-output-equals-record", "estimate -o naming a time record",
        _cli("estimate", "{tmp}/rec.npz", "--u", "u", "--y", "y", "--fs", "100", "-o",
             "{tmp}/rec.npz", "--force",
             build=lambda t: np.savez(t / "rec.npz", u=np.ones(64), y=np.ones(64))), None,
        "same file as the input"),
    Bad("cli-estimate-nan-record", "estimate: a time record with NaN samples",
        _cli("estimate", "{tmp}/rec.npz", "--u", "u", "--y", "y", "--fs", "100", "-o",
             "{tmp}/frf.npz",
             build=lambda t: np.savez(t / "rec.npz", u=np.r_[np.ones(60), np.nan, np.ones(3)],
                                      y=np.ones(64))), None,
        r"rec\.npz': array 'u' \(--u\) has 1 NaN or Inf sample\(s\), first at sample 60"),
    Bad("cli-estimate-square-record", "estimate: a square matrix record (samples or channels?)",
        _cli("estimate", "{tmp}/rec.npz", "--u", "u", "--y", "y", "--fs", "100", "-o",
             "{tmp}/frf.npz",
             build=lambda t: np.savez(t / "rec.npz", u=np.ones((8, 8)), y=np.ones(8))), None,
        "is a square 8x8 matrix: cannot tell samples from channels"),
    Bad("cli-plot-extension", "decouple --plot of no image format",
        _cli("decouple", IN, "--plot", "{tmp}/l.txt", build=npz), None,
        r"--plot output must end in \.png, \.pdf or \.svg"),
    Bad("cli-blocks-underscore", "decouple --blocks with a size written 1_0",
        _cli("decouple", IN, "--blocks", "1_0", build=npz), None,
        "--blocks must be 'auto' or block sizes separated by commas such as 2,1,1, got '1_0'"),
    Bad("cli-method-with-blocks", "decouple --method with --blocks",
        _cli("decouple", IN, "--method", "tensor", "--blocks", "1,1", build=npz), None,
        "--method tensor does not apply with --blocks"),
    Bad("cli-transforms-folder", "--transforms prefix naming a folder",
        _cli("decouple", IN, "--transforms", "{tmp}/", build=npz), None, "names a folder"),
    Bad("cli-output-dash", "an output given as '-'",
        _cli("decouple", IN, "--json", "-", build=npz), None,
        "output '-': writing an output file to stdout is not supported"),
    Bad("cli-empty-value", "an empty output name (an unset shell variable)",
        _cli("decouple", IN, "--json", "", build=npz), None, "empty value ''"),
    Bad("cli-report-extension", "report -o not ending in .html",
        _cli("report", IN, "-o", "{tmp}/r.png", build=npz), None,
        "must end in .html or .htm"),
    Bad("cli-batch-folder", "batch given a folder as a file",
        _cli("batch", "{tmp}", "--out", "{tmp}/out", build=npz), None,
        "is a folder, not an FRF file"),
]

ALL = API + CLI


def _snapshot(tmp: Path) -> dict[str, str]:
    return {str(p.relative_to(tmp)): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file()
                                      else "<dir>")
            for p in sorted(tmp.rglob("*"))}


@pytest.mark.parametrize("case", API, ids=[c.id for c in API])
def test_api_bad_input(case: Bad, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    call = case.setup(tmp_path)
    before = _snapshot(tmp_path)
    assert case.expect is not None
    with pytest.raises(case.expect, match=case.match) as info:
        call()
    assert "\n" not in str(info.value).strip(), "the message must be one line"
    assert _snapshot(tmp_path) == before, "the failed call changed the folder"
    assert not (tmp_path / "PWNED").exists()


def _run_cli(case: Bad, tmp: Path) -> tuple[subprocess.CompletedProcess[str], dict[str, str]]:
    argv = case.setup(tmp)
    before = _snapshot(tmp)
    proc = subprocess.run([sys.executable, "-m", "frfdecouple", *argv], capture_output=True,
                          text=True, cwd=tmp, timeout=300)
    return proc, before


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Run every CLI row once, a few subprocesses at a time (each row its own process)."""
    from concurrent.futures import ThreadPoolExecutor

    tmps = {c.id: tmp_path_factory.mktemp(c.id) for c in CLI}
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {c.id: pool.submit(_run_cli, c, tmps[c.id]) for c in CLI}
        return {k: (*f.result(), tmps[k]) for k, f in futures.items()}


@pytest.mark.parametrize("case", CLI, ids=[c.id for c in CLI])
@pytest.mark.slow  # the rows run in subprocesses (isolation), several seconds in all
def test_cli_bad_input(case: Bad, cli_runs: dict[str, Any]) -> None:
    proc, before, tmp = cli_runs[case.id]
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert re.search(case.match, lines[0]), lines[0]
    assert _snapshot(tmp) == before, "the failed command changed the folder"
    assert not (tmp / "PWNED").exists()


# -- legitimate edge cases that must be accepted ---------------------------------------------
def test_zero_hz_is_accepted_everywhere(tmp_path: Path) -> None:
    frf = with_zero_hz()
    for name in ("z.npz", "z.mat", "z.csv", "z.uff"):
        assert fd.load(fd.save(frf, tmp_path / name) or tmp_path / name).freq[0] == 0.0
    # integrator removal multiplies by (j 2 pi f)^P: weight 0 at 0 Hz, the fit proceeds
    dec = fd.decouple(frf, integrator=1, rank=2)
    assert dec.Ty.shape == (2, 2) and np.isfinite(dec.rel_error)


def test_zero_hz_log_plot() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frf = with_zero_hz()
    plot = fd.plot_bode_matrix([frf], labels=["raw"])
    xs = [np.asarray(line.get_xdata()) for line in plot.lines[0]]
    plt.close(plot.figure)
    assert xs and all(x.size == frf.n_freq - 1 and x.min() > 0 for x in xs)  # 0 Hz left out


def test_pickle_payload_is_live(tmp_path: Path) -> None:
    """The catalogue's pickle rows could fail: unpickling the payload does create the marker."""
    pickle.loads(pickle_as_npz(tmp_path).read_bytes())  # noqa: S301 - our own test payload
    assert (tmp_path / "PWNED").exists()


def test_butterworth_edges_beyond_data_are_fine() -> None:
    dec = fd.decouple(plant(), weighting=Butterworth(order=2, low=0.01, high=1e4))
    assert dec.Ty.shape == (2, 2)


def test_catalogue_is_big_and_ids_unique() -> None:
    ids = [c.id for c in ALL]
    assert len(ids) == len(set(ids))
    assert len(ids) >= 30


def render_markdown() -> str:
    """docs/errors.md, generated from the table."""
    out = [
        "# The bad-input catalogue",
        "",
        "Every row is a test in `tests/test_bad_input.py` (the row id is the test id).",
        "API rows raise the listed exception with a one-line message matching the pattern;",
        "CLI rows (`frfdecouple ...`) exit with status 2 and print one line `error: ...`",
        "matching the pattern, without a traceback. No row leaves a partial output file,",
        "modifies an input, or lets a pickle payload run.",
        "",
        "Accepted edge cases (tested too): a 0 Hz bin is legitimate data in every format;",
        "integrator removal (`integrator=P > 0`) multiplies by `(j 2 pi f)^P`, so the 0 Hz bin",
        "gets weight zero (a negative `P` divides by it and is refused); log-scale Bode plots",
        "leave the 0 Hz bin out. Butterworth edges beyond the data range are fine.",
        "",
        "To add a case: append a `Bad(...)` row to `API` or `CLI` in `tests/test_bad_input.py`",
        "and regenerate this file with `python tests/test_bad_input.py > docs/errors.md`.",
        "",
    ]
    for title, rows in (("API", API), ("CLI", CLI)):
        out += [f"## {title}", "", "| id | bad input | error | message pattern |",
                "|---|---|---|---|"]
        for c in rows:
            err = "exit 2, `error: ...`" if c.expect is None else f"`{c.expect.__name__}`"
            pat = c.match.replace("|", "\\|")
            out.append(f"| `{c.id}` | {c.doc} | {err} | `{pat}` |")
        out.append("")
    return "\n".join(out) + "\n" + _untrusted_sections()


def _untrusted_sections() -> str:
    """The guarantee for untrusted files and the fuzzing campaign (tests/fuzz/fuzz_report.py)."""
    import importlib.util

    path = ROOT / "tests" / "fuzz" / "fuzz_report.py"
    spec = importlib.util.spec_from_file_location("fuzz_report", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return str(module.render())


def test_docs_list_every_row() -> None:
    doc = (ROOT / "docs" / "errors.md").read_text(encoding="utf-8")
    missing = [c.id for c in ALL if f"`{c.id}`" not in doc]
    assert not missing, f"docs/errors.md lacks {missing}: regenerate it (see its header)"


if __name__ == "__main__":
    print(render_markdown())
