"""Compute docs/validation_loops.md: how fast can independent loops be made with each decoupler.

For each decoupler, loops are designed by ``design_loops`` at every bandwidth
of a stated scan (the same on every channel, phase margin 45 deg) and checked
on the raw plant by ``check_loops``; ``max_certified_bandwidth`` reports the
highest bandwidth up to which every scanned one is certified, and the same
for stable. Run ``python examples/validation_loops.py [OUT_DIR]`` (default:
the repository's docs/); tests/test_validation_loops_page.py reruns it and
compares every number with the committed page.
"""

from __future__ import annotations

if __name__ == "__main__":  # rerun under the pages' pinned numerics, before numpy loads
    import _pinned

    _pinned.pin()

import sys
from dataclasses import dataclass
from pathlib import Path

import _pinned  # examples/_pinned.py: the pages' pinned numerics
import numpy as np

import frfdecouple as fd

ROOT = Path(__file__).resolve().parent.parent
#: The beam-tank band of interest (Hz), as in docs/validation.md.
BEAM_BAND = (1.0, 60.0)
#: The bandwidths scanned on the beam-tank data (Hz).
BEAM_SCAN = np.round(np.geomspace(0.5, 40.0, 14), 3)
#: The AVIS-like band of interest (Hz) and its grid: 0.05 Hz bins from 0.05 to 500 Hz, fine
#: enough for the lightly damped suspension modes (1-5 Hz) that a 0.25 Hz grid cannot follow.
AVIS_BAND = (0.5, 200.0)
AVIS_GRID = {"f_min": 0.05, "f_max": 500.0, "n_freq": 10_000}
#: The bandwidths scanned on the AVIS-like plant (Hz).
AVIS_SCAN = np.round(np.geomspace(5.0, 100.0, 12), 3)
AVIS_SEED = 0


#: The bandwidths at which each decoupler's verdict is spelled out below the table (Hz).
BEAM_EXAMPLE_BW = 10.0
AVIS_EXAMPLE_BW = 40.0


@dataclass(frozen=True)
class Row:
    plant: str
    method: str
    scan: fd.BandwidthScan | None
    why: str = ""
    example: str = ""


def _example(frf: fd.FRF, d: fd.Decoupling, bw: float) -> str:
    """The verdict at one bandwidth, with the reason when it is not certified."""
    des = fd.design_loops(d, bw)
    refused = [f"c{i + 1}" for i, ok in enumerate(des.feasible) if not ok]
    chk = fd.check_loops(frf, des)
    text = f"{chk.verdict}"
    if refused:
        text += f"; refused channels {', '.join(refused)}"
    if chk.stable is None and chk.reason:
        text += f"; Nyquist: {chk.reason}"
    if not chk.certified:
        text += f"; certificate: {chk.certificate_reason}"
    return text


def _row(plant: str, name: str, frf: fd.FRF, d: fd.Decoupling, scan: np.ndarray,
         bw: float) -> Row:
    return Row(plant, name, fd.max_certified_bandwidth(frf, d, scan), example=_example(frf, d, bw))


def _f0(band: tuple[float, float]) -> float:
    return float(np.sqrt(band[0] * band[1]))


def beam_rows() -> list[Row]:
    frf = fd.examples.beam_tank()
    P = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)
    decs = {
        "raw": fd.apply(frf, np.eye(2), np.eye(2), method="none"),
        "symmetric/antisymmetric": fd.apply(frf, P, P, method="symmetric"),
        "tensor": fd.decouple(frf, band=BEAM_BAND),
        "robust": fd.robust_decouple(frf, band=BEAM_BAND).best,
        f"robust, loops at {BEAM_EXAMPLE_BW:g} Hz": fd.robust_decouple(
            frf, band=BEAM_BAND, criterion="loops", bandwidth=BEAM_EXAMPLE_BW).best,
        "svd": fd.svd_decouple(frf, _f0(BEAM_BAND)),
        "static": fd.static_decouple(frf, _f0(BEAM_BAND)),
    }
    return [_row("beam-tank", name, frf, d, BEAM_SCAN, BEAM_EXAMPLE_BW)
            for name, d in decs.items()]


def avis_rows() -> list[Row]:
    a = fd.examples.avis_like(seed=AVIS_SEED, **AVIS_GRID)
    frf = a.frf
    decs = {
        "kinematic": fd.apply(frf, a.Ty_kinematic, a.Tu_kinematic, method="kinematic"),
        "tensor": fd.decouple(frf, band=AVIS_BAND),
        "robust": fd.robust_decouple(frf, band=AVIS_BAND).best,
        f"robust, loops at {AVIS_EXAMPLE_BW:g} Hz": fd.robust_decouple(
            frf, band=AVIS_BAND, criterion="loops", bandwidth=AVIS_EXAMPLE_BW).best,
        "svd": fd.svd_decouple(frf, _f0(AVIS_BAND)),
    }
    rows = [Row("AVIS-like", "raw", None, "not defined: the raw plant is 6 x 8")]
    rows += [_row("AVIS-like", name, frf, d, AVIS_SCAN, AVIS_EXAMPLE_BW)
             for name, d in decs.items()]
    rows.append(Row("AVIS-like", "static", None, "not defined: static_decouple needs a square "
                    "plant"))
    return rows


def _hz(v: float | None) -> str:
    return "none" if v is None else f"{v:g}"


def _iso(v: tuple[float, ...]) -> str:
    return ", ".join(f"{b:g}" for b in v) if v else "-"


