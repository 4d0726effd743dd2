"""Time valid loads of ~10 MB files with two source trees (before / after), same machine, same run.

``python tests/fuzz/bench_load.py /work/main/src src`` writes the files once and
times ``frfdecouple.load`` in alternating child processes (one per tree and
round), reporting the median of each tree's per-round medians.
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
import json, sys, time
import frfdecouple as fd
paths = json.loads(sys.argv[1])
out = {}
for name, p in paths.items():
    fd.load(p)  # warm the page cache and imports
    ts = []
    for _ in range(7):
        t0 = time.perf_counter(); fd.load(p); ts.append(time.perf_counter() - t0)
    ts.sort(); out[name] = ts[len(ts) // 2]
print(json.dumps(out))
"""


def write_files(folder: Path) -> dict[str, str]:
    import numpy as np
    import scipy.io

    import frfdecouple as fd

    rng = np.random.default_rng(0)
    n = 10_000_000 // (16 * 64)  # 8 x 8 x 9765 complex = 10 MB
    f = np.linspace(1.0, 1000.0, n)
    H = rng.standard_normal((8, 8, n)) + 1j * rng.standard_normal((8, 8, n))
    frf = fd.FRF(f, H)
    files = {"npz": folder / "p.npz", "mat5": folder / "p5.mat", "mat5z": folder / "p5z.mat",
             "mat73": folder / "p73.mat"}
    fd.save(frf, files["npz"])
    scipy.io.savemat(files["mat5"], {"H": H, "freq": f}, do_compression=False)
    fd.save(frf, files["mat5z"], version="5")
    fd.save(frf, files["mat73"], version="7.3")
    return {k: str(v) for k, v in files.items()}


def main() -> None:
    trees = sys.argv[1:] or ["/work/main/src", "src"]
    rounds = 5
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_files(Path(tmp))
        sizes = {k: os.path.getsize(v) for k, v in paths.items()}
        per: dict[str, dict[str, list[float]]] = {t: {k: [] for k in paths} for t in trees}
        for _ in range(rounds):
            for t in trees:
                env = dict(os.environ, PYTHONPATH=str(Path(t).resolve()))
                proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(paths)], env=env,
                                      capture_output=True, text=True, check=False)
                if proc.returncode:
                    raise SystemExit(f"{t}: {proc.stderr[-2000:]}")
                out = proc.stdout
                for k, v in json.loads(out).items():
                    per[t][k].append(v)
    for k in paths:
        row = [f"{statistics.median(per[t][k]) * 1e3:7.1f} ms" for t in trees]
        print(f"{k:6s} {sizes[k] / 1e6:5.1f} MB  " + "  ".join(row))


if __name__ == "__main__":
    main()
