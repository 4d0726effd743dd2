"""The "Untrusted files" sections of docs/errors.md (rendered by tests/test_bad_input.py).

The campaign's counts come from ``tests/data/fuzz/campaign.json``, which
``make fuzz`` writes; the measurements below were taken as stated.
"""

from __future__ import annotations

import json
from pathlib import Path

CAMPAIGN = Path(__file__).resolve().parents[1] / "data" / "fuzz" / "campaign.json"

GUARANTEE = """\
## Untrusted files

**The guarantee.** For any sequence of bytes given as any supported input (FRF files:
MAT v4/v5/v7/v7.3, NPZ, CSV, UFF 58; time-record files for `estimate`; result JSON and
NPZ for `load_decoupling` and `export`), the library either reads it or raises
`ValueError` (`TypeError` for a variable of the wrong kind, `FileNotFoundError` /
`IsADirectoryError` for a missing path) whose message names the file and says what is
wrong; the command line exits with status 2 and one `error:` line. No input crashes the
calling process, hangs it, or makes it allocate more than `max_bytes`.

How each format is held to it:

| input | checked before parsing | then |
|---|---|---|
| MAT v4 | every 20-byte matrix header: type code, sizes inside the file, declared bytes | SciPy reads the checked file |
| MAT v5/v7 | every data element (`io/_matwalk.py`): tags inside their matrix, flags/dimensions/name types and sizes, numeric data of a numeric type and exactly `prod(dims)` items, cells and structs as many matrices as declared, nesting <= 32, at most 64 dimensions and 100,000 matrices (variables, cells, struct fields; each a Python object in SciPy's reader); compressed variables inflated here in one call bounded by `max_bytes` | SciPy reads an uncompressed image of the checked variables; sparse, object, function-handle and opaque variables become placeholders and never reach SciPy |
| MAT v7.3 (HDF5) | the file is parsed in a child process (`io/_sandbox.py`: a spare child forked from a small server that runs `io/_h5child.py`, which imports NumPy and h5py only, never SciPy or the rest of frfdecouple; address space limited to 3 x `max_bytes` + 512 MiB, 20 s + 1 s per 50 MB); in the child, external links, external storage and virtual datasets are refused (they read other local files), every dataset's declared shape x item size is counted against `max_bytes` before it is read, attributes over 64 KiB are ignored, at most 10,000 objects (each visit costs libhdf5 lookups: the bound keeps a load within seconds) and 32 levels are visited (reference cycles) | libhdf5 reads the arrays straight into a shared file this process maps (no pickling, no copy); a child that dies or overruns its time is a `ValueError` naming the file, and the next load gets a fresh child |
| NPZ | the zip directory's own size (before `zipfile` parses it) and at most 10,000 members; its declared sizes against `max_bytes`; each member's `.npy` header parsed and checked (no object dtypes, shape x item size == the member's size) before the array is allocated; only stored/deflated members | the member is read straight into the array, CRC checked |
| CSV, UFF | file size against `max_bytes` | parsed (CSV one line at a time, into one array of 8 bytes a cell; header checks linear in its length); every cell or field error names file, line and column |
| result JSON | size <= 64 MiB, nesting <= 64 levels, at most 4,000,000 values (commas, `[` and `{` counted), UTF-8 | parsed with `json`; integers over 4300 digits, NaN tokens and wrong types give the documented error |

Whatever a parser still raises on malformed bytes (`NotImplementedError`,
`zipfile.BadZipFile`, `struct.error`, `UnicodeDecodeError`, `IndexError`,
`OverflowError`, `EOFError`, `KeyError`, h5py's `OSError`/`RuntimeError`, pyuff's bare
`Exception`, `csv.Error`, `zlib.error`, `tokenize.TokenError`, `RecursionError`,
`SystemError`, `MemoryError`) becomes `ValueError: '<file>' is not a readable <format>
(corrupt or truncated? <cause>)`.

**Size limit.** `load(..., max_bytes=)`, `read_time_record(..., max_bytes=)` and
`--max-bytes N` (suffixes K, M, G, T) bound the bytes of decoded arrays and decompressed
data a file may declare, and the file's own size. The default, 2 GiB, admits the largest
benchmark plant, 64 x 64 x 10^4 complex (0.66 GB; 1 GB with its standard deviations). A
MAT, HDF5 or NPZ header declaring 10^12 elements is refused before anything of that size
is allocated (tested: under 100 MB of allocations on the way). Measured: 1 ms for MAT v5; for
v7.3 16 ms, and 0.29 s as the first v7.3 load of a process, which starts the sandbox's server
(at load average 6 on 2 cores, where the earlier forkserver, which imported the whole package
and SciPy, took 0.97 s, and 2.2 s at load average 9; see "Load time").

**The SciPy crash.** SciPy's compiled MAT v5 reader dies with a segmentation fault on a
numeric data element whose type is not numeric (`docs/scipy-loadmat-segfault.md` has a
minimal reproducer and the cause, for an upstream report). Two ways to stop it were
measured on the 190 crashers that 3,000 byte-mutated MAT v5 files gave, and on the
libhdf5 crash the first 10,000-mutant campaign found:

| defence | SciPy crashers stopped | libhdf5 crash | cost per load of a 10 MB file |
|---|---|---|---|
| element walk before SciPy | 190 of 190: 189 refused with the fault named, 1 read with its corrupt variable left out | cannot see it | below the noise on a quiet machine (MAT v5 22.4 -> 21.6 ms, compressed 83.7 -> 83.3 ms); +27 ms and +38 ms under heavy load |
| parse in a child process, RLIMIT_AS, time limit | 190 of 190 (189 child deaths reported as errors) | stopped | first load of a process +2-3 s with a multiprocessing forkserver that preloaded the package (now +0.29 s under load: a server importing NumPy and h5py only); per load, with the arrays pickled through a pipe, MAT v5 +198 ms; with them in a file mapping, v7.3 +41 ms over h5py; with a spare child already forked and libhdf5 reading into the shared file (chosen), v7.3 +34 ms over h5py at load average 6 (see "Load time") |

The combination is chosen: MAT v4/v5/v7 files are walked (every SciPy crasher stopped,
the fault named, within the load-time bound), and MAT v7.3 files are parsed in the child.
The campaign found one corrupt v7.3 mutant (in 10,000) after which a *later*, unrelated
load in the same process died with signal 11 inside h5py (`f[ref]` of a cell's object
reference); the file alone loads, and in an earlier run the crash struck the JSON reader
instead: most likely state left corrupt inside libhdf5, which no walk of the file can
prevent.

**Load time** (`tests/fuzz/bench_load.py`: main's code and this one in alternating child
processes, same run, medians of 5 x 7 loads of 10 MB files, load average 4 on 2 cores):
NPZ 10.7 -> 11.3 ms, MAT v5 22.4 -> 21.6 ms, compressed MAT v5 83.7 -> 83.3 ms: within
max(50 ms, 10 %). An earlier run at load average 12 gave +5, +27 and +38 ms.

MAT v7.3 (`tests/fuzz/bench_v73.py`: the multiprocessing-forkserver sandbox and this one in
alternating fresh processes, 7 rounds, medians of 15 paired loads of the same 10 MB file; the
machine was shared with other jobs, load average 6-7 on 2 cores, so every figure is
inflated): h5py reading it directly 28-31 ms; `frfdecouple.load` 95.7 ms before (67.9 ms over
h5py), 60.7 ms now (34.1 ms over h5py: within the 50 ms asked); the same reader without the
child 25.9 ms. Refusing the 10^12 header: 28.8 -> 16.0 ms, and as the first v7.3 load of a
process 0.97 -> 0.29 s. At load average 9: overhead 128.8 -> 32.4 ms, first load 2.16 ->
0.53 s; at load average 2, before this change, the overhead was 41 ms.

On the quiet machine (load average 0.9, the same script, 1087a27's code against this one,
2026-12-16): h5py directly 15.1 ms; `frfdecouple.load` 51.8 -> 40.6 ms (36.7 -> 25.2 ms over
h5py); refusing the 10^12 header 15.6 -> 8.4 ms, and as the first v7.3 load of a process
0.58 -> 0.24 s.
"""