def render(rows: list[Row], fig: str) -> str:
    L = ["# Validation: how fast can the loops be made, one by one?", ""]
    L.append("Computed by `examples/validation_loops.py`; the numbers are checked against the "
             "code by `tests/test_validation_loops_page.py`. Method: "
             "[method, section 8](method.md#8-loops-and-stability).")
    L.append("")
    L.append("For each decoupler, one SISO loop per decoupled channel is tuned by "
             "`design_loops` on the measured diagonal at each bandwidth of the scan (the same "
             "target on every channel, phase margin 45 deg, integral action where the channel "
             "has no zero at DC), and the closed MIMO loop is judged on the raw, coupled plant by "
             "`check_loops`. *Certified* means the independence certificate holds (plant stable, "
             "every SISO loop stable by its own Nyquist verdict on the data, rho(E T~) < 1 at "
             "every grid frequency); *stable* is the generalized Nyquist verdict on the data. "
             "The highest figures are those up to which every scanned bandwidth passes; "
             "bandwidths that pass above them are listed as isolated. A bandwidth where a "
             "channel's crossover is refused (not enough phase within one lead, poor coherence) "
             "or where the verdict is undetermined counts as failing.")
    L.append("")
    L.append(f"Scans: beam-tank {', '.join(f'{b:g}' for b in BEAM_SCAN)} Hz; AVIS-like "
             f"{', '.join(f'{b:g}' for b in AVIS_SCAN)} Hz.")
    L.append("")
    L.append("| plant | decoupler | highest certified (Hz) | highest stable (Hz) | isolated "
             "certified | isolated stable | designed / undetermined |")
    L.append("|---|---|---|---|---|---|---|")
    for r in rows:
        if r.scan is None:
            L.append(f"| {r.plant} | {r.method} | {r.why} | | | | |")
            continue
        s = r.scan
        und = sum(1 for v in s.stable if v is None)
        L.append(f"| {r.plant} | {r.method} | {_hz(s.highest_certified)} | "
                 f"{_hz(s.highest_stable)} | {_iso(s.isolated_certified)} | "
                 f"{_iso(s.isolated_stable)} | {int(s.designed.sum())} of {s.bandwidths.size} "
                 f"/ {und} |")
    L.append("")
    L.append(f"Each decoupler's verdict spelled out at one bandwidth (beam-tank "
             f"{BEAM_EXAMPLE_BW:g} Hz, AVIS-like {AVIS_EXAMPLE_BW:g} Hz):")
    L.append("")
    for r in rows:
        if r.example:
            L.append(f"- {r.plant}, {r.method}: {r.example}")
    L.append("")
    L.append("Reading the table. On the beam-tank data the coherence is poor below about "
             "1.6 Hz and above about 300 Hz (the sweep's range), so those bins are left out and "
             "the verdict must be closed inside 1.6-300 Hz: where the loop is still large at "
             "either end, or a channel's crossover is refused, the answer is undetermined or "
             "not designed, not a guess. The AVIS-like plant is simulated with 0.05 Hz bins "
             "down to 0.05 Hz so that its suspension modes and the geophones' zero at DC are "
             "resolved.")
    L.append("")
    L.append("The rows *robust, loops at ... Hz* are the robust search scored by the loop "
             "certificate (`robust_decouple(..., criterion=\"loops\", bandwidth=...)`, "
             "[method, section 8](method.md#8-loops-and-stability)): each candidate gets the "
             "loops of `design_loops` at that one bandwidth and the candidate whose loops "
             "certify with the largest margin is kept (else the largest smallest margin); the "
             "decoupler so chosen is then scanned like the others.")
    L.append("")
    L.append(f"![certificate margin of each decoupler's loops on the AVIS-like plant at "
             f"{AVIS_SCAN[4]:g} Hz](figures/{fig})")
    L.append("")
    L.append("*AVIS-like plant (seed 0), loops at "
             f"{AVIS_SCAN[4]:g} Hz: the certificate margin 1 - rho(E T~) against frequency for "
             "each decoupler; the certificate needs it above 0 everywhere.*")
    L.append("")
    return "\n".join(L)


def _figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = fd.examples.avis_like(seed=AVIS_SEED, **AVIS_GRID)
    decs = {
        "kinematic": fd.apply(a.frf, a.Ty_kinematic, a.Tu_kinematic),
        "tensor": fd.decouple(a.frf, band=AVIS_BAND),
        "svd": fd.svd_decouple(a.frf, _f0(AVIS_BAND)),
    }
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    bw = float(AVIS_SCAN[4])
    for name, d in decs.items():
        chk = fd.check_loops(a.frf, fd.design_loops(d, bw))
        ax.semilogx(chk.freq, chk.margin, lw=1.0, label=f"{name} ({chk.verdict})")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylim(-1.0, 1.05)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("1 - rho(E T~)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(out_dir: str | Path | None = None) -> Path:
    out = Path(out_dir) if out_dir is not None else ROOT / "docs"
    (out / "figures").mkdir(parents=True, exist_ok=True)
    fig = "validation_loops_margin.png"
    rows = beam_rows() + avis_rows()
    _figure(out / "figures" / fig)
    page = out / "validation_loops.md"
    page.write_text(render(rows, fig).rstrip("\n") + "\n\n" + _pinned.NOTE + "\n",
                    encoding="utf-8")
    return page


if __name__ == "__main__":
    print(main(sys.argv[1] if len(sys.argv) > 1 else None))
