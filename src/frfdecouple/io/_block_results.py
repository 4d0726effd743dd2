"""The block result file format (JSON, or NPZ with the JSON as ``meta``): dictionaries and arrays.

This module knows the format, not the result types: ``BlockDecoupling.to_dict()``
gives the dictionary :func:`write_block_result` writes, and
``load_block_decoupling`` builds a ``LoadedBlockDecoupling`` from what
:func:`read_block_result` reads.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._atomic import atomic_path, check_output_path
from ._checks import check_input_file
from ._limits import guarded
from ._results import _matrix, _readonly, check_band, check_sections
from ._safejson import parse_json, read_json
from ._tables import restore_floats

__all__ = ["BLOCK_RESULT_FORMAT", "write_block_result", "read_block_result", "BlockResultFile"]

#: Identifier and version of the JSON block result format.
BLOCK_RESULT_FORMAT = "frfdecouple-block-result/1"


def write_block_result(meta: Mapping[str, Any], path: str | os.PathLike[str], *,
                       arrays: Mapping[str, np.ndarray] | None = None,
                       force: bool = True) -> None:
    """Write a block result dictionary as JSON (``.json``) or NPZ (``.npz``), atomically.

    ``meta`` must be JSON-serialisable (no NaN/Infinity literals) and hold
    ``"format": BLOCK_RESULT_FORMAT``; the NPZ file holds ``arrays`` and the
    JSON text of ``meta`` as its ``meta`` entry.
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
            f"cannot tell the result format from the extension of {str(out)!r}: use .json or .npz")


@dataclass(frozen=True)
class BlockResultFile:
    """What a block result file holds, checked against the format.

    Attributes
    ----------
    meta : dict
        The JSON dictionary, non-finite floats restored.
    Ty, Tu : ndarray
        Finite real transforms (read-only) that agree with ``blocks``.
    blocks : tuple of int
    band : tuple of float or None
    path : str
    """

    meta: dict[str, Any] = field(repr=False)
    Ty: np.ndarray
    Tu: np.ndarray
    blocks: tuple[int, ...]
    band: tuple[float, float] | None
    path: str = ""


def _read_meta(p: Path) -> dict[str, Any]:
    suffix = p.suffix.lower()
    if suffix == ".json":
        meta = read_json(p)
    elif suffix == ".npz":
        from ._npz import read_npz_arrays

        arrays = read_npz_arrays(p, "block result file")
        if "meta" not in arrays:
            raise ValueError(f"{str(p)!r} is not a frfdecouple block result file: it lacks "
                             f"'meta' (it holds {sorted(arrays)})")
        meta = parse_json(str(arrays["meta"]), p, "its 'meta' entry")
    else:
        raise ValueError(f"cannot tell the result format of {str(p)!r} from its extension: "
                         "use .json or .npz")
    if not isinstance(meta, dict) or meta.get("format") != BLOCK_RESULT_FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        hint = (" (a diagonal result: read it with load_decoupling)"
                if isinstance(fmt, str) and fmt.startswith("frfdecouple-result/") else "")
        raise ValueError(f"{str(p)!r} is not a frfdecouple block result file (format {fmt!r}, "
                         f"expected {BLOCK_RESULT_FORMAT!r}){hint}")
    missing = [k for k in ("Ty", "Tu", "blocks", "method", "rel_error") if k not in meta]
    if missing:
        raise ValueError(f"{str(p)!r}: block result file lacks {missing}")
    return meta


def read_block_result(path: str | os.PathLike[str]) -> BlockResultFile:
    """Read and check a block result file (``.json`` or ``.npz``)."""
    p = check_input_file(path, "block result file")
    return guarded(p, "block result file", lambda: _read(p))


def _read(p: Path) -> BlockResultFile:
    meta = _read_meta(p)
    Ty, Tu = _matrix(meta["Ty"], "Ty", p), _matrix(meta["Tu"], "Tu", p)
    raw = meta["blocks"]
    if not isinstance(raw, list) or not all(
            isinstance(L, int) and not isinstance(L, bool) for L in raw):
        raise ValueError(f"{str(p)!r}: blocks must be a list of integers, got "
                         f"{str(raw)[:60]!r}")
    blocks = tuple(raw)
    if (not blocks or Ty.shape[1] != Tu.shape[0] or sum(blocks) != Ty.shape[1]
            or min(blocks) < 1):
        raise ValueError(f"{str(p)!r}: Ty {Ty.shape}, Tu {Tu.shape} and blocks "
                         f"{str(blocks)[:60]} disagree on the number of channels")
    if sum(blocks) > min(Ty.shape[0], Tu.shape[1]):
        raise ValueError(f"{str(p)!r}: blocks {str(blocks)[:60]} have {sum(blocks)} channels, "
                         f"more than min(n_out, n_in) = {min(Ty.shape[0], Tu.shape[1])} of Ty "
                         f"{Ty.shape} and Tu {Tu.shape}")
    band = check_band(meta.get("band"), p)  # finite, 0 <= low < high, as the fit checked it
    for key in ("method", "version"):
        if key in meta and not isinstance(meta[key], str):
            raise ValueError(f"{str(p)!r}: {key!r} must be a string, got "
                             f"{str(meta[key])[:60]!r}")
    info = meta.get("frf")
    if isinstance(info, dict):
        for key, n in (("n_out", Ty.shape[0]), ("n_in", Tu.shape[1])):
            if key in info and (isinstance(info[key], bool) or info[key] != n):
                raise ValueError(f"{str(p)!r}: frf {key!r} is {str(info[key])[:60]!r}, but Ty "
                                 f"{Ty.shape} and Tu {Tu.shape} are for {Ty.shape[0]} x "
                                 f"{Tu.shape[1]}")
    check_sections(meta, p, Ty, Tu)
    return BlockResultFile(meta=restore_floats(meta), Ty=_readonly(Ty), Tu=_readonly(Tu),
                           blocks=blocks, band=band, path=str(p))
