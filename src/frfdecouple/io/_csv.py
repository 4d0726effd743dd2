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
import logging
import os
import re
from pathlib import Path

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path
from ._checks import check_input_file, frf_or_error
from ._limits import DEFAULT_MAX_BYTES, check_max_bytes, over_limit

__all__ = ["read_csv", "write_csv", "FREQ_HEADERS"]

logger = logging.getLogger(__name__)

#: Accepted headers of the frequency column (case-insensitive).
FREQ_HEADERS = ("freq_hz", "freq", "f", "f_hz", "frequency", "frequency_hz", "hz",
                "freq [hz]", "f [hz]", "frequency [hz]", "freq (hz)", "frequency (hz)")
_PAIR = re.compile(r"^\s*(.*?)\s*H\s*\[\s*([^,\[\]]+?)\s*,\s*([^,\[\]]+?)\s*\]\s*$",
                   re.IGNORECASE)
_COH = re.compile(r"^\s*coh\s*\[\s*([^,\[\]]+?)\s*\]\s*$", re.IGNORECASE)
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


def _merge_brackets(cells: list[str]) -> list[str]:
    """Re-join cells split at the comma inside an unquoted ``H[out,in]``."""
    out: list[str] = []
    for cell in cells:
        if out and out[-1].count("[") > out[-1].count("]"):
            out[-1] = out[-1] + "," + cell
        else:
            out.append(cell)
    return out


def _detect_delimiter(header: str) -> str:
    if ";" in header:
        return ";"
    if "\t" in header:
        return "\t"
    return ","


