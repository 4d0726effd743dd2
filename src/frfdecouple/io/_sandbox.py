"""Run a file parser in a short-lived child process, so that a crash inside it is an error.

Used for MAT v7.3 (HDF5) files: libhdf5 is C code that trusts the file's
object headers, and no walk of ours can check all of them. The fuzzing
campaign found corrupt v7.3 files that leave libhdf5 in a state that crashes
a *later* load in the same process, so each v7.3 file is parsed in a fresh
child process, with an address-space limit (``RLIMIT_AS``) and a time limit;
a child that dies or overruns its time becomes a ``ValueError`` naming the
file.

The children come from a small server process started on the first v7.3
load: an interpreter that imports NumPy and h5py only (``io/_h5child.py``, run
by path, imports nothing else: no SciPy, no other part of frfdecouple), reads
one small file to initialise libhdf5, then forks one *spare* child at a time,
which waits for the next request. A load therefore neither starts an
interpreter nor waits for a fork: the spare child reads the file, the server
reaps it and forks the next. The server ends when this process closes its
end of the socket (at exit, or when it dies).

The child reads the arrays straight into a file it maps shared (in
``/dev/shm`` where there is one), named here; this process maps the same file
privately: the data is written once, neither pickled nor copied through the
socket.
"""

from __future__ import annotations

import atexit
import logging
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from ._limits import over_limit, unreadable_text

__all__ = ["run_isolated", "TIME_LIMIT_S", "CHILD_FILE"]

logger = logging.getLogger(__name__)

#: Seconds a child may take, plus one per 50 MB of file (a load of a valid
#: file takes a fraction of that; the bound stops a hang).
TIME_LIMIT_S = 20.0
#: The file the server runs; it imports the standard library, NumPy and h5py only.
CHILD_FILE = str(Path(__file__).with_name("_h5child.py"))
#: How the server starts: isolated mode (no current folder or PYTHONPATH on the
#: path), then this process's ``sys.path`` (the arguments after the file), then the file.
_BOOT = ("import sys, runpy; sys.path[:] = sys.argv[2:]; "
         "runpy.run_path(sys.argv[1], run_name='__frfdecouple_server__')")
_lock = threading.Lock()


class _Server:
    """The server process and this process's end of its socket."""

    def __init__(self) -> None:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        fd = theirs.fileno()
        env = dict(os.environ, FRFDECOUPLE_SERVER_FD=str(fd), OPENBLAS_NUM_THREADS="1",
                   OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")  # no threads: safe to fork
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-I", "-c", _BOOT, _child_code(), *sys.path],
                pass_fds=(fd,), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                start_new_session=True)  # its own process group: ^C in a terminal is ours
        finally:
            theirs.close()
        self.conn = Connection(ours.detach())
        self.owner = os.getpid()
        self.exit_due = False  # the last child's exit report is still to be read

    def alive(self) -> bool:
        return self.owner == os.getpid() and self.proc.poll() is None and not self.conn.closed

    def close(self) -> None:
        """Stop the server and any child of it (they share its process group)."""
        if self.owner != os.getpid():
            return  # inherited by a fork: the server is the parent's
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except OSError:
            pass
        self.conn.close()
        self.proc.wait()


_server: _Server | None = None


def _shutdown() -> None:
    """At exit: close the socket, so that the server and its spare child end."""
    if _server is not None and _server.owner == os.getpid():
        _server.conn.close()
        try:
            _server.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            _server.close()


atexit.register(_shutdown)


def _child_code() -> str:
    """The server's file: its bytecode as importing it here cached it (checked against the
    source then), else the source."""
    from . import _h5child  # imported here (h5py with it), not when the package is imported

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


def _ready_server() -> _Server:
    """The server, started if need be, with the previous child's exit report read."""
    global _server
    if _server is not None and _server.alive() and _server.exit_due:
        try:  # the previous child sent its result and exits: the server reports it
            if _server.conn.poll(5.0) and _server.conn.recv()[0] == "exit":
                _server.exit_due = False
        except (EOFError, OSError, ValueError, TypeError, IndexError):
            pass
    if _server is None or not _server.alive() or _server.exit_due:
        if _server is not None:
            _server.close()
        _server = _Server()
    return _server


def run_isolated(entry: str | Callable[..., Any], args: tuple[Any, ...], p: Path, kind: str,
                 max_bytes: int) -> tuple[Any, np.ndarray]:
    """``entry(*args)`` in a child process: its result and the buffer of its arrays.

    ``entry`` names a function of ``io/_h5child.py`` (called with ``alloc=``,
    which gives the buffer; the result must pickle with the standard library
    and NumPy alone) or is any picklable callable of the standard library,
    NumPy or h5py (then the buffer is empty). A fault reported by the child,
    its death or its overrunning the time is raised here as a ``ValueError``
    naming the file ``p`` (``kind`` says what it should have been). The child
    may use ``3 * max_bytes + 512 MiB`` of address space beyond what it
    starts with and :data:`TIME_LIMIT_S` (plus one second per 50 MB of ``p``)
    of time. Where there is no ``os.fork`` (Windows) the file is parsed in
    this process.
    """
    if not hasattr(os, "fork"):  # pragma: no cover - Windows
        logger.info("%s: parsed in this process (no fork on this platform)", p)
        return _in_process(entry, args, p, kind, max_bytes)
    extra = 3 * max_bytes + (512 << 20)
    shared = _shared_name()
    timeout = TIME_LIMIT_S + os.path.getsize(p) / 50e6
    try:
        with _lock:
            status, payload, size = _ask(entry, args, extra, shared, timeout)
            if status == "ok":
                return payload, _map(shared, size)
    finally:
        try:
            os.unlink(shared)  # mapped already, if it was made: the memory stays with the map
        except FileNotFoundError:
            pass
    raise _error(status, payload, p, kind, max_bytes)


def _ask(entry: Any, args: tuple[Any, ...], extra: int, shared: str,
         timeout: float) -> tuple[str, Any, int]:
    """Send one request to the spare child: its answer, ``crashed`` or a ``fault`` (hang)."""
    global _server
    server = _ready_server()
    deadline = time.monotonic() + timeout
    pid = None
    fault = None
    try:
        server.conn.send((entry, args, extra, shared, int(timeout) + 5))
        while fault is None:
            if not server.conn.poll(max(deadline - time.monotonic(), 0.0)):
                fault = f"reading it took more than {timeout:.0f} s (corrupt?)"
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                break
            message = server.conn.recv()
            if message[0] == "pid":
                pid = int(message[1])
            elif message[0] == "exit":  # the child died before it answered
                code = int(message[1])
                how = f"signal {-code}" if code < 0 else f"exit status {code}"
                return "crashed", how, 0
            else:
                status, payload, size = message
                server.exit_due = True
                return str(status), payload, int(size)
    except Exception:  # the socket closed or held garbage: the server or the child died
        fault = "its parser crashed (corrupt file?)"
    server.close()  # the stream may hold half a message: a fresh server next time
    _server = None
    return "fault", fault, 0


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
    if status == "crashed":
        return ValueError(f"{str(p)!r} is not a readable {kind}: its parser crashed ({payload}; "
                          "corrupt file?)")
    if status == "fault":
        return ValueError(f"{str(p)!r} is not a readable {kind}: {payload}")
    return ValueError(f"{str(p)!r} is not a readable {kind} ({payload})")


def _in_process(entry: str | Callable[..., Any], args: tuple[Any, ...], p: Path, kind: str,
                max_bytes: int) -> tuple[Any, np.ndarray]:
    """:func:`run_isolated` without the child: the same outcomes, in this process."""
    from . import _h5child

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
