"""Structure-aware mutation fuzzing of every input format, in a worker process that may die.

Seeds are small valid files written here (``write_seeds``). Each mutant is one
seed changed by a format-aware mutator (``MUTATORS``): ``.npy`` headers and
payloads inside re-zipped NPZ members, MAT v5 tags and dimensions (also
inside inflated-and-recompressed variables), MAT v4 headers, HDF5 metadata
outside the raw data, CSV and UFF fields, JSON values; plus plain byte
flips, truncations, insertions and duplications.

A :class:`Worker` is a persistent child interpreter that loads one file per
request and answers one JSON line: ``ok`` (loaded), ``refused`` (a documented
exception naming the file), or ``unexpected`` (anything else), and whether
the load got past the container checks to array decoding. A crash (signal)
or a hang (over :data:`HANG_S`) kills or loses the child; the parent records
the mutant and starts a new worker, so the campaign never dies with it.

``python tests/fuzz/fuzz_harness.py --per-format N`` runs a campaign (``make fuzz``).
"""

from __future__ import annotations

import io
import json
import os
import random
import select
import struct
import subprocess
import sys
import time
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
#: A load taking longer than this is a hang (the issue's bound).
HANG_S = 20.0
#: max_bytes given to every fuzzed load: bombs are refused well below the machine's memory.
FUZZ_MAX_BYTES = 256 << 20
#: formats fuzzed: name -> (file suffix, what loads it)
FORMATS = {
    "npz": ".npz", "mat5": ".mat", "mat5z": ".mat", "mat4": ".mat", "mat73": ".mat",
    "csv": ".csv", "uff": ".uff", "json": ".json", "record_csv": ".csv",
}
INTERESTING32 = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 14, 15, 16, 20, 0x7F, 0x80, 0xFF, 0x100, 0xFFFF,
                 0x10000, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 0xFFFFFFFE, 1 << 20, 10 ** 6]


# -- seeds ------------------------------------------------------------------------------------
def _frf() -> Any:
    from frfdecouple import FRF

    f = np.linspace(1.0, 20.0, 6)
    s = 2j * np.pi * f
    H = np.stack([np.stack([1 / (s + 1 + i + 2 * j) for j in range(2)]) for i in range(2)])
    return FRF(f, H, inputs=["u1", "u2"], outputs=["y1", "y2"])


def write_seeds(folder: Path) -> dict[str, Path]:
    """One small valid file per format in ``folder``."""
    import scipy.io

    import frfdecouple as fd

    folder.mkdir(parents=True, exist_ok=True)
    frf = _frf()
    seeds = {name: folder / f"seed_{name}{ext}" for name, ext in FORMATS.items()}
    fd.save(frf, seeds["npz"])
    content = {"H": frf.H, "freq": frf.freq.reshape(-1, 1), "inputs": np.array(
        [["u1", "u2"]], dtype=object), "meta": {"rig": "beam", "n": np.int32(3)}}
    scipy.io.savemat(seeds["mat5"], content, do_compression=False, oned_as="column")
    scipy.io.savemat(seeds["mat5z"], content, do_compression=True, oned_as="column")
    scipy.io.savemat(seeds["mat4"], {"H": frf.H[0, 0].reshape(1, -1), "freq": frf.freq},
                     format="4")
    fd.save(frf, seeds["mat73"], version="7.3")
    fd.save(frf, seeds["csv"])
    fd.save(frf, seeds["uff"])
    fd.apply(frf, np.eye(2), np.eye(2)).save(seeds["json"])
    t = np.arange(64) / 100.0
    rows = ["t,u1,y1,y2"] + [f"{a:.3f},{np.sin(7 * a):.6f},{np.cos(3 * a):.6f},{a:.4f}"
                              for a in t]
    seeds["record_csv"].write_text("\n".join(rows) + "\n", encoding="utf-8")
    return seeds


# -- mutators ---------------------------------------------------------------------------------
def _bytes_mutate(d: bytes, rng: random.Random, lo: int = 0, hi: int | None = None) -> bytes:
    """1..4 byte-level edits inside ``[lo, hi)``: flip, set, word, delete, insert, duplicate."""
    b = bytearray(d)
    hi = len(b) if hi is None else hi
    for _ in range(rng.randint(1, 4)):
        top = min(hi, len(b))
        if top <= lo:
            break
        i = rng.randrange(lo, top)
        op = rng.randrange(7)
        if op == 0:
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            b[i] = rng.choice([0, 1, 0x7F, 0x80, 0xFF])
        elif op == 2:
            b[i:i + 4] = struct.pack("<I", rng.choice(INTERESTING32))
        elif op == 3:
            del b[i:i + rng.randint(1, 16)]
        elif op == 4:
            j = rng.randrange(len(b))
            b[i:i] = b[j:j + rng.randint(1, 32)]
        elif op == 5:
            b[i:i + rng.randint(1, 32)] = bytes(rng.randint(1, 32))
        else:
            del b[rng.randrange(len(b)):]  # truncate
    return bytes(b)


