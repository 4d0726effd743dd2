"""The JSON (and NPZ) result format written by ``Decoupling.save`` and the CLI."""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path, check_output_path
from ._limits import guarded
from ._safejson import parse_json, read_json

if TYPE_CHECKING:  # pragma: no cover
    from ..decoupling._result import Decoupling

__all__ = ["save_decoupling", "decoupling_to_dict", "RESULT_FORMAT", "LoadedDecoupling",
           "load_decoupling", "export_transforms", "load_transforms", "read_matrix_csv",
           "transform_paths"]

#: Identifier and version of the JSON result format.
RESULT_FORMAT = "frfdecouple-result/1"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": value.real.tolist(), "imag": value.imag.tolist()}
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return repr(value)


def decoupling_to_dict(dec: Decoupling) -> dict[str, Any]:
    """The JSON result format as a dictionary."""
    from .. import __version__

    return {
        "format": RESULT_FORMAT,
        "version": __version__,
        "method": dec.method,
        "rank": dec.rank,
        "Ty": dec.Ty.tolist(),
        "Tu": dec.Tu.tolist(),
        "rel_error": _jsonable(float(dec.rel_error)),
        "band": None if dec.band is None else list(dec.band),
        "options": _jsonable(dec.options),
        "diagnostics": _jsonable(dec.diagnostics.to_dict()),
        "frf": {
            "n_out": dec.frf.n_out, "n_in": dec.frf.n_in, "n_freq": dec.frf.n_freq,
            "freq_min_hz": float(dec.frf.freq[0]), "freq_max_hz": float(dec.frf.freq[-1]),
            "inputs": list(dec.frf.inputs), "outputs": list(dec.frf.outputs),
        },
    }


def save_decoupling(dec: Decoupling, path: str | os.PathLike[str], *, force: bool = True) -> None:
    """Write ``dec`` as JSON (``.json``) or NPZ (``.npz``), atomically."""
    out = check_output_path(path, force=force)
    suffix = out.suffix.lower()
    if suffix == ".json":
        text = json.dumps(decoupling_to_dict(dec), indent=2, allow_nan=False)
        with atomic_path(out) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")
    elif suffix == ".npz":
        meta = json.dumps(decoupling_to_dict(dec), allow_nan=False)
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh, Ty=dec.Ty, Tu=dec.Tu, siso=dec.siso, freq=dec.frf.freq,
                decoupled=dec.decoupled.H, meta=np.array(meta),
            )
    else:
        raise ValueError(
            f"cannot tell the result format from the extension of {str(out)!r}: use .json or .npz"
        )


# -- reading results back ---------------------------------------------------------------
def _restore_floats(value: Any) -> Any:
    """Undo :func:`_jsonable`'s text for non-finite floats ("inf", "-inf", "nan")."""
    if isinstance(value, dict):
        return {k: _restore_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore_floats(v) for v in value]
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class LoadedDecoupling:
    """A decoupling result read back from a file by :func:`load_decoupling`.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
    Tu : ndarray, shape (r, n_in)
        The real transforms, bit-identical to those saved.
    rel_error : float
    method : str
    options : dict
        The options as stored (JSON types: lists instead of arrays; objects
        such as a ``Butterworth`` weighting as their ``repr``).
    diagnostics : dict
        ``Diagnostics.to_dict()`` as stored.
    band : tuple of float or None
    version : str
        frfdecouple version that wrote the file.
    frf_info : dict
        Shape, frequency range (Hz) and signal names of the decoupled FRF.
    siso : ndarray, shape (r, n_freq), or None
        SISO FRFs (NPZ results only).
    freq : ndarray or None
        Frequencies in Hz of ``siso`` and ``decoupled`` (NPZ results only).
    decoupled : FRF or None
        The decoupled plant (NPZ results only).
    path : str
        The file read.
    """

    Ty: np.ndarray
    Tu: np.ndarray
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: dict[str, Any]
    band: tuple[float, float] | None
    version: str
    frf_info: dict[str, Any] = field(repr=False)
    siso: np.ndarray | None = field(default=None, repr=False)
    freq: np.ndarray | None = field(default=None, repr=False)
    decoupled: FRF | None = field(default=None, repr=False)
    path: str = ""

    @property
    def rank(self) -> int:
        """Number of decoupled channels ``r``."""
        return int(self.Ty.shape[1])

    @property
    def output_transform(self) -> np.ndarray:
        """``pinv(Ty)`` ``(r, n_out)``: sensors -> decoupled measurements."""
        return np.linalg.pinv(self.Ty)

    @property
    def input_transform(self) -> np.ndarray:
        """``pinv(Tu)`` ``(n_in, r)``: decoupled controller outputs -> actuators."""
        return np.linalg.pinv(self.Tu)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names of the decoupled FRF (``u1..`` when not stored)."""
        names = self.frf_info.get("inputs") or [f"u{j + 1}" for j in range(self.Tu.shape[1])]
        return tuple(str(n) for n in names)

    @property
    def outputs(self) -> tuple[str, ...]:
        """Output names of the decoupled FRF (``y1..`` when not stored)."""
        names = self.frf_info.get("outputs") or [f"y{i + 1}" for i in range(self.Ty.shape[0])]
        return tuple(str(n) for n in names)

    def summary(self) -> str:
        """A readable multi-line report."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        lines = [
            f"Decoupling ({self.method}) read from {self.path!r} (frfdecouple {self.version}): "
            f"{self.Ty.shape[0]} outputs x {self.Tu.shape[1]} inputs -> {self.rank} channels, "
            f"band {band}",
            f"  relative reconstruction error: {self.rel_error:.3e}",
            "  Ty =", _fmt(self.Ty), "  Tu =", _fmt(self.Tu),
        ]
        lines += [f"  WARNING: {w}" for w in self.diagnostics.get("warnings", [])]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _fmt(M: np.ndarray) -> str:
    return "\n".join("    [" + " ".join(f"{v:+.4f}" for v in row) + "]" for row in M)


