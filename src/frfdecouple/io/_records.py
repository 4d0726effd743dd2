"""Reading measured time records (input and output signals) from MAT, NPZ and CSV files.

Used by ``frfdecouple estimate``. A record is selected by *names*: each of
``u``, ``y`` and ``time`` is a comma-separated list of variable names
(MAT-files, ``.npz``; a struct field is ``struct.field``) or column names
(CSV). The named items are stacked as channels, in the order given: a vector
is one channel, a 2-D variable is ``k`` channels: ``(n_samples, k)`` (time
down the rows, MATLAB's usual layout) or ``(k, n_samples)``. Time runs along
the axis whose length matches the ``time`` stamps (within one sample) when
exactly one does, else along the longer axis (logged at INFO; a record has
far more samples than channels); a square matrix is an error. Integer (ADC
counts) and single-precision data are converted to float64. NaN or Inf
samples are an error naming the file, the variable and the first bad sample.
Time stamps must be the samples': as many as the record has samples, or one
fewer or one more (some loggers write one fewer); other counts are an error
(the stamps give the sampling frequency).

CSV layout: an optional block of comment lines starting with ``#``, then one
header line with a unique name per column, then one line per sample, all
cells numeric (comma-separated; ``;`` or tab also accepted, detected from the
header). Example::

    # beam test, 1 kHz
    t,piezo1,piezo2,sensor1,sensor2
    0.000,0.0,0.0,0.0049,0.0
    0.001,-0.0126,-0.0126,0.0098,0.0
"""

from __future__ import annotations

import csv
import logging
import os
from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._checks import check_input_file
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, guarded, over_limit

__all__ = ["TimeRecord", "read_time_record", "sampling_frequency", "RECORD_EXTENSIONS"]

logger = logging.getLogger(__name__)

#: Extensions of the time-record files understood here.
RECORD_EXTENSIONS = (".mat", ".npz", ".csv", ".txt")


@dataclass(frozen=True)
class TimeRecord:
    """One experiment read from a file: ``u`` (n_samples, n_in), ``y`` (n_samples, n_out)."""

    path: str
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    time: np.ndarray | None = field(default=None, repr=False)


def _split(names: str, option: str) -> list[str]:
    items = [n.strip() for n in str(names).split(",")]
    if not items or any(not n for n in items):
        raise ValueError(f"{option} must be a comma-separated list of names, got {names!r}")
    if len(set(items)) != len(items):
        raise ValueError(f"{option} names a variable twice: {names!r}")
    return items


def _describe(variables: dict[str, Any]) -> str:
    parts = []
    for name in sorted(variables):
        v = variables[name]
        if isinstance(v, np.ndarray):
            parts.append(f"{name} ({'x'.join(str(s) for s in v.shape) or 'scalar'})")
        else:
            parts.append(f"{name} (not numeric)")
    return ", ".join(parts) if parts else "nothing"


def _read_mat(p: Path, max_bytes: int) -> dict[str, Any]:
    from ._mat import read_mat_variables

    return read_mat_variables(p, max_bytes=max_bytes)


def _read_npz(p: Path, max_bytes: int) -> dict[str, Any]:
    from ._npz import read_npz_arrays

    return dict(read_npz_arrays(p, "time-record file", max_bytes=max_bytes))


def _read_csv(p: Path, max_bytes: int) -> dict[str, Any]:
    if p.stat().st_size > max_bytes:
        raise over_limit(p, "the file", p.stat().st_size, max_bytes)
    try:
        return _read_csv_utf8(p)
    except UnicodeDecodeError as exc:
        # was 'not a readable CSV file (corrupt or truncated?)' for a Latin-1 'µm' header
        raise ValueError(
            f"{str(p)!r} is not a UTF-8 text (CSV) file ({exc}); save it as UTF-8 (a "
            "spreadsheet's 'CSV UTF-8'), as the FRF CSV reader requires too") from None


def _read_csv_utf8(p: Path) -> dict[str, Any]:
    with open(p, newline="", encoding="utf-8-sig") as fh:  # one line at a time, into one array
        body = ((i + 1, line) for i, line in enumerate(fh)
                if line.strip() and not line.lstrip().startswith("#"))
        first = next(body, None)
        if first is None:
            raise ValueError(f"{str(p)!r} has no header line (only comments or blank lines)")
        header_no, header = first
        delimiter = max((",", ";", "\t"), key=header.count)
        where = [header_no]

        def feed() -> Iterator[str]:
            yield header
            for n, line in body:
                where[0] = n
                yield line

        rows = csv.reader(feed(), delimiter=delimiter)
        names = [c.strip() for c in next(rows)]
        if any(not n for n in names) or len(set(names)) != len(names):
            raise ValueError(
                f"{str(p)!r} line {header_no}: the header must give a unique, non-empty name to "
                f"every column, got {str(names)[:200]}"
            )
        values = array("d")
        n_rows = 0
        for row in rows:
            line_no = where[0]
            if len(row) != len(names):
                raise ValueError(
                    f"{str(p)!r} line {line_no} has {len(row)} cells but the header has "
                    f"{len(names)} columns"
                )
            for c, cell in enumerate(row):
                try:
                    values.append(float(cell))
                except ValueError:
                    raise ValueError(
                        f"{str(p)!r} line {line_no}, column {names[c][:200]!r}: "
                        f"{cell.strip()[:200]!r} is not a number"
                    ) from None
            n_rows += 1
    if not n_rows:
        raise ValueError(f"{str(p)!r} has a header but no samples")
    data = np.frombuffer(values, dtype=np.float64).reshape(n_rows, len(names))
    return {name: data[:, c] for c, name in enumerate(names)}