def _words_mutate(d: bytes, rng: random.Random, lo: int, hi: int) -> bytes:
    """Set 1..3 aligned 32-bit words in ``[lo, hi)`` (tags, sizes, dimensions) to edge values."""
    b = bytearray(d)
    for _ in range(rng.randint(1, 3)):
        if hi - lo < 4:
            break
        i = lo + 4 * rng.randrange((hi - lo) // 4)
        old = struct.unpack_from("<I", b, i)[0]
        new = rng.choice(INTERESTING32 + [old + 1, max(old - 1, 0), old * 2, old << 16])
        struct.pack_into("<I", b, i, new & 0xFFFFFFFF)
    return bytes(b)


def _payload_mutate(d: bytes, rng: random.Random, lo: int, hi: int) -> bytes:
    """1..4 in-place value edits in ``[lo, hi)`` (no shift): bits, bytes, NaN/Inf/huge doubles."""
    b = bytearray(d)
    for _ in range(rng.randint(1, 4)):
        if hi - lo < 8:
            break
        i = rng.randrange(lo, hi - 8)
        op = rng.randrange(3)
        if op == 0:
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            b[i] = rng.choice([0, 0xFF, 0x7F, 0x80])
        else:
            b[i:i + 8] = struct.pack("<d", rng.choice([float("nan"), float("inf"), -1e308,
                                                       0.0, -0.0, 5e-324]))
    return bytes(b)


def mutate_npz(d: bytes, rng: random.Random) -> bytes:
    if rng.random() < 0.25:
        return _bytes_mutate(d, rng)
    with zipfile.ZipFile(io.BytesIO(d)) as zf:
        members = [(i.filename, zf.read(i)) for i in zf.infolist()]
    k = rng.randrange(len(members))
    name, data = members[k]
    hlen = data.find(b"\n") + 1
    roll = rng.random()
    if roll < 0.5:  # the .npy header text: shape, dtype, order
        header = data[:hlen].decode("latin1")
        edits = [("(", rng.choice(["(1000000000000, ", "(-1, ", "(0, ", "(", "((", "(2**70, "])),
                 ("'descr': '", rng.choice(["'descr': '|O", "'descr': '<U9", "'descr': '>",
                                            "'descr': 'x", "'descr': '<c32", "'descr': '"])),
                 ("False", rng.choice(["True", "None", "1", "Fals"])),
                 ("}", rng.choice(["", "}}", ", 'x': 1}", "}"]))]
        a, b_ = rng.choice(edits)
        header = header.replace(a, b_, 1)
        data = header.encode("latin1") + data[hlen:]
    elif roll < 0.8:
        data = _bytes_mutate(data, rng, hlen)  # payload
    else:
        data = _words_mutate(data, rng, 0, min(hlen + 16, len(data)))
    members[k] = (name, data)
    out = io.BytesIO()
    method = rng.choice([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
    with zipfile.ZipFile(out, "w", method) as zf:
        for n, m in members:
            zf.writestr(n, m)
    return out.getvalue()


def _mat5_tags(d: bytes) -> list[int]:
    """Offsets of the top-level element tags of a little-endian MAT v5 image."""
    out, pos = [], 128
    while pos + 8 <= len(d):
        out.append(pos)
        pos += 8 + struct.unpack_from("<I", d, pos + 4)[0]
    return out


def _mat5_matrix_mutate(d: bytes, rng: random.Random, lo: int, hi: int) -> bytes:
    """Edit one miMATRIX ``d[lo:hi]``: its flags/dims/name tags (words) or its payload."""
    roll = rng.random()
    if roll < 0.7:
        return _payload_mutate(d, rng, min(lo + 64, hi), hi)
    if roll < 0.92:
        return _words_mutate(d, rng, lo, min(lo + 64, hi))
    return _bytes_mutate(d, rng, lo, hi)


def mutate_mat5(d: bytes, rng: random.Random) -> bytes:
    pos = rng.choice(_mat5_tags(d))
    n = struct.unpack_from("<I", d, pos + 4)[0]
    return _mat5_matrix_mutate(d, rng, pos, pos + 8 + n)


def mutate_mat5z(d: bytes, rng: random.Random) -> bytes:
    """Inflate one compressed variable, mutate its tags or bytes, recompress."""
    if rng.random() < 0.05:
        return _bytes_mutate(d, rng, 128)
    tags = _mat5_tags(d)
    pos = rng.choice(tags)
    n = struct.unpack_from("<I", d, pos + 4)[0]
    inner = zlib.decompress(d[pos + 8:pos + 8 + n])
    inner = _mat5_matrix_mutate(inner, rng, 0, len(inner))
    packed = zlib.compress(inner)
    return d[:pos] + struct.pack("<II", 15, len(packed)) + packed + d[pos + 8 + n:]


def mutate_mat4(d: bytes, rng: random.Random) -> bytes:
    # the 20-byte headers: type, rows, columns, imaginary flag, name length
    spans, pos = [], 0
    while pos + 20 <= len(d):
        mopt, m, n, imagf, namlen = struct.unpack_from("<5i", d, pos)
        spans.append((pos, pos + 20 + namlen, pos + 20 + namlen + m * n * 8 * (1 + imagf)))
        pos = spans[-1][2]
    s, data, end = rng.choice(spans)
    roll = rng.random()
    if roll < 0.5:
        return _payload_mutate(d, rng, data, end)
    if roll < 0.8:
        return _words_mutate(d, rng, s, s + 20)
    return _bytes_mutate(d, rng)


def _h5_raw_ranges(d: bytes) -> list[tuple[int, int]]:
    import h5py

    ranges = []
    with h5py.File(io.BytesIO(d), "r") as f:
        def visit(_name: str, obj: Any) -> None:
            offset = obj.id.get_offset() if isinstance(obj, h5py.Dataset) else None
            if offset is not None:
                ranges.append((offset, offset + obj.id.get_storage_size()))
        f.visititems(visit)
    return ranges


def mutate_mat73(d: bytes, rng: random.Random, _cache: dict[int, Any] = {}) -> bytes:  # noqa: B006
    """Mutate the HDF5 metadata (object headers, heaps, B-trees), not the raw data."""
    key = hash(d)
    if key not in _cache:
        _cache.clear()
        _cache[key] = _h5_raw_ranges(d)
    raw = _cache[key]
    b = d
    for _ in range(rng.randint(1, 3)):
        while True:
            i = rng.randrange(512, len(d) - 8)
            if not any(lo <= i < hi for lo, hi in raw):
                break
        if rng.random() < 0.5:
            b = _words_mutate(b, rng, i - i % 4, i - i % 4 + 4)
        else:
            bb = bytearray(b)
            bb[i] = rng.choice([0, 1, 0xFF, 0x80, bb[i] ^ (1 << rng.randrange(8))])
            b = bytes(bb)
    if rng.random() < 0.1:
        b = b[:rng.randrange(512, len(b))]
    return b


_CELLS = ["nan", "inf", "-inf", "1e309", "", "-0", "1,5", "0x10", "1" * 5000, "abc", "1e-320",
          "Re H[y1,u1]", "H[", "\x00", "é", "  ", "1;2", "\"", "Phase_deg H[y1,u1]"]


def _wide_header(lines: list[str], rng: random.Random) -> list[str]:
    """Header shapes whose checks were quadratic: thousands of pairs that leave most of the
    matrix missing, or a cell with a long blank run (the header pattern backtracked)."""
    k = next((i for i, line in enumerate(lines) if line.lower().startswith(("freq", "t,"))), 0)
    if rng.random() < 0.5:
        n = 5000
        lines[k] = lines[k] + "," + ",".join(f'"Re H[w{i},v{i}]","Im H[w{i},v{i}]"'
                                             for i in range(n))
    else:
        cells = lines[k].split(",")
        j = rng.randrange(len(cells))
        cells[j] = cells[j][:4] + " " * 60_000 + cells[j][4:]
        lines[k] = ",".join(cells)
    return lines


def mutate_csv(d: bytes, rng: random.Random) -> bytes:
    if rng.random() < 0.2:
        return _bytes_mutate(d, rng)
    lines = d.decode("utf-8", "replace").split("\n")
    if rng.random() < 0.04:
        return "\n".join(_wide_header(lines, rng)).encode("utf-8", "surrogatepass")
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(lines))
        cells = lines[k].split(",")
        op = rng.randrange(5)
        if op == 0 and cells:
            cells[rng.randrange(len(cells))] = rng.choice(_CELLS)
        elif op == 1 and len(cells) > 1:
            del cells[rng.randrange(len(cells))]
        elif op == 2:
            cells.insert(rng.randrange(len(cells) + 1), rng.choice(_CELLS))
        elif op == 3:
            lines.insert(k, lines[rng.randrange(len(lines))])
        else:
            del lines[k]
            continue
        lines[k] = ",".join(cells)
    return "\n".join(lines).encode("utf-8", "surrogatepass")


def mutate_uff(d: bytes, rng: random.Random) -> bytes:
    if rng.random() < 0.2:
        return _bytes_mutate(d, rng)
    lines = d.decode("latin1").split("\n")
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(lines))
        fields = lines[k].split()
        op = rng.randrange(4)
        if op == 0 and fields:
            j = rng.randrange(len(fields))
            fields[j] = rng.choice(["0", "-1", "58", "2147483648", "99999999999", "1E+309",
                                    "nan", "-6", "7", "5", "2", "", "X", fields[j] * 2])
            lines[k] = "".join(f.rjust(10) for f in fields)
        elif op == 1:
            del lines[k]
        elif op == 2:
            lines.insert(k, lines[rng.randrange(len(lines))])
        else:
            lines[k] = lines[k][: rng.randrange(len(lines[k]) + 1)]
    return "\n".join(lines).encode("latin1")


def _json_values(rng: random.Random) -> Any:
    return rng.choice([None, True, -1, 0, 2 ** 70, 1e308, "x", "nan",
                       [], {}, [[1.0, 2.0]], [[1.0], [2.0, 3.0]], [[]], {"a": 1},
                       [[[[[[[[[[[[1]]]]]]]]]]]], "frfdecouple-result/999", [[1e308, -1e308]]])


def mutate_json(d: bytes, rng: random.Random) -> bytes:
    roll = rng.random()
    if roll < 0.2:
        return _bytes_mutate(d, rng)
    if roll < 0.25:
        n = rng.choice([1000, 100_000])
        return ("[" * n + "]" * n).encode() if rng.random() < 0.5 else b"1" * 5000
    doc = json.loads(d)
    for _ in range(rng.randint(1, 3)):
        node, path = doc, []
        while isinstance(node, (dict, list)) and node and rng.random() < 0.7:
            key = rng.choice(list(node)) if isinstance(node, dict) else rng.randrange(len(node))
            path.append((node, key))
            node = node[key]
        if path:
            parent, key = path[-1]
            if rng.random() < 0.2 and isinstance(parent, dict):
                del parent[key]
            else:
                parent[key] = _json_values(rng)
    return json.dumps(doc).encode()


MUTATORS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "npz": mutate_npz, "mat5": mutate_mat5, "mat5z": mutate_mat5z, "mat4": mutate_mat4,
    "mat73": mutate_mat73, "csv": mutate_csv, "uff": mutate_uff, "json": mutate_json,
    "record_csv": mutate_csv,
}


