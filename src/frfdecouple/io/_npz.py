"""NPZ FRF files: arrays ``freq`` (Hz), ``H`` (n_out, n_in, n_freq), optional ``std``,
``coherence``, ``inputs``, ``outputs``. Always read with ``allow_pickle=False``."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path

__all__ = ["read_npz", "write_npz"]


def read_npz(path: str | os.PathLike[str], *, H: str = "H", freq: str = "freq") -> FRF:
    """Read an FRF from an ``.npz`` file (never unpickles)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"FRF file {str(p)!r} does not exist")
    if p.stat().st_size == 0:
        raise ValueError(f"FRF file {str(p)!r} is empty")
    try:
        with np.load(p, allow_pickle=False) as data:
            names = list(data.files)
            for key in (H, freq):
                if key not in names:
                    raise ValueError(
                        f"{str(p)!r} has no array {key!r}; it holds {names}; an FRF .npz needs "
                        f"'{freq}' (Hz) and '{H}' (n_out, n_in, n_freq) (or pass H=/freq= names)"
                    )
            arrays = {k: data[k] for k in names}
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise ValueError(
                f"{str(p)!r} holds pickled Python objects; frfdecouple never unpickles user "
                "files: save plain numeric arrays (np.savez) instead"
            ) from None
        raise
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{str(p)!r} is not a readable .npz file ({exc})") from None
    kwargs = {}
    for key in ("inputs", "outputs"):
        if key in arrays:
            kwargs[key] = [str(x) for x in np.atleast_1d(arrays[key]).tolist()]
    for key in ("std", "coherence"):
        if key in arrays:
            kwargs[key] = arrays[key]
    return FRF(arrays[freq], arrays[H], **kwargs)


def write_npz(frf: FRF, path: str | os.PathLike[str]) -> None:
    """Write ``frf`` to ``path`` (``.npz``) atomically; names as unicode arrays."""
    arrays = {"freq": frf.freq, "H": frf.H, "inputs": np.array(frf.inputs),
              "outputs": np.array(frf.outputs)}
    if frf.std is not None:
        arrays["std"] = frf.std
    if frf.coherence is not None:
        arrays["coherence"] = frf.coherence
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]