def _orient(arr: np.ndarray, name: str, p: Path, option: str, kind: str,
            n_time: int | None) -> np.ndarray:
    """``arr`` (2-D, both sides > 1) as ``(n_samples, n_channels)``.

    Time runs along the axis whose length matches the time stamps (within one
    sample) when exactly one does, else along the longer axis; a square
    matrix without time stamps to decide is an error.
    """
    rows, cols = arr.shape
    if n_time is not None:
        fit = [abs(rows - n_time) <= 1, abs(cols - n_time) <= 1]
        if fit == [True, False]:
            return arr
        if fit == [False, True]:
            logger.info("%s: %s %r (%s) is %dx%d: %d channels along the rows (time stamps "
                        "along the columns)", p, kind, name, option, rows, cols, rows)
            return arr.T
    if rows > cols:
        return arr
    if cols > rows:
        logger.info("%s: %s %r (%s) is %dx%d: read as %d channels of %d samples (time runs "
                    "along the longer axis)", p, kind, name, option, rows, cols, rows, cols)
        return arr.T
    raise ValueError(f"{str(p)!r}: {kind} {name!r} ({option}) is a square {rows}x{cols} matrix: "
                     "cannot tell samples from channels; store it as (n_samples, n_channels) "
                     "or give --time stamps")


def _channels(variables: dict[str, Any], names: list[str], p: Path, option: str,
              kind: str, n_time: int | None = None) -> tuple[np.ndarray, tuple[str, ...]]:
    columns = []
    labels: list[str] = []
    for name in names:
        if name not in variables:
            raise ValueError(
                f"{str(p)!r} has no {kind} {name!r} (given by {option}); it holds "
                f"{_describe(variables)}"
            )
        v = variables[name]
        if not isinstance(v, np.ndarray) or not (
            np.issubdtype(v.dtype, np.number) or v.dtype == np.bool_
        ):
            raise TypeError(f"{str(p)!r}: {kind} {name!r} ({option}) is not numeric")
        if np.iscomplexobj(v):
            raise TypeError(f"{str(p)!r}: {kind} {name!r} ({option}) is complex; time records "
                            "must be real")
        arr = np.asarray(v, dtype=np.float64)
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.ravel()  # MATLAB row or column vector
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise ValueError(f"{str(p)!r}: {kind} {name!r} ({option}) must be a vector or a "
                             f"(n_samples, n_channels) matrix, got shape {arr.shape}")
        if arr.shape[1] > 1:
            arr = _orient(arr, name, p, option, kind, n_time)
        bad = ~np.isfinite(arr)
        if bad.any():
            j = int(np.flatnonzero(bad.any(axis=0))[0])
            label = name if arr.shape[1] == 1 else f"{name} column {j + 1}"
            raise ValueError(f"{str(p)!r}: {kind} {label!r} ({option}) has "
                             f"{int(bad[:, j].sum())} NaN or Inf sample(s), first at sample "
                             f"{int(np.argmax(bad[:, j]))}; remove or interpolate them")
        columns.append(arr)
        labels += [name] if arr.shape[1] == 1 else [f"{name}{i + 1}" for i in range(arr.shape[1])]
    lengths = {c.shape[0] for c in columns}
    if len(lengths) > 1:
        raise ValueError(f"{str(p)!r}: the {option} {kind}s have different lengths "
                         f"{[c.shape[0] for c in columns]}")
    return np.concatenate(columns, axis=1), tuple(labels)


