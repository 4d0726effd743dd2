"""MATLAB MAT-files: v4, v6, v7 (scipy.io) and v7.3 (HDF5, via h5py).

Reading finds the response and the frequency variables by name (options
``H=``, ``freq=`` in Hz or ``omega=`` in rad/s) or by a documented
auto-detection, and reorders ``H`` from ``layout``. In v7.3 files MATLAB
stores every array with its axes reversed (column-major order seen from
HDF5) and complex numbers as a compound type with fields ``real`` and
``imag``; both are undone here.
"""

from __future__ import annotations

import datetime
import io
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path
from ._checks import (
    Layout,
    check_input_file,
    check_layout,
    frf_or_error,
    from_out_in_freq,
    resolve_layout,
    to_out_in_freq,
)
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, over_limit, unreadable
from ._matwalk import walk_v4, walk_v5
from ._npz import check_freq_first
from ._sandbox import run_isolated

__all__ = ["read_mat", "write_mat", "read_mat_variables", "FREQ_NAMES", "H_NAMES"]

#: Variable names taken as the frequency vector in Hz (case-insensitive).
FREQ_NAMES = ("freq", "freqs", "freq_hz", "f", "f_hz", "frequency", "frequencies", "hz")
#: Variable names taken as the response (case-insensitive).
H_NAMES = ("h", "frf", "g", "resp", "response", "frdata")
#: Names that look like angular frequency: never taken silently (units unknown).
_OMEGA_NAMES = ("w", "omega", "w_rad", "omega_rad", "rad_s")
_NAME_VARS = {"inputs": ("inputs", "inputname", "input_names"),
              "outputs": ("outputs", "outputname", "output_names")}
_STD_NAMES = ("std", "h_std", "hstd", "std_h")
_COH_NAMES = ("coherence", "coh", "gamma2")
_MATLAB_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")
_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                    "int64", "uint64", "logical"}


