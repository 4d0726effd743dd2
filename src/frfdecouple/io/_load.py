"""``load`` / ``save``: FRF files, format chosen by extension (or ``format=``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..data._frf import FRF
from ._npz import read_npz, write_npz

__all__ = ["load", "save"]

_READERS = {"npz": read_npz}
_WRITERS = {"npz": write_npz}
_EXTENSIONS = {".npz": "npz"}


def _format(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in _READERS:
            raise ValueError(f"format must be one of {sorted(_READERS)}, got {format!r}")
        return format
    fmt = _EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise ValueError(
            f"cannot tell the format of {str(path)!r} from its extension; known extensions: "
            f"{sorted(_EXTENSIONS)} (or pass format=)"
        )
    return fmt


def load(path: str | os.PathLike[str], *, format: str | None = None, **options: Any) -> FRF:
    """Read an FRF file; the format is chosen by the extension unless ``format`` is given."""
    p = Path(path)
    fmt = _format(p, format)
    if not p.exists():
        raise FileNotFoundError(f"FRF file {str(p)!r} does not exist")
    return _READERS[fmt](p, **options)


def save(frf: FRF, path: str | os.PathLike[str], *, format: str | None = None,
         force: bool = True, **options: Any) -> None:
    """Write ``frf`` to ``path`` atomically; the format is chosen by the extension."""
    from ._atomic import check_output_path

    if not isinstance(frf, FRF):
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    p = check_output_path(path, force=force)
    _WRITERS[_format(p, format)](frf, p, **options)