def _find_header(lines: list[tuple[int, str]], delimiter: str | None) -> int:
    """Index in ``lines`` of the header row: the first whose first cell is a frequency header."""
    for k, (_, line) in enumerate(lines):
        delim = delimiter or _detect_delimiter(line)
        first = next(csv.reader([line], delimiter=delim), [""])
        if first and first[0].strip().lower() in FREQ_HEADERS:
            return k
    return -1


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
        raise ValueError(f"{str(p)!r} is not a UTF-8 text (CSV) file ({exc})") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{str(p)!r} holds no header and no data (only comments or blanks)")
    start = _find_header(lines, delimiter)
    if start < 0:
        first = lines[0][1].strip()
        raise ValueError(f"{str(p)!r}: no header row whose first column is the frequency in Hz "
                         f"headed 'freq_hz' (or {list(FREQ_HEADERS[1:4])} ...); first row "
                         f"{first[:60]!r}")
    if start:
        logger.info("%s: skipped %d preamble line(s) before the header on line %d", p, start,
                    lines[start][0])
        lines = lines[start:]
    delim = delimiter or _detect_delimiter(lines[0][1])
    if decimal == "," and delim == ",":
        raise ValueError(f"{str(p)!r}: decimal=',' needs a delimiter other than ',' but the "
                         "header is comma-separated; pass delimiter=")
    rows = list(csv.reader(io.StringIO("\n".join(line for _, line in lines)), delimiter=delim))
    header = [c.strip() for c in rows[0]]
    if delim == ",":
        header = _merge_brackets(header)
    # column roles
    outputs: list[str] = []
    inputs: list[str] = []
    cols: dict[tuple[str, str], dict[str, int]] = {}
    coh_cols: dict[str, int] = {}
    bare: dict[str, int] = {}
    for c, name in enumerate(header[1:], 1):
        m = _PAIR.match(name)
        part = _part(m.group(1)) if m is not None else None
        if m is not None and part is not None:
            o, i = m.group(2), m.group(3)
            entry = cols.setdefault((o, i), {})
            if part in entry:
                raise ValueError(f"{str(p)!r}: column {name!r} appears twice")
            entry[part] = c
            if o not in outputs:
                outputs.append(o)
            if i not in inputs:
                inputs.append(i)
            continue
        m2 = _COH.match(name)
        if m2 is not None:
            coh_cols[m2.group(1)] = c
            continue
        part = _part(name)
        if part is not None and m is None:
            if part in bare:
                raise ValueError(f"{str(p)!r}: column {name!r} appears twice")
            bare[part] = c
            continue
        hint = (" (a phase column must give its unit: 'Phase_deg' / 'Phase [deg]' or "
                "'Phase_rad' / 'Phase [rad]')" if "phase" in name.lower() else "")
        raise ValueError(f"{str(p)!r}: column {c + 1} header {name!r} is not '<part> H[out,in]' "
                         "with <part> Re, Im, Mag, Mag_dB, Phase_deg, Phase_rad or Std, nor "
                         f"'Coh[out]'{hint}")
    if bare:
        if cols or coh_cols:
            raise ValueError(f"{str(p)!r}: columns {sorted(header[c] for c in bare.values())} "
                             "name no H[out,in] entry but other columns do; name every column "
                             "'<part> H[out,in]'")
        cols[("y1", "u1")] = bare  # a single-input single-output export
        outputs, inputs = ["y1"], ["u1"]
    if not cols:
        raise ValueError(f"{str(p)!r}: no H[out,in] columns after the frequency column")
    for (o, i), parts in cols.items():
        keys = set(parts) - {"std"}
        if keys not in ({"re", "im"}, {"mag", "phase_deg"}, {"mag_db", "phase_deg"},
                        {"mag", "phase_rad"}, {"mag_db", "phase_rad"}):
            raise ValueError(f"{str(p)!r}: H[{o},{i}] has columns {sorted(parts)}; it needs "
                             "Re and Im, or Mag or Mag_dB with Phase_deg or Phase_rad")
    missing = [f"H[{o},{i}]" for o in outputs for i in inputs if (o, i) not in cols]
    if missing:
        raise ValueError(f"{str(p)!r}: the FRF matrix is incomplete: no columns for {missing[:6]}"
                         f"{' ...' if len(missing) > 6 else ''}")
    # values
    body = rows[1:]
    if not body:
        raise ValueError(f"{str(p)!r} has a header but no data rows")
    data = np.empty((len(body), len(header)))
    for r, row in enumerate(body):
        line_no = lines[r + 1][0]
        if len(row) != len(header):
            raise ValueError(f"{str(p)!r} line {line_no}: {len(row)} values, the header has "
                             f"{len(header)} columns")
        for c, cell in enumerate(row):
            text_value = cell.strip()
            if decimal == ",":
                text_value = text_value.replace(",", ".")
            try:
                data[r, c] = float(text_value)
            except ValueError:
                hint = (f" (the decimal mark is {decimal!r})" if decimal == "," or "," not in cell
                        else " (the decimal mark is '.'; pass decimal=',' for a decimal comma)")
                raise ValueError(f"{str(p)!r} line {line_no}, column {header[c]!r}: {cell!r} is "
                                 f"not a number{hint}") from None
    n = len(body)
    H = np.empty((len(outputs), len(inputs), n), dtype=complex)
    std = np.zeros(H.shape) if any("std" in v for v in cols.values()) else None
    for a, o in enumerate(outputs):
        for b, i in enumerate(inputs):
            parts = cols[(o, i)]
            if "re" in parts:
                H[a, b] = data[:, parts["re"]] + 1j * data[:, parts["im"]]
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
    return frf_or_error(p, lambda: FRF(data[:, 0], H, inputs=inputs, outputs=outputs, std=std,
                                       coherence=coherence))


def write_csv(frf: FRF, path: str | os.PathLike[str], *, form: str = "reim",
              delimiter: str = ",") -> None:
    """Write ``frf`` as CSV atomically (``form="reim"`` exact, or ``"magphase"``)."""
    if form not in _FORMS:
        raise ValueError(f"form must be one of {sorted(_FORMS)}, got {form!r}")
    if delimiter not in (",", ";", "\t"):
        raise ValueError(f"delimiter must be ',', ';' or a tab, got {delimiter!r}")
    for name in frf.outputs + frf.inputs:
        if any(ch in name for ch in ",[]\n\r\"") or name != name.strip():
            raise ValueError(f"signal name {name!r} cannot appear in a CSV header H[out,in] "
                             "(no commas, brackets, quotes, newlines or edge spaces)")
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
                columns += [np.abs(h), np.rad2deg(np.angle(h))]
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
