"""The result file format (JSON, or NPZ with the JSON as ``meta``): dictionaries and arrays.

This module knows the format, not the result types: ``Decoupling.to_dict()``
gives the dictionary :func:`write_result` writes, and
:func:`frfdecouple.load_decoupling` builds a ``LoadedDecoupling`` from what
:func:`read_result` reads.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..data import FRF
from ._atomic import atomic_path, check_output_path
from ._checks import check_input_file
from ._limits import guarded, over_limit
from ._safejson import MAX_JSON_BYTES, parse_json, read_json
from ._tables import restore_floats

__all__ = ["RESULT_FORMAT", "write_result", "read_result", "ResultFile", "export_transforms",
           "load_transforms", "read_matrix_csv", "transform_paths"]

#: Identifier and version of the JSON result format.
RESULT_FORMAT = "frfdecouple-result/1"
#: The JSON format of a decoupling of many sets (``SetDecoupling.save``): its common ``Ty``,
#: ``Tu`` are read as a result file's (:func:`_sets_as_result`).
SETS_FORMAT = "frfdecouple-sets/1"


def write_result(meta: Mapping[str, Any], path: str | os.PathLike[str], *,
                 arrays: Mapping[str, np.ndarray] | None = None, force: bool = True) -> None:
    """Write a result dictionary as JSON (``.json``) or NPZ (``.npz``), atomically.

    ``meta`` must be JSON-serialisable (strict: no NaN/Infinity literals) and
    hold ``"format": RESULT_FORMAT``. The NPZ file holds ``arrays`` and the
    JSON text of ``meta`` as its ``meta`` entry; the JSON file holds ``meta``
    only.
    """
    out = check_output_path(path, force=force)
    suffix = out.suffix.lower()
    if suffix == ".json":
        text = json.dumps(meta, indent=2, allow_nan=False)
        with atomic_path(out) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")
    elif suffix == ".npz":
        text = json.dumps(meta, allow_nan=False)
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            entries: dict[str, Any] = {**dict(arrays or {}), "meta": np.array(text)}
            np.savez(fh, **entries)
    else:
        raise ValueError(
            f"cannot tell the result format from the extension of {str(out)!r}: use .json or .npz"
        )


# -- reading results back ---------------------------------------------------------------
def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ResultFile:
    """What a result file holds, checked against the format.

    Attributes
    ----------
    meta : dict
        The JSON dictionary, non-finite floats restored (``"inf"`` -> ``inf``).
    Ty, Tu : ndarray
        Finite real 2-D transforms that agree on the rank (read-only).
    band : tuple of float or None
    siso : ndarray or None
    freq : ndarray or None
    decoupled : FRF or None
        The SISO FRFs, their frequencies (Hz) and the decoupled plant (NPZ only).
    path : str
    sets : dict or None
        A sets file's per-set statistics, checked: ``labels`` (tuple of str), ``median``,
        ``p90``, ``set_norms`` (read-only float arrays, one per label) and ``worst_set``
        (an index); ``None`` for other files.
    """

    meta: dict[str, Any] = field(repr=False)
    Ty: np.ndarray
    Tu: np.ndarray
    band: tuple[float, float] | None
    siso: np.ndarray | None = field(default=None, repr=False)
    freq: np.ndarray | None = field(default=None, repr=False)
    decoupled: FRF | None = field(default=None, repr=False)
    path: str = ""
    sets: dict[str, Any] | None = field(default=None, repr=False)


def _holds_bool(value: Any) -> bool:
    """Whether a JSON value (nested lists) holds a boolean anywhere."""
    if isinstance(value, bool):
        return True
    return isinstance(value, list) and any(_holds_bool(v) for v in value)


def _matrix(value: Any, name: str, p: Path) -> np.ndarray:
    # booleans and complex numbers are not matrix entries: NumPy read true as 1.0 and took
    # the real part of a complex array (a hand-edited file loaded other transforms)
    if (_holds_bool(value) or (isinstance(value, np.ndarray)
                               and value.dtype.kind not in "iuf")):
        kind = value.dtype if isinstance(value, np.ndarray) else "booleans"
        raise ValueError(f"{str(p)!r}: {name} must hold real numbers, got {kind}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{str(p)!r}: {name} is not a numeric matrix") from None
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{str(p)!r}: {name} must be a non-empty 2-D matrix, got shape "
                         f"{arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{str(p)!r}: {name} contains NaN or Inf")
    return arr


def _from_meta(meta: Any, p: Path) -> dict[str, Any]:
    if not isinstance(meta, dict):
        raise ValueError(f"{str(p)!r} is not a frfdecouple result file (no JSON object)")
    fmt = meta.get("format")
    if fmt == SETS_FORMAT:
        meta = _sets_as_result(meta, p)
        fmt = RESULT_FORMAT
    if isinstance(fmt, str) and fmt.startswith("frfdecouple-block-result/"):
        # (said only "is not a frfdecouple result file", with no hint where it is read)
        raise ValueError(f"{str(p)!r} is a block result (format {fmt!r}), not a diagonal "
                         "one: read it with load_block_decoupling; `frfdecouple decouple "
                         "--blocks ... --transforms PREFIX` writes its transforms")
    if not isinstance(fmt, str) or not fmt.startswith("frfdecouple-result/"):
        raise ValueError(f"{str(p)!r} is not a frfdecouple result file (format {fmt!r}, "
                         f"expected {RESULT_FORMAT!r})")
    if fmt != RESULT_FORMAT:
        raise ValueError(f"{str(p)!r} uses result format {fmt!r}; this frfdecouple reads "
                         f"{RESULT_FORMAT!r} (upgrade frfdecouple)")
    missing = [k for k in ("Ty", "Tu", "method", "rel_error") if k not in meta]
    if missing:
        raise ValueError(f"{str(p)!r}: result file lacks {missing}")
    if not isinstance(meta["method"], str):  # (a hand-edited 3 or null loaded)
        raise ValueError(f"{str(p)!r}: 'method' must be a string, got "
                         f"{str(meta['method'])[:60]!r}")
    return meta


def _sets_as_result(meta: dict[str, Any], p: Path) -> dict[str, Any]:
    """A :data:`SETS_FORMAT` dictionary as a result file's: the common transforms, the method,
    the RMS relative error over the sets, the band, the options, and the warnings and notes
    as the diagnostics (the per-set statistics: :func:`_set_statistics`)."""
    for key, kind in (("warnings", list), ("notes", list), ("options", (dict, type(None)))):
        if not isinstance(meta.get(key, [] if kind is list else None), kind):
            raise ValueError(f"{str(p)!r}: {key!r} of a sets result must be a "
                             f"{'list' if kind is list else 'JSON object'}")
    out: dict[str, Any] = {k: meta[k] for k in ("Ty", "Tu", "method", "rel_error", "band",
                                                "version", "frf") if k in meta}
    out["format"] = RESULT_FORMAT
    out["options"] = meta.get("options")
    out["diagnostics"] = {"warnings": meta.get("warnings", []), "notes": meta.get("notes", [])}
    return out


_SET_KEYS = ("labels", "median", "p90", "worst_set", "set_norms")


def _set_statistics(meta: Any, p: Path) -> dict[str, Any] | None:
    """The per-set statistics of a sets result (:data:`SETS_FORMAT`), checked: ``labels``
    strings, ``median``, ``p90`` and ``set_norms`` numbers (``"inf"``/``"nan"`` as
    :func:`jsonable` writes them), one per label, and ``worst_set`` an index into them;
    ``None`` for another format, or a sets file that holds none of them."""
    if not isinstance(meta, dict) or meta.get("format") != SETS_FORMAT:
        return None
    present = [k for k in _SET_KEYS if k in meta]
    if not present:
        return None
    if len(present) < len(_SET_KEYS):
        raise ValueError(f"{str(p)!r}: a sets result holds {present} of its per-set "
                         f"statistics but lacks {[k for k in _SET_KEYS if k not in meta]}")
    labels = meta["labels"]
    if (not isinstance(labels, list) or not labels
            or not all(isinstance(x, str) for x in labels)):
        raise ValueError(f"{str(p)!r}: 'labels' of a sets result must be a non-empty list of "
                         f"strings, got {str(labels)[:60]!r}")
    k = len(labels)
    out: dict[str, Any] = {"labels": tuple(labels)}
    for key in ("median", "p90", "set_norms"):
        vals = restore_floats(meta[key])
        if (not isinstance(vals, list) or len(vals) != k
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in vals)):
            raise ValueError(f"{str(p)!r}: {key!r} of a sets result must be a list of {k} "
                             f"numbers (one per label), got {str(meta[key])[:60]!r}")
        out[key] = _readonly(np.array(vals, dtype=float))
    worst = meta["worst_set"]
    if isinstance(worst, bool) or not isinstance(worst, int) or not 0 <= worst < k:
        raise ValueError(f"{str(p)!r}: 'worst_set' of a sets result must be an index from 0 "
                         f"to {k - 1}, got {str(worst)[:60]!r}")
    out["worst_set"] = worst
    return out


def check_sections(meta: dict[str, Any], p: Path, Ty: np.ndarray, Tu: np.ndarray) -> None:
    """Check what the loaded records use later: ``rel_error`` a number, ``options``,
    ``diagnostics`` and ``frf`` objects (or null), the signal names in ``frf`` lists of
    strings as long as ``Ty`` has rows and ``Tu`` columns, ``diagnostics.warnings`` a list."""
    rel_error = meta.get("rel_error")
    if rel_error in ("inf", "-inf", "nan"):  # non-finite, as jsonable writes it
        rel_error = 0.0
    if isinstance(rel_error, bool) or not isinstance(rel_error, (int, float)):
        raise ValueError(f"{str(p)!r}: rel_error must be a number, got {str(rel_error)[:60]!r}")
    for key in ("options", "diagnostics", "frf"):
        if not isinstance(meta.get(key), (dict, type(None))):
            raise ValueError(f"{str(p)!r}: {key!r} must be a JSON object, got "
                             f"{type(meta[key]).__name__}")
    info = meta.get("frf") or {}
    for key, n in (("outputs", Ty.shape[0]), ("inputs", Tu.shape[1])):
        names = info.get(key)
        if names in (None, []):
            continue
        if (not isinstance(names, list) or len(names) != n
                or not all(isinstance(x, str) for x in names)):
            raise ValueError(f"{str(p)!r}: frf {key!r} must be a list of {n} names, got "
                             f"{str(names)[:60]!r}")
    warns = (meta.get("diagnostics") or {}).get("warnings")
    if warns is not None and not isinstance(warns, list):
        raise ValueError(f"{str(p)!r}: diagnostics 'warnings' must be a list, got "
                         f"{str(warns)[:60]!r}")


def check_band(band: Any, p: Path) -> tuple[float, float] | None:
    """The stored band: null, or two numbers (``"inf"``, as :func:`jsonable` writes it, too)."""
    if band is None:
        return None
    if not (isinstance(band, list) and len(band) == 2) or any(
            isinstance(b, bool) or not isinstance(b, (int, float, str)) for b in band):
        raise ValueError(f"{str(p)!r}: band must be [low, high] or null, got {str(band)[:60]!r}")
    try:
        lo, hi = float(band[0]), float(band[1])
    except (ValueError, OverflowError):
        raise ValueError(f"{str(p)!r}: band must be [low, high] or null, got "
                         f"{str(band)[:60]!r}") from None
    # the checks the fit made of its band (decouple refuses an infinite, negative or empty
    # band), here, where the file can be named: a hand-edited [5, 1], ["nan", 5] or [-5, 5]
    # loaded, and apply() then refused it without naming the file
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"{str(p)!r}: band must be [low, high] in Hz with 0 <= low < high, "
                         f"both finite, got {str(band)[:60]!r}")
    return lo, hi


def _record(meta: dict[str, Any], p: Path, Ty: np.ndarray, Tu: np.ndarray,
            **extra: Any) -> ResultFile:
    if Ty.shape[1] != Tu.shape[0]:
        raise ValueError(f"{str(p)!r}: Ty {Ty.shape} and Tu {Tu.shape} disagree on the rank")
    band = check_band(meta.get("band"), p)
    check_sections(meta, p, Ty, Tu)
    return ResultFile(meta=restore_floats(meta), Ty=_readonly(Ty), Tu=_readonly(Tu), band=band,
                      path=str(p), **extra)


def _load_json(p: Path) -> ResultFile:
    raw = read_json(p)
    meta = _from_meta(raw, p)
    return _record(meta, p, _matrix(meta["Ty"], "Ty", p), _matrix(meta["Tu"], "Tu", p),
                   sets=_set_statistics(raw, p))


def _load_npz(p: Path) -> ResultFile:
    from ._npz import read_npz_arrays

    arrays = read_npz_arrays(p, "result file")
    missing = [k for k in ("meta", "Ty", "Tu") if k not in arrays]
    if missing:
        raise ValueError(f"{str(p)!r} is not a frfdecouple result file: it lacks {missing} "
                         f"(it holds {sorted(arrays)})")
    meta = _from_meta(parse_json(str(arrays["meta"]), p, "its 'meta' entry"), p)
    Ty, Tu = _matrix(arrays["Ty"], "Ty", p), _matrix(arrays["Tu"], "Tu", p)
    extra: dict[str, Any] = {}
    if all(k in arrays for k in ("siso", "freq", "decoupled")):
        names = [f"c{m + 1}" for m in range(Ty.shape[1])]
        try:
            dec = FRF(arrays["freq"], arrays["decoupled"], inputs=names, outputs=names)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{str(p)!r}: decoupled plant: {exc}") from None
        extra = {"siso": _readonly(arrays["siso"].astype(complex)), "freq": dec.freq,
                 "decoupled": dec}
    return _record(meta, p, Ty, Tu, **extra)


def read_result(path: str | os.PathLike[str]) -> ResultFile:
    """Read and check a result file (``.json`` or ``.npz``) written by :func:`write_result`."""
    p = check_input_file(path, "result file")
    suffix = p.suffix.lower()
    if suffix == ".json":
        return guarded(p, "result file", lambda: _load_json(p))
    if suffix == ".npz":
        return guarded(p, "result file", lambda: _load_npz(p))
    raise ValueError(f"cannot tell the result format of {str(p)!r} from its extension: "
                     "use .json or .npz")


# -- transforms as CSV for a controller configuration -----------------------------------
_TRANSFORMS = ("Ty", "Tu", "Ty_pinv", "Tu_pinv")


def _transform_tables(dec: Any) -> dict[str, tuple[np.ndarray, list[str], list[str], str]]:
    Ty = np.asarray(dec.Ty, dtype=float)
    Tu = np.asarray(dec.Tu, dtype=float)
    frf = getattr(dec, "frf", None)  # a Decoupling knows its FRF; a LoadedDecoupling the names
    if isinstance(frf, FRF):
        outputs, inputs = list(frf.outputs), list(frf.inputs)
    else:
        outputs, inputs = list(dec.outputs), list(dec.inputs)
    ch = [f"c{m + 1}" for m in range(Ty.shape[1])]
    # the inverses that form the result's decoupled plant, where the result has them (a
    # Decoupling, a block result, a loaded one: pinv for transforms of channels in comparable
    # units, the same bits; for channels in units far apart the rescaled inverse, which pinv
    # of the transform alone is not); else pinv
    Py = np.asarray(dec.output_transform if hasattr(dec, "output_transform")
                    else np.linalg.pinv(Ty), dtype=float)
    Pu = np.asarray(dec.input_transform if hasattr(dec, "input_transform")
                    else np.linalg.pinv(Tu), dtype=float)
    return {
        "Ty": (Ty, outputs, ch, "Ty (n_out x r): H ~ Ty diag(s) Tu; rows outputs, columns "
               "channels"),
        "Tu": (Tu, ch, inputs, "Tu (r x n_in); rows channels, columns inputs"),
        "Ty_pinv": (Py, ch, outputs, "pinv(Ty) (r x n_out): measured outputs "
                    "-> decoupled measurements"),
        "Tu_pinv": (Pu, inputs, ch, "pinv(Tu) (n_in x r): decoupled controller "
                    "outputs -> actuator commands"),
    }


def transform_paths(prefix: str | os.PathLike[str], inverses: bool = True) -> dict[str, Path]:
    """The files :func:`export_transforms` writes for ``prefix``: ``<prefix>_Ty.csv``, ..."""
    names = _TRANSFORMS if inverses else _TRANSFORMS[:2]
    if not isinstance(prefix, (str, os.PathLike)):  # os.fspath: "expected str, bytes ..."
        raise TypeError(f"prefix must be a str or os.PathLike, got {type(prefix).__name__}")
    base = os.fspath(prefix)
    return {n: Path(f"{base}_{n}.csv") for n in names}


def export_transforms(dec: Any, prefix: str | os.PathLike[str], *, force: bool = False,
                      inverses: bool = True) -> tuple[Path, ...]:
    """Write ``Ty``, ``Tu`` (and ``pinv`` of each) as labelled CSV matrices.

    Files ``<prefix>_Ty.csv``, ``<prefix>_Tu.csv`` and, with ``inverses``,
    ``<prefix>_Ty_pinv.csv`` (sensors -> decoupled measurements) and
    ``<prefix>_Tu_pinv.csv`` (decoupled controller outputs -> actuators), the
    two a controller applies: the result's ``output_transform`` and
    ``input_transform`` where it has them (the inverses that form its decoupled
    plant, rescaled for channels in units far apart), else ``pinv``. Layout: a
    ``#`` comment line, a header row (empty corner cell, then the column
    labels), then one row per matrix row
    starting with its label; values with ``repr`` precision, so
    :func:`load_transforms` returns ``Ty``, ``Tu`` bit-identical.

    Every path is checked before anything is written (folder exists, no
    overwrite unless ``force``); each file is written atomically.

    Parameters
    ----------
    dec : Decoupling or LoadedDecoupling
    prefix : path-like
    force : bool
        Overwrite existing files.
    inverses : bool
        Also write the pseudo-inverses.

    Returns
    -------
    tuple of Path
        The files written.

    Raises
    ------
    TypeError
        When ``dec`` has no ``Ty`` and ``Tu`` (not a decoupling result).
    FileExistsError
        When one of the files exists and ``force`` is false (nothing is
        written).
    FileNotFoundError
        When the folder of ``prefix`` does not exist.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import FRF, apply, export_transforms, load_transforms
    >>> f = np.linspace(1.0, 10.0, 8)
    >>> dec = apply(FRF(f, np.ones((2, 2, 8), complex)), np.eye(2), [[1.0, 0.5], [0.0, 1.0]])
    >>> prefix = os.path.join(tempfile.mkdtemp(), "axis")
    >>> [p.name for p in export_transforms(dec, prefix)]
    ['axis_Ty.csv', 'axis_Tu.csv', 'axis_Ty_pinv.csv', 'axis_Tu_pinv.csv']
    >>> Ty, Tu = load_transforms(prefix)
    >>> bool(np.array_equal(Tu, dec.Tu))
    True
    """
    if not hasattr(dec, "Ty") or not hasattr(dec, "Tu"):
        raise TypeError(f"dec must be a Decoupling or LoadedDecoupling, got {type(dec).__name__}")
    paths = transform_paths(prefix, inverses)
    for p in paths.values():
        check_output_path(p, force=force)
    tables = _transform_tables(dec)
    for name, p in paths.items():
        M, rows, cols, title = tables[name]
        buf = io.StringIO()
        buf.write(f"# frfdecouple {title}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([""] + cols)
        for label, row in zip(rows, M, strict=True):
            w.writerow([label] + [repr(float(v)) for v in row])
        with atomic_path(p) as tmp:
            tmp.write_text(buf.getvalue(), encoding="utf-8")
    return tuple(paths.values())


def read_matrix_csv(path: str | os.PathLike[str]) -> tuple[np.ndarray, list[str], list[str]]:
    """Read a labelled CSV matrix written by :func:`export_transforms`.

    Returns ``(M, row_labels, column_labels)``. A file that is not such a matrix
    (not UTF-8 text, ragged, non-numeric or non-finite values, larger than
    64 MiB) raises ``ValueError`` naming it.
    """
    p = check_input_file(path, "matrix file")
    size = p.stat().st_size
    if size > MAX_JSON_BYTES:
        raise over_limit(p, "the matrix file", size, MAX_JSON_BYTES)
    M, labels, cols = guarded(p, "matrix file (CSV)", lambda: _read_matrix_csv(p))
    if M.size and not np.all(np.isfinite(M)):
        raise ValueError(f"{str(p)!r}: the matrix contains NaN or Inf")
    return M, labels, cols


def _read_matrix_csv(p: Path) -> tuple[np.ndarray, list[str], list[str]]:
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not a UTF-8 text (CSV) file ({exc})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    if len(rows) < 2:
        raise ValueError(f"{str(p)!r}: a matrix file needs a header row and at least one row")
    cols = rows[0][1:]
    labels, values = [], []
    for k, row in enumerate(rows[1:], 2):
        if len(row) != len(cols) + 1:
            raise ValueError(f"{str(p)!r} row {k}: {len(row) - 1} values, header has {len(cols)}")
        labels.append(row[0])
        try:
            values.append([float(v) for v in row[1:]])
        except ValueError:
            raise ValueError(f"{str(p)!r} row {k}: non-numeric value") from None
    return np.array(values, dtype=float), labels, cols


def load_transforms(prefix: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read ``(Ty, Tu)`` back from the files of :func:`export_transforms`.

    Parameters
    ----------
    prefix : str or path
        The prefix given to :func:`export_transforms` (the files are
        ``<prefix>_Ty.csv`` and ``<prefix>_Tu.csv``).

    Returns
    -------
    (ndarray, ndarray)
        ``Ty`` ``(n_out, r)`` and ``Tu`` ``(r, n_in)``, exactly as written.

    Raises
    ------
    FileNotFoundError
        When ``<prefix>_Ty.csv`` or ``<prefix>_Tu.csv`` does not exist.
    ValueError
        When a file is not such a matrix (not UTF-8 text, ragged, non-numeric
        or non-finite values, larger than 64 MiB), or ``Ty`` and ``Tu``
        disagree on the rank; the message names the file.
    """
    paths = transform_paths(prefix, inverses=False)
    Ty = read_matrix_csv(paths["Ty"])[0]
    Tu = read_matrix_csv(paths["Tu"])[0]
    if Ty.shape[1] != Tu.shape[0]:
        raise ValueError(f"{str(paths['Ty'])!r} has {Ty.shape[1]} columns but "
                         f"{str(paths['Tu'])!r} has {Tu.shape[0]} rows")
    return Ty, Tu