def render(campaign: dict | None = None) -> str:
    """The two sections: the guarantee, and the campaign's counts (if it has been run)."""
    if campaign is None and CAMPAIGN.exists():
        campaign = json.loads(CAMPAIGN.read_text(encoding="utf-8"))
    out = [GUARANTEE, "## Fuzzing campaign", ""]
    out.append(
        "`tests/fuzz/fuzz_harness.py` mutates small valid seeds it writes itself, with mutators "
        "that know each format: `.npy` headers and payloads inside re-zipped NPZ members; MAT "
        "v5 tags, dimensions and payloads, also inside inflated-and-recompressed variables; "
        "MAT v4 headers; HDF5 metadata (object headers, heaps, B-trees: every byte outside "
        "the raw data); CSV cells, rows and headers; UFF fields and lines; JSON values and "
        "nesting; plus byte flips, truncations, insertions and duplications. A persistent "
        "worker process loads each mutant and is restarted after a crash or a hang (over "
        "20 s), so either is a recorded failure. \"Decoded\" is the share of mutants that "
        "got past the container checks to array decoding (SciPy or h5py reading arrays, "
        "NPZ members read, CSV rows or UFF records parsed, JSON parsed)."
    )
    out.append("")
    out.append("`make test` runs 300 mutants per format (`tests/fuzz/test_fuzz.py`, marked "
               "`slow`). `make fuzz` runs 10,000 per format through the worker, then, where "
               "`atheris` installs (it does for CPython 3.11 here), a coverage-guided "
               "campaign of 10,000 executions per format (`tests/fuzz/atheris_target.py`: "
               "libFuzzer keeps the inputs reaching new code of the instrumented library, and "
               "its mutations are the same structure-aware mutators), one child per format, "
               "restarted after a finding.")
    out.append("")
    if campaign is None:
        out.append("The campaign has not been run on this checkout (`make fuzz`).")
        return "\n".join(out) + "\n"
    fmts = campaign["formats"]
    total = sum(v["mutants"] for v in fmts.values())
    bad = sum(v.get(k, 0) for v in fmts.values() for k in ("unexpected", "crash", "hang"))
    out.append(f"Last run: {campaign['per_format']:,} mutants per format, seed "
               f"{campaign['seed']}, {total:,} in all, {campaign['duration_s']} s on 2 shared "
               f"cores (beside the coverage-guided campaign); {bad} failures.")
    out.append("")
    out.append("| format | mutants | loaded | refused | unexpected / crash / hang | decoded |")
    out.append("|---|---|---|---|---|---|")
    for name, v in fmts.items():
        fails = f"{v.get('unexpected', 0)} / {v.get('crash', 0)} / {v.get('hang', 0)}"
        out.append(f"| {name} | {v['mutants']:,} | {v.get('ok', 0):,} | "
                   f"{v.get('refused', 0):,} | {fails} | {v['decoded_share']:.0%} |")
    out.append("")
    ath = campaign.get("atheris")
    if ath:
        found = sum(len(v["findings"]) for v in ath.values())
        out.append(f"Coverage-guided (atheris): {campaign.get('atheris_duration_s', '?')} s; "
                   f"{found} findings.")
        out.append("")
        out.append("| format | executions | coverage (edges) | findings |")
        out.append("|---|---|---|---|")
        for name, v in ath.items():
            out.append(f"| {name} | {v['runs']:,} | {v['coverage']} | {len(v['findings'])} |")
        out.append("")
        out.append("For MAT v7.3 the parsing runs in the child process, outside libFuzzer's "
                   "view: its coverage counts the parent's side only, so that campaign is "
                   "guided little beyond the mutators' structure.")
        out.append("")
    out.append("What the campaigns found, each minimised or kept under `tests/data/fuzz/` with a "
               "regression test that it now gives a clean error:")
    out.append("")
    for line in FINDINGS + campaign.get("findings", []):
        out.append(f"- {line}")
    return "\n".join(out) + "\n"


FINDINGS = [
    "MAT v5, before this work: `scipy.io.loadmat` segfaults (signal 11, sometimes 7) on a "
    "numeric element of a non-numeric data type, uncompressed or compressed "
    "(`mat5-real-part-type-*.mat`, `mat5z-real-part-type-0.mat`, "
    "`mat5-crash-in-dropped-variable.mat`).",
    "NPZ: a names array (`inputs`/`outputs`) holding code points beyond Unicode raised "
    "`SystemError` from NumPy (`npz-name-beyond-unicode.npz`); now refused by name.",
    "MAT v7.3: one mutant left libhdf5 corrupt so that a later load died (signal 11); not "
    "reproducible alone, so no file is kept; v7.3 files are parsed in a child since.",
    "JSON (first campaign, same worker, after the v7.3 mutants): a 1000-deep array died "
    "with signal 11; alone it gives the documented error; most likely the same libhdf5 "
    "state (the later campaigns, with the child, saw no crash).",
]
