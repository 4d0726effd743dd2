"""Pack the four beam-tank runs into ``src/frfdecouple/examples/_data/beam_tank.npz`` losslessly.

Usage: ``python tools/pack_beam_tank.py [SOURCE_DIR]`` (default ``../shared/data/beam-tank``).

The arrays are stored as the original float64 values (``np.savez_compressed``,
deflate). Identical arrays are stored once: the time stamps are the same in all
four files and the input signals are bit-identical between the two repeats of
each excitation. The script checks that every array of every run is
reconstructed bit-exactly and prints the SHA-256 of each original array (the
values kept in ``frfdecouple/examples/_beam_tank.py``).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import scipy.io as sio

RUNS = ("symexc_1", "symexc_2", "asymexc_1", "asymexc_2")
ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "src" / "frfdecouple" / "examples" / "_data" / "beam_tank.npz"


def main(source: Path) -> None:
    data = {}
    for run in RUNS:
        mat = sio.loadmat(source / f"{run}.mat")
        # C order: the two input channels interleave, which deflate compresses far better
        data[run] = {k: np.ascontiguousarray(mat[k]) for k in ("times", "inputvalues",
                                                               "outputvalues")}
        for k, v in data[run].items():
            if v.dtype != np.float64:
                raise SystemExit(f"{run}.{k} is {v.dtype}, expected float64")
    times = data[RUNS[0]]["times"]
    arrays = {"times": times}
    for run in RUNS:
        if not np.array_equal(data[run]["times"], times):
            raise SystemExit(f"{run}: times differ from {RUNS[0]}; store them per run")
        exc = run.split("_")[0]
        key = f"inputvalues_{exc}"
        if key in arrays:
            if not np.array_equal(arrays[key], data[run]["inputvalues"]):
                raise SystemExit(f"{run}: inputs differ from the other {exc} run")
        else:
            arrays[key] = data[run]["inputvalues"]
        arrays[f"outputvalues_{run}"] = data[run]["outputvalues"]
    np.savez_compressed(TARGET, **arrays)
    with np.load(TARGET, allow_pickle=False) as back:
        for run in RUNS:
            exc = run.split("_")[0]
            got = {"times": back["times"], "inputvalues": back[f"inputvalues_{exc}"],
                   "outputvalues": back[f"outputvalues_{run}"]}
            for k, v in data[run].items():
                g = got[k]
                if g.dtype != v.dtype or g.shape != v.shape or g.tobytes() != v.tobytes():
                    raise SystemExit(f"{run}.{k} not reproduced bit-exactly")
                print(f'    "{run}:{k}": "{hashlib.sha256(v.tobytes()).hexdigest()}",')
    print(f"wrote {TARGET} ({TARGET.stat().st_size / 1e6:.2f} MB); all arrays bit-exact")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "data" / "beam-tank")
