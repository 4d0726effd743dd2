"""Writing result tables: CSV from rows of dictionaries, strict JSON; both atomic."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

from ._atomic import atomic_path, check_output_path

__all__ = ["write_csv_rows", "write_json"]


def write_csv_rows(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str], *,
                   force: bool = True) -> None:
    """Write ``rows`` (dictionaries with the same keys) as CSV with a header line, atomically.

    ``None`` is written as an empty field.
    """
    if not rows:
        raise ValueError("there are no rows to write")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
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
