"""The block result format of ``BlockDecoupling.save``, read by ``load_block_decoupling``."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._atomic import atomic_path, check_output_path
from ._results import _matrix, _readonly

if TYPE_CHECKING:  # pragma: no cover - type names only, no import at run time
    from ..decoupling._blocks import BlockDecoupling

__all__ = ["BLOCK_RESULT_FORMAT", "save_block_decoupling", "block_decoupling_to_dict",
           "LoadedBlockDecoupling", "read_block_decoupling"]

#: Identifier and version of the JSON block result format.
BLOCK_RESULT_FORMAT = "frfdecouple-block-result/1"


def _jsonable(value: Any) -> Any:
    """JSON types for a result's options and diagnostics (non-finite floats as text)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return repr(value)


def _restore_floats(value: Any) -> Any:
    """Undo :func:`_jsonable`'s text for non-finite floats."""
    if isinstance(value, dict):
        return {k: _restore_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore_floats(v) for v in value]
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("frfdecouple")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def block_decoupling_to_dict(dec: BlockDecoupling) -> dict[str, Any]:
    """The JSON block result format as a dictionary."""
    return {
        "format": BLOCK_RESULT_FORMAT,
        "version": _package_version(),
        "method": dec.method,
        "blocks": list(dec.blocks),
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


def save_block_decoupling(dec: BlockDecoupling, path: str | os.PathLike[str], *,
                          force: bool = True) -> None:
    """Write ``dec`` as JSON (``.json``) or NPZ (``.npz``, with the decoupled plant), atomically."""
    out = check_output_path(path, force=force)
    suffix = out.suffix.lower()
    meta = block_decoupling_to_dict(dec)
    if suffix == ".json":
        text = json.dumps(meta, indent=2, allow_nan=False)
        with atomic_path(out) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")
    elif suffix == ".npz":
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, Ty=dec.Ty, Tu=dec.Tu, freq=dec.frf.freq, decoupled=dec.decoupled.H,
                     meta=np.array(json.dumps(meta, allow_nan=False)))
    else:
        raise ValueError(
            f"cannot tell the result format from the extension of {str(out)!r}: use .json or .npz")


@dataclass(frozen=True)
class LoadedBlockDecoupling:
    """A block decoupling read back from a file by :func:`load_block_decoupling`.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
    Tu : ndarray, shape (r, n_in)
        Bit-identical to those saved.
    blocks : tuple of int
    rel_error : float
    method : str
    options, diagnostics : dict
        As stored (JSON types).
    band : tuple of float or None
    version : str
        frfdecouple version that wrote the file.
    frf_info : dict
        Shape, frequency range (Hz) and signal names of the decoupled FRF.
    path : str
    """

    Ty: np.ndarray
    Tu: np.ndarray
    blocks: tuple[int, ...]
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: dict[str, Any]
    band: tuple[float, float] | None
    version: str
    frf_info: dict[str, Any] = field(repr=False)
    path: str = ""

    def summary(self) -> str:
        """A readable multi-line report."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        rows = "\n".join("    [" + " ".join(f"{v:+.4f}" for v in row) + "]" for row in self.Ty)
        cols = "\n".join("    [" + " ".join(f"{v:+.4f}" for v in row) + "]" for row in self.Tu)
        return (f"Block decoupling ({self.method}) read from {self.path!r} (frfdecouple "
                f"{self.version}): blocks {self.blocks}, band {band}\n"
                f"  relative reconstruction error: {self.rel_error:.3e}\n"
                f"  Ty =\n{rows}\n  Tu =\n{cols}")


def _read(p: Path) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    suffix = p.suffix.lower()
    if suffix == ".json":
        try:
            meta = json.loads(p.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{str(p)!r} is not a valid UTF-8 JSON file ({exc})") from None
    elif suffix == ".npz":
        from ._npz import read_npz_arrays

        arrays = read_npz_arrays(p, "block result file")
        if "meta" not in arrays:
            raise ValueError(f"{str(p)!r} is not a frfdecouple block result file: it lacks "
                             f"'meta' (it holds {sorted(arrays)})")
        try:
            meta = json.loads(str(arrays["meta"]))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{str(p)!r}: its 'meta' entry is not valid JSON "
                             f"({exc.msg})") from None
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
    return meta, _matrix(meta["Ty"], "Ty", p), _matrix(meta["Tu"], "Tu", p)


def read_block_decoupling(path: str | os.PathLike[str]) -> LoadedBlockDecoupling:
    """Read a block result file (JSON or NPZ) into a :class:`LoadedBlockDecoupling`."""
    from ._checks import check_input_file

    p = check_input_file(path, "block result file")
    meta, Ty, Tu = _read(p)
    try:
        blocks = tuple(int(L) for L in meta["blocks"])
    except (TypeError, ValueError):
        raise ValueError(f"{str(p)!r}: blocks must be a list of integers, got "
                         f"{meta['blocks']!r}") from None
    if Ty.shape[1] != Tu.shape[0] or sum(blocks) != Ty.shape[1] or min(blocks) < 1:
        raise ValueError(f"{str(p)!r}: Ty {Ty.shape}, Tu {Tu.shape} and blocks {blocks} "
                         "disagree on the number of channels")
    band = meta.get("band")
    if band is not None:
        if not (isinstance(band, list) and len(band) == 2):
            raise ValueError(f"{str(p)!r}: band must be [low, high] or null, got {band!r}")
        band = (float(band[0]), float(band[1]))
    return LoadedBlockDecoupling(
        Ty=_readonly(Ty), Tu=_readonly(Tu), blocks=blocks,
        rel_error=float(_restore_floats(meta["rel_error"])), method=str(meta["method"]),
        options=_restore_floats(meta.get("options") or {}),
        diagnostics=_restore_floats(meta.get("diagnostics") or {}), band=band,
        version=str(meta.get("version", "")), frf_info=dict(meta.get("frf") or {}), path=str(p))
