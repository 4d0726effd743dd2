"""A bounded walk over the data elements of a MAT-file (v4 and v5/v7) before SciPy parses it.

SciPy's compiled MAT v5 reader trusts the data type of each element tag: a
numeric array whose real-part tag holds a data type that is not numeric (0,
14, 255, ... any value that is not a MAT numeric type) makes
``scipy.io.loadmat`` read through an unset table entry and the process dies
with a segmentation fault (``docs/scipy-loadmat-segfault.md`` has a
reproducer). A fuzzing campaign found no other crash, but every element is
checked here anyway, so that SciPy only sees what MATLAB itself would write:

* every tag lies inside the file (or the decompressed variable) and every
  sub-element ends where its matrix ends;
* array flags, dimensions and names have their prescribed types and sizes;
  numeric data has a numeric type and exactly ``prod(dims)`` items;
* cells and structs hold as many matrices as their dimensions say, nested at
  most :data:`MAX_DEPTH` deep; struct field-name lengths are 1..64;
* an array has at most :data:`MAX_DIMS` dimensions, a file at most
  :data:`MAX_OBJECTS` matrices (each is a Python object in SciPy's reader);
* the decoded arrays and the decompressed bytes stay within ``max_bytes``;
  compressed variables are inflated here, in bounded steps, so a
  decompression bomb is refused after ``max_bytes`` of output, never more.

Variables of a class the FRF readers never use (sparse, objects, function
handles, opaque classes) are not handed to SciPy at all: they become
placeholders. The walk returns an uncompressed MAT v5 image holding the
checked variables (the file's own bytes when nothing was compressed or left
out, so a valid uncompressed file is not copied).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from ._limits import over_limit

__all__ = ["MatImage", "walk_v5", "walk_v4", "MAX_DEPTH", "MAX_DIMS", "MAX_OBJECTS"]

#: Deepest nesting of cells and structs accepted (MATLAB files holding FRFs
#: nest two or three levels; the bound keeps the walk and SciPy's recursion short).
MAX_DEPTH = 32
#: Most dimensions of one array (NumPy's own limit is 64; a longer dimensions
#: element would only make the walk multiply huge integers).
MAX_DIMS = 64
#: Most matrices (variables, cells, struct fields) in one file: each becomes a
#: Python object in SciPy's reader, so the count bounds its time and memory.
MAX_OBJECTS = 100_000

_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED = 1, 5, 6, 14, 15
#: bytes per item of the MAT v5 numeric data types (miINT8 .. miUINT64)
_NUMERIC = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8}
#: data types allowed for character data (numeric codes or UTF-8/16/32 text)
_CHAR = {**{k: v for k, v in _NUMERIC.items() if k in (1, 2, 3, 4, 5, 6)}, 16: 1, 17: 2, 18: 4}
_CELL, _STRUCT, _OBJECT, _CHAR_CLASS, _SPARSE = 1, 2, 3, 4, 5
#: bytes per item of the numeric classes (mxDOUBLE_CLASS .. mxUINT64_CLASS)
_CLASS_ITEM = {6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}
_DROPPED = {_OBJECT: "object", _SPARSE: "sparse", 16: "function handle", 17: "opaque object"}
_COMPLEX_FLAG = 0x800
#: inflate compressed variables this many bytes at a time (bounds a bomb's overshoot)
_INFLATE_STEP = 4 << 20
_FEED = 1 << 16


class _Bad(Exception):
    """A structural fault; turned into a ValueError naming the file and the variable."""


@dataclass
class MatImage:
    """An uncompressed MAT v5 image of the checked variables, and the left-out ones."""

    data: bytes
    placeholders: dict[str, str] = field(default_factory=dict)


@dataclass
class _Walker:
    buf: bytes | bytearray
    endian: str
    max_bytes: int
    p: Path
    declared: int = 0
    dropped: str | None = None
    objects: int = 0

    def u32(self, pos: int) -> int:
        return int(struct.unpack_from(self.endian + "I", self.buf, pos)[0])

    def tag(self, pos: int, end: int) -> tuple[int, int, int, int]:
        """``(mdtype, n_bytes, data_start, next_pos)`` of the sub-element at ``pos``."""
        if pos + 8 > end:
            raise _Bad(f"a data element tag at byte {pos} runs past the end of its matrix")
        first = self.u32(pos)
        if first >> 16:  # small data element: type and size in 4 bytes, data in the next 4
            mdtype, n = first & 0xFFFF, first >> 16
            if n > 4:
                raise _Bad(f"a small data element at byte {pos} declares {n} bytes (at most 4)")
            return mdtype, n, pos + 4, pos + 8
        n = self.u32(pos + 4)
        start = pos + 8
        nxt = start + n + (-n % 8)
        if nxt > end:
            raise _Bad(f"a data element at byte {pos} declares {n:,} bytes, past the end of its "
                       "matrix")
        return first, n, start, nxt

    def count(self, n_items: int, itemsize: int, what: str) -> None:
        self.declared += n_items * itemsize
        if self.declared > self.max_bytes:
            raise over_limit(self.p, what, self.declared, self.max_bytes)

    def matrix(self, pos: int, end: int, depth: int) -> None:
        """Check the miMATRIX element whose data runs from ``pos`` to ``end``."""
        self.objects += 1
        if self.objects > MAX_OBJECTS:
            raise _Bad(f"more than {MAX_OBJECTS:,} matrices (variables, cells and struct fields)")
        if pos == end:
            return  # an empty matrix: SciPy reads a 0x0 double
        if depth > MAX_DEPTH:
            raise _Bad(f"cells or structs nested more than {MAX_DEPTH} deep")
        mdtype, n, start, pos = self.tag(pos, end)
        if mdtype != _MI_UINT32 or n != 8:
            raise _Bad(f"array flags must be 8 bytes of type miUINT32, got {n} of type {mdtype}")
        flags = self.u32(start)
        cls = flags & 0xFF
        mdtype, n, start, pos = self.tag(pos, end)
        if mdtype != _MI_INT32 or n % 4 or n < 8:
            raise _Bad(f"dimensions must be >= 2 values of type miINT32, got {n} bytes of type "
                       f"{mdtype}")
        if n // 4 > MAX_DIMS:
            raise _Bad(f"{n // 4:,} dimensions (at most {MAX_DIMS})")
        dims = struct.unpack_from(f"{self.endian}{n // 4}i", self.buf, start)
        if min(dims) < 0:
            raise _Bad(f"negative dimension in {list(dims)}")
        size = 1
        for d in dims:
            size *= d
        mdtype, n, start, pos = self.tag(pos, end)
        if mdtype != _MI_INT8 or n > 4096:
            raise _Bad(f"the array name must be miINT8 text, got {n} bytes of type {mdtype}")
        if cls in _CLASS_ITEM:
            item = _CLASS_ITEM[cls] * (2 if flags & _COMPLEX_FLAG else 1)
            self.count(size, item, f"a {'x'.join(map(str, dims))} array")
            for _part in range(2 if flags & _COMPLEX_FLAG else 1):
                mdtype, n, start, pos = self.tag(pos, end)
                if mdtype not in _NUMERIC:
                    raise _Bad(f"numeric data of type {mdtype}, which is not a numeric type")
                if n != size * _NUMERIC[mdtype]:
                    raise _Bad(f"a {'x'.join(map(str, dims))} array holds {n:,} bytes of data "
                               f"type {mdtype}, not {size * _NUMERIC[mdtype]:,}")
        elif cls == _CHAR_CLASS:
            self.count(size, 4, "a character array")
            mdtype, n, start, pos = self.tag(pos, end)
            if mdtype not in _CHAR:
                raise _Bad(f"character data of type {mdtype}, which is not a character type")
            if mdtype in (16, 17):  # UTF-8 / UTF-16: variable width, at most 4 bytes a character
                if n > 4 * size:
                    raise _Bad(f"{n:,} bytes of text for {size:,} characters")
            elif n != size * _CHAR[mdtype]:
                raise _Bad(f"{n:,} bytes of character data for {size:,} characters")
        elif cls == _CELL:
            if size * 8 > end - pos:
                raise _Bad(f"a cell array declares {size:,} cells, more than its bytes can hold")
            self.count(size, 8, "a cell array")
            for _k in range(size):
                pos = self.child(pos, end, depth)
        elif cls == _STRUCT:
            mdtype, n, start, pos = self.tag(pos, end)
            if mdtype != _MI_INT32 or n != 4:
                raise _Bad("a struct's field-name length must be one miINT32")
            length = struct.unpack_from(self.endian + "i", self.buf, start)[0]
            if not 1 <= length <= 64:
                raise _Bad(f"a struct's field-name length is {length} (MATLAB: 1..64)")
            mdtype, n, start, pos = self.tag(pos, end)
            if mdtype != _MI_INT8 or n % length:
                raise _Bad(f"a struct's field names are {n} bytes of type {mdtype}, not miINT8 "
                           f"in blocks of {length}")
            n_fields = n // length
            if size * n_fields * 8 > end - pos:
                raise _Bad(f"a struct array declares {size:,} x {n_fields} fields, more than "
                           "its bytes can hold")
            # SciPy makes an array of size elements even when there are no fields
            self.count(size * max(n_fields, 1), 8, "a struct array")
            for _k in range(size * n_fields):
                pos = self.child(pos, end, depth)
        elif cls in _DROPPED:
            if self.dropped is None:
                self.dropped = _DROPPED[cls]
            return  # not handed to SciPy: its content is not checked
        else:
            raise _Bad(f"unknown MATLAB array class {cls}")
        if self.dropped is None and pos < end:
            raise _Bad(f"{end - pos} unexplained bytes at the end of a matrix")

    def child(self, pos: int, end: int, depth: int) -> int:
        """Check the nested miMATRIX at ``pos``; return the position after it."""
        mdtype, n, start, nxt = self.tag(pos, end)
        if mdtype != _MI_MATRIX or start == pos + 4:
            raise _Bad(f"a cell or struct field of data type {mdtype}, not a matrix")
        if n % 8:
            raise _Bad(f"a nested matrix of {n} bytes, not a multiple of 8")
        self.matrix(start, start + n, depth + 1)
        return nxt

    def name(self, pos: int, end: int) -> str:
        """The name of the top-level matrix whose data starts at ``pos`` (best effort)."""
        try:
            for _ in range(2):
                _m, _n, _s, pos = self.tag(pos, end)
            _m, n, s, _p = self.tag(pos, end)
            return self.buf[s:s + n].decode("ascii", "replace")
        except (_Bad, struct.error):
            return ""


def _inflate(payload: memoryview, already: int, p: Path, max_bytes: int) -> bytearray:
    """Inflate ``payload`` while ``already`` + its output stays within ``max_bytes``.

    In steps of :data:`_INFLATE_STEP` bytes, so a decompression bomb stops
    after ``max_bytes - already`` bytes of output plus one step.
    """
    d = zlib.decompressobj()
    out = bytearray()
    for i in range(0, len(payload), _FEED):  # small input pieces: no large tail copies
        data: bytes | memoryview = payload[i:i + _FEED]
        while data and not d.eof:
            try:
                chunk = d.decompress(data, _INFLATE_STEP)
            except zlib.error as exc:
                raise _Bad(f"a compressed variable does not inflate ({exc})") from None
            if already + len(out) + len(chunk) > max_bytes:
                raise over_limit(p, "a compressed variable", already + len(out) + len(chunk),
                                 max_bytes)
            out += chunk
            data = d.unconsumed_tail
        if d.eof:
            break
    return out


def walk_v5(raw: bytes, p: Path, max_bytes: int) -> MatImage:
    """Check a MAT v5/v7 file's elements (see the module notes); return what SciPy may read.

    Raises ``ValueError`` naming the file, the variable and the fault.
    """
    if len(raw) < 128:
        raise ValueError(f"{str(p)!r} is not a readable MAT-file (only {len(raw)} bytes, shorter "
                         "than the 128-byte header)")
    mark = raw[126:128]
    if mark not in (b"IM", b"MI"):
        raise ValueError(f"{str(p)!r} is not a readable MAT-file (endian mark {mark!r}, expected "
                         "b'IM' or b'MI')")
    endian = "<" if mark == b"IM" else ">"
    view = memoryview(raw)
    pieces: list[bytes | bytearray | memoryview] = [view[:128]]
    placeholders: dict[str, str] = {}
    rebuilt = False
    inflated = 0  # bytes inflated so far
    declared = 0
    objects = 0  # matrices walked so far
    pos, index = 128, 0
    while pos < len(raw):
        index += 1
        where = f"variable {index} (byte {pos})"
        try:
            if pos + 8 > len(raw):
                raise _Bad(f"{len(raw) - pos} stray bytes at the end of the file")
            mdtype, n = struct.unpack_from(endian + "II", raw, pos)
            start, nxt = pos + 8, pos + 8 + n
            if nxt > len(raw):
                raise _Bad(f"declares {n:,} bytes but the file ends {len(raw) - start:,} "
                           "bytes later (truncated?)")
            if mdtype == _MI_COMPRESSED:
                inner = _inflate(view[start:nxt], inflated, p, max_bytes)
                inflated += len(inner)
                if len(inner) < 8:
                    raise _Bad("a compressed variable inflates to less than one tag")
                imd, inn = struct.unpack_from(endian + "II", inner, 0)
                if imd != _MI_MATRIX or 8 + inn > len(inner):
                    raise _Bad(f"a compressed variable holds data type {imd} of {inn:,} bytes "
                               f"in {len(inner) - 8:,}, not a whole matrix")
                element: bytes | memoryview = memoryview(inner)[:8 + inn]
                src: bytes | bytearray = inner
                m_start, m_end = 8, 8 + inn
                rebuilt = True
            elif mdtype == _MI_MATRIX:
                element, src, m_start, m_end = view[pos:nxt], raw, start, nxt
            else:
                raise _Bad(f"data type {mdtype} at the top level, not a (compressed) matrix")
            w = _Walker(src, endian, max_bytes, p, declared=declared, objects=objects)
            name = w.name(m_start, m_end)
            where = f"variable {name!r}" if name else where
            w.matrix(m_start, m_end, 0)
            declared, objects = w.declared, w.objects
        except _Bad as exc:
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: {where}: {exc}") from None
        except struct.error as exc:
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: {where}: {exc}") from None
        if w.dropped is not None:
            placeholders[name or f"variable{index}"] = w.dropped
            rebuilt = True
        else:
            pieces.append(element)
        pos = nxt
    data = b"".join(pieces) if rebuilt else raw
    return MatImage(data, placeholders)


def walk_v4(raw: bytes, p: Path, max_bytes: int) -> None:
    """Check the headers of a MAT v4 file: each matrix lies inside the file and within bounds."""
    pos, declared, index = 0, 0, 0
    while pos < len(raw):
        index += 1
        if pos + 20 > len(raw):
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: matrix {index} has a "
                             "truncated header")
        for endian in ("<", ">"):
            mopt, mrows, ncols, imagf, namlen = struct.unpack_from(endian + "5i", raw, pos)
            if 0 <= mopt < 5000:
                break
        else:
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: matrix {index} has an "
                             f"invalid type code {mopt}")
        prec, order, kind = (mopt % 100) // 10, (mopt % 1000) // 100, mopt % 10
        item = {0: 8, 1: 4, 2: 4, 3: 2, 4: 2, 5: 1}.get(prec)
        if item is None or order != 0 or kind > 2 or min(mrows, ncols) < 0 \
                or imagf not in (0, 1) or not 0 < namlen <= 4096:
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: matrix {index} has an "
                             f"invalid header (type {mopt}, {mrows}x{ncols}, name of {namlen} "
                             "bytes)")
        n_bytes = mrows * ncols * item * (1 + imagf)
        declared += mrows * ncols * 8 * (1 + imagf)
        if declared > max_bytes:
            raise over_limit(p, f"matrix {index} ({mrows}x{ncols})", declared, max_bytes)
        nxt = pos + 20 + namlen + n_bytes
        if nxt > len(raw):
            raise ValueError(f"{str(p)!r} is not a readable MAT-file: matrix {index} "
                             f"({mrows}x{ncols}) needs {n_bytes:,} bytes but the file ends "
                             "before (truncated?)")
        pos = nxt
