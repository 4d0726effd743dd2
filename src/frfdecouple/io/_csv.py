"""CSV FRF files: one row per frequency, one column pair per output/input pair.

The layout (``docs/formats.md``)::

    # frfdecouple FRF: freq in Hz; H[output,input] as Re/Im columns
    freq_hz,"Re H[y1,u1]","Im H[y1,u1]","Re H[y1,u2]","Im H[y1,u2]",...
    1.0,0.25,-0.5,...

* Lines starting with ``#`` and blank lines are ignored; so are preamble
  lines (an analyser's title, date, settings) before the header row, which
  is the first row whose first cell is a frequency header (logged).
* The first column is the frequency in Hz, headed ``freq_hz`` (``freq``,
  ``f``, ``frequency``, ``hz`` and ``... [Hz]`` variants are accepted).
* Every other column is ``<part> H[<output>,<input>]`` with ``<part>`` one of
  ``Re``/``Im`` (also ``Real``, ``Imag``, ``Imaginary``), ``Mag`` (also
  ``Magnitude``, ``Abs``, ``Amplitude``) or ``Mag_dB`` (``20 log10 |H|``;
  also ``Magnitude [dB]``, ``Mag (dB)``, ``dB``) with ``Phase_deg`` (also
  ``Phase [deg]``, ``Phase (deg)``) or ``Phase_rad`` (``Phase [rad]``), ``Std``
  (standard deviation of the entry, optional), or the column is
  ``Coh[<output>]`` (multiple coherence, optional). A phase column without a
  unit is refused. Case and the spaces around the part are free. Each pair
  must appear with one complete representation; pairs may come in any
  order; outputs and inputs are ordered by first appearance.
* A single-input single-output export may name its columns by part alone
  (``Frequency [Hz], Magnitude [dB], Phase [deg]``): that is ``H[y1,u1]``.
* The header cells contain a comma, so a writer quotes them (standard CSV,
  as spreadsheets do); unquoted ``Re H[y1,u1]`` cells are re-joined too.
* The delimiter is ``,`` (``;`` or a tab are detected from the header, or
  pass ``delimiter=``); the decimal mark is ``.``, or ``,`` with
  ``decimal=","`` (then the delimiter must be ``;`` or a tab).

Writing uses the shortest representation that round-trips float64
(``repr``), so ``form="reim"`` is exact; ``form="magphase"`` is exact to
rounding (about 1e-15 relative).
"""

from __future__ import annotations

import csv
import io
import itertools
import logging
import os
import re
from array import array
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path
from ._checks import binary_hint, check_input_file, frf_or_error
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, over_limit

__all__ = ["read_csv", "write_csv", "FREQ_HEADERS"]

logger = logging.getLogger(__name__)

#: Accepted headers of the frequency column (case-insensitive).
FREQ_HEADERS = ("freq_hz", "freq", "f", "f_hz", "frequency", "frequency_hz", "hz",
                "freq [hz]", "f [hz]", "frequency [hz]", "freq (hz)", "frequency (hz)")
#: The line breaks of ``str.splitlines``
_BREAK = re.compile("\r\n|[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")
_FORMS = {"reim": ("re", "im"), "magphase": ("mag", "phase_deg")}
#: Spellings of each column part (lower case, spaces squeezed, brackets as written).
_PARTS = {
    "re": ("re", "real", "real part"),
    "im": ("im", "imag", "imaginary", "imag part", "imaginary part"),
    "mag": ("mag", "magnitude", "abs", "amplitude"),
    "mag_db": ("mag_db", "mag db", "mag [db]", "mag (db)", "magnitude_db", "magnitude [db]",
               "magnitude (db)", "db", "amplitude [db]", "amplitude (db)"),
    "phase_deg": ("phase_deg", "phase deg", "phase [deg]", "phase (deg)", "phase [°]",
                  "phase (°)", "phase [degrees]", "phase (degrees)"),
    "phase_rad": ("phase_rad", "phase rad", "phase [rad]", "phase (rad)", "phase [radians]",
                  "phase (radians)"),
    "std": ("std",),
}
_PART_OF = {spelling: part for part, names in _PARTS.items() for spelling in names}
_PHASES = ("phase_deg", "phase_rad")
#: Decimal marks understood.
DECIMALS = (".", ",")