# -- the worker (child side) ------------------------------------------------------------------
def _instrument(state: dict[str, bool]) -> None:
    """Mark ``state["decoded"]`` when a load reaches array decoding (past the container)."""
    import scipy.io

    from frfdecouple.io import _csv, _mat, _npz, _records, _results

    def mark(fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*a: Any, **k: Any) -> Any:
            out = fn(*a, **k)
            state["decoded"] = True
            return out
        return wrapped

    scipy.io.loadmat = mark(scipy.io.loadmat)  # v4/v5: SciPy decoded the checked image
    _mat.run_isolated = mark(_mat.run_isolated)  # v7.3: the child decoded the datasets
    _npz._member = mark(_npz._member)
    is_header = _csv._is_header

    def header_found(*a: Any, **k: Any) -> bool:
        found = is_header(*a, **k)
        state["decoded"] = state["decoded"] or found  # past the header, to the rows
        return found

    _csv._is_header = header_found
    import pyuff

    read_sets = pyuff.UFF.read_sets

    def decoding(self: Any, *a: Any, **k: Any) -> Any:
        state["decoded"] = True  # the block index parsed; pyuff decodes a record
        return read_sets(self, *a, **k)

    pyuff.UFF.read_sets = decoding
    _results._from_meta = mark(_results._from_meta)  # the JSON parsed to a document
    import csv as csv_module

    class _CsvShim:  # the record reader found its header and decodes the rows
        def __getattr__(self, name: str) -> Any:
            return getattr(csv_module, name)

        @staticmethod
        def reader(*a: Any, **k: Any) -> Any:
            state["decoded"] = True
            return csv_module.reader(*a, **k)

    _records.csv = _CsvShim()  # type: ignore[assignment]


