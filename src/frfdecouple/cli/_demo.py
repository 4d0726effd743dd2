"""The demo's jobs: each writes its files into the demo folder and prints its summary."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ..analysis import check_loops, design_loops
from ..decoupling import apply, decouple, robust_decouple
from ..examples import avis_like, beam_tank, paper_example
from ..interaction import interaction_bound, interaction_summary
from ..io import atomic_path
from ..preprocessing import Butterworth
from ..presentation import plot_bode_matrix, plot_loops, report
from ..solver import congruence

__all__ = ["paper_demo", "real_data_demo", "DEMO_FILES"]

#: Every file the demo writes into its folder (``--quick``: the ``paper_`` ones). A rerun
#: replaces these and nothing else: files of the user's own in the folder are kept.
DEMO_FILES = ("paper_result.json", "paper_bode.png", "paper_loops.png", "paper_report.html",
              "beam_tank_result.json", "beam_tank_bode.png", "beam_tank_report.html",
              "beam_tank_summary.json", "avis_like_result.json", "avis_like_bode.png")


def _savefig(fig, path: Path) -> None:  # type: ignore[no-untyped-def]
    from ._common import save_figure

    save_figure(fig, path)


#: Crossover (Hz) of the loops the demo designs on the published example.
PAPER_BANDWIDTH = 20.0


def paper_demo(out: Path) -> None:
    """The published 2x2 simulation: recovered Ty, Tu and the off-diagonal level."""
    import matplotlib

    matplotlib.use("Agg")

    ex = paper_example()
    dec = decouple(ex.frf)
    print("=" * 78)
    print("Published simulation (2x2, s1 ~ 10 Hz, s2 ~ 100 Hz, mixed by the paper's Ty, Tu)")
    print("=" * 78)
    print(dec.summary())
    cy = congruence(ex.Ty, dec.Ty)
    cu = congruence(ex.Tu.T, dec.Tu.T)
    print(f"  congruence with the published Ty: 1 - {1 - cy:.1e}; with Tu^T: 1 - {1 - cu:.1e}")
    dec.save(out / "paper_result.json")
    p = plot_bode_matrix([ex.frf, dec.decoupled], labels=["coupled H", "pinv(Ty) H pinv(Tu)"],
                            phase=False, emphasize_diagonal=True,
                            title="Published example: before / after tensor decoupling")
    _savefig(p.figure, out / "paper_bode.png")
    # the engineer's next step: one SISO loop per decoupled channel, checked on the coupled plant
    design = design_loops(dec, PAPER_BANDWIDTH)
    check = check_loops(ex.frf, design)
    print(f"  loops at {PAPER_BANDWIDTH:g} Hz, designed channel by channel on the decoupled plant:")
    print("  " + check.summary().replace("\n", "\n  "))
    lp = plot_loops(check, design, title=f"Published example: loops at {PAPER_BANDWIDTH:g} Hz")
    _savefig(lp.figure, out / "paper_loops.png")
    _report(ex.frf, out / "paper_report.html", title="Published 2x2 simulation", band=None,
            bandwidth=PAPER_BANDWIDTH)


def _report(frf, path: Path, *, title: str, band, **kwargs) -> None:  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report(frf, path, title=title, band=band, force=True,
               methods=("robust", "tensor", "svd", "static", "none"), **kwargs)


def real_data_demo(out: Path) -> None:
    """The measured beam-tank data and the AVIS-like benchmark."""
    _beam_tank_demo(out)
    _avis_demo(out)


def _beam_tank_demo(out: Path) -> None:
    print()
    print("=" * 78)
    print("Measured beam-tank data (2x2, real records; BSD-2-Clause, see the README)")
    print("=" * 78)
    frf = beam_tank()
    print(frf)
    band = (1.0, 60.0)
    print("\nRaw plant over 1-60 Hz (the band where the repeated runs agree and the paper's "
          "weighting band):")
    print(interaction_summary(frf, band=band).table())
    P = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sym = apply(frf, P, P, band=band, method="sym/antisym")
        search = robust_decouple(frf, band=band)
        print("\nCandidate table (robust_decouple):")
        print(search.table())
        dec = search.best
    print()
    print(dec.summary())
    rows = []
    for name, d in (("raw", apply(frf, np.eye(2), np.eye(2), band=band, method="none")),
                    ("sym/antisym P", sym), (f"tensor ({dec.method})", dec)):
        s = d.diagnostics.interaction_after
        if s is None:
            continue
        rb = s.stats["interaction_bound"]
        gr = s.stats["gershgorin_row"]
        rows.append((name, rb.median, rb.p90, gr.median, gr.p90))
    print("\n  1-60 Hz            rho(|E|) median   p90    Gershgorin row median   p90")
    for name, a, b, c, e in rows:
        print(f"  {name:<18} {a:12.3f} {b:8.3f} {c:18.3f} {e:9.3f}")
    dec.save(out / "beam_tank_result.json")
    p = plot_bode_matrix(
        [frf, sym.decoupled, dec.decoupled],
        labels=["raw", "sym/antisym P", "tensor"], band=band, emphasize_diagonal=True,
        title="Beam-tank: raw, symmetric/antisymmetric and tensor decoupling")
    _savefig(p.figure, out / "beam_tank_bode.png")
    _report(frf, out / "beam_tank_report.html", title="Measured beam-tank data", band=band)
    keys = ("method", "rho_median", "rho_p90", "gersh_row_median", "gersh_row_p90")
    with atomic_path(out / "beam_tank_summary.json") as tmp:
        tmp.write_text(json.dumps([dict(zip(keys, r, strict=True)) for r in rows], indent=2))


def _avis_demo(out: Path) -> None:
    print()
    print("=" * 78)
    print("AVIS-like benchmark (simulated 6x8 vibration isolation system)")
    print("=" * 78)
    av = avis_like(seed=0)
    band = (1.0, 60.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dec = decouple(av.frf, band=band, integrator=1,
                          weighting=Butterworth(order=5, low=0.5, high=60.0))
        kin = apply(av.frf, av.Ty_kinematic, av.Tu_kinematic, band=band, method="kinematic")
    print(dec.summary())
    for name, d in (("kinematic", kin), ("tensor", dec)):
        b = interaction_bound(d.decoupled.band(*band))
        print(f"  {name:<10} median rho(|E|) over 1-60 Hz: {float(np.median(b)):.4f}")
    dec.save(out / "avis_like_result.json")
    p = plot_bode_matrix([kin.decoupled, dec.decoupled], labels=["kinematic", "tensor"],
                            band=band, emphasize_diagonal=True,
                            title="AVIS-like: kinematic vs tensor decoupling")
    _savefig(p.figure, out / "avis_like_bode.png")
