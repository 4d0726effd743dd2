"""MAT v7.3 (HDF5) parsing, as run in the sandbox's server and its children (``_sandbox.py``).

This module imports the standard library, NumPy and h5py, nothing else (no
SciPy, no other part of frfdecouple): the sandbox runs this file by path
(``python -I -c ... _h5child.py``) as a small server that forks one spare
child at a time, so neither the server nor a child imports the rest of the
package, and the first v7.3 load of a process waits only for NumPy and h5py
to import. The server is single-threaded (BLAS thread pools are kept to one
thread by its environment), so forking it is safe.

:func:`read_v73` walks the file with bounds (objects visited, nesting depth,
declared bytes against ``max_bytes``, attribute sizes), refuses external
links, external storage and virtual datasets, and reads every numeric dataset
straight into one buffer given by ``alloc`` (in the child: a shared file
mapping the parent maps in turn, so the arrays are written once and never
copied or pickled). It returns plain data the parent turns into variables:

- ``("array", shape, dtype, offset)``: the HDF5 dataset's array at ``offset``
  of the buffer, in HDF5 (C, reversed MATLAB) order; complex numbers stored as
  a ``real``/``imag`` compound arrive as a complex ``dtype``;
- ``("empty", cls)``: an empty MATLAB variable of class ``cls``;
- ``("unsupported", kind)``: a variable of a kind the reader does not convert;
- a list of str: a char array or a cell array of char.

Faults are raised as :class:`Refused` (the file reaches outside itself or is
over a bound; the message follows the file's name), :class:`OverLimit` (declared
bytes over ``max_bytes``) or whatever h5py / libhdf5 raise; :func:`_serve`
reports them to the parent as data, which words the documented errors.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import h5py
import numpy as np

__all__ = ["read_v73", "Refused", "OverLimit", "MAX_OBJECTS", "MAX_DEPTH", "MAX_ATTR"]

#: Objects visited at most in one v7.3 file (variables, struct fields, cells): each
#: visit costs libhdf5 lookups (0.1-0.5 ms), so the count bounds the time a file takes.
MAX_OBJECTS = 10_000
#: Nesting levels visited at most (structs in structs, cells in cells).
MAX_DEPTH = 32
#: Attributes longer than this are ignored (MATLAB's are a few bytes).
MAX_ATTR = 1 << 16
#: Offsets of arrays in the result buffer are multiples of this.
_ALIGN = 64
_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                    "int64", "uint64", "logical"}
_SKIP = ("#refs#", "#subsystem#")


class Refused(Exception):
    """The file reaches outside itself or exceeds a bound; the text follows the file name."""


class OverLimit(Exception):
    """A dataset declares more bytes than allowed: ``args = (what, n_bytes)``."""


class _Walk:
    """Bounds of one read: bytes declared, objects visited; the datasets still to be read."""

    def __init__(self, f: Any, max_bytes: int) -> None:
        self.f = f
        self.max_bytes = max_bytes
        self.used = 0
        self.visits = 0
        self.pending: list[tuple[Any, np.dtype[Any], int]] = []
        self.size = 0

    def visit(self, depth: int) -> None:
        self.visits += 1
        if self.visits > MAX_OBJECTS or depth > MAX_DEPTH:
            raise Refused(f"is not a readable MAT-file v7.3 / HDF5 file: more than "
                          f"{MAX_OBJECTS:,} objects or nesting deeper than {MAX_DEPTH} (cyclic "
                          "references?)")

    def member(self, group: Any, key: str) -> Any:
        """``group[key]``, refusing links to other files."""
        link = group.get(key, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            raise Refused(f"{key!r} is an external link to {link.filename!r}; frfdecouple reads "
                          "no file but the one given")
        return group[key]

    def _count(self, ds: Any, itemsize: int) -> None:
        """Check where ``ds`` keeps its data and count its declared bytes against the bound."""
        if ds.is_virtual:
            raise Refused(f"dataset {ds.name!r} is a virtual dataset (it maps other files); "
                          "frfdecouple reads no file but the one given")
        if ds.external:
            raise Refused(f"dataset {ds.name!r} keeps its data in external file(s) "
                          f"{[e[0] for e in ds.external][:3]}; frfdecouple reads no file but the "
                          "one given")
        n = int(np.prod(ds.shape, dtype=object)) if ds.shape else 1
        self.used += n * max(itemsize, 1)
        if self.used > self.max_bytes:
            raise OverLimit(f"dataset {ds.name!r} (shape {ds.shape})", self.used)

    def small(self, ds: Any) -> Any:
        """``ds[()]`` now (char and cell data), after the checks."""
        self._count(ds, ds.dtype.itemsize)
        return ds[()]

    def later(self, ds: Any, dtype: np.dtype[Any], target: np.dtype[Any]) -> tuple[Any, ...]:
        """Book ``ds`` to be read into the buffer as ``dtype`` (for the parent: ``target``)."""
        self._count(ds, target.itemsize)
        offset = self.size
        n = (int(np.prod(ds.shape, dtype=object)) if ds.shape else 1) * target.itemsize
        self.size += -(-n // _ALIGN) * _ALIGN
        self.pending.append((ds, dtype, offset))
        return ("array", tuple(int(s) for s in ds.shape), target, offset)

    def read_all(self, alloc: Callable[[int], np.ndarray]) -> None:
        """Read every booked dataset into its place in one buffer from ``alloc``."""
        if not self.size:
            return
        buffer = alloc(self.size)
        for ds, dtype, offset in self.pending:
            dest = np.ndarray(ds.shape, dtype=dtype, buffer=buffer, offset=offset)
            if dest.size == 0:
                continue
            if ds.shape:
                ds.read_direct(dest)  # libhdf5 reads (and converts) straight into the buffer
            else:  # a scalar dataspace
                value = np.asarray(ds[()])
                if dtype.names is not None:
                    dest["real"], dest["imag"] = value["real"], value["imag"]
                else:
                    dest[...] = value


def _attr(obj: Any, name: str, default: Any) -> Any:
    """Attribute ``name`` of ``obj`` when it is small (its size is checked before reading)."""
    if name not in obj.attrs:
        return default
    aid = obj.attrs.get_id(name)
    n = int(np.prod(aid.shape, dtype=object)) if aid.shape else 1
    if n * aid.dtype.itemsize > MAX_ATTR:
        return default
    return obj.attrs[name]


def _decode_class(obj: Any) -> str:
    cls = _attr(obj, "MATLAB_class", b"")
    if isinstance(cls, np.ndarray):
        cls = cls.tobytes()
    return cls.decode("ascii", "replace") if isinstance(cls, bytes) else str(cls)


def _numeric(w: _Walk, ds: Any) -> Any:
    """Book a numeric dataset (complex as a ``real``/``imag`` compound) or name what it is."""
    dt = ds.dtype
    if dt.names is None:
        return w.later(ds, dt.newbyteorder("="), dt.newbyteorder("="))
    if set(dt.names) != {"real", "imag"}:
        return ("unsupported", "compound")
    real, imag = dt.fields["real"][0], dt.fields["imag"][0]
    if real.kind not in "biuf" or imag.kind not in "biuf":
        return ("unsupported", "compound")
    target = np.result_type(real, np.complex64)  # as NumPy combines the real part with complex64
    part = np.dtype(f"f{target.itemsize // 2}")
    pair = np.dtype([("real", part), ("imag", part)])  # the memory layout of ``target``
    return w.later(ds, pair, target)


def _value(w: _Walk, ds: Any, depth: int, in_cell: bool = False) -> Any:
    w.visit(depth)
    if isinstance(ds, h5py.Group):
        return ("unsupported", _decode_class(ds) or "struct")
    if ds.shape is None:  # a null dataspace (h5py.Empty): MATLAB writes none
        return ("unsupported", "null dataspace")
    cls = _decode_class(ds)
    if _attr(ds, "MATLAB_empty", 0):
        return [] if cls in ("char", "cell") else ("empty", cls)
    if _attr(ds, "MATLAB_sparse", None) is not None:
        return ("unsupported", "sparse")
    if ds.dtype.kind not in "biufc" and ds.dtype.names is None and ds.dtype != h5py.ref_dtype:
        return ("unsupported", str(ds.dtype))
    if cls == "char":
        codes = np.atleast_2d(np.asarray(w.small(ds)).T)  # MATLAB (rows, length)
        if codes.dtype.kind not in "iu":
            return ("unsupported", f"char of {codes.dtype}")
        if codes.size and (codes.min() < 0 or codes.max() > 0x10FFFF):
            raise ValueError(f"character codes out of range in {ds.name!r}")
        return ["".join(chr(int(c)) for c in row).rstrip() for row in codes]
    if cls == "cell":
        out = []
        for ref in np.asarray(w.small(ds)).ravel(order="C"):  # C order of the transpose
            if not isinstance(ref, h5py.Reference) or not ref:
                return ("unsupported", "cell")
            item = _value(w, w.f[ref], depth + 1, in_cell=True)
            if not (isinstance(item, list) and len(item) <= 1):
                return ("unsupported", "cell")
            out.append(item[0] if item else "")
        return out
    if in_cell:  # a cell of numbers: not converted, so not read
        return ("unsupported", "cell")
    if cls and cls not in _NUMERIC_CLASSES:
        return ("unsupported", cls)
    if ds.dtype == h5py.ref_dtype:
        return ("unsupported", "reference")
    return _numeric(w, ds)


def _flatten(w: _Walk, name: str, obj: Any, out: dict[str, Any], depth: int = 0) -> None:
    """Store ``obj`` under ``name``; the fields of a scalar struct (a group) as ``name.field``."""
    w.visit(depth)
    if isinstance(obj, h5py.Group):
        cls = _decode_class(obj)
        if cls not in ("", "struct"):
            out[name] = ("unsupported", cls)
            return
        for key in obj:
            _flatten(w, f"{name}.{key}", w.member(obj, key), out, depth + 1)
        return
    if not isinstance(obj, h5py.Dataset):
        out[name] = ("unsupported", type(obj).__name__)
        return
    if obj.dtype == h5py.ref_dtype and _decode_class(obj) != "cell":
        out[name] = ("unsupported", "struct array")  # fields of a struct array are references
        return
    out[name] = _value(w, obj, depth)


def read_v73(path: str, max_bytes: int, alloc: Callable[[int], np.ndarray]) -> dict[str, Any]:
    """The variables of the v7.3 MAT-file ``path`` (see the module docstring for their form).

    ``alloc(n)`` gives the writable ``n``-byte buffer the arrays are read into
    (called at most once, after every declared size was checked).
    """
    with h5py.File(path, "r") as f:
        w = _Walk(f, max_bytes)
        out: dict[str, Any] = {}
        for name in f:
            if name not in _SKIP:
                _flatten(w, name, w.member(f, name), out)
        w.read_all(alloc)
        return out


class _SharedFile:
    """``alloc`` for the child: a new file ``name`` of ``n`` bytes, mapped shared."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.size = 0

    def __call__(self, n: int) -> np.ndarray:
        import mmap

        fd = os.open(self.name, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.ftruncate(fd, n)
            view = mmap.mmap(fd, n, access=mmap.ACCESS_WRITE)
        finally:
            os.close(fd)
        self.size = n
        return np.frombuffer(view, dtype=np.uint8)


def _vm_bytes() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - not Linux
        pass
    return 0


def _serve(conn: Any, entry: Any, args: tuple[Any, ...], extra: int, shared: str,
           seconds: int) -> None:
    """The child's work: limits, then ``entry(*args)``; the outcome sent to the parent as data.

    The limits: ``extra`` bytes of address space beyond the child's own, and an
    alarm after ``seconds`` (the parent stops the child at its own time limit,
    which comes first; the alarm ends a child whose parent is gone).

    ``entry`` is the name of a function of this module (called with ``alloc=``,
    a shared file named ``shared`` the parent maps) or any picklable callable
    (its result sent as it is).
    """
    try:
        import resource

        limit = _vm_bytes() + extra
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ImportError, ValueError, OSError):  # pragma: no cover - no rlimits here
        pass
    import signal

    signal.alarm(max(int(seconds), 1))
    try:
        if isinstance(entry, str):
            alloc = _SharedFile(shared)
            result = globals()[entry](*args, alloc=alloc)
            conn.send(("ok", result, alloc.size))
        else:
            conn.send(("ok", entry(*args), 0))
    except Refused as exc:
        conn.send(("refused", str(exc), 0))
    except OverLimit as exc:
        conn.send(("over", exc.args, 0))
    except MemoryError:
        conn.send(("plain", "needs more memory than its declared sizes allow (corrupt?)", 0))
    except BaseException as exc:  # anything else a parser raises: reported, never a crash
        detail = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
        conn.send(("unreadable", (type(exc).__name__, detail), 0))
    finally:
        conn.close()


