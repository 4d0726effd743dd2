"""Checks shared by the FRF readers and writers (input files, layouts, options)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np

from ..data._frf import FRF

__all__ = ["LAYOUTS", "Layout", "check_input_file", "check_layout", "to_out_in_freq",
           "from_out_in_freq", "frf_or_error", "check_options"]

#: Axis orders accepted for ``H`` in files: output, input, frequency (MATLAB's
#: ``frd`` / python-control order, the default) or frequency first.
LAYOUTS = ("out_in_freq", "freq_out_in")
Layout = Literal["out_in_freq", "freq_out_in"]

T = TypeVar("T")


def check_input_file(path: str | os.PathLike[str], what: str = "FRF file") -> Path:
    """Return ``Path(path)`` after checking that it is an existing, non-empty file."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{what} {str(p)!r} does not exist")
    if p.is_dir():
        raise IsADirectoryError(f"{what} {str(p)!r} is a folder, not a file")
    if p.stat().st_size == 0:
        raise ValueError(f"{what} {str(p)!r} is empty (0 bytes)")
    return p


def check_layout(layout: Any) -> Layout:
    """Validate the ``layout`` option."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    return layout  # type: ignore[no-any-return]


def to_out_in_freq(H: np.ndarray, layout: Layout, n_freq: int | None = None) -> np.ndarray:
    """Reorder ``H`` from ``layout`` to ``(n_out, n_in, n_freq)``.

    MATLAB drops trailing singleton dimensions, so a frequency-first array of
    one input arrives 2-D ``(n_freq, n_out)`` and an output-first array of
    one frequency arrives ``(n_out, n_in)``; both are restored when
    ``n_freq`` confirms the reading. Other shapes are passed on unchanged for
    :class:`FRF` to reject with its own message.
    """
    H = np.asarray(H)
    if layout == "freq_out_in":
        if H.ndim == 2 and n_freq is not None and H.shape[0] == n_freq:
            H = H[:, :, None]
        if H.ndim == 3:
            H = np.transpose(H, (1, 2, 0))
        return H
    if H.ndim == 2 and n_freq == 1:
        H = H[:, :, None]
    return H


def from_out_in_freq(H: np.ndarray, layout: Layout) -> np.ndarray:
    """Reorder ``(n_out, n_in, n_freq)`` to ``layout``."""
    if layout == "freq_out_in":
        return np.ascontiguousarray(np.transpose(H, (2, 0, 1)))
    return np.asarray(H)


def frf_or_error(path: Path, build: Callable[[], T]) -> T:
    """Run ``build`` and prefix any ValueError/TypeError with the file name."""
    try:
        return build()
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{str(path)!r}: {exc}") from None


def check_options(func: str, fmt: str, given: Iterable[str], allowed: Iterable[str]) -> None:
    """Reject options a format does not know, listing those it does."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        known = sorted(allowed)
        raise TypeError(
            f"{func}() got unknown option(s) {unknown} for the {fmt!r} format; "
            f"it accepts {known if known else 'no options'}"
        )


def checked_frf(frf: Any) -> FRF:
    """The FRF to be written (TypeError otherwise)."""
    if not isinstance(frf, FRF):
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    return frf