def _part(text: str) -> str | None:
    """The normalised part of a column header (``None`` when unknown)."""
    return _PART_OF.get(re.sub(r"\s+", " ", text.strip().lower()))


def _name(text: str) -> str:
    """``text`` stripped, as ``\\s*(x+?)\\s*`` matches it: its last character when all blank."""
    return text.strip() or text[-1:]


def _pair(name: str) -> tuple[str, str, str] | None:
    """``(part, output, input)`` of a ``<part> H[<output>,<input>]`` header, else ``None``.

    Parsed by hand (a regular expression for it backtracks quadratically on
    long blank runs): the ``[`` is the last one in ``name``, ``H`` (either
    case) precedes it, the part holds no newline.
    """
    k = name.rfind("[")
    head = name[:k].rstrip()
    if k < 0 or head[-1:] not in ("H", "h"):
        return None
    part = head[:-1].strip()
    inner = name[k + 1:].rstrip()
    if "\n" in part or not inner.endswith("]"):
        return None
    inner = inner[:-1]
    if inner.count(",") != 1 or "]" in inner:
        return None
    o, i = inner.split(",")
    if not o or not i:
        return None
    return part, _name(o), _name(i)


def _coh(name: str) -> str | None:
    """The output of a ``Coh[<output>]`` header (either case), else ``None``."""
    text = name.strip()
    rest = text[3:].lstrip()
    if text[:3].lower() != "coh" or rest[:1] != "[" or rest[-1:] != "]":
        return None
    inner = rest[1:-1]
    if not inner or any(c in inner for c in ",[]"):
        return None
    return _name(inner)


def _merge_brackets(cells: list[str]) -> list[str]:
    """Re-join cells split at the comma inside an unquoted ``H[out,in]``."""
    out: list[str] = []
    parts: list[str] = []  # the cell being re-joined
    depth = 0  # its '[' count less its ']' count
    for cell in cells:
        if parts and depth > 0:
            parts.append(cell)
        else:
            if parts:
                out.append(",".join(parts))
            parts, depth = [cell], 0
        depth += cell.count("[") - cell.count("]")
    if parts:
        out.append(",".join(parts))
    return out


def _kept_lines(text: str) -> Iterator[tuple[int, str]]:
    """``(number, line)`` of the lines that are neither blank nor comments, numbered as
    ``text.splitlines()`` numbers them (one at a time: no list of every line)."""
    pos, n = 0, 0
    for m in _BREAK.finditer(text):
        line = text[pos:m.start()]
        pos, n = m.end(), n + 1
        if line and not line.isspace() and not line.lstrip().startswith("#"):
            yield n, line
    line = text[pos:]
    if line and not line.isspace() and not line.lstrip().startswith("#"):
        yield n + 1, line


def _joined(first: tuple[int, str], rest: Iterator[tuple[int, str]],
            where: list[int]) -> Iterator[str]:
    """The lines from ``first`` on as ``"\\n".join`` would give them to ``csv.reader``;
    ``where[0]``: the number of the line last given."""
    n, line = first
    for nxt in rest:
        where[0] = n
        yield line + "\n"
        n, line = nxt
    where[0] = n
    yield line


def _detect_delimiter(header: str) -> str:
    if ";" in header:
        return ";"
    if "\t" in header:
        return "\t"
    return ","


def _is_header(line: str, delimiter: str | None) -> bool:
    """Whether ``line``'s first cell is a frequency header."""
    if line.lstrip()[:1] not in ("f", "F", "h", "H", '"'):  # cheap: no CSV parse of the rest
        return False
    delim = delimiter or _detect_delimiter(line)
    first = next(csv.reader([line], delimiter=delim), [""])
    return bool(first) and first[0].strip().lower() in FREQ_HEADERS


