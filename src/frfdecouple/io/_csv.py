"""CSV FRF files: one row per frequency, one column pair per output/input pair.

The layout (``docs/formats.md``)::

    # frfdecouple FRF: freq in Hz; H[output,input] as Re/Im columns
    freq_hz,"Re H[y1,u1]","Im H[y1,u1]","Re H[y1,u2]","Im H[y1,u2]",...
    1.0,0.25,-0.5,...

* Lines starting with ``#`` and blank lines are ignored.
* The first column is the frequency in Hz, headed ``freq_hz`` (``freq``,
  ``f``, ``frequency``, ``hz`` and ``... [Hz]`` variants are accepted).
* Every other column is ``<part> H[<output>,<input>]`` with ``<part>`` one of
  ``Re``/``Im`` (real and imaginary part), ``Mag``/``Phase_deg`` (magnitude
  and phase in degrees), ``Mag_dB``/``Phase_deg`` (``20 log10 |H|``),
  ``Std`` (standard deviation of the entry, optional), or the column is
  ``Coh[<output>]`` (multiple coherence, optional). Case and the spaces
  around the part are free. Each pair must appear with one complete
  representation; pairs may come in any order; outputs and inputs are
  ordered by first appearance.
* The header cells contain a comma, so a writer quotes them (standard CSV,
  as spreadsheets do); unquoted ``Re H[y1,u1]`` cells are re-joined too.
* The delimiter is ``,`` (``;`` or a tab are detected from the header, or
  pass ``delimiter=``); the decimal mark is ``.``.

Writing uses the shortest representation that round-trips float64
(``repr``), so ``form="reim"`` is exact; ``form="magphase"`` is exact to
rounding (about 1e-15 relative).
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np

from ..data._frf import FRF
from ._atomic import atomic_path
from ._checks import check_input_file, frf_or_error

__all__ = ["read_csv", "write_csv", "FREQ_HEADERS"]

#: Accepted headers of the frequency column (case-insensitive).
FREQ_HEADERS = ("freq_hz", "freq", "f", "f_hz", "frequency", "frequency_hz", "hz",
                "freq [hz]", "f [hz]", "frequency [hz]", "freq (hz)", "frequency (hz)")
_PAIR = re.compile(r"^\s*(re|im|mag|mag_db|phase_deg|std)\s*H\s*\[\s*([^,\[\]]+?)\s*,"
                   r"\s*([^,\[\]]+?)\s*\]\s*$", re.IGNORECASE)
_COH = re.compile(r"^\s*coh\s*\[\s*([^,\[\]]+?)\s*\]\s*$", re.IGNORECASE)
_FORMS = {"reim": ("re", "im"), "magphase": ("mag", "phase_deg")}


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


def read_csv(path: str | os.PathLike[str], *, delimiter: str | None = None) -> FRF:
    """Read an FRF from a CSV file in the documented layout (see the module notes)."""
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise ValueError(f"delimiter must be a single character, got {delimiter!r}")
    p = check_input_file(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not a UTF-8 text (CSV) file ({exc})") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{str(p)!r} holds no header and no data (only comments or blanks)")
    delim = delimiter or _detect_delimiter(lines[0][1])
    rows = list(csv.reader(io.StringIO("\n".join(line for _, line in lines)), delimiter=delim))
    header = [c.strip() for c in rows[0]]
    if delim == ",":
        header = _merge_brackets(header)
    if header[0].lower() not in FREQ_HEADERS:
        raise ValueError(f"{str(p)!r}: the first column must be the frequency in Hz headed "
                         f"'freq_hz', got {header[0]!r}")
    # column roles
    outputs: list[str] = []
    inputs: list[str] = []
    cols: dict[tuple[str, str], dict[str, int]] = {}
    coh_cols: dict[str, int] = {}
    for c, name in enumerate(header[1:], 1):
        m = _PAIR.match(name)
        if m is not None:
            part, o, i = m.group(1).lower(), m.group(2), m.group(3)
            entry = cols.setdefault((o, i), {})
            if part in entry:
                raise ValueError(f"{str(p)!r}: column {name!r} appears twice")
            entry[part] = c
            if o not in outputs:
                outputs.append(o)
            if i not in inputs:
                inputs.append(i)
            continue
        m = _COH.match(name)
        if m is not None:
            coh_cols[m.group(1)] = c
            continue
        raise ValueError(f"{str(p)!r}: column {c + 1} header {name!r} is not 'Re H[out,in]', "
                         "'Im H[out,in]', 'Mag H[out,in]', 'Mag_dB H[out,in]', "
                         "'Phase_deg H[out,in]', 'Std H[out,in]' or 'Coh[out]'")
    if not cols:
        raise ValueError(f"{str(p)!r}: no H[out,in] columns after the frequency column")
    for (o, i), parts in cols.items():
        keys = set(parts) - {"std"}
        if keys not in ({"re", "im"}, {"mag", "phase_deg"}, {"mag_db", "phase_deg"}):
            raise ValueError(f"{str(p)!r}: H[{o},{i}] has columns {sorted(parts)}; it needs "
                             "Re and Im, or Mag and Phase_deg, or Mag_dB and Phase_deg")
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
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise ValueError(f"{str(p)!r} line {line_no}, column {header[c]!r}: {cell!r} is "
                                 "not a number (the decimal mark is '.')") from None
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
                H[a, b] = mag * np.exp(1j * np.deg2rad(data[:, parts["phase_deg"]]))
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
