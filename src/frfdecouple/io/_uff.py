"""Universal files (``.uff``/``.unv``), dataset 58 "function at nodal DOF", via pyuff.

Each dataset-58 record holds one SISO FRF from a reference (input) node and
direction to a response (output) node and direction. Reading groups the
records into ``H[out, in, freq]``; writing emits one record per pair.

Signal names
    Read: ``"<node>:<dir>"`` with ``dir`` one of ``+X -X +Y -Y +Z -Z +RX ...
    -RZ`` (``"<node>"`` alone for a scalar direction), e.g. ``"101:+Z"``;
    when every record's ID line 1 reads ``H[<output>,<input>]`` consistently
    with the nodes (as this module writes it), those names are used instead.
    Write: names of the form above (node at most 2**31 - 1) are written as their
    node and direction; other names get nodes ``1, 2, ...`` with a scalar
    direction, and ID line 1 always carries ``H[<output>,<input>]`` so the names
    survive a round trip. A name must be 1 to 36 characters without commas,
    brackets or line breaks (else ``ValueError``): two fill the 80-column line.

Precision
    ASCII records keep 12 significant digits of each real and imaginary part
    (``E20.11``) and 6 of the frequency (``E13.5``, as the format prescribes
    for the abscissa); the writer refuses an ASCII file when rounding would
    merge frequencies. ``binary=True`` keeps float64 exactly (but a zero
    imaginary part reads back as +0.0: pyuff does not keep the sign of zero).
    ``std`` and ``coherence`` are not written.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path
from ._checks import check_input_file, frf_or_error
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, over_limit

__all__ = ["read_uff", "write_uff", "node_label", "parse_node_label"]

_DIRS = {0: "", 1: "+X", -1: "-X", 2: "+Y", -2: "-Y", 3: "+Z", -3: "-Z",
         4: "+RX", -4: "-RX", 5: "+RY", -5: "-RY", 6: "+RZ", -6: "-RZ"}
_DIR_CODES = {v: k for k, v in _DIRS.items() if v}
_LABEL = re.compile(r"^(\d+)(?::([+-]R?[XYZ]))?$")
_ID1 = re.compile(r"^H\[([^,\[\]]+),([^,\[\]]+)\]$")
_FUNC_TYPES = {0: "general", 1: "time response", 2: "auto spectrum", 3: "cross spectrum",
               4: "frequency response function", 5: "transmissibility", 6: "coherence",
               9: "PSD", 26: "multiple coherence"}
#: Record 8 field 1 (abscissa specific data type) values taken as frequency in Hz.
_FREQ_ABSCISSA = (0, 18)
_ABSCISSA_TYPES = {17: "time", 19: "order", 20: "RPM"}


def node_label(node: int, direction: int) -> str:
    """Signal name of a node and direction, e.g. ``node_label(101, 3) == '101:+Z'``."""
    d = _DIRS.get(int(direction))
    if d is None:
        raise ValueError(f"direction must be an integer in -6..6, got {direction!r}")
    return f"{int(node)}:{d}" if d else f"{int(node)}"


def parse_node_label(label: str) -> tuple[int, int] | None:
    """``(node, direction)`` of a name written by :func:`node_label`, else ``None``."""
    m = _LABEL.match(label)
    if m is None:
        return None
    return int(m.group(1)), _DIR_CODES[m.group(2)] if m.group(2) else 0


def _pyuff() -> Any:
    try:
        import pyuff
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("universal files need pyuff: pip install 'frfdecouple[uff]'") from exc
    return pyuff


def _read_records(p: Path) -> list[dict[str, Any]]:
    pyuff = _pyuff()
    raw = p.read_bytes()
    if not raw.rstrip().endswith(b"-1"):
        raise ValueError(f"{str(p)!r} is not a complete universal file: it does not end with the "
                         "'    -1' delimiter (truncated?)")
    quiet = io.StringIO()
    try:
        with contextlib.redirect_stdout(quiet):
            uf = pyuff.UFF(str(p))
            types = [int(t) for t in uf.get_set_types()]
    except Exception as exc:  # pyuff raises bare Exception
        raise ValueError(f"{str(p)!r} is not a readable universal file ({exc})") from None
    if not types:
        raise ValueError(f"{str(p)!r} holds no universal-file datasets (no '    -1' delimited "
                         "blocks): is it a universal file?")
    idx = [k for k, t in enumerate(types) if t == 58]
    if not idx:
        raise ValueError(f"{str(p)!r} holds no dataset 58 (function at nodal DOF); dataset types "
                         f"present: {sorted(set(types))}")
    records = []
    for k in idx:
        try:
            with contextlib.redirect_stdout(quiet):
                rec = uf.read_sets(k)
        except Exception as exc:  # pyuff raises bare Exception
            raise ValueError(f"{str(p)!r}: dataset 58 record {idx.index(k) + 1} (block {k + 1}) "
                             f"is unreadable, corrupt or truncated ({exc})") from None
        records.append(rec)
    return records


def read_uff(path: str | os.PathLike[str], *, function_type: int = 4,
             max_bytes: int = DEFAULT_MAX_BYTES) -> FRF:
    """Read an FRF matrix from the dataset-58 records of a universal file.

    Parameters
    ----------
    path : path-like
    function_type : int
        Record 6 field 1 of the records to use (4: frequency response
        function, the default; 0: general; 5: transmissibility; ...).
        Records of other function types (coherence, spectra) are ignored.
    max_bytes : int
        Refuse a file larger than this (default 2 GiB).

    Returns
    -------
    FRF

    Notes
    -----
    Every (response, reference) pair must appear exactly once and all
    records must share one abscissa (frequency in Hz: abscissa data type 18,
    or 0 "unknown"; time, order or RPM abscissae are refused). The ordinate
    must be complex (data type 5, single, or 6, double precision): a record
    of real values (magnitude only?) is refused. Datasets other than 58
    (units 164, header 151, nodes 15/2411, ...) are skipped.
    """
    if isinstance(function_type, bool) or not isinstance(function_type, (int, np.integer)):
        raise TypeError(f"function_type must be an integer, got {function_type!r}")
    max_bytes = check_max_bytes(max_bytes)
    p = check_input_file(path)
    if p.stat().st_size > max_bytes:
        raise over_limit(p, "the file", p.stat().st_size, max_bytes)
    records = _read_records(p)
    chosen = [(k, r) for k, r in enumerate(records, 1) if int(r.get("func_type", -1))
              == function_type]
    if not chosen:
        present = sorted({int(r.get("func_type", -1)) for r in records})
        desc = [f"{t} ({_FUNC_TYPES.get(t, 'other')})" for t in present]
        raise ValueError(f"{str(p)!r} has no dataset 58 record of function type {function_type}"
                         f" ({_FUNC_TYPES.get(function_type, 'other')}); function types present: "
                         f"{desc}: pass function_type=")
    outs: dict[tuple[int, int], None] = {}  # ordered sets
    ins: dict[tuple[int, int], None] = {}
    x0: np.ndarray | None = None
    first = 0
    cells: dict[tuple[tuple[int, int], tuple[int, int]], tuple[int, np.ndarray]] = {}
    id1: dict[tuple[tuple[int, int], tuple[int, int]], str] = {}
    for k, rec in chosen:
        rsp = (int(rec["rsp_node"]), int(rec["rsp_dir"]))
        ref = (int(rec["ref_node"]), int(rec["ref_dir"]))
        for d in (rsp[1], ref[1]):
            if d not in _DIRS:
                raise ValueError(f"{str(p)!r}: record {k} has direction {d}, outside -6..6")
        ord_type = int(rec.get("ord_data_type", 6))
        if ord_type in (2, 4):
            raise ValueError(
                f"{str(p)!r}: record {k} ({node_label(*rsp)} / {node_label(*ref)}) holds real "
                f"ordinates (ordinate data type {ord_type}, real "
                f"{'single' if ord_type == 2 else 'double'}), not complex: an FRF needs both "
                "magnitude and phase (export it as complex, data type 5 or 6)"
            )
        x_type = int(rec.get("abscissa_spec_data_type", 18))
        if x_type not in _FREQ_ABSCISSA:
            raise ValueError(
                f"{str(p)!r}: record {k} ({node_label(*rsp)} / {node_label(*ref)}) has abscissa "
                f"data type {x_type} ({_ABSCISSA_TYPES.get(x_type, 'not frequency')}); an FRF "
                "needs frequency in Hz (type 18, or 0 'unknown')"
            )
        x = np.asarray(rec["x"], dtype=float)
        data = np.asarray(rec["data"])
        n_pts = int(rec.get("num_pts", x.size))
        if x.size != n_pts or data.size != n_pts:
            raise ValueError(f"{str(p)!r}: record {k} announces {n_pts} points but holds "
                             f"{data.size} (truncated or corrupt?)")
        if x0 is None:
            x0, first = x, k
        elif x.size != x0.size or not np.allclose(x, x0, rtol=1e-9, atol=0.0):
            raise ValueError(
                f"{str(p)!r}: records do not share one abscissa: record {k} "
                f"({node_label(*rsp)} / {node_label(*ref)}) has {x.size} points "
                f"{x[0]:g}-{x[-1]:g} Hz, record {first} has {x0.size} points "
                f"{x0[0]:g}-{x0[-1]:g} Hz; resample them onto one frequency grid first"
            )
        if (rsp, ref) in cells:
            raise ValueError(f"{str(p)!r}: records {cells[(rsp, ref)][0]} and {k} both hold the "
                             f"pair response {node_label(*rsp)} / reference {node_label(*ref)}")
        cells[(rsp, ref)] = (k, data)
        id1[(rsp, ref)] = str(rec.get("id1", "")).strip()
        outs.setdefault(rsp)
        ins.setdefault(ref)
    if x0 is None:  # unreachable: chosen is non-empty
        raise ValueError(f"{str(p)!r} holds no usable dataset 58 record")
    n_missing = len(outs) * len(ins) - len(cells)  # every key of cells is a pair of them
    if n_missing:
        missing = itertools.islice((f"{node_label(*o)} / {node_label(*i)}" for o in outs
                                    for i in ins if (o, i) not in cells), 6)
        raise ValueError(f"{str(p)!r}: the FRF matrix is incomplete: no record for the "
                         f"response / reference pair(s) {list(missing)}"
                         f"{' ...' if n_missing > 6 else ''} ({n_missing} missing)")
    H = np.empty((len(outs), len(ins), x0.size), dtype=complex)
    for a, o in enumerate(outs):
        for b, i in enumerate(ins):
            H[a, b] = cells[(o, i)][1]
    outputs = [node_label(*o) for o in outs]
    inputs = [node_label(*i) for i in ins]
    named = _names_from_id1(id1, list(outs), list(ins))
    if named is not None:
        outputs, inputs = named
    return frf_or_error(p, lambda: FRF(x0, H, inputs=inputs, outputs=outputs))


def _names_from_id1(id1: dict[Any, str], outs: list[Any], ins: list[Any]
                    ) -> tuple[list[str], list[str]] | None:
    out_names: dict[Any, str] = {}
    in_names: dict[Any, str] = {}
    for (o, i), text in id1.items():
        m = _ID1.match(text)
        if m is None:
            return None
        if out_names.setdefault(o, m.group(1)) != m.group(1):
            return None
        if in_names.setdefault(i, m.group(2)) != m.group(2):
            return None
    outputs = [out_names[o] for o in outs]
    inputs = [in_names[i] for i in ins]
    if len(set(outputs)) != len(outputs) or len(set(inputs)) != len(inputs):
        return None
    return outputs, inputs


#: The largest node number written as a node: record 6's node fields are I10, and readers
#: take them as 32-bit integers (a wider number shifted the record's columns)
_MAX_NODE = 2**31 - 1


def _nodes(names: tuple[str, ...]) -> list[tuple[int, int]]:
    parsed = [parse_node_label(n) for n in names]
    if (all(q is not None and q[0] <= _MAX_NODE for q in parsed)
            and len(set(parsed)) == len(parsed)):
        return [q for q in parsed if q is not None]
    return [(k + 1, 0) for k in range(len(names))]


def write_uff(frf: FRF, path: str | os.PathLike[str], *, binary: bool = False) -> None:
    """Write ``frf`` as dataset-58 records (one per output/input pair), atomically.

    ``binary=False`` writes ASCII (frequency to 6 significant digits, each
    real/imaginary part to 12); ``binary=True`` writes the binary variant
    (float64, exact). Names: see the module notes.
    """
    if not isinstance(binary, (bool, np.bool_)):
        raise TypeError(f"binary must be True or False, got {binary!r}")
    binary = bool(binary)
    pyuff = _pyuff()
    if frf.n_freq < 2:
        raise ValueError("a universal file needs at least 2 frequencies (pyuff derives the "
                         f"abscissa increment), the FRF has {frf.n_freq}")
    for name in frf.inputs + frf.outputs:
        if (not name or len(name) > 36 or any(c in name for c in ",[]")
                or len(f"a{name}b".splitlines()) > 1):
            raise ValueError(f"signal name {name!r} cannot be stored in a universal file's ID line "
                             "(not empty, at most 36 characters, no commas, brackets, newlines "
                             "or other line breaks)")
    if not binary:
        rounded = np.array([float(f"{v:13.5e}") for v in frf.freq])
        if np.any(np.diff(rounded) <= 0):
            k = int(np.argmax(np.diff(rounded) <= 0))
            raise ValueError(
                f"ASCII universal files keep 6 significant digits of the frequency: "
                f"{float(frf.freq[k])!r} and {float(frf.freq[k + 1])!r} Hz would merge; save with "
                "binary=True"
            )
    outs, ins = _nodes(frf.outputs), _nodes(frf.inputs)
    sets: list[dict[str, Any]] = []
    for a, (o_node, o_dir) in enumerate(outs):
        for b, (i_node, i_dir) in enumerate(ins):
            sets.append({
                "type": 58, "binary": int(binary), "func_type": 4,
                "func_id": len(sets) + 1, "ver_num": 0, "load_case_id": 0,
                "id1": f"H[{frf.outputs[a]},{frf.inputs[b]}]", "id2": "frfdecouple",
                "rsp_node": o_node, "rsp_dir": o_dir, "ref_node": i_node, "ref_dir": i_dir,
                "abscissa_spacing": 0, "abscissa_spec_data_type": 18,
                "ordinate_spec_data_type": 0, "orddenom_spec_data_type": 0,
                "z_axis_spec_data_type": 0, "abscissa_axis_units_lab": "Hz",
                "x": np.array(frf.freq, dtype=float), "data": np.array(frf.H[a, b]),
            })
    with atomic_path(path) as tmp:
        try:
            with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
                # pyuff's binary writer reopens the file and leaves it to the garbage
                # collector (closed as pyuff returns): its ResourceWarning is pyuff's own
                warnings.simplefilter("ignore", ResourceWarning)
                pyuff.UFF(str(tmp)).write_sets(sets, mode="add")  # the temp file is empty; pyuff's
                # binary writer truncates the header in "overwrite" mode
        except Exception as exc:  # pyuff raises bare Exception
            raise ValueError(f"writing the universal file failed ({exc})") from None