def _warm_up() -> None:
    """Read a small v7.3-like file once, so that children start with libhdf5 initialised."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="frfdecouple-") as folder:
        path = os.path.join(folder, "warm.mat")
        with h5py.File(path, "w") as f:
            z = np.zeros((3, 2), dtype=[("real", "<f8"), ("imag", "<f8")])
            f.create_dataset("H", data=z).attrs["MATLAB_class"] = np.bytes_("double")
            f.create_dataset("f", data=np.ones((3, 1))).attrs["MATLAB_class"] = np.bytes_("double")
            text = f.create_group("#refs#").create_dataset("a", data=np.array([[97]], "<u2"))
            text.attrs["MATLAB_class"] = np.bytes_("char")
            cell = f.create_dataset("names", data=np.array([[text.ref]], dtype=h5py.ref_dtype))
            cell.attrs["MATLAB_class"] = np.bytes_("cell")
        read_v73(path, 1 << 20, alloc=lambda n: np.empty(n, dtype=np.uint8))


def _spare(conn: Any) -> int:
    """A spare child: wait for one request, answer it; 3 when the parent has gone."""
    try:
        entry, args, extra, shared, seconds = conn.recv()
    except (EOFError, OSError):
        return 3
    conn.send(("pid", os.getpid()))
    _serve(conn, entry, args, extra, shared, seconds)
    return 0


def _server(fd: int) -> None:
    """Fork a spare child, reap it, report its exit status; until the parent goes."""
    import signal
    from multiprocessing.connection import Connection

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - a failed warm-up only costs the children time
        pass
    while True:
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                code = _spare(conn)
            finally:
                os._exit(code)
        _pid, status = os.waitpid(pid, 0)
        code = os.waitstatus_to_exitcode(status)
        if code == 3:
            return
        try:
            conn.send(("exit", code))
        except OSError:
            return


if __name__ == "__frfdecouple_server__":  # run by the sandbox: python -I -c ... this file
    _server(int(os.environ["FRFDECOUPLE_SERVER_FD"]))
