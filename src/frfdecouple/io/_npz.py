"""NPZ FRF files: arrays ``freq`` (Hz), ``H`` (n_out, n_in, n_freq), optional ``std``,
``coherence``, ``inputs``, ``outputs``. Always read with ``allow_pickle=False``."""

from __future__ import annotations

import math
import os
import zipfile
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

__all__ = ["read_npz", "write_npz", "read_npz_arrays", "check_freq_first"]

#: NPZ members are read this many bytes at a time, straight into the array
_READ_STEP = 1 << 20
#: Most members an archive may hold (``np.savez`` writes one per array; each is
#: parsed and read, so the count bounds the time a file can take)
MAX_MEMBERS = 10_000
#: Largest zip directory read (room for MAX_MEMBERS entries with long names)
_MAX_DIRECTORY = MAX_MEMBERS * 400
_PICKLE_MSG = ("holds pickled Python objects; frfdecouple never unpickles user files "
               "(allow_pickle=False): save plain numeric arrays with np.savez instead")


def read_npz_arrays(path: str | os.PathLike[str], what: str = "FRF file", *,
                    max_bytes: int = DEFAULT_MAX_BYTES) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read with ``allow_pickle=False``.

    A pickle (or an object array) is refused with ``ValueError`` and never
    executed; a truncated or corrupt archive gives ``ValueError`` too. Each
    member's ``.npy`` header is read and checked (its shape and type must
    account exactly for the member's declared size, and all members together
    must stay within ``max_bytes``) before its array is allocated, so a
    header or a compressed member claiming terabytes is refused at once.
    """
    max_bytes = check_max_bytes(max_bytes)
    p = check_input_file(path, what)
    if p.stat().st_size > max_bytes:
        raise over_limit(p, "the file", p.stat().st_size, max_bytes)
    with open(p, "rb") as fh:
        magic = fh.read(6)
    if magic[:1] == b"\x80" and magic[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        raise ValueError(f"{str(p)!r} {_PICKLE_MSG}")
    if magic == b"\x93NUMPY":
        raise ValueError(
            f"{str(p)!r} is a single .npy array, not an .npz archive of named arrays; "
            "save it with np.savez(path, freq=..., H=...)"
        )
    if magic[:2] != b"PK":
        raise ValueError(f"{str(p)!r} is not a readable .npz file (not a zip archive; "
                         f"it starts with {magic!r})")
    try:
        _check_directory(p)
        with zipfile.ZipFile(p) as zf:
            if len(zf.infolist()) > MAX_MEMBERS:
                raise ValueError(f"{str(p)!r}: the archive holds {len(zf.infolist()):,} members, "
                                 f"more than {MAX_MEMBERS:,} (corrupt?)")
            infos = [i for i in zf.infolist() if i.filename.endswith(".npy")]
            total = sum(i.file_size for i in infos)
            if total > max_bytes:
                raise over_limit(p, f"the archive's {len(infos)} member(s)", total, max_bytes)
            return {i.filename[:-4]: _member(zf, i, p) for i in infos}
    except ValueError as exc:
        if str(exc).startswith(repr(str(p))):
            raise
        raise unreadable(p, ".npz file", exc) from None
    except Exception as exc:  # zipfile, zlib and the .npy header parser raise many types
        raise unreadable(p, ".npz file", exc) from None


def _check_directory(p: Path) -> None:
    """Refuse a zip directory too large for :data:`MAX_MEMBERS` members before it is parsed.

    ``zipfile`` makes a Python object of every directory entry (46 bytes and
    more in the file, several hundred in memory), so the directory's declared
    size is checked first, as the end-of-directory record gives it.
    """
    end_record = getattr(zipfile, "_EndRecData", None)  # what ZipFile itself reads
    if end_record is None:  # pragma: no cover - a future zipfile without it
        return
    with open(p, "rb") as fh:
        end = end_record(fh)
    if end and end[5] > _MAX_DIRECTORY:  # index 5: the directory's size in bytes
        raise ValueError(f"{str(p)!r}: the archive's directory declares {end[5]:,} bytes, more "
                         f"than {_MAX_DIRECTORY:,} (thousands of members? corrupt?)")


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, p: Path) -> np.ndarray:
    """The array of one ``.npy`` member, checked against its declared size before allocation."""
    from numpy.lib import format as npy

    name = info.filename[:-4]
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise ValueError(f"{str(p)!r}: member {name!r} uses zip compression method "
                         f"{info.compress_type} (np.savez writes 0, stored, or 8, deflated)")
    with zf.open(info) as fp:
        version = npy.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(fp)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npy.read_array_header_2_0(fp)
        else:
            raise ValueError(f"{str(p)!r}: member {name!r} has .npy format version {version}")
        if dtype.hasobject:
            raise ValueError(f"{str(p)!r} {_PICKLE_MSG}")
        count = math.prod(shape)
        n_bytes = count * dtype.itemsize
        header = fp.tell()
        if header + n_bytes != info.file_size or count > info.file_size:
            raise ValueError(f"{str(p)!r}: member {name!r} declares a {shape} {dtype} array "
                             f"({n_bytes:,} bytes) but holds {info.file_size - header:,} bytes")
        arr = np.empty(shape, dtype=dtype, order="F" if fortran else "C")
        flat = arr.reshape(-1, order="A").view(np.uint8).data if n_bytes else None
        got = 0
        reader: Any = fp  # a zipfile.ZipExtFile, which has readinto
        while flat is not None and got < n_bytes:
            k = reader.readinto(flat[got:got + _READ_STEP])
            if not k:
                raise ValueError(f"{str(p)!r}: member {name!r} ends after {got:,} of {n_bytes:,} "
                                 "bytes (truncated?)")
            got += k
        if fp.read(1):  # also makes zipfile check the member's CRC
            raise ValueError(f"{str(p)!r}: member {name!r} holds more than its header declares")
    return arr


def _names(arr: np.ndarray, key: str, p: Path) -> list[str]:
    if arr.dtype.kind not in "US":
        raise TypeError(f"{str(p)!r}: {key!r} must be an array of strings, got dtype {arr.dtype}")
    if arr.dtype.kind == "U" and arr.size:
        order = arr.dtype.byteorder  # '<', '>' or '=': a big-endian file's names are valid too
        codes = np.ascontiguousarray(arr).view(np.dtype(np.uint32).newbyteorder(order))
        if codes.max() > 0x10FFFF or np.any((codes >= 0xD800) & (codes <= 0xDFFF)):
            raise ValueError(f"{key!r} holds invalid Unicode characters (corrupt?)")
    return [str(x) for x in np.atleast_1d(arr).tolist()]


def read_npz(path: str | os.PathLike[str], *, H: str = "H", freq: str = "freq",
             layout: Layout = "auto", max_bytes: int = DEFAULT_MAX_BYTES) -> FRF:
    """Read an FRF from an ``.npz`` file (never unpickles).

    Parameters
    ----------
    path : path-like
    H, freq : str
        Names of the response and frequency (Hz) arrays.
    layout : {"auto", "out_in_freq", "freq_out_in"}
        Axis order of ``H`` (and ``std``) in the file. ``auto`` (default):
        ``out_in_freq`` when the last axis of ``H`` has ``n_freq`` entries,
        else ``freq_out_in`` when the first has (logged at INFO).
    max_bytes : int
        Refuse an archive whose arrays declare more bytes than this (default
        2 GiB); see :func:`frfdecouple.load`.
    """
    layout = check_layout(layout)
    p = Path(path)
    arrays = read_npz_arrays(p, max_bytes=max_bytes)
    names = sorted(arrays)
    for key, role in ((freq, "freq (Hz)"), (H, "H")):
        if key not in arrays:
            raise ValueError(
                f"{str(p)!r} has no array {key!r} for {role}; it holds {names}: pass "
                f"H=/freq= with the right names (an FRF .npz needs 'freq' in Hz and 'H')"
            )

    def build() -> FRF:
        f = np.asarray(arrays[freq])
        n = f.size if f.ndim == 1 else None
        h = np.asarray(arrays[H])
        lay = resolve_layout(h.shape, layout, n, name=f"H (array {H!r})") if n else (
            "freq_out_in" if layout == "freq_out_in" else "out_in_freq")
        kwargs: dict[str, Any] = {}
        for key in ("inputs", "outputs"):
            if key in arrays:
                kwargs[key] = _names(arrays[key], key, p)
        if "std" in arrays:
            kwargs["std"] = to_out_in_freq(arrays["std"], lay, n)
        if "coherence" in arrays:
            c = np.asarray(arrays["coherence"])
            kwargs["coherence"] = c.T if lay == "freq_out_in" and c.ndim == 2 else c
        return FRF(f, to_out_in_freq(h, lay, n), **kwargs)

    return frf_or_error(p, build)


def check_freq_first(frf: FRF, layout: str) -> None:
    """Refuse ``layout="freq_out_in"`` when ``load`` (``layout="auto"``) would misread the file.

    ``(n_freq, n_out, n_in)`` with ``n_in == n_freq`` has ``n_freq`` entries on its last
    axis, so ``auto`` reads it as ``(n_out, n_in, n_freq)``: a different FRF, without a word.
    """
    if layout == "freq_out_in" and frf.n_in == frf.n_freq and frf.H.size > 1:
        raise ValueError(
            f"layout='freq_out_in' writes H as (n_freq, n_out, n_in) = "
            f"{(frf.n_freq, frf.n_out, frf.n_in)}, with n_in == n_freq == {frf.n_freq}: "
            "load() (layout='auto') would read it as (n_out, n_in, n_freq), a different FRF; "
            "write layout='out_in_freq' (the default)"
        )


def write_npz(frf: FRF, path: str | os.PathLike[str], *, layout: Layout = "out_in_freq") -> None:
    """Write ``frf`` to ``path`` (``.npz``) atomically; names as unicode arrays.

    Refused (``ValueError``): a signal name ending in a NUL character (numpy's
    unicode arrays drop it), and ``layout="freq_out_in"`` when ``n_in == n_freq``
    (``load`` would read the file as output-first).
    """
    layout = check_layout(layout, reading=False)
    for name in frf.outputs + frf.inputs:
        if name.endswith("\x00"):
            raise ValueError(f"signal name {name!r} cannot be stored in an .npz file: it ends in "
                             "a NUL character, which numpy drops")
    check_freq_first(frf, layout)
    arrays: dict[str, np.ndarray] = {
        "freq": frf.freq, "H": from_out_in_freq(frf.H, layout),
        "inputs": np.array(frf.inputs, dtype=str), "outputs": np.array(frf.outputs, dtype=str),
    }
    if frf.std is not None:
        arrays["std"] = from_out_in_freq(frf.std, layout)
    if frf.coherence is not None:
        arrays["coherence"] = frf.coherence.T if layout == "freq_out_in" else frf.coherence
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]