class _Unsupported:
    """A MATLAB variable of a class this reader does not convert (struct, object, ...)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind


# -- reading -------------------------------------------------------------------------
def _mat_version(p: Path, head: bytes) -> str:
    import h5py
    from scipy.io.matlab import matfile_version

    try:
        if h5py.is_hdf5(p):
            return "7.3"
    except Exception as exc:  # libhdf5 reports an unreadable file in several ways
        raise unreadable(p, "MAT-file", exc) from None
    try:
        major, _minor = matfile_version(io.BytesIO(head))
    except Exception as exc:  # scipy raises several types for non-MAT data
        raise ValueError(
            f"{str(p)!r} is not a MAT-file ({type(exc).__name__}: {exc})"
        ) from None
    if major == 2:  # header says v7.3 but the HDF5 part is unreadable
        raise ValueError(f"{str(p)!r} has a MATLAB v7.3 header but no readable HDF5 data "
                         "(truncated or corrupt?)")
    return "4" if major == 0 else "5"


def _flatten_v5(name: str, value: Any, out: dict[str, Any]) -> None:
    """Store ``value`` under ``name``; the fields of a scalar struct as ``name.field``."""
    if isinstance(value, np.ndarray) and value.dtype.names is not None:
        if value.size != 1:
            out[name] = _Unsupported(f"{_dims(value.shape)} struct array")
            return
        record = value.ravel()[0]
        for field in value.dtype.names:
            _flatten_v5(f"{name}.{field}", record[field], out)
        return
    out[name] = _convert_v5(value)


def _dims(shape: tuple[int, ...]) -> str:
    return "x".join(str(s) for s in shape) or "scalar"


def _convert_v5(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.names is not None:
            return _Unsupported("struct")
        if value.dtype.kind in "US":
            return [str(s).rstrip() for s in value.ravel(order="F")]
        if value.dtype == object:
            items = [_convert_v5(v) for v in value.ravel(order="F")]
            if all(isinstance(v, list) and len(v) <= 1 for v in items):
                return [v[0] if v else "" for v in items]
            return _Unsupported("cell")
        if np.issubdtype(value.dtype, np.number) or value.dtype == np.bool_:
            return value
    return _Unsupported(type(value).__name__)


def _read_v5(p: Path, raw: bytes, version: str, max_bytes: int) -> dict[str, Any]:
    from scipy.io import loadmat

    out: dict[str, Any] = {}
    if version == "4":
        walk_v4(raw, p, max_bytes)
        data = raw
    else:
        image = walk_v5(raw, p, max_bytes)
        data = image.data
        out.update({k: _Unsupported(v) for k, v in image.placeholders.items()})
    try:
        loaded = loadmat(io.BytesIO(data), squeeze_me=False, chars_as_strings=True,
                         mat_dtype=False)
    except Exception as exc:  # truncated / corrupt data: scipy raises many types
        raise unreadable(p, "MAT-file", exc) from None
    for k, v in loaded.items():
        if not k.startswith("__"):
            _flatten_v5(k, v, out)
    return out


def _utf16(text: str) -> str:
    """``text`` with its UTF-16 surrogate pairs (MATLAB's char above U+FFFF) joined; a lone
    surrogate is kept as it is."""
    if not any("\ud800" <= c <= "\udfff" for c in text):
        return text
    return text.encode("utf-16-le", "surrogatepass").decode("utf-16-le", "surrogatepass")


def _read_v73(p: Path, max_bytes: int) -> dict[str, Any]:
    """The variables of a v7.3 file, parsed in a child process (``io/_h5child.py``).

    The child walks the file within bounds and refuses what reaches other
    files (see :func:`frfdecouple.io._h5child.read_v73`); its arrays arrive in
    one buffer, in HDF5 order, and are transposed here to undo the axis
    reversal of column-major storage.
    """
    kind = "MAT-file v7.3 / HDF5 file"
    values, buffer = run_isolated("read_v73", (str(p), max_bytes), p, kind, max_bytes)
    out: dict[str, Any] = {}
    for name, v in values.items():
        if isinstance(v, list):  # text: MATLAB's UTF-16 code units, surrogate pairs joined
            out[name] = [_utf16(text) for text in v]
        elif v[0] == "array":
            _tag, shape, dtype, offset = v
            n_bytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if offset + n_bytes > buffer.size:
                raise ValueError(f"{str(p)!r} is not a readable {kind} (its parser returned "
                                 "an array beyond its buffer)")
            arr = (np.ndarray(shape, dtype=dtype, buffer=buffer, offset=offset) if n_bytes
                   else np.zeros(shape, dtype=dtype))
            out[name] = arr.T
        elif v[0] == "empty":
            out[name] = np.zeros((0,))
        else:
            out[name] = _Unsupported(str(v[1]))
    return out


def read_mat_variables(path: str | os.PathLike[str], *,
                       max_bytes: int = DEFAULT_MAX_BYTES) -> dict[str, Any]:
    """Every variable of a MAT-file: numeric arrays, lists of strings, or placeholders.

    The fields of a scalar struct are variables named ``struct.field`` (nested
    structs ``a.b.c``); struct arrays, objects and sparse arrays are listed
    as placeholders. The file is checked before it is parsed (see
    :func:`frfdecouple.load`): any fault raises ``ValueError`` naming the file,
    and so does a file declaring more than ``max_bytes`` of data.
    """
    max_bytes = check_max_bytes(max_bytes)
    p = check_input_file(path)
    size = p.stat().st_size
    if size > max_bytes:
        raise over_limit(p, "the file", size, max_bytes)
    with open(p, "rb") as fh:
        head = fh.read(128)
        version = _mat_version(p, head)
        if version == "7.3":  # libhdf5 cannot be trusted with corrupt files: a child parses
            return _read_v73(p, max_bytes)
        raw = head + fh.read()
    return _read_v5(p, raw, version, max_bytes)


def _describe(variables: dict[str, Any]) -> str:
    if not variables:
        return "no variables"
    parts = []
    for name in sorted(variables):
        v = variables[name]
        if isinstance(v, np.ndarray):
            shape = _dims(v.shape)
            kind = "complex" if np.iscomplexobj(v) else str(v.dtype)
            parts.append(f"{name} ({shape} {kind})")
        elif isinstance(v, list):
            parts.append(f"{name} ({len(v)} strings)")
        else:
            parts.append(f"{name} ({v.kind})")
    return ", ".join(parts)


def _leaf(name: str) -> str:
    return name.rsplit(".", 1)[-1]


def _container(name: str) -> str:
    return name.rsplit(".", 1)[0] if "." in name else ""


def _find(variables: dict[str, Any], candidates: tuple[str, ...],
          container: str | None = None) -> list[str]:
    """Variables whose name (a struct field's own name) is one of ``candidates``.

    ``container``: only top-level variables (``""``) or the fields of that struct.
    """
    lower = {c.lower() for c in candidates}
    return [name for name in variables if _leaf(name).lower() in lower
            and (container is None or _container(name) == container)]


def _vector(value: Any, name: str, p: Path) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{str(p)!r}: variable {name!r} must be a numeric vector, "
                        f"got a {getattr(value, 'kind', 'list of strings')}")
    if sum(s > 1 for s in value.shape) > 1:
        raise ValueError(f"{str(p)!r}: variable {name!r} must be a vector (the frequencies), "
                         f"got shape {'x'.join(str(s) for s in value.shape)}")
    return np.ravel(value)


def _pick(variables: dict[str, Any], given: str | None, auto: tuple[str, ...], role: str,
          p: Path, option: str) -> str | None:
    if given is not None:
        if not isinstance(given, str):
            raise TypeError(f"{option} must be a variable name (str), got {given!r}")
        if given not in variables:
            raise ValueError(f"{str(p)!r} has no variable {given!r} ({option}); it holds "
                             f"{_describe(variables)}")
        return given
    found = _find(variables, auto)
    if len(found) > 1:
        raise ValueError(
            f"{str(p)!r}: several variables could be {role}: {sorted(found)}; pass {option}='NAME'"
            f" (the file holds {_describe(variables)})"
        )
    return found[0] if found else None


def frf_from_variables(variables: dict[str, Any], p: Path, *, H: str | None = None,
                       freq: str | None = None, omega: str | None = None,
                       layout: Layout = "auto") -> FRF:
    """Assemble an FRF from named variables (shared by the MAT reader)."""
    layout = check_layout(layout)
    if freq is not None and omega is not None:
        raise TypeError("pass either freq= (a variable in Hz) or omega= (in rad/s), not both")
    if omega is not None:
        w_name = _pick(variables, omega, (), "", p, "omega") or omega
        f_values = _vector(variables[w_name], w_name, p) / (2.0 * np.pi)
        f_name = w_name
    else:
        f_pick = _pick(variables, freq, FREQ_NAMES, "the frequency vector", p, "freq")
        if f_pick is None:
            w = _find(variables, _OMEGA_NAMES)
            if w:
                raise ValueError(
                    f"{str(p)!r}: found {w[0]!r}, which looks like angular frequency; pass "
                    f"omega={w[0]!r} if it is in rad/s or freq={w[0]!r} if it is in Hz "
                    f"(the file holds {_describe(variables)})"
                )
            raise ValueError(
                f"{str(p)!r}: cannot tell which variable holds the frequencies (looked for "
                f"{list(FREQ_NAMES)}); the file holds {_describe(variables)}; pass freq='NAME' "
                "(Hz) or omega='NAME' (rad/s)"
            )
        f_name = f_pick
        f_values = _vector(variables[f_name], f_name, p)
    n = f_values.size
    h_name = _pick(variables, H, H_NAMES, "the response H", p, "H")
    if h_name is None:
        axes = {"out_in_freq": (2,), "freq_out_in": (0,), "auto": (2, 0)}[layout]
        cands = [k for k, v in variables.items() if k != f_name and isinstance(v, np.ndarray)
                 and v.ndim == 3 and any(v.shape[a] == n for a in axes)]
        if len(cands) != 1:
            what = "no" if not cands else f"several ({sorted(cands)})"
            where = {"out_in_freq": "last", "freq_out_in": "first",
                     "auto": "first or last"}[layout]
            raise ValueError(
                f"{str(p)!r}: cannot tell which variable holds H: {what} 3-D numeric variables "
                f"with {n} frequencies along the {where} axis (looked for names "
                f"{list(H_NAMES)}); the file holds {_describe(variables)}; pass H='NAME'"
            )
        h_name = cands[0]
    h_value = variables[h_name]
    if not isinstance(h_value, np.ndarray):
        raise TypeError(f"{str(p)!r}: variable {h_name!r} (H) must be a numeric array, got a "
                        f"{getattr(h_value, 'kind', 'list of strings')}")
    container = _container(h_name)

    def build() -> FRF:
        lay = resolve_layout(h_value.shape, layout, n, name=f"H (variable {h_name!r})")
        kwargs: dict[str, Any] = {}
        for key, names in _NAME_VARS.items():
            found = _find(variables, names, container)
            if found and isinstance(variables[found[0]], list):
                kwargs[key] = variables[found[0]]
        std = _find(variables, _STD_NAMES, container)
        if std and isinstance(variables[std[0]], np.ndarray):
            kwargs["std"] = to_out_in_freq(variables[std[0]], lay, n)
        coh = _find(variables, _COH_NAMES, container)
        if coh and isinstance(variables[coh[0]], np.ndarray):
            c = variables[coh[0]]
            kwargs["coherence"] = c.T if lay == "freq_out_in" and c.ndim == 2 else c
        return FRF(f_values, to_out_in_freq(h_value, lay, n), **kwargs)

    return frf_or_error(p, build)


def read_mat(path: str | os.PathLike[str], *, H: str | None = None, freq: str | None = None,
             omega: str | None = None, layout: Layout = "auto",
             max_bytes: int = DEFAULT_MAX_BYTES) -> FRF:
    """Read an FRF from a MATLAB MAT-file (v4 to v7.3).

    Parameters
    ----------
    path : path-like
    H : str, optional
        Name of the response variable. Default: the one variable named one
        of :data:`H_NAMES` (case-insensitive), else the one 3-D numeric
        variable with ``n_freq`` entries on the frequency axis.
    freq : str, optional
        Name of the frequency vector in Hz. Default: the one variable named
        one of :data:`FREQ_NAMES`.
    omega : str, optional
        Name of a frequency vector in rad/s (e.g. ``w`` from MATLAB's
        ``[resp, w] = frdata(sys)``); converted to Hz.
    layout : {"auto", "out_in_freq", "freq_out_in"}
        ``out_in_freq``: ``H(out, in, k)``, MATLAB ``frd``/``frdata`` order.
        ``freq_out_in``: ``H(k, out, in)``, MATLAB ``tfestimate(..., 'mimo')``
        order. ``auto`` (default): ``out_in_freq`` when the last axis of ``H``
        has ``n_freq`` entries, else ``freq_out_in`` when the first has
        (logged at INFO). MATLAB drops trailing singleton dimensions; the
        reader restores them. A vector is a SISO response in any layout.
    max_bytes : int
        Refuse a file that declares more bytes of data than this (default
        :data:`~frfdecouple.io._limits.DEFAULT_MAX_BYTES`, 2 GiB); see
        :func:`frfdecouple.load`.

    Returns
    -------
    FRF

    Notes
    -----
    The fields of a scalar struct are variables named ``struct.field`` (pass
    e.g. ``H="meas.H"``); auto-detection looks at field names too and fails
    when several variables qualify. Optional variables ``inputs``/
    ``InputName``, ``outputs``/``OutputName`` (cell arrays of char), ``std``
    and ``coherence`` are used when present beside ``H`` (in the same struct,
    or at the top level for a top-level ``H``).
    """
    layout = check_layout(layout)
    p = check_input_file(path)
    variables = read_mat_variables(p, max_bytes=max_bytes)
    return frf_from_variables(variables, p, H=H, freq=freq, omega=omega, layout=layout)


# -- writing -------------------------------------------------------------------------
def _v73_header() -> bytes:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%a %b %d %H:%M:%S %Y")
    text = f"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: {now} HDF5 schema 1.00 ."
    head = text.encode("ascii")[:116].ljust(116, b" ")
    return head + b" " * 8 + b"\x00\x02" + b"IM"  # subsystem offset, version 0x0200, endian


def _h5_write_array(f: Any, name: str, arr: np.ndarray) -> None:
    arr = np.asarray(arr)
    if np.iscomplexobj(arr):
        data = np.empty(arr.shape, dtype=[("real", "<f8"), ("imag", "<f8")])
        data["real"] = arr.real
        data["imag"] = arr.imag
    else:
        data = arr.astype("<f8")
    ds = f.create_dataset(name, data=data.T)  # column-major: reversed axes
    ds.attrs["MATLAB_class"] = np.bytes_("double")


def _h5_write_cellstr(f: Any, name: str, items: tuple[str, ...]) -> None:
    import h5py

    refs_group = f.require_group("#refs#")
    refs = np.empty((len(items), 1), dtype=h5py.ref_dtype)  # MATLAB 1 x n -> HDF5 (n, 1)
    for k, text in enumerate(items):
        key = f"{name}_{k}"
        if text:
            # MATLAB's char is UTF-16: a character above U+FFFF takes a surrogate pair
            units = np.frombuffer(text.encode("utf-16-le", "surrogatepass"), dtype="<u2")
            codes = units.reshape(-1, 1)  # MATLAB 1 x L -> (L, 1)
            ds = refs_group.create_dataset(key, data=codes)
        else:
            ds = refs_group.create_dataset(key, data=np.array([0, 0], dtype="<u8"))
            ds.attrs["MATLAB_empty"] = np.uint8(1)
        ds.attrs["MATLAB_class"] = np.bytes_("char")
        ds.attrs["MATLAB_int_decode"] = np.int32(2)
        refs[k, 0] = ds.ref
    cell = f.create_dataset(name, data=refs, dtype=h5py.ref_dtype)
    cell.attrs["MATLAB_class"] = np.bytes_("cell")


def write_mat(frf: FRF, path: str | os.PathLike[str], *, version: str = "5",
              layout: Layout = "out_in_freq", H: str = "H", freq: str = "freq") -> None:
    """Write ``frf`` to a MAT-file atomically.

    ``version="5"`` (MATLAB v7, compressed, via scipy) or ``"7.3"`` (HDF5 as
    MATLAB writes it: 512-byte header block, reversed axes, complex as a
    ``real``/``imag`` compound). Variables: ``H`` in ``layout``, ``freq``
    (Hz, column vector), ``inputs`` and ``outputs`` (cell arrays of char;
    v7.3: UTF-16, as MATLAB's char), ``std`` and ``coherence`` when present.
    Refused (``ValueError``): a signal name with trailing blanks (the reader
    strips them, as MATLAB pads char matrices), a NUL in a name with
    ``version="5"`` (scipy writes it as a space), and ``layout="freq_out_in"``
    when ``n_in == n_freq`` (``load`` would read the file as output-first).
    """
    layout = check_layout(layout, reading=False)
    if version not in ("5", "7.3"):
        raise ValueError(f"version must be '5' (MATLAB v5/v7) or '7.3' (HDF5), got {version!r}")
    for opt, name in (("H", H), ("freq", freq)):
        if not isinstance(name, str) or not _MATLAB_NAME.match(name):
            raise ValueError(f"{opt} must be a valid MATLAB variable name, got {name!r}")
    if H == freq or {H, freq} & {"inputs", "outputs", "std", "coherence"}:
        raise ValueError(f"H={H!r} and freq={freq!r} must be distinct and not one of "
                         "'inputs', 'outputs', 'std', 'coherence'")
    for name in frf.outputs + frf.inputs:
        # read_mat strips trailing blanks (MATLAB pads char matrices); scipy writes NUL as ' '
        if name != name.rstrip():
            raise ValueError(f"signal name {name!r} cannot be stored in a MAT-file: its trailing "
                             "blanks would be dropped on reading; strip them")
        if version == "5" and "\x00" in name:
            raise ValueError(f"signal name {name!r} cannot be stored in a MAT-file v5: it holds "
                             "a NUL character, which scipy writes as a space (use version='7.3')")
    check_freq_first(frf, layout)
    arrays: dict[str, np.ndarray] = {H: from_out_in_freq(frf.H, layout),
                                     freq: frf.freq.reshape(-1, 1)}
    if frf.std is not None:
        arrays["std"] = from_out_in_freq(frf.std, layout)
    if frf.coherence is not None:
        arrays["coherence"] = frf.coherence.T if layout == "freq_out_in" else frf.coherence
    if version == "5":
        from scipy.io import savemat

        content: dict[str, Any] = dict(arrays)
        for key in ("inputs", "outputs"):
            cell = np.empty((1, len(getattr(frf, key))), dtype=object)
            cell[0, :] = list(getattr(frf, key))
            content[key] = cell
        with atomic_path(path) as tmp:
            savemat(tmp, content, format="5", do_compression=True, oned_as="column")
        return
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", userblock_size=512) as f:
            for name, arr in arrays.items():
                _h5_write_array(f, name, arr)
            _h5_write_cellstr(f, "inputs", frf.inputs)
            _h5_write_cellstr(f, "outputs", frf.outputs)
        with open(tmp, "r+b") as fh:
            fh.write(_v73_header())
