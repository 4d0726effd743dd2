"""The JSON (and NPZ) result format written by ``Decoupling.save`` and the CLI."""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from ._atomic import atomic_path, check_output_path

if TYPE_CHECKING:  # pragma: no cover
    from ..decoupling._result import Decoupling

__all__ = ["save_decoupling", "decoupling_to_dict", "RESULT_FORMAT"]

#: Identifier and version of the JSON result format.
RESULT_FORMAT = "frfdecouple-result/1"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": value.real.tolist(), "imag": value.imag.tolist()}
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return repr(value)


def decoupling_to_dict(dec: Decoupling) -> dict[str, Any]:
    """The JSON result format as a dictionary."""
    from .. import __version__

    return {
        "format": RESULT_FORMAT,
        "version": __version__,
        "method": dec.method,
        "rank": dec.rank,
        "Ty": dec.Ty.tolist(),
        "Tu": dec.Tu.tolist(),
        "rel_error": dec.rel_error,
        "band": None if dec.band is None else list(dec.band),
        "options": _jsonable(dec.options),
        "diagnostics": _jsonable(dec.diagnostics.to_dict()),
        "frf": {
            "n_out": dec.frf.n_out, "n_in": dec.frf.n_in, "n_freq": dec.frf.n_freq,
            "freq_min_hz": float(dec.frf.freq[0]), "freq_max_hz": float(dec.frf.freq[-1]),
            "inputs": list(dec.frf.inputs), "outputs": list(dec.frf.outputs),
        },
    }


def save_decoupling(dec: Decoupling, path: str | os.PathLike[str], *, force: bool = True) -> None:
    """Write ``dec`` as JSON (``.json``) or NPZ (``.npz``), atomically."""
    out = check_output_path(path, force=force)
    suffix = out.suffix.lower()
    if suffix == ".json":
        text = json.dumps(decoupling_to_dict(dec), indent=2, allow_nan=False)
        with atomic_path(out) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")
    elif suffix == ".npz":
        meta = json.dumps(decoupling_to_dict(dec), allow_nan=False)
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh, Ty=dec.Ty, Tu=dec.Tu, siso=dec.siso, freq=dec.frf.freq,
                decoupled=dec.decoupled.H, meta=np.array(meta),
            )
    else:
        raise ValueError(
            f"cannot tell the result format from the extension of {str(out)!r}: use .json or .npz"
        )
