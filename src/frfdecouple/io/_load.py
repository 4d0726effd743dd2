"""``load`` / ``save``: FRF files, format chosen by extension (or ``format=``)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data._frf import FRF
from ._checks import check_options, checked_frf
from ._csv import read_csv, write_csv
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, guarded
from ._mat import read_mat, write_mat
from ._npz import read_npz, write_npz
from ._uff import read_uff, write_uff

__all__ = ["load", "save", "FORMATS", "DEFAULT_MAX_BYTES"]


@dataclass(frozen=True)
class _Format:
    reader: Callable[..., FRF]
    read_options: tuple[str, ...]
    writer: Callable[..., None]
    write_options: tuple[str, ...]


_FORMATS: dict[str, _Format] = {
    "npz": _Format(read_npz, ("H", "freq", "layout"), write_npz, ("layout",)),
    "mat": _Format(read_mat, ("H", "freq", "omega", "layout"), write_mat,
                   ("version", "layout", "H", "freq")),
    "uff": _Format(read_uff, ("function_type",), write_uff, ("binary",)),
    "csv": _Format(read_csv, ("delimiter", "decimal"), write_csv, ("form", "delimiter")),
}
_KINDS = {"npz": ".npz file", "mat": "MAT-file", "uff": "universal file", "csv": "CSV file"}
#: File extensions and the format each selects.
FORMATS = {".npz": "npz", ".mat": "mat", ".uff": "uff", ".unv": "uff", ".csv": "csv",
           ".txt": "csv"}


def _format(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in _FORMATS:
            raise ValueError(f"format must be one of {sorted(_FORMATS)}, got {format!r}")
        return format
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise ValueError(
            f"cannot tell the format of {str(path)!r} from its extension {path.suffix!r}; known "
            f"extensions: {sorted(FORMATS)} (or pass format=)"
        )
    return fmt


def load(path: str | os.PathLike[str], *, format: str | None = None,
         max_bytes: int = DEFAULT_MAX_BYTES, **options: Any) -> FRF:
    """Read an FRF file; the format is chosen by the extension unless ``format`` is given.

    Parameters
    ----------
    path : path-like
        ``.npz``, ``.mat`` (v4 to v7.3), ``.uff``/``.unv`` (dataset 58) or
        ``.csv``/``.txt`` (the layout in ``docs/formats.md``).
    format : {"npz", "mat", "uff", "csv"}, optional
        Overrides the extension.
    max_bytes : int
        The most bytes of data the file may declare (decoded arrays and
        decompressed members together; the file's own size too). Default
        :data:`DEFAULT_MAX_BYTES`, 2 GiB, which admits a 64 x 64 x 10^4
        complex FRF with its standard deviations; a file declaring more is
        refused before anything of that size is allocated.
    **options
        Format options: ``npz``: ``H``, ``freq`` (array names), ``layout``;
        ``mat``: ``H``, ``freq`` (Hz) or ``omega`` (rad/s) variable names,
        ``layout`` (``"auto"``, the default: ``"out_in_freq"``, MATLAB's
        ``frd`` order, when the last axis of ``H`` has ``n_freq`` entries,
        else ``"freq_out_in"``, ``tfestimate``'s, when the first has; or
        either explicitly); ``npz``: the same ``layout``; ``uff``:
        ``function_type`` (default 4, FRF); ``csv``: ``delimiter``,
        ``decimal`` (``"."`` or ``","``). Unknown options raise ``TypeError``.

    Returns
    -------
    FRF

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    IsADirectoryError
        ``path`` is a folder.
    ValueError
        Empty, truncated or corrupt file, a pickle, missing or ambiguous
        variables, data the :class:`FRF` rejects, or more than ``max_bytes``
        declared; the message names the file. Also an unknown ``format`` or
        extension, a bad ``max_bytes`` or a bad option value.
    TypeError
        ``path`` is not path-like, or an option the format does not take (the
        message lists those it does).

    Notes
    -----
    **Untrusted files.** Any sequence of bytes, given as any supported
    format, either loads or raises one of the exceptions above with the
    file's name and what is wrong: no crash of the calling process, no hang,
    no unbounded allocation. MAT v4/v5/v7 files are checked element by
    element before SciPy parses them (SciPy's compiled reader crashes on some
    corrupt tags), ``.npz`` members by their ``.npy`` headers before
    allocation; MAT v7.3 (HDF5) files are parsed in a child process (a
    corrupt file can leave libhdf5 unsafe) and refuse external links,
    external storage and virtual datasets, which would read other local files.
    ``docs/errors.md`` lists the cases and the fuzzing campaign behind them.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import FRF, load, save
    >>> frf = FRF(np.linspace(1.0, 10.0, 4), np.ones((2, 2, 4), complex))
    >>> path = os.path.join(tempfile.mkdtemp(), "plant.csv")
    >>> save(frf, path)
    >>> load(path) == frf
    True
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    p = Path(path)
    fmt = _format(p, format)
    spec = _FORMATS[fmt]
    check_options("load", fmt, options, spec.read_options)
    max_bytes = check_max_bytes(max_bytes)
    if not p.exists():
        raise FileNotFoundError(f"FRF file {str(p)!r} does not exist")
    return guarded(p, _KINDS[fmt], lambda: spec.reader(p, max_bytes=max_bytes, **options))


def save(frf: FRF, path: str | os.PathLike[str], *, format: str | None = None,
         force: bool = True, **options: Any) -> None:
    """Write ``frf`` to ``path`` atomically; the format is chosen by the extension.

    Parameters
    ----------
    frf : FRF
    path : path-like
        ``.npz`` (exact), ``.mat`` (exact; ``version="5"`` default or
        ``"7.3"``), ``.uff``/``.unv`` (ASCII: 12 significant digits of H and
        6 of the frequency; ``binary=True``: exact), ``.csv`` (exact with
        ``form="reim"``, the default; ``form="magphase"``).
    format : {"npz", "mat", "uff", "csv"}, optional
        Overrides the extension.
    force : bool
        Overwrite an existing file (default ``True``; the CLI's default is
        to refuse unless ``--force``).
    **options
        Format options: ``npz``: ``layout``; ``mat``: ``version``,
        ``layout``, ``H``, ``freq`` (variable names); ``uff``: ``binary``;
        ``csv``: ``form``, ``delimiter``.

    Raises
    ------
    TypeError
        ``frf`` is not an :class:`FRF`, ``path`` is not path-like, ``force``
        is not a bool, or an option the format does not take (the message
        lists those it does).
    ValueError
        An unknown ``format`` or extension, or a bad option value (e.g.
        ``version="4"``, ``form="abc"``, an ASCII UFF whose rounding would
        merge two frequencies); a signal name the format cannot store so that
        ``load`` gives it back (CSV: empty, commas, brackets, quotes, line
        breaks, edge spaces, a ``;`` or tab the reader would take for the
        delimiter; MAT: trailing blanks, and NUL in v5; NPZ: a trailing NUL;
        UFF: empty, over 36 characters, commas, brackets, line breaks); or
        ``layout="freq_out_in"`` with ``n_in == n_freq``, which ``load``
        would read as output-first; a name that is not valid Unicode (a lone
        surrogate), in every format.
    FileExistsError
        ``path`` exists and ``force`` is false.
    FileNotFoundError
        The folder of ``path`` does not exist.
    IsADirectoryError
        ``path`` is a folder.
    PermissionError
        The folder is not writable (the message names ``path`` and the
        folder); nothing is written.

    Notes
    -----
    The file is written to a temporary file in the same folder and renamed
    onto ``path`` only when complete, so a failure never leaves a partial file.
    """
    frf = checked_frf(frf)
    from ._atomic import check_output_path

    if not isinstance(force, (bool, np.bool_)):
        raise TypeError(f"force must be True or False, got {force!r}")

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    fmt = _format(Path(path), format)
    spec = _FORMATS[fmt]
    check_options("save", fmt, options, spec.write_options)
    for name in frf.outputs + frf.inputs:
        try:
            name.encode("utf-8")
        except UnicodeEncodeError:  # a lone surrogate (undecodable bytes, surrogateescape)
            raise ValueError(f"signal name {name!r} is not valid Unicode text (it holds a lone "
                             "surrogate, e.g. from undecodable bytes); no FRF file format can "
                             "store it so that load() gives it back") from None
    p = check_output_path(path, force=force)
    spec.writer(frf, p, **options)