def read_csv(path: str | os.PathLike[str], *, delimiter: str | None = None,
             decimal: str = ".", max_bytes: int = DEFAULT_MAX_BYTES) -> FRF:
    """Read an FRF from a CSV file in the documented layout (see the module notes).

    Parameters
    ----------
    path : path-like
    delimiter : str, optional
        The column separator; default: ``;`` or a tab when the header holds
        one, else ``,``.
    decimal : {".", ","}
        The decimal mark. ``","`` (European spreadsheets) needs a delimiter
        other than ``,``.
    max_bytes : int
        Refuse a file larger than this (default 2 GiB).
    """
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ValueError(f"delimiter must be a single character, got {delimiter!r}")
    if decimal not in DECIMALS:
        raise ValueError(f"decimal must be '.' or ',', got {decimal!r}")
    if decimal == "," and delimiter == ",":
        raise ValueError("decimal=',' needs a delimiter other than ',' (e.g. ';' or a tab)")
    max_bytes = check_max_bytes(max_bytes)
    p = check_input_file(path)
    if p.stat().st_size > max_bytes:
        raise over_limit(p, "the file", p.stat().st_size, max_bytes)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not a UTF-8 text (CSV) file ({exc})"
                         f"{binary_hint(p)}") from None
    lines = _kept_lines(text)  # read one at a time: memory stays near the file's size
    first_row: str | None = None
    start = 0
    for header_line in lines:
        if _is_header(header_line[1], delimiter):
            break
        first_row = header_line[1] if first_row is None else first_row
        start += 1
    else:
        if first_row is None:
            raise ValueError(f"{str(p)!r} holds no header and no data (only comments or blanks)")
        raise ValueError(f"{str(p)!r}: no header row whose first column is the frequency in Hz "
                         f"headed 'freq_hz' (or {list(FREQ_HEADERS[1:4])} ...); first row "
                         f"{first_row.strip()[:60]!r}")
    if start:
        logger.info("%s: skipped %d preamble line(s) before the header on line %d", p, start,
                    header_line[0])
    delim = delimiter or _detect_delimiter(header_line[1])
    if decimal == "," and delim == ",":
        raise ValueError(f"{str(p)!r}: decimal=',' needs a delimiter other than ',' but the "
                         "header is comma-separated; pass delimiter=")
    where = [0]
    rows = csv.reader(_joined(header_line, lines, where), delimiter=delim)
    header = [c.strip() for c in next(rows)]
    if delim == ",":
        header = _merge_brackets(header)
    # column roles (outputs and inputs: dictionaries as ordered sets)
    outputs: dict[str, None] = {}
    inputs: dict[str, None] = {}
    cols: dict[tuple[str, str], dict[str, int]] = {}
    coh_cols: dict[str, int] = {}
    bare: dict[str, int] = {}
    for c, name in enumerate(header[1:], 1):
        m = _pair(name)
        part = _part(m[0]) if m is not None else None
        if m is not None and part is not None:
            o, i = m[1], m[2]
            entry = cols.setdefault((o, i), {})
            if part in entry:
                raise ValueError(f"{str(p)!r}: column {name[:200]!r} appears twice")
            entry[part] = c
            outputs.setdefault(o)
            inputs.setdefault(i)
            continue
        m2 = _coh(name)
        if m2 is not None:
            coh_cols[m2] = c
            continue
        part = _part(name)
        if part is not None and m is None:
            if part in bare:
                raise ValueError(f"{str(p)!r}: column {name[:200]!r} appears twice")
            bare[part] = c
            continue
        hint = (" (a phase column must give its unit: 'Phase_deg' / 'Phase [deg]' or "
                "'Phase_rad' / 'Phase [rad]')" if "phase" in name.lower() else "")
        raise ValueError(f"{str(p)!r}: column {c + 1} header {name[:200]!r} is not "
                         "'<part> H[out,in]' "
                         "with <part> Re, Im, Mag, Mag_dB, Phase_deg, Phase_rad or Std, nor "
                         f"'Coh[out]'{hint}")
    if bare:
        if cols or coh_cols:
            raise ValueError(f"{str(p)!r}: columns {sorted(header[c] for c in bare.values())} "
                             "name no H[out,in] entry but other columns do; name every column "
                             "'<part> H[out,in]'")
        cols[("y1", "u1")] = bare  # a single-input single-output export
        outputs, inputs = {"y1": None}, {"u1": None}
    if not cols:
        raise ValueError(f"{str(p)!r}: no H[out,in] columns after the frequency column")
    for (o, i), parts in cols.items():
        keys = set(parts) - {"std"}
        if keys not in ({"re", "im"}, {"mag", "phase_deg"}, {"mag_db", "phase_deg"},
                        {"mag", "phase_rad"}, {"mag_db", "phase_rad"}):
            raise ValueError(f"{str(p)!r}: H[{o},{i}] has columns {sorted(parts)}; it needs "
                             "Re and Im, or Mag or Mag_dB with Phase_deg or Phase_rad")
    n_missing = len(outputs) * len(inputs) - len(cols)  # every key of cols is a pair of them
    if n_missing:
        missing = itertools.islice((f"H[{o},{i}]" for o in outputs for i in inputs
                                    if (o, i) not in cols), 6)
        raise ValueError(f"{str(p)!r}: the FRF matrix is incomplete: no columns for "
                         f"{list(missing)}{' ...' if n_missing > 6 else ''}")
    # values, row by row into one flat buffer (8 bytes a cell)
    values = array("d")
    n = 0
    for row in rows:
        line_no = where[0]
        if len(row) != len(header):
            raise ValueError(f"{str(p)!r} line {line_no}: {len(row)} values, the header has "
                             f"{len(header)} columns")
        for c, cell in enumerate(row):
            text_value = cell.strip()
            if decimal == ",":
                text_value = text_value.replace(",", ".")
            try:
                values.append(float(text_value))
            except ValueError:
                hint = (f" (the decimal mark is {decimal!r})" if decimal == "," or "," not in cell
                        else " (the decimal mark is '.'; pass decimal=',' for a decimal comma)")
                raise ValueError(f"{str(p)!r} line {line_no}, column {header[c][:200]!r}: "
                                 f"{cell[:200]!r} is not a number{hint}") from None
        n += 1
    if not n:
        raise ValueError(f"{str(p)!r} has a header but no data rows")
    data = np.frombuffer(values, dtype=float).reshape(n, len(header))
    H = np.empty((len(outputs), len(inputs), n), dtype=complex)
    std = np.zeros(H.shape) if any("std" in v for v in cols.values()) else None
    for a, o in enumerate(outputs):
        for b, i in enumerate(inputs):
            parts = cols[(o, i)]
            with np.errstate(over="ignore", invalid="ignore"):  # FRF refuses Inf and NaN
                if "re" in parts:  # the parts set apart: re + 1j * im loses an imaginary -0.0
                    H.real[a, b] = data[:, parts["re"]]
                    H.imag[a, b] = data[:, parts["im"]]
                else:
                    mag = (data[:, parts["mag"]] if "mag" in parts
                           else 10.0 ** (data[:, parts["mag_db"]] / 20.0))
                    phase = (np.deg2rad(data[:, parts["phase_deg"]]) if "phase_deg" in parts
                             else data[:, parts["phase_rad"]])
                    H[a, b] = mag * np.exp(1j * phase)
            if std is not None:
                if "std" not in parts:
                    raise ValueError(f"{str(p)!r}: Std columns are given for some pairs but not "
                                     f"for H[{o},{i}]")
                std[a, b] = data[:, parts["std"]]
    coherence = None
    if coh_cols:
        if set(coh_cols) != set(outputs):
            raise ValueError(f"{str(p)!r}: Coh[] columns {sorted(coh_cols)} must cover exactly "
                             f"the outputs {outputs}")
        coherence = np.stack([data[:, coh_cols[o]] for o in outputs])
    return frf_or_error(p, lambda: FRF(data[:, 0], H, inputs=list(inputs), outputs=list(outputs),
                                       std=std, coherence=coherence))


