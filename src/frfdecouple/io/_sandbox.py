"""Run a file parser in a short-lived child process, so that a crash inside it is an error.

Used for MAT v7.3 (HDF5) files: libhdf5 is C code that trusts the file's
object headers, and no walk of ours can check all of them. The fuzzing
campaign found corrupt v7.3 files that leave libhdf5 in a state that crashes
a *later* load in the same process, so each v7.3 file is parsed in a child
forked from a forkserver that has NumPy and h5py preloaded (no interpreter
start per load), with an address-space limit (``RLIMIT_AS``) and a time
limit. The child sends the variables back through a pipe; a child that dies
or overruns its time becomes a ``ValueError`` naming the file.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["run_isolated", "TIME_LIMIT_S"]

logger = logging.getLogger(__name__)

#: Seconds a child may take, plus one per 50 MB of file (a load of a valid
#: file takes a fraction of that; the bound stops a hang).
TIME_LIMIT_S = 20.0
#: Modules the forkserver imports once, so that a child starts in milliseconds.
_PRELOAD = ["numpy", "h5py", "frfdecouple.io._mat"]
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


def _vm_bytes() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - not Linux
        pass
    return 0


def _pack(result: Any) -> tuple[bytes, str, list[int]]:
    """Pickle ``result`` with its array buffers written to a temporary file, not the pipe.

    A pipe moves large arrays in 64 KiB turns between two processes; a file in
    ``/dev/shm`` (memory) or the temporary folder is one copy each way.
    """
    import pickle
    import tempfile

    buffers: list[Any] = []
    head = pickle.dumps(result, protocol=5, buffer_callback=buffers.append)
    folder = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
    fd, name = tempfile.mkstemp(prefix="frfdecouple-", dir=folder)
    sizes = []
    with os.fdopen(fd, "wb") as fh:
        for b in buffers:
            raw = b.raw()
            fh.write(raw)
            sizes.append(raw.nbytes)
    return head, name, sizes


def _unpack(packed: tuple[bytes, str, list[int]]) -> Any:
    """The result of :func:`_pack`: its arrays map the file privately (copy-on-write), no copy."""
    import mmap
    import pickle

    head, name, sizes = packed
    try:
        total = sum(sizes)
        buffers: list[Any] = []
        if total:
            with open(name, "rb") as fh:
                if os.fstat(fh.fileno()).st_size != total:
                    raise ValueError("the parser's result file is incomplete")
                view = memoryview(mmap.mmap(fh.fileno(), total, access=mmap.ACCESS_COPY))
            start = 0
            for n in sizes:
                buffers.append(view[start:start + n])
                start += n
    finally:
        os.unlink(name)
    return pickle.loads(head, buffers=buffers)


def _child(conn: Any, func: Callable[..., Any], args: tuple[Any, ...], extra: int) -> None:
    try:
        import resource

        limit = _vm_bytes() + extra
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ImportError, ValueError, OSError):  # pragma: no cover - no rlimits here
        pass
    try:
        conn.send(("ok", _pack(func(*args))))
    except (ValueError, TypeError) as exc:
        conn.send((type(exc).__name__, str(exc)))
    except MemoryError:
        conn.send(("ValueError", "needs more memory than its declared sizes allow (corrupt?)"))
    except BaseException as exc:  # anything else a parser raises: reported, never a crash
        conn.send(("ValueError", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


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


def run_isolated(func: Callable[..., Any], args: tuple[Any, ...], p: Path, kind: str,
                 max_bytes: int) -> Any:
    """``func(*args)`` in a child process; its result, or its error raised here.

    ``func`` must be a module-level function whose result pickles. The child
    may use ``3 * max_bytes + 512 MiB`` of address space beyond what it
    starts with and :data:`TIME_LIMIT_S` (plus one second per 50 MB of the
    file ``p``) of time.
    """
    if mp.current_process().daemon:  # e.g. a multiprocessing.Pool worker: no children allowed
        logger.info("%s: parsed in this process (a daemonic process may not start a child)", p)
        return func(*args)
    ctx = _ctx()
    receive, send = ctx.Pipe(duplex=False)
    extra = 3 * max_bytes + (512 << 20)
    proc = ctx.Process(target=_child, args=(send, func, args, extra), daemon=True)
    _start(proc)
    send.close()
    timeout = TIME_LIMIT_S + os.path.getsize(p) / 50e6
    status = None
    try:
        if not receive.poll(timeout):
            raise ValueError(f"{str(p)!r} is not a readable {kind}: reading it took more than "
                             f"{timeout:.0f} s (corrupt?)")
        status, payload = receive.recv()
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
        # else the child exits by itself once it has sent its result; multiprocessing reaps it
    if status == "ok":
        return _unpack(payload)
    error = TypeError if status == "TypeError" else ValueError
    text = str(payload)
    if not text.startswith(repr(str(p))):
        text = f"{str(p)!r} is not a readable {kind} ({text})"
    raise error(text)
