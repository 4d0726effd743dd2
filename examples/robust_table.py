"""Candidate tables of :func:`frfdecouple.robust_decouple` per validation case.

:func:`robust_section` returns the Markdown section for ``docs/validation.md``:
for the measured beam-tank data (1-60 Hz), the AVIS-like benchmark (several
seeds and noise levels) and the realistic simulated family, the raw plant's
median ``rho(|E|)``, every single weighting strategy run as
``decouple(..., weights=name)``, and the search; then the full candidate table
of every case. Every number is computed here (no timings: they vary).

Usage::

    python examples/robust_table.py            # prints the section
    python examples/robust_table.py --time     # also prints the search time per case (stderr)
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.interaction import criterion_values

#: The AVIS-like cases (as in examples/validation.py): seeds and SNRs in dB.
AVIS_SEEDS = (0, 1, 2)
AVIS_SNRS = (60.0, 40.0, 30.0)
BAND = (1.0, 60.0)
REALISTIC_SEEDS = (0, 1)


@dataclass(frozen=True)
class RobustCase:
    """One case: the search and the single strategies."""

    name: str
    result: fd.RobustResult
    singles: dict[str, float]  # strategy -> median rho over the band (decouple(weights=name))
    square: bool


def _median(frf: FRF, dec: fd.Decoupling, band: tuple[float, float]) -> float:
    m = frf.band_mask(*band)
    return float(np.median(criterion_values(FRF(frf.freq[m], dec.decoupled.H[:, :, m]),
                                            "interaction_bound")))


def run_case(name: str, frf: FRF, band: tuple[float, float], **opts) -> RobustCase:  # type: ignore[no-untyped-def]
    """Search and single strategies on one FRF (warnings silenced: they go into the tables)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fd.robust_decouple(frf, band=band, decouple_options=opts or None)
        singles = {}
        for s in fd.weighting_strategies():
            if (s == "std" and frf.std is None) or (s == "coherence" and frf.coherence is None):
                continue
            singles[s] = _median(frf, fd.decouple(frf, band=band, weights=s, **opts), band)
    return RobustCase(name, res, singles, frf.n_out == frf.n_in)


def robust_cases() -> list[RobustCase]:
    """Every case of the section, in order."""
    cases = [run_case("beam-tank (measured)", fd.examples.beam_tank(), BAND)]
    for seed in AVIS_SEEDS:
        for snr in AVIS_SNRS:
            a = fd.examples.avis_like(seed=seed, snr_db=snr)
            cases.append(run_case(f"AVIS-like seed {seed}, {snr:g} dB", a.frf, BAND, rank=6))
    for seed in REALISTIC_SEEDS:
        for p in fd.examples.realistic_family(seed):
            cases.append(run_case(f"realistic {p.kind}, seed {seed}", p.frf, p.band))
    return cases


def _f(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.4f}"


#: What changed in the search since the previous version of the page (said on the page).
CHANGE_NOTE = (
    "The refinement's L-BFGS stops at its iteration cap or at a relative-reduction test, so "
    "where it ends depends on the last bits of its Perron roots and vectors. They now come "
    "from a batched Noda iteration (warm-started from the previous evaluation) instead of two "
    "`np.linalg.eig` per evaluation, and its conditioning penalty has an analytic gradient "
    "instead of finite differences (the refinement is 1.7-2.8x faster). Against the page "
    "computed with `eig`, the search median of AVIS-like seed 0, 40 dB rose in the fourth "
    "decimal (0.0397 to 0.0399, p90 0.0782 to 0.0783), and the p90 of realistic coupled, "
    "seed 0 from 0.7508 to 0.7509; no other case moved. The `eig` version itself gives "
    "0.0399 on that case when its start is changed in its last bit (scaled by 1 +- 2^-52), "
    "so the lower value was a rounding accident of the capped optimiser, not a property of "
    "the method. Since then, a fit with per-entry weights (the single-strategy columns "
    "`relative`, `std` and `coherence`) also runs from the algebraic start of the unweighted "
    "data and keeps the fit of lower weighted error: the `relative` column of realistic "
    "vanishing_diagonal, seed 0 fell from 0.2600 to 0.0545 (weighted error 0.357 to 0.128: "
    "the start of `W * H` had led to a worse stationary point); no other cell moved."
)


def robust_section(cases: list[RobustCase] | None = None) -> str:
    """The Markdown section (a summary table, then each case's candidate table)."""
    if cases is None:
        cases = robust_cases()
    strategies = fd.weighting_strategies()
    out = [
        "## Robust decoupling of real data (`robust_decouple`)",
        "",
        "Median `rho(|E|)` over 1-60 Hz (lower is better). *raw*: the plant as measured "
        "(square plants only); one column per weighting strategy, run alone as "
        "`decouple(frf, band=(1, 60), weights=name)` in the data's units (`-`: not applicable, "
        "or rejected for `cond > 100`); *search*: `robust_decouple(frf, band=(1, 60))`, which "
        "fits on the equilibrated plant and refines the best candidate. AVIS-like cases use "
        "rank 6 and no preprocessing.",
        "",
        CHANGE_NOTE,
        "",
        "| case | raw | " + " | ".join(strategies) + " | search | p90 | chosen |",
        "|---|---:|" + "---:|" * len(strategies) + "---:|---:|---|",
    ]
    for c in cases:
        r = c.result
        best = r.chosen_candidate
        cells = [c.name, _f(r.raw_median) if c.square else "n/a"]
        cells += [_f(c.singles[s]) if s in c.singles else "-" for s in strategies]
        cells += [_f(best.median), _f(best.p90), f"`{r.chosen}`"]
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "### Candidate tables", "",
            "Every candidate of every case (`*`: chosen; cond in the search's equilibrated "
            "units).", ""]
    for c in cases:
        r = c.result
        out += [f"**{c.name}**", "",
                "| | candidate | strategy | seed | median | p90 | cond Ty | cond Tu | status |",
                "|---|---|---|---:|---:|---:|---:|---:|---|"]
        for k in r.candidates:
            status = "ok" if k.rejected is None else f"rejected: {k.rejected}"
            out.append("| " + " | ".join([
                "*" if k.name == r.chosen else "", f"`{k.name}`", k.strategy,
                "-" if k.seed is None else str(k.seed), _f(k.median), _f(k.p90),
                _g(k.cond_Ty), _g(k.cond_Tu), status]) + " |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _g(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.3g}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", action="store_true", help="print the search time per case")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cases = robust_cases()
    print(robust_section(cases))
    if args.time:
        for c in cases:
            print(f"{c.name}: search {c.result.seconds:.2f} s", file=sys.stderr)
        print(f"total {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
