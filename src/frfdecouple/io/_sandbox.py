"""Run a file parser in a short-lived child process, so that a crash inside it is an error.

Used for MAT v7.3 (HDF5) files: libhdf5 is C code that trusts the file's
object headers, and no walk of ours can check all of them. The fuzzing
campaign found corrupt v7.3 files that leave libhdf5 in a state that crashes
a *later* load in the same process, so each v7.3 file is parsed in a child
forked from a forkserver, with an address-space limit (``RLIMIT_AS``) and a
time limit. A child that dies or overruns its time becomes a ``ValueError``
naming the file.

The forkserver preloads NumPy and h5py only, and the child runs
``io/_h5child.py`` (which imports nothing else) with :func:`runpy.run_path`:
neither imports SciPy or the rest of frfdecouple, so the first v7.3 load of a
process pays for NumPy and h5py, not for the package. The child reads the
arrays straight into a file it maps shared (in ``/dev/shm`` where there is
one), named by the parent; the parent maps the same file privately: the data
is written once, neither pickled nor copied through the pipe.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import runpy
import secrets
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import _h5child
from ._limits import over_limit, unreadable_text

__all__ = ["run_isolated", "TIME_LIMIT_S", "CHILD_FILE"]

logger = logging.getLogger(__name__)

#: Seconds a child may take, plus one per 50 MB of file (a load of a valid
#: file takes a fraction of that; the bound stops a hang).
TIME_LIMIT_S = 20.0
#: The file each child runs; it imports the standard library, NumPy and h5py only.
CHILD_FILE = _h5child.__file__
#: Modules the forkserver imports once, so that a child starts in milliseconds.
_PRELOAD = ["numpy", "h5py"]
_context: Any = None
_start_lock = threading.Lock()


def _ctx() -> Any:
    global _context
    if _context is None:
        if "forkserver" in mp.get_all_start_methods():
            _context = mp.get_context("forkserver")
            _context.set_forkserver_preload(_PRELOAD)
        else:  # pragma: no cover - Windows
            _context = mp.get_context("spawn")
    return _context


def _child_code() -> str:
    """The child's file: its bytecode as the import above cached it (checked against the
    source then), else the source (compiled afresh in each child, about 7 ms)."""
    cached = getattr(_h5child.__spec__, "cached", None)
    return cached if cached and os.path.isfile(cached) else str(CHILD_FILE)


def _shared_name() -> str:
    """A fresh path for the child's result file (not created here)."""
    folder = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
    return os.path.join(folder or tempfile.gettempdir(), f"frfdecouple-{secrets.token_hex(8)}")


def _map(name: str, size: int) -> Any:
    """The child's result file, mapped privately (copy-on-write): the arrays' memory."""
    import mmap

    if not size:
        return np.empty(0, dtype=np.uint8)
    with open(name, "rb") as fh:
        if os.fstat(fh.fileno()).st_size != size:
            raise ValueError("the parser's result file is incomplete")
        return np.frombuffer(mmap.mmap(fh.fileno(), size, access=mmap.ACCESS_COPY),
                             dtype=np.uint8)


def _start(proc: Any) -> None:
    """``proc.start()`` without re-running the caller's main script in the child.

    multiprocessing's forkserver and spawn children import the parent's
    ``__main__`` (a script without an ``if __name__ == "__main__"`` guard would
    run again); the child here needs nothing of it, so the preparation data
    leaves it out.
    """
    from multiprocessing import spawn

    original = spawn.get_preparation_data

    def without_main(name: str) -> dict[str, Any]:
        data = dict(original(name))
        data.pop("init_main_from_path", None)
        data.pop("init_main_from_name", None)
        return data

    with _start_lock:
        spawn.get_preparation_data = without_main  # type: ignore[assignment]
        try:
            proc.start()
        finally:
            spawn.get_preparation_data = original  # type: ignore[assignment]