def worker_main() -> None:
    """Serve load requests (one JSON line each) on stdin; answer one JSON line each."""
    import faulthandler
    import resource
    import warnings

    faulthandler.enable()  # a crash prints the Python stack of the dying worker on stderr
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    warnings.simplefilter("ignore")
    import frfdecouple as fd
    from frfdecouple.io._records import read_time_record

    state = {"decoded": False}
    _instrument(state)
    documented = (ValueError, TypeError, FileNotFoundError, IsADirectoryError)
    for line in sys.stdin:
        req = json.loads(line)
        path, fmt = req["path"], req["format"]
        state["decoded"] = False
        if fmt == "_selftest_crash":  # proves the parent survives a dying worker
            os.kill(os.getpid(), 11)
        if fmt == "_selftest_hang":
            time.sleep(3600)
        try:
            if fmt == "json":
                fd.load_decoupling(path)
            elif fmt == "record_csv":
                read_time_record(path, u="u1", y="y1,y2", time="t", max_bytes=FUZZ_MAX_BYTES)
            else:
                fd.load(path, max_bytes=FUZZ_MAX_BYTES)
            status, detail = "ok", ""
        except documented as exc:
            named = str(Path(path)) in str(exc) or os.path.basename(path) in str(exc)
            status = "refused" if named and type(exc) in documented else "unexpected"
            detail = f"{type(exc).__name__}: {str(exc)[:300]}"
        except BaseException as exc:  # the point of the worker: report anything
            status, detail = "unexpected", f"{type(exc).__name__}: {str(exc)[:300]}"
        print(json.dumps({"status": status, "decoded": state["decoded"], "detail": detail}),
              flush=True)


