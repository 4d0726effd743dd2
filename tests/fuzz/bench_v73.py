"""Time MAT v7.3 loads and refusals with source trees side by side (same machine, same run).

``python tests/fuzz/bench_v73.py OLD_SRC NEW_SRC`` writes a 10 MB v7.3 FRF file
(8 x 8 x 9765 complex) and a v7.3 header declaring a 10^12-element dataset, then
in alternating fresh processes, one per tree and round, times:

- ``cold``: refusing the 10^12 header as the first v7.3 load of the process
  (the sandbox starts), and ``warm``: the median of 5 more refusals;
- ``direct``: h5py reading the file in the process (``H`` as a complex array,
  ``freq``) and building the FRF; ``load``: ``frfdecouple.load`` of the file;
  ``load-direct``: the median of the 15 paired differences (the load's overhead);
- ``in-process``: the same reader without the child (trees that have it).

Each figure is the median over the rounds (``ROUNDS``, default 5) of the
per-process medians, in ms.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, statistics, sys, time
import h5py
import numpy as np
import frfdecouple as fd
huge, big = sys.argv[1], sys.argv[2]
out = {}
def refuse():
    t0 = time.perf_counter()
    try:
        fd.load(huge)
    except ValueError as exc:
        assert "declares" in str(exc), exc
    return time.perf_counter() - t0
out["cold"] = refuse()
out["warm"] = statistics.median(refuse() for _ in range(5))
def direct():
    t0 = time.perf_counter()
    with h5py.File(big, "r") as f:
        a = f["H"][()]
        z = np.empty(a.shape, complex)
        z.real, z.imag = a["real"], a["imag"]
        fr = f["freq"][()]
    fd.FRF(fr.ravel(), z.T)
    return time.perf_counter() - t0
def via():
    t0 = time.perf_counter()
    fd.load(big)
    return time.perf_counter() - t0
direct(), via()
d, v = [], []
for _ in range(15):
    d.append(direct())
    v.append(via())
out["direct"] = statistics.median(d)
out["load"] = statistics.median(v)
out["load-direct"] = statistics.median(b - a for a, b in zip(d, v))
from frfdecouple.io import _mat, _sandbox
if hasattr(_sandbox, "_in_process"):
    _mat.run_isolated = _sandbox._in_process
    via()
    out["in-process"] = statistics.median(via() for _ in range(15))
print(json.dumps(out))
"""


def write_files(folder: Path) -> tuple[str, str]:
    import h5py
    import numpy as np

    import frfdecouple as fd

    huge = folder / "huge73.mat"
    with h5py.File(huge, "w", userblock_size=512) as f:
        ds = f.create_dataset("H", shape=(10**6, 10**6), dtype="<f8", chunks=(64, 64))
        ds.attrs["MATLAB_class"] = np.bytes_("double")
    with open(huge, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file".ljust(124, b" ") + b"\x00\x02IM")
    rng = np.random.default_rng(0)
    n = 10_000_000 // (16 * 64)
    H = rng.standard_normal((8, 8, n)) + 1j * rng.standard_normal((8, 8, n))
    big = folder / "p73.mat"
    fd.save(fd.FRF(np.linspace(1.0, 1000.0, n), H), big, version="7.3")
    return str(huge), str(big)


def main() -> None:
    trees = sys.argv[1:] or ["/work/main/src", "src"]
    rounds = int(os.environ.get("ROUNDS", "5"))
    with tempfile.TemporaryDirectory() as tmp:
        huge, big = write_files(Path(tmp))
        runs: dict[str, list[dict[str, float]]] = {t: [] for t in trees}
        for _ in range(rounds):
            for t in trees:
                env = dict(os.environ, PYTHONPATH=str(Path(t).resolve()))
                proc = subprocess.run([sys.executable, "-c", CHILD, huge, big], env=env,
                                      capture_output=True, text=True, check=False)
                if proc.returncode:
                    raise SystemExit(f"{t}: {proc.stderr[-2000:]}")
                runs[t].append(json.loads(proc.stdout))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; ms:")
    for t in trees:
        keys = runs[t][0]
        row = {k: round(statistics.median(r[k] for r in runs[t]) * 1e3, 1) for k in keys}
        print(t, row)


if __name__ == "__main__":
    main()