def read_time_record(path: str | os.PathLike[str], *, u: str, y: str,
                     time: str | None = None,
                     max_bytes: int = DEFAULT_MAX_BYTES) -> TimeRecord:
    """Read one experiment's inputs ``u``, outputs ``y`` and optional time stamps from a file.

    ``u``, ``y`` and ``time`` are comma-separated variable (MAT, NPZ) or column
    (CSV) names; see the module docstring for the CSV layout. ``max_bytes``
    bounds the data the file may declare, as for :func:`frfdecouple.load`;
    any fault of the file raises ``ValueError`` naming it, among them time
    stamps whose count differs from the samples' by more than one.
    """
    max_bytes = check_max_bytes(max_bytes)
    p = check_input_file(path, what="time-record file")
    ext = p.suffix.lower()
    if ext == ".mat":
        variables, kind = guarded(p, "MAT-file", lambda: _read_mat(p, max_bytes)), "variable"
    elif ext == ".npz":
        variables, kind = guarded(p, ".npz file", lambda: _read_npz(p, max_bytes)), "array"
    elif ext in (".csv", ".txt"):
        variables, kind = guarded(p, "CSV file", lambda: _read_csv(p, max_bytes)), "column"
    else:
        raise ValueError(f"cannot read time records from {str(p)!r}: the extension must be one "
                         f"of {list(RECORD_EXTENSIONS)}")
    u_names, y_names = _split(u, "--u"), _split(y, "--y")
    both = set(u_names) & set(y_names)
    if both:
        raise ValueError(f"{sorted(both)} given as both input (--u) and output (--y)")
    t = None
    if time is not None:
        t_names = _split(time, "--time")
        t_value = variables.get(t_names[0]) if len(t_names) == 1 else None
        if isinstance(t_value, np.ndarray) and sum(s > 1 for s in t_value.shape) > 1:
            raise ValueError(f"{str(p)!r}: --time {time!r} must be one vector of time stamps, "
                             f"got shape {t_value.shape}")
        T, _ = _channels(variables, t_names, p, "--time", kind)
        if T.shape[1] != 1:
            raise ValueError(f"{str(p)!r}: --time {time!r} must be one vector of time stamps, "
                             f"got {T.shape[1]} columns")
        t = T[:, 0]
    n_time = None if t is None else t.size
    U, inputs = _channels(variables, u_names, p, "--u", kind, n_time)
    Y, outputs = _channels(variables, y_names, p, "--y", kind, n_time)
    if U.shape[0] != Y.shape[0]:
        raise ValueError(f"{str(p)!r}: the inputs (--u) have {U.shape[0]} samples but the outputs "
                         f"(--y) have {Y.shape[0]}")
    if t is not None and abs(t.size - U.shape[0]) > 1:
        # the stamps give the sampling frequency: stamps of another record (or every other
        # sample's) gave a wrong fs without a word
        raise ValueError(f"{str(p)!r}: --time {time!r} has {t.size} time stamps but the record "
                         f"has {U.shape[0]} samples; the stamps must be the samples' (one fewer "
                         "or one more is accepted)")
    logger.info("%s: %d samples, inputs %s, outputs %s", p, U.shape[0], inputs, outputs)
    return TimeRecord(path=str(p), u=U, y=Y, inputs=inputs, outputs=outputs, time=t)


def sampling_frequency(time: np.ndarray, where: str) -> float:
    """Sampling frequency in Hz from uniformly spaced time stamps in seconds.

    The interval is the mean spacing ``(t[-1] - t[0]) / (len(t) - 1)``; every
    spacing must be within 1 % of it. The result is rounded to 12 significant
    digits. The number of stamps need not equal the number of samples (some
    loggers write one fewer).
    """
    t = np.asarray(time)
    if t.dtype == object or np.iscomplexobj(t) or not (
            np.issubdtype(t.dtype, np.number) or t.dtype == np.bool_):
        raise TypeError(f"{where}: the time stamps must be real numbers (seconds), got an array "
                        f"of dtype {t.dtype}")
    t = t.astype(np.float64, copy=False)
    if t.ndim != 1:
        raise ValueError(f"{where}: the time stamps must be one vector (seconds), got shape "
                         f"{t.shape}")
    if t.size < 2:
        raise ValueError(f"{where}: need at least two time stamps to get the sampling interval")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{where}: the time stamps contain NaN or Inf")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        d = np.diff(t)
        dt = (t[-1] - t[0]) / (t.size - 1)
        fs = 1.0 / dt
    if not (np.isfinite(dt) and np.all(np.isfinite(d))):
        raise ValueError(f"{where}: the time stamps span more than the float64 range "
                         f"({t[0]:g} to {t[-1]:g} s); give them in other units or give --fs")
    if dt <= 0 or np.max(np.abs(d - dt)) > 0.01 * dt:
        k = int(np.argmax(np.abs(d - dt)))
        raise ValueError(
            f"{where}: the time stamps are not uniformly spaced and increasing (mean interval "
            f"{dt:g} s, interval {d[k]:g} s at sample {k}); resample the record or give --fs"
        )
    if not np.isfinite(fs):
        raise ValueError(f"{where}: the sampling interval {dt:g} s is too small: its reciprocal "
                         "overflows float64; give the time stamps in other units or give --fs")
    # 12 significant digits: the stamps' own round-off (0.001 s steps summed in
    # binary) would otherwise give e.g. 999.9999999999999 Hz
    return float(f"{fs:.12g}")