# -- the parent side ----------------------------------------------------------------------------
class Worker:
    """A persistent child interpreter loading one file per request; restarted after a crash."""

    def __init__(self, hang_s: float = HANG_S) -> None:
        self.proc: subprocess.Popen[str] | None = None
        self.restarts = 0
        self.hang_s = hang_s

    def _start(self) -> subprocess.Popen[str]:
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep
                   + os.environ.get("PYTHONPATH", ""))
        return subprocess.Popen([sys.executable, "-c",
                                 f"import sys; sys.path.insert(0, {str(HERE)!r}); "
                                 "import fuzz_harness; fuzz_harness.worker_main()"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                env=env, cwd=str(ROOT))

    def load(self, path: Path, fmt: str) -> dict[str, Any]:
        """``{"status": ok|refused|unexpected|crash|hang, "decoded": bool, "detail": str}``."""
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        proc = self.proc
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps({"path": str(path), "format": fmt}) + "\n")
            proc.stdin.flush()
        except BrokenPipeError:
            pass
        ready, _, _ = select.select([proc.stdout], [], [], self.hang_s)
        line = proc.stdout.readline() if ready else ""
        if line:
            return dict(json.loads(line))
        hang = not ready
        proc.kill()
        proc.wait()
        self.proc = None
        self.restarts += 1
        if hang:
            return {"status": "hang", "decoded": False, "detail": f"no answer in {self.hang_s} s"}
        return {"status": "crash", "decoded": False,
                "detail": f"worker died with exit status {proc.returncode}"}

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


@dataclass
class Tally:
    """Outcomes of one format's mutants."""

    n: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    decoded: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)

    def add(self, result: dict[str, Any], mutant: Path) -> None:
        self.n += 1
        self.counts[result["status"]] = self.counts.get(result["status"], 0) + 1
        self.decoded += bool(result["decoded"])
        if result["status"] in ("unexpected", "crash", "hang"):
            self.failures.append((str(mutant), result["detail"]))

    @property
    def decoded_share(self) -> float:
        return self.decoded / max(self.n, 1)


