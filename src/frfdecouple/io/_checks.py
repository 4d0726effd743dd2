"""Checks shared by the FRF readers and writers (input files, layouts, options)."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np

from ..data._frf import FRF

__all__ = ["LAYOUTS", "Layout", "FixedLayout", "check_input_file", "check_layout",
           "resolve_layout", "to_out_in_freq", "from_out_in_freq", "frf_or_error",
           "check_options", "binary_hint"]

#: Axis orders accepted for ``H`` in files: output, input, frequency (MATLAB's
#: ``frd`` / python-control order) or frequency first (MATLAB ``tfestimate(...,
#: 'mimo')``); ``"auto"`` (reading only) tells them apart by the frequency count.
LAYOUTS = ("auto", "out_in_freq", "freq_out_in")
Layout = Literal["auto", "out_in_freq", "freq_out_in"]
FixedLayout = Literal["out_in_freq", "freq_out_in"]

logger = logging.getLogger(__name__)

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
    if not p.is_file():  # a pipe, socket or device: reading it could block or never end
        raise ValueError(f"{what} {str(p)!r} is not a regular file (a pipe or a device?)")
    if p.stat().st_size == 0:
        raise ValueError(f"{what} {str(p)!r} is empty (0 bytes)")
    return p


#: Leading bytes of the binary formats a text reader may be handed by mistake (a file saved
#: with ``format=`` other than its extension's, or renamed): what it then is, and its format.
_SIGNATURES = (
    (b"PK\x03\x04", "a zip archive (an .npz file?)", "npz"),
    (b"\x89HDF\r\n\x1a\n", "an HDF5 file (a MAT-file v7.3?)", "mat"),
    (b"MATLAB 5.0 MAT-file", "a MAT-file (v5 to v7)", "mat"),
)


def binary_hint(p: Path) -> str:
    """``"; it is ... : pass format='...'"`` for a file whose first bytes are those of a
    binary FRF format (a MAT v7.3 file's HDF5 signature may sit at byte 512), else ``""``.
    The text readers add it to their "not a UTF-8 text" error, which said nothing of what
    the file was when ``save(frf, "x.csv", format="npz")`` had written a zip under that
    name."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(520)
    except OSError:
        return ""
    for magic, what, fmt in _SIGNATURES:
        if head.startswith(magic) or (fmt == "mat" and head[512:].startswith(magic)):
            return f"; it is {what}: load it with format={fmt!r}"
    return ""


def check_layout(layout: Any, *, reading: bool = True) -> Layout:
    """Validate the ``layout`` option (``"auto"`` only when reading)."""
    allowed = LAYOUTS if reading else LAYOUTS[1:]
    if not isinstance(layout, str) or layout not in allowed:
        raise ValueError(f"layout must be one of {list(allowed)}, got {layout!r}")
    return layout  # type: ignore[return-value]


def _shape(shape: tuple[int, ...]) -> str:
    return "x".join(str(s) for s in shape) or "scalar"


def resolve_layout(shape: tuple[int, ...], layout: Layout, n_freq: int,
                   name: str = "H") -> FixedLayout:
    """The axis order of an array of ``shape`` holding ``n_freq`` frequencies.

    ``"auto"``: ``out_in_freq`` when the last axis has ``n_freq`` entries (also
    when the first has too: the documented default wins), else ``freq_out_in``
    when the first axis has them (logged); a 2-D array is read as
    ``out_in_freq`` (and then restored or rejected by :func:`to_out_in_freq`).
    An explicit layout is checked against the shape: a 3-D array whose
    frequencies sit on the other end raises ``ValueError`` naming the layout
    to pass.
    """
    if layout == "auto":
        if (len(shape) == 2 and n_freq > 1 and shape[0] == n_freq and shape[1] != n_freq
                and shape[1] > 1):
            # MATLAB drops the trailing singleton of a frequency-first (n_freq, n_out, 1):
            # read as output-first it fails in FRF, whose hint (reshape H) a file cannot take
            raise ValueError(
                f"{name} has shape {_shape(shape)}: 2-D with the {n_freq} frequencies on its "
                f"first axis, which 'auto' does not guess; for a frequency-first response of "
                f"one input ({n_freq} frequencies x {shape[1]} outputs) pass "
                f"layout='freq_out_in' (the CLI's --layout freq_out_in), or store H as "
                f"(n_out, n_in, n_freq)"
            )
        if len(shape) == 3 and shape[2] != n_freq and shape[0] == n_freq:
            logger.info("%s, shape %s, has the %d frequencies on its first axis: read as (n_freq, "
                        "n_out, n_in) (layout='freq_out_in')", name, _shape(shape), n_freq)
            return "freq_out_in"
        return "out_in_freq"
    if len(shape) == 3:
        axis, other = (2, 0) if layout == "out_in_freq" else (0, 2)
        if shape[axis] != n_freq and shape[other] == n_freq:
            hint = "freq_out_in" if layout == "out_in_freq" else "out_in_freq"
            order = "(n_out, n_in, n_freq)" if layout == "out_in_freq" else \
                "(n_freq, n_out, n_in)"
            raise ValueError(
                f"{name} has shape {_shape(shape)}: the {n_freq} frequencies are on its "
                f"{'first' if other == 0 else 'last'} axis, but layout={layout!r} reads it as "
                f"{order}; pass layout={hint!r} (or 'auto')"
            )
    return layout


def to_out_in_freq(H: np.ndarray, layout: FixedLayout, n_freq: int | None = None) -> np.ndarray:
    """Reorder ``H`` from ``layout`` to ``(n_out, n_in, n_freq)``.

    A vector of ``n_freq > 1`` values (``(n,)``, ``(n, 1)``, ``(1, n)``, ...)
    is a single-input single-output response in any layout. MATLAB drops
    trailing singleton dimensions, so a frequency-first array of one input
    arrives 2-D ``(n_freq, n_out)`` and an output-first array of one
    frequency arrives ``(n_out, n_in)``; both are restored when ``n_freq``
    confirms the reading. Other shapes are passed on unchanged for
    :class:`FRF` to reject with its own message.
    """
    H = np.asarray(H)
    if (n_freq is not None and n_freq > 1 and H.size == n_freq
            and sum(s > 1 for s in H.shape) == 1):
        return H.reshape(1, 1, n_freq)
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