def run_isolated(entry: str | Callable[..., Any], args: tuple[Any, ...], p: Path, kind: str,
                 max_bytes: int) -> tuple[Any, np.ndarray]:
    """``entry(*args)`` in a child process: its result and the buffer of its arrays.

    ``entry`` names a function of ``io/_h5child.py`` (called with ``alloc=``,
    which gives the buffer; the result must pickle with the standard library
    and NumPy alone) or is any picklable callable (then the buffer is empty).
    A fault reported by the child, its death or its overrunning the time is
    raised here as a ``ValueError`` naming the file ``p`` (``kind`` says what
    it should have been). The child may use ``3 * max_bytes + 512 MiB`` of
    address space beyond what it starts with and :data:`TIME_LIMIT_S` (plus
    one second per 50 MB of ``p``) of time.
    """
    if mp.current_process().daemon:  # e.g. a multiprocessing.Pool worker: no children allowed
        logger.info("%s: parsed in this process (a daemonic process may not start a child)", p)
        return _in_process(entry, args, p, kind, max_bytes)
    ctx = _ctx()
    receive, send = ctx.Pipe(duplex=False)
    extra = 3 * max_bytes + (512 << 20)
    shared = _shared_name()
    request = (send, entry, args, extra, shared)
    proc = ctx.Process(target=runpy.run_path, args=(_child_code(),),
                       kwargs={"init_globals": {"_REQUEST": request},
                               "run_name": "__frfdecouple_child__"}, daemon=True)
    status = None
    try:
        _start(proc)
        send.close()
        timeout = TIME_LIMIT_S + os.path.getsize(p) / 50e6
        try:
            if not receive.poll(timeout):
                raise ValueError(f"{str(p)!r} is not a readable {kind}: reading it took more "
                                 f"than {timeout:.0f} s (corrupt?)")
            status, payload, size = receive.recv()
        except (EOFError, ConnectionError, OSError):
            proc.join(5)
            code = proc.exitcode
            how = f"signal {-code}" if code is not None and code < 0 else f"exit status {code}"
            raise ValueError(f"{str(p)!r} is not a readable {kind}: its parser crashed ({how}; "
                             "corrupt file?)") from None
        finally:
            receive.close()
            if status is None and proc.is_alive():
                proc.kill()  # overran its time: stopped here
                proc.join()
            # else the child exits by itself once it has sent its result; multiprocessing reaps
        if status == "ok":
            return payload, _map(shared, size)
    finally:
        try:
            os.unlink(shared)  # mapped already, if it was made: the memory stays with the map
        except FileNotFoundError:
            pass
    raise _error(status, payload, p, kind, max_bytes)


def _error(status: Any, payload: Any, p: Path, kind: str, max_bytes: int) -> ValueError:
    """The documented error for a fault the child reported."""
    if status == "refused":
        return ValueError(f"{str(p)!r}: {payload}")
    if status == "over":
        what, n_bytes = payload
        return over_limit(p, str(what), int(n_bytes), max_bytes)
    if status == "unreadable":
        name, detail = payload
        return ValueError(unreadable_text(p, kind, str(name), str(detail)))
    return ValueError(f"{str(p)!r} is not a readable {kind} ({payload})")


def _in_process(entry: str | Callable[..., Any], args: tuple[Any, ...], p: Path, kind: str,
                max_bytes: int) -> tuple[Any, np.ndarray]:
    """:func:`run_isolated` without the child: the same outcomes, in this process."""
    if not isinstance(entry, str):
        return entry(*args), np.empty(0, dtype=np.uint8)
    buffers: list[np.ndarray] = []

    def alloc(n: int) -> np.ndarray:
        buffers.append(np.empty(n, dtype=np.uint8))
        return buffers[-1]

    try:
        result = getattr(_h5child, entry)(*args, alloc=alloc)
    except _h5child.Refused as exc:
        raise _error("refused", str(exc), p, kind, max_bytes) from None
    except _h5child.OverLimit as exc:
        raise _error("over", exc.args, p, kind, max_bytes) from None
    except MemoryError:
        raise _error("plain", "needs more memory than its declared sizes allow (corrupt?)", p,
                     kind, max_bytes) from None
    except Exception as exc:  # h5py / libhdf5 raise OSError, RuntimeError, KeyError, ...
        detail = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
        raise _error("unreadable", (type(exc).__name__, detail), p, kind, max_bytes) from None
    return result, buffers[0] if buffers else np.empty(0, dtype=np.uint8)