def write_csv(frf: FRF, path: str | os.PathLike[str], *, form: str = "reim",
              delimiter: str = ",") -> None:
    """Write ``frf`` as CSV atomically (``form="reim"`` exact, or ``"magphase"``).

    A signal name must read back as written (else ``ValueError``): not empty,
    no commas, brackets, quotes, line breaks or edge spaces; a ``;`` only with
    ``delimiter=";"`` and a tab only with ``";"`` or a tab, since the reader
    takes a header holding ``;`` (else a tab) for that delimiter.
    """
    if form not in _FORMS:
        raise ValueError(f"form must be one of {sorted(_FORMS)}, got {form!r}")
    if delimiter not in (",", ";", "\t"):
        raise ValueError(f"delimiter must be ',', ';' or a tab, got {delimiter!r}")
    names = frf.outputs + frf.inputs
    for name in names:
        if (not name or any(ch in name for ch in ",[]\"") or _BREAK.search(name)
                or name != name.strip()):
            raise ValueError(f"signal name {name!r} cannot appear in a CSV header H[out,in] "
                             "(not empty; no commas, brackets, quotes, newlines or other line "
                             "breaks, or edge spaces)")
    # read_csv takes the delimiter from the header: ';' if it holds one, else a tab, else ','
    detected = _detect_delimiter(delimiter + "".join(names))
    if detected != delimiter:
        name = next(n for n in names if detected in n)
        raise ValueError(f"signal name {name!r} holds {detected!r}, which load() would take for "
                         f"the delimiter of a CSV file written with delimiter={delimiter!r}; "
                         f"rename the signal or pass delimiter={detected!r}")
    a_name, b_name = {"reim": ("Re", "Im"), "magphase": ("Mag", "Phase_deg")}[form]
    header = ["freq_hz"]
    columns = [frf.freq]
    for a, o in enumerate(frf.outputs):
        for b, i in enumerate(frf.inputs):
            h = frf.H[a, b]
            header += [f"{a_name} H[{o},{i}]", f"{b_name} H[{o},{i}]"]
            if form == "reim":
                columns += [h.real, h.imag]
            else:
                mag = np.abs(h)
                if not np.isfinite(mag).all():  # |H| above the largest float64: "inf"
                    k = int(np.argmin(np.isfinite(mag)))
                    raise ValueError(
                        f"form='magphase' cannot store |H[{o},{i}]| at {frf.freq[k]:g} Hz: it "
                        "exceeds the largest float64 (the file would hold 'inf', which load() "
                        "refuses); use form='reim', which is exact")
                columns += [mag, np.rad2deg(np.angle(h))]
            if frf.std is not None:
                header.append(f"Std H[{o},{i}]")
                columns.append(frf.std[a, b])
    if frf.coherence is not None:
        for a, o in enumerate(frf.outputs):
            header.append(f"Coh[{o}]")
            columns.append(frf.coherence[a])
    table = np.stack(columns, axis=1)
    buf = io.StringIO()
    buf.write(f"# frfdecouple FRF: freq in Hz; H[output,input] as {a_name}/{b_name} columns\n")
    writer = csv.writer(buf, delimiter=delimiter, lineterminator="\n")
    writer.writerow(header)
    for row in table:
        writer.writerow([repr(float(v)) for v in row])
    with atomic_path(path) as tmp:
        Path(tmp).write_text(buf.getvalue(), encoding="utf-8")