def _matrix(value: Any, name: str, p: Path) -> np.ndarray:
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
    if not isinstance(fmt, str) or not fmt.startswith("frfdecouple-result/"):
        raise ValueError(f"{str(p)!r} is not a frfdecouple result file (format {fmt!r}, "
                         f"expected {RESULT_FORMAT!r})")
    if fmt != RESULT_FORMAT:
        raise ValueError(f"{str(p)!r} uses result format {fmt!r}; this frfdecouple reads "
                         f"{RESULT_FORMAT!r} (upgrade frfdecouple)")
    missing = [k for k in ("Ty", "Tu", "method", "rel_error") if k not in meta]
    if missing:
        raise ValueError(f"{str(p)!r}: result file lacks {missing}")
    return meta


def _record(meta: dict[str, Any], p: Path, Ty: np.ndarray, Tu: np.ndarray,
            **extra: Any) -> LoadedDecoupling:
    if Ty.shape[1] != Tu.shape[0]:
        raise ValueError(f"{str(p)!r}: Ty {Ty.shape} and Tu {Tu.shape} disagree on the rank")
    band = meta.get("band")
    if band is not None:
        if not (isinstance(band, list) and len(band) == 2):
            raise ValueError(f"{str(p)!r}: band must be [low, high] or null, got {band!r}")
        band = (float(band[0]), float(band[1]))
    return LoadedDecoupling(
        Ty=_readonly(Ty), Tu=_readonly(Tu), rel_error=float(_restore_floats(meta["rel_error"])),
        method=str(meta["method"]), options=_restore_floats(meta.get("options") or {}),
        diagnostics=_restore_floats(meta.get("diagnostics") or {}), band=band,
        version=str(meta.get("version", "")), frf_info=dict(meta.get("frf") or {}),
        path=str(p), **extra,
    )


def _load_json(p: Path) -> LoadedDecoupling:
    meta = _from_meta(read_json(p), p)
    return _record(meta, p, _matrix(meta["Ty"], "Ty", p), _matrix(meta["Tu"], "Tu", p))


def _load_npz(p: Path) -> LoadedDecoupling:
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