def campaign(folder: Path, per_format: int, seed: int = 0, formats: list[str] | None = None,
             keep: Path | None = None) -> dict[str, Tally]:
    """Run ``per_format`` mutants of every format; failing mutants are copied to ``keep``."""
    seeds = write_seeds(folder / "seeds")
    work = folder / "mutants"
    work.mkdir(parents=True, exist_ok=True)
    worker = Worker()
    tallies: dict[str, Tally] = {}
    try:
        for fmt in formats or list(FORMATS):
            rng = random.Random(f"{seed}-{fmt}")
            original = seeds[fmt].read_bytes()
            tally = tallies[fmt] = Tally()
            target = work / f"mutant_{fmt}{FORMATS[fmt]}"
            for k in range(per_format):
                target.write_bytes(MUTATORS[fmt](original, rng))
                result = worker.load(target, fmt)
                tally.add(result, target)
                if result["status"] in ("unexpected", "crash", "hang") and keep is not None:
                    keep.mkdir(parents=True, exist_ok=True)
                    kept = keep / f"{fmt}_{seed}_{k}{FORMATS[fmt]}"
                    kept.write_bytes(target.read_bytes())
                    tally.failures[-1] = (str(kept), result["detail"])
    finally:
        worker.close()
    return tallies


def atheris_campaign(folder: Path, per_format: int, formats: list[str] | None = None,
                     keep: Path | None = None) -> dict[str, dict[str, Any]]:
    """Coverage-guided runs (``atheris_target.py``), one child per format, restarted on a finding.

    Returns per format the executions, the findings (files libFuzzer wrote)
    and the coverage libFuzzer reported at the end.
    """
    import re

    out: dict[str, dict[str, Any]] = {}
    for fmt in formats or list(FORMATS):
        done, findings, cov, starts = 0, [], 0, 0
        prefix = (keep or folder) / f"atheris-{fmt}-"
        prefix.parent.mkdir(parents=True, exist_ok=True)
        while done < per_format and starts < 50:
            starts += 1
            proc = subprocess.run(
                [sys.executable, str(HERE / "atheris_target.py"), fmt,
                 str(folder / f"corpus-{fmt}"),
                 f"-runs={per_format - done}", f"-timeout={int(HANG_S)}", "-max_len=65536",
                 "-print_final_stats=1", f"-artifact_prefix={prefix}", f"-seed={starts}"],
                capture_output=True, text=True, check=False, cwd=str(ROOT),
                env=dict(os.environ, PYTHONPATH=str(ROOT / "src")))
            text = proc.stdout + proc.stderr
            m = re.search(r"stat::number_of_executed_units: (\d+)", text)
            runs = int(m.group(1)) if m else max([int(x) for x in re.findall(r"^#(\d+)", text,
                                                                               re.M)] or [0])
            done += max(runs, 1)
            covs = re.findall(r"cov: (\d+)", text)
            cov = max([cov] + [int(c) for c in covs])
            if proc.returncode != 0:
                art = re.findall(r"Test unit written to (\S+)", text)
                findings.append({"file": art[-1] if art else "", "exit": proc.returncode,
                                 "what": (re.findall(r"(Finding: .*|deadly signal|timeout)",
                                                     text) or ["?"])[0][:300]})
        out[fmt] = {"runs": done, "findings": findings, "coverage": cov, "starts": starts}
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-format", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--formats", nargs="*", default=None)
    ap.add_argument("--keep", type=Path, default=ROOT / "fuzz-findings")
    ap.add_argument("--json", type=Path, default=None, help="write the counts here")
    ap.add_argument("--atheris", action="store_true",
                    help="also run a coverage-guided atheris campaign (if atheris imports)")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        tallies = campaign(Path(tmp), args.per_format, args.seed, args.formats, args.keep)
    duration = time.monotonic() - t0
    report: dict[str, Any] = {
        "per_format": args.per_format, "seed": args.seed, "duration_s": round(duration),
        "formats": {k: {"mutants": t.n, **t.counts, "decoded_share": round(
            t.decoded_share, 3)} for k, t in tallies.items()}}
    if args.atheris:
        try:
            import atheris  # noqa: F401
        except ImportError:
            print("atheris does not import here: mutation-based campaign only", file=sys.stderr)
        else:
            t1 = time.monotonic()
            with tempfile.TemporaryDirectory() as tmp:
                report["atheris"] = atheris_campaign(Path(tmp), args.per_format, args.formats,
                                                     args.keep)
            report["atheris_duration_s"] = round(time.monotonic() - t1)
    print(json.dumps(report, indent=1))
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    bad = sum(len(t.failures) for t in tallies.values()) + sum(
        len(v["findings"]) for v in report.get("atheris", {}).values())
    for t in tallies.values():
        for path, detail in t.failures[:20]:
            print(f"FAILURE {path}: {detail}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
