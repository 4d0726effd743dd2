"""Writing result tables: CSV from rows of dictionaries, strict JSON (both atomic); JSON types."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._atomic import atomic_path, check_output_path

__all__ = ["write_csv_rows", "write_json", "jsonable", "restore_floats"]


def jsonable(value: Any) -> Any:
    """``value`` in JSON types: arrays as (nested) lists, complex arrays as ``{"real", "imag"}``,
    non-finite floats as the strings ``"inf"``, ``"-inf"``, ``"nan"``, other objects as their
    ``repr``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": jsonable(value.real), "imag": jsonable(value.imag)}
        if value.dtype.kind == "O" or (value.dtype.kind == "f" and not np.isfinite(value).all()):
            return jsonable(value.tolist())  # each non-finite float as its string
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return jsonable(value.item())  # a non-finite np.float64 as its string too
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return repr(value)


def restore_floats(value: Any) -> Any:
    """Undo :func:`jsonable`'s text for non-finite floats ("inf", "-inf", "nan")."""
    if isinstance(value, dict):
        return {k: restore_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [restore_floats(v) for v in value]
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def write_csv_rows(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str], *,
                   force: bool = True) -> None:
    """Write ``rows`` (dictionaries with the same keys) as CSV with a header line, atomically.

    ``None`` is written as an empty field.
    """
    if not rows:
        raise ValueError("there are no rows to write")
    keys = list(rows[0])
    for k, row in enumerate(rows):
        if row.keys() != rows[0].keys():  # DictWriter wrote a missing key as "" silently
            raise ValueError(f"rows to write to {str(path)!r}: row {k} has the keys {list(row)}, "
                             f"row 0 {keys}; every row needs the same keys")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)
    out = check_output_path(path, force=force)
    with atomic_path(out) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")


def write_json(obj: Any, path: str | os.PathLike[str], *, force: bool = True) -> None:
    """Write ``obj`` as strict JSON (no NaN/Infinity literals), indented, atomically."""
    text = json.dumps(obj, indent=2, allow_nan=False)
    out = check_output_path(path, force=force)
    with atomic_path(out) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
