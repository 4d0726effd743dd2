"""Atomic file writing: a temporary file in the target folder, then a rename."""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "check_output_path"]


def check_output_path(path: str | os.PathLike[str], *, force: bool = False,
                      inputs: tuple[str | os.PathLike[str], ...] = ()) -> Path:
    """Validate an output path before anything is computed or written.

    Raises ``TypeError`` for a ``path`` that is not a str or os.PathLike,
    ``FileNotFoundError`` when the folder does not exist,
    ``FileExistsError`` when the file exists and ``force`` is false, and
    ``ValueError`` when it names one of ``inputs``.
    """
    if not isinstance(path, (str, os.PathLike)):  # Path() raised "expected str, bytes ..."
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    out = Path(path)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"output folder {str(parent)!r} does not exist (for {str(out)!r})")
    if out.is_dir():
        raise IsADirectoryError(f"output path {str(out)!r} is a folder, not a file")
    for item in inputs:
        p = Path(item)
        if p.exists() and out.exists() and os.path.samefile(p, out):
            raise ValueError(f"output {str(out)!r} is the same file as the input {str(p)!r}; "
                             "choose another output path")
        if p.resolve() == out.resolve():
            raise ValueError(f"output {str(out)!r} is the same file as the input {str(p)!r}; "
                             "choose another output path")
    if out.exists() and not force:
        raise FileExistsError(f"output file {str(out)!r} exists; pass --force (force=True) "
                              "to overwrite it")
    return out


#: Bytes of the target's name kept in the temporary file's name (which adds at most 34)
_MAX_HEAD = 200


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left as it
    was, so a failed write never leaves a partial output file. A file
    overwritten keeps its permission bits.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    # created exclusively with mode 0666 filtered by the umask, like a plain open()
    # (tempfile.mkstemp would give 0600); its name within the 255 bytes a name may have
    head, suffix = target.name, target.suffix if len(os.fsencode(target.suffix)) <= 16 else ""
    while len(os.fsencode(head)) > _MAX_HEAD:
        head = head[:-1]
    while True:
        tmp_path = parent / f".{head}.{secrets.token_hex(6)}.tmp{suffix}"
        try:
            fd = os.open(tmp_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            break
        except FileExistsError:
            continue
        except OSError as exc:  # a read-only folder or file system: name the target, not the
            # temporary file nobody asked for
            raise type(exc)(exc.errno, f"cannot write {str(target)!r}: no file can be created in "
                            f"its folder {str(parent)!r} ({exc.strerror})") from None
    os.close(fd)
    try:
        yield tmp_path
        with contextlib.suppress(FileNotFoundError):  # an overwritten file keeps its mode (a
            # private 0600 file stayed private; the new one had 0666 less the umask)
            os.chmod(tmp_path, stat.S_IMODE(os.stat(target).st_mode))
        os.replace(tmp_path, target)
    except BaseException:
        if tmp_path.exists():
            tmp_path.unlink()
        raise
