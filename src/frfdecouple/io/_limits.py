"""Limits shared by the readers of untrusted files: the size bound and the error it raises.

Every reader checks the sizes a file *declares* (array dimensions, member
sizes, decompressed lengths) against ``max_bytes`` before anything of that
size is allocated, so that a corrupt or hostile header cannot exhaust memory.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["DEFAULT_MAX_BYTES", "check_max_bytes", "over_limit", "unreadable", "unreadable_text",
           "guarded"]

T = TypeVar("T")

#: Default bound on the bytes of decoded arrays (and of decompressed data) a
#: file may declare: 2 GiB. It admits the largest benchmark plant, 64 x 64 x
#: 10^4 complex (0.66 GB, 1 GB with its standard deviations); a file that
#: declares more is refused before anything is allocated. Override with
#: ``max_bytes=`` (library) or ``--max-bytes`` (command line).
DEFAULT_MAX_BYTES = 2 << 30


def check_max_bytes(max_bytes: Any) -> int:
    """Validate the ``max_bytes`` option: a whole number of bytes >= 1."""
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int):
        try:
            import numpy as np

            if isinstance(max_bytes, np.integer):
                max_bytes = int(max_bytes)
            else:
                raise TypeError
        except TypeError:
            raise TypeError(f"max_bytes must be an integer number of bytes, got {max_bytes!r} "
                            f"({type(max_bytes).__name__})") from None
    if max_bytes < 1:
        raise ValueError(f"max_bytes must be >= 1 (bytes), got {max_bytes}")
    return int(max_bytes)


def over_limit(p: Path, what: str, n_bytes: int, max_bytes: int) -> ValueError:
    """The error for a file that declares more than ``max_bytes``."""
    return ValueError(
        f"{str(p)!r}: {what} declares {n_bytes:,} bytes, more than max_bytes={max_bytes:,} "
        "(corrupt, or a larger file than expected: pass max_bytes= / --max-bytes to allow it)"
    )


def unreadable(p: Path, kind: str, exc: BaseException) -> ValueError:
    """The error for a file a parser rejected: names the file, the format and the cause."""
    detail = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
    return ValueError(unreadable_text(p, kind, type(exc).__name__, detail))


def unreadable_text(p: Path, kind: str, exc_name: str, detail: str) -> str:
    """The message of :func:`unreadable` from the exception's type name and first line."""
    cause = f"{exc_name}: {detail}" if detail else exc_name
    return f"{str(p)!r} is not a readable {kind} (corrupt or truncated? {cause})"


def _parser_errors() -> tuple[type[BaseException], ...]:
    import csv
    import struct
    import tokenize
    import zipfile
    import zlib

    return (UnicodeError, NotImplementedError, zipfile.BadZipFile, zipfile.LargeZipFile,
            struct.error, IndexError, OverflowError, EOFError, KeyError, RuntimeError,
            RecursionError, MemoryError, csv.Error, zlib.error, tokenize.TokenError,
            SyntaxError, AttributeError, LookupError, SystemError)


def guarded(p: Path, kind: str, call: Callable[[], T]) -> T:
    """Run a reader so that any fault of the file surfaces as the documented error.

    ``ValueError``/``TypeError`` messages gain the file name when they lack it;
    the exceptions parsers raise on malformed bytes (``struct.error``,
    ``BadZipFile``, ``UnicodeDecodeError``, ``NotImplementedError``,
    ``IndexError``, ``OverflowError``, h5py's ``RuntimeError``, ...) become a
    ``ValueError`` saying the file is not a readable ``kind``.
    """
    try:
        return call()
    except _parser_errors() as exc:
        raise unreadable(p, kind, exc) from None
    except (ValueError, TypeError) as exc:
        if str(p) in str(exc) or type(exc) not in (ValueError, TypeError):
            if type(exc) in (ValueError, TypeError):
                raise
            raise unreadable(p, kind, exc) from None
        raise type(exc)(f"{str(p)!r}: {exc}") from None