def load_decoupling(path: str | os.PathLike[str], frf: Any = None
                    ) -> LoadedDecoupling | Decoupling:
    """Read a decoupling result written by ``Decoupling.save`` or the CLI (JSON or NPZ).

    Parameters
    ----------
    path : path-like
        A ``.json`` or ``.npz`` result file.
    frf : FRF or python-control FrequencyResponseData, optional
        When given, the stored transforms are re-evaluated on it with
        :func:`frfdecouple.apply` (over the stored band) and a full
        :class:`Decoupling` is returned.

    Returns
    -------
    LoadedDecoupling or Decoupling
        Without ``frf``: a frozen record of what the file holds (``Ty``,
        ``Tu`` bit-identical to those saved). With ``frf``: a Decoupling.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import FRF, apply, load_decoupling
    >>> f = np.linspace(1.0, 10.0, 8)
    >>> H = np.zeros((2, 2, 8), complex); H[0, 0] = 1 / (1 + 1j * f); H[1, 1] = 2.0
    >>> dec = apply(FRF(f, H), np.eye(2), np.eye(2))
    >>> path = os.path.join(tempfile.mkdtemp(), "dec.json")
    >>> dec.save(path)
    >>> rec = load_decoupling(path)
    >>> bool(np.array_equal(rec.Ty, dec.Ty)), rec.method
    (True, 'user')
    """
    from ._checks import check_input_file

    p = check_input_file(path, "result file")
    suffix = p.suffix.lower()
    if suffix == ".json":
        rec = guarded(p, "result file", lambda: _load_json(p))
    elif suffix == ".npz":
        rec = guarded(p, "result file", lambda: _load_npz(p))
    else:
        raise ValueError(f"cannot tell the result format of {str(p)!r} from its extension: "
                         "use .json or .npz")
    if frf is None:
        return rec
    from ..decoupling._result import _coerce_frf, apply

    target = _coerce_frf(frf)
    if (target.n_out, target.n_in) != (rec.Ty.shape[0], rec.Tu.shape[1]):
        raise ValueError(
            f"frf has {target.n_out} outputs x {target.n_in} inputs but the result in "
            f"{str(p)!r} is for {rec.Ty.shape[0]} x {rec.Tu.shape[1]}"
        )
    return apply(target, rec.Ty, rec.Tu, band=rec.band, method=rec.method)


# -- transforms as CSV for a controller configuration -----------------------------------
_TRANSFORMS = ("Ty", "Tu", "Ty_pinv", "Tu_pinv")


def _transform_tables(dec: Any) -> dict[str, tuple[np.ndarray, list[str], list[str], str]]:
    Ty = np.asarray(dec.Ty, dtype=float)
    Tu = np.asarray(dec.Tu, dtype=float)
    if isinstance(dec, LoadedDecoupling):
        outputs, inputs = list(dec.outputs), list(dec.inputs)
    else:
        outputs, inputs = list(dec.frf.outputs), list(dec.frf.inputs)
    ch = [f"c{m + 1}" for m in range(Ty.shape[1])]
    return {
        "Ty": (Ty, outputs, ch, "Ty (n_out x r): H ~ Ty diag(s) Tu; rows outputs, columns "
               "channels"),
        "Tu": (Tu, ch, inputs, "Tu (r x n_in); rows channels, columns inputs"),
        "Ty_pinv": (np.linalg.pinv(Ty), ch, outputs, "pinv(Ty) (r x n_out): measured outputs "
                    "-> decoupled measurements"),
        "Tu_pinv": (np.linalg.pinv(Tu), inputs, ch, "pinv(Tu) (n_in x r): decoupled controller "
                    "outputs -> actuator commands"),
    }


def transform_paths(prefix: str | os.PathLike[str], inverses: bool = True) -> dict[str, Path]:
    """The files :func:`export_transforms` writes for ``prefix``: ``<prefix>_Ty.csv``, ..."""
    names = _TRANSFORMS if inverses else _TRANSFORMS[:2]
    base = os.fspath(prefix)
    return {n: Path(f"{base}_{n}.csv") for n in names}


def export_transforms(dec: Any, prefix: str | os.PathLike[str], *, force: bool = False,
                      inverses: bool = True) -> tuple[Path, ...]:
    """Write ``Ty``, ``Tu`` (and ``pinv`` of each) as labelled CSV matrices.

    Files ``<prefix>_Ty.csv``, ``<prefix>_Tu.csv`` and, with ``inverses``,
    ``<prefix>_Ty_pinv.csv`` (sensors -> decoupled measurements) and
    ``<prefix>_Tu_pinv.csv`` (decoupled controller outputs -> actuators), the
    two a controller applies. Layout: a ``#`` comment line, a header row
    (empty corner cell, then the column labels), then one row per matrix row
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

    Returns ``(M, row_labels, column_labels)``.
    """
    from ._checks import check_input_file

    p = check_input_file(path, "matrix file")
    lines = [ln for ln in p.read_text(encoding="utf-8").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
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
    """
    paths = transform_paths(prefix, inverses=False)
    Ty = read_matrix_csv(paths["Ty"])[0]
    Tu = read_matrix_csv(paths["Tu"])[0]
    if Ty.shape[1] != Tu.shape[0]:
        raise ValueError(f"{str(paths['Ty'])!r} has {Ty.shape[1]} columns but "
                         f"{str(paths['Tu'])!r} has {Tu.shape[0]} rows")
    return Ty, Tu
