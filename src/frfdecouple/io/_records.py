"""Reading measured time records (input and output signals) from MAT, NPZ and CSV files.

Used by ``frfdecouple estimate``. A record is selected by *names*: each of
``u``, ``y`` and ``time`` is a comma-separated list of variable names
(MAT-files, ``.npz``) or column names (CSV). The named items are stacked as
channels, in the order given: a vector is one channel, a 2-D variable
``(n_samples, k)`` is ``k`` channels (time down the rows, MATLAB's usual
layout).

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
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._checks import check_input_file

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


def _read_mat(p: Path) -> dict[str, Any]:
    from ._mat import read_mat_variables

    return read_mat_variables(p)


def _read_npz(p: Path) -> dict[str, Any]:
    try:
        with np.load(p, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise ValueError(
                f"{str(p)!r} holds pickled Python objects; frfdecouple never unpickles user "
                "files: save plain numeric arrays (np.savez) instead"
            ) from None
        raise ValueError(f"{str(p)!r} is not a readable .npz file ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{str(p)!r} is not a readable .npz file ({exc})") from None


def _read_csv(p: Path) -> dict[str, Any]:
    with open(p, newline="", encoding="utf-8-sig") as fh:
        lines = [(i + 1, line) for i, line in enumerate(fh)]
    body = [(n, line) for n, line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise ValueError(f"{str(p)!r} has no header line (only comments or blank lines)")
    header_no, header = body[0]
    delimiter = max((",", ";", "\t"), key=header.count)
    rows = list(csv.reader([line for _, line in body], delimiter=delimiter))
    names = [c.strip() for c in rows[0]]
    if any(not n for n in names) or len(set(names)) != len(names):
        raise ValueError(
            f"{str(p)!r} line {header_no}: the header must give a unique, non-empty name to every "
            f"column, got {names}"
        )
    if len(rows) < 2:
        raise ValueError(f"{str(p)!r} has a header but no samples")
    data = np.empty((len(rows) - 1, len(names)))
    for r, ((line_no, _), row) in enumerate(zip(body[1:], rows[1:], strict=True)):
        if len(row) != len(names):
            raise ValueError(
                f"{str(p)!r} line {line_no} has {len(row)} cells but the header has "
                f"{len(names)} columns"
            )
        for c, cell in enumerate(row):
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise ValueError(
                    f"{str(p)!r} line {line_no}, column {names[c]!r}: {cell.strip()!r} is not "
                    "a number"
                ) from None
    return {name: data[:, c] for c, name in enumerate(names)}


def _channels(variables: dict[str, Any], names: list[str], p: Path, option: str,
              kind: str) -> tuple[np.ndarray, tuple[str, ...]]:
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
        columns.append(arr)
        labels += [name] if arr.shape[1] == 1 else [f"{name}{i + 1}" for i in range(arr.shape[1])]
    lengths = {c.shape[0] for c in columns}
    if len(lengths) > 1:
        raise ValueError(f"{str(p)!r}: the {option} {kind}s have different lengths "
                         f"{[c.shape[0] for c in columns]}")
    return np.concatenate(columns, axis=1), tuple(labels)


def read_time_record(path: str | os.PathLike[str], *, u: str, y: str,
                     time: str | None = None) -> TimeRecord:
    """Read one experiment's inputs ``u``, outputs ``y`` and optional time stamps from a file.

    ``u``, ``y`` and ``time`` are comma-separated variable (MAT, NPZ) or column
    (CSV) names; see the module docstring for the CSV layout.
    """
    p = check_input_file(path, what="time-record file")
    ext = p.suffix.lower()
    if ext == ".mat":
        variables, kind = _read_mat(p), "variable"
    elif ext == ".npz":
        variables, kind = _read_npz(p), "array"
    elif ext in (".csv", ".txt"):
        variables, kind = _read_csv(p), "column"
    else:
        raise ValueError(f"cannot read time records from {str(p)!r}: the extension must be one "
                         f"of {list(RECORD_EXTENSIONS)}")
    u_names, y_names = _split(u, "--u"), _split(y, "--y")
    both = set(u_names) & set(y_names)
    if both:
        raise ValueError(f"{sorted(both)} given as both input (--u) and output (--y)")
    U, inputs = _channels(variables, u_names, p, "--u", kind)
    Y, outputs = _channels(variables, y_names, p, "--y", kind)
    t = None
    if time is not None:
        T, _ = _channels(variables, _split(time, "--time"), p, "--time", kind)
        if T.shape[1] != 1:
            raise ValueError(f"{str(p)!r}: --time {time!r} must be one vector of time stamps, "
                             f"got {T.shape[1]} columns")
        t = T[:, 0]
    logger.info("%s: %d samples, inputs %s, outputs %s", p, U.shape[0], inputs, outputs)
    return TimeRecord(path=str(p), u=U, y=Y, inputs=inputs, outputs=outputs, time=t)


def sampling_frequency(time: np.ndarray, where: str) -> float:
    """Sampling frequency in Hz from uniformly spaced time stamps in seconds.

    The interval is the mean spacing ``(t[-1] - t[0]) / (len(t) - 1)``; every
    spacing must be within 1 % of it. The result is rounded to 12 significant
    digits. The number of stamps need not equal the number of samples (some
    loggers write one fewer).
    """
    t = np.asarray(time, dtype=np.float64)
    if t.size < 2:
        raise ValueError(f"{where}: need at least two time stamps to get the sampling interval")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{where}: the time stamps contain NaN or Inf")
    d = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    if dt <= 0 or np.max(np.abs(d - dt)) > 0.01 * dt:
        k = int(np.argmax(np.abs(d - dt)))
        raise ValueError(
            f"{where}: the time stamps are not uniformly spaced and increasing (mean interval "
            f"{dt:g} s, interval {d[k]:g} s at sample {k}); resample the record or give --fs"
        )
    # 12 significant digits: the stamps' own round-off (0.001 s steps summed in
    # binary) would otherwise give e.g. 999.9999999999999 Hz
    return float(f"{1.0 / dt:.12g}")
