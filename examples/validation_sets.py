"""Write ``docs/validation_sets.md``: one decoupler for many FRF sets (issue 15).

Every number on the page is computed here; nothing is typed in.
``tests/test_validation_sets_page.py`` runs this script into a temporary folder
and checks that every number in the committed page matches. The lead splices
the page into ``docs/validation.md`` as its "Many sets" section.

Usage::

    python examples/validation_sets.py              # docs/validation_sets.md, docs/figures/
    python examples/validation_sets.py --output DIR # DIR/validation_sets.md, DIR/figures/
"""

from __future__ import annotations

if __name__ == "__main__":  # rerun under the pages' pinned numerics, before numpy loads
    import _pinned

    _pinned.pin()

import argparse
import warnings
from dataclasses import dataclass
from pathlib import Path

import _pinned  # examples/_pinned.py: the pages' pinned numerics
import numpy as np
from scipy.optimize import linear_sum_assignment

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.examples import avis_like, planted_sets

#: Machine seeds of the AVIS-like sets.
SEEDS = (0, 1, 2)
#: Evaluation (and fit) band in Hz.
BAND = (1.0, 60.0)
#: The payload configurations: the nominal one first. The centre of gravity moves (m),
#: the mass distribution changes and the isolators' stiffness changes unevenly between
#: modules (row 0 vertical, row 1 horizontal). A uniform mass scale would leave the mode
#: shapes, and so the ideal decoupler, unchanged.
PAYLOADS: tuple[tuple[str, dict[str, object]], ...] = (
    ("nominal", {}),
    ("CoG +6 cm x", {"cog_shift": (0.06, 0.0, 0.0)}),
    ("CoG -5 cm y, +3 cm z, wide", {"cog_shift": (0.0, -0.05, 0.03),
                                    "inertia_scale": (1.0, 1.0, 1.6)}),
    ("stiffness uneven", {"stiffness_scale": [[1.4, 1.0, 0.7, 1.0], [1.3, 1.0, 0.8, 1.0]]}),
    ("CoG -4 x +4 y cm, stiffness", {"cog_shift": (-0.04, 0.04, 0.0),
                                     "stiffness_scale": [[0.8, 1.2, 1.0, 1.3], [1.0] * 4]}),
)
#: Seeds of the planted family.
PLANTED_SEEDS = (0, 1, 2, 3, 4)

DOCS = Path(__file__).resolve().parent.parent / "docs"


@dataclass(frozen=True)
class AvisSets:
    seed: int
    frfs: list[FRF]
    angles: np.ndarray  # per set: largest angle (deg) between its own and the nominal Ty columns
    rows: dict[str, np.ndarray]  # method -> per-set medians of rho(|E|) over the band
    chosen: str
    best: fd.SetDecoupling


def _column_angles(A: np.ndarray, B: np.ndarray) -> float:
    """Largest angle (degrees) between matched columns of ``A`` and ``B`` (1-D subspaces)."""
    An = A / np.linalg.norm(A, axis=0)
    Bn = B / np.linalg.norm(B, axis=0)
    C = np.minimum(np.abs(An.T @ Bn), 1.0)
    r, c = linear_sum_assignment(C, maximize=True)
    return float(np.degrees(np.arccos(C[r, c].min())))


def _median(d: fd.Decoupling) -> float:
    after = d.diagnostics.interaction_after
    assert after is not None
    return float(after.stats["interaction_bound"].median)


def avis_sets(seed: int) -> AvisSets:
    plants = [avis_like(seed=seed, noise_seed=1000 * seed + k, **kw)  # type: ignore[arg-type]
              for k, (_, kw) in enumerate(PAYLOADS)]
    frfs = [p.frf for p in plants]
    labels = [name for name, _ in PAYLOADS]
    search = fd.robust_decouple_sets(frfs, band=BAND, labels=labels)
    own = [fd.robust_decouple(h, band=BAND).best for h in frfs]
    angles = np.array([_column_angles(d.Ty, own[0].Ty) for d in own])
    kin = fd.compare_sets(frfs, band=BAND, methods=(), labels=labels, transforms={
        "kinematic": (plants[0].Ty_kinematic, plants[0].Tu_kinematic)}).row("kinematic")
    rows = {
        "robust_decouple_sets": search.candidate(search.chosen).median,
        "decouple_sets": search.candidate("sets/none").median,
        "nominal decoupler (robust)": search.candidate("nominal/robust").median,
        "nominal decoupler (cpd)": search.candidate("nominal/cpd").median,
        "kinematic": kin.median,
        "per-set optimum (robust, each its own)": np.array([_median(d) for d in own]),
    }
    return AvisSets(seed=seed, frfs=frfs, angles=angles, rows=rows, chosen=search.chosen,
                    best=search.best)


@dataclass(frozen=True)
class PlantedCase:
    seed: int
    congruence: float
    own_congruence: float
    worst_common: float
    worst_own: float
    within: bool


def planted_case(seed: int) -> PlantedCase:
    p = planted_sets(3, seed=seed)
    r = fd.decouple_sets(p.frfs)
    own = [fd.decouple(h) for h in p.frfs]
    own_med = np.array([_median(d) for d in own])
    within = bool(np.all(r.median <= np.maximum(1.1 * own_med, own_med + 0.01)))
    return PlantedCase(seed=seed, congruence=p.congruence(r.Ty, r.Tu),
                       own_congruence=min(p.congruence(d.Ty, d.Tu) for d in own),
                       worst_common=r.worst_median, worst_own=float(own_med.max()),
                       within=within)


def _f(x: float) -> str:
    return f"{x:.3f}"


def render(avis: list[AvisSets], planted: list[PlantedCase], figure: str) -> str:
    lines = [
        "# Validation: many sets",
        "",
        "One static decoupler for several FRF sets of one machine (method: "
        "`docs/method.md`, section 10). Written by `examples/validation_sets.py`; "
        "every number is computed, and `tests/test_validation_sets_page.py` checks that the "
        "page matches the code.",
        "",
        "## AVIS-like plant with a varied payload",
        "",
        f"Each machine (seeds {', '.join(str(s) for s in SEEDS)}; 40 dB SNR, its own noise "
        f"per set) is measured with {len(PAYLOADS)} payloads: the centre of gravity moves, "
        "the mass distribution changes and the isolators' stiffness changes unevenly between "
        "modules (`examples.avis_like`'s `cog_shift`, `inertia_scale`, `stiffness_scale`):",
        "",
    ]
    lines += [f"- {k + 1}. {name}: `{kw or 'defaults'}`" for k, (name, kw) in enumerate(PAYLOADS)]
    lines += [
        "",
        "**The sets really differ.** Largest angle (degrees) between a column of the set's "
        "own `Ty` (robust_decouple on that set alone) and the matched column of the nominal "
        "set's:",
        "",
        "| seed | " + " | ".join(name for name, _ in PAYLOADS[1:]) + " |",
        "| --- |" + " --- |" * (len(PAYLOADS) - 1),
    ]
    for a in avis:
        lines.append(f"| {a.seed} | " + " | ".join(f"{x:.1f}" for x in a.angles[1:]) + " |")
    lines += [
        "",
        f"**Median of rho(|E|) over {BAND[0]:g}-{BAND[1]:g} Hz**, worst set and median over "
        "the sets (lower is better). Every decoupler but the per-set optimum is one pair "
        "`Ty`, `Tu` applied to every set; the per-set optimum gives each set its own, the "
        "lower bound of any common decoupler.",
        "",
        "| seed | decoupler | worst set | median set |",
        "| --- | --- | --- | --- |",
    ]
    for a in avis:
        for name, med in a.rows.items():
            lines.append(f"| {a.seed} | {name} | {_f(float(med.max()))} | "
                         f"{_f(float(np.median(med)))} |")
    worse = [a.seed for a in avis
             if a.rows["robust_decouple_sets"].max()
             > a.rows["nominal decoupler (robust)"].max()]
    lines += [
        "",
        "robust_decouple_sets chose " + ", ".join(f"`{a.chosen}` (seed {a.seed})" for a in avis)
        + ". Its worst-set median is never above the nominal set's decoupler's (its "
        "reference candidate, admissible by construction): "
        + ("holds for every seed." if not worse else f"FAILS for seeds {worse}."),
        "",
        "Per set, seed 0 (median rho(|E|), robust_decouple_sets / per-set optimum):",
        "",
        "| set | robust_decouple_sets | per-set optimum |",
        "| --- | --- | --- |",
    ]
    a0 = avis[0]
    for k, (name, _) in enumerate(PAYLOADS):
        lines.append(f"| {k + 1}. {name} | {_f(float(a0.rows['robust_decouple_sets'][k]))} | "
                     f"{_f(float(a0.rows['per-set optimum (robust, each its own)'][k]))} |")
    lines += [
        "",
        "A payload that moves the centre of gravity by centimetres turns the rigid-body "
        "mode shapes, so no single static decoupler reaches each set's own optimum; the "
        "common one bounds the worst set, the per-set ones show what scheduling the "
        "decoupler by payload would gain.",
        "",
        f"![seed 0: every set decoupled by the common decoupler]({figure})",
        "",
        "## Planted family: exactly common factors, each set alone rank deficient",
        "",
        "`examples.planted_sets(3)`: three 3x3 sets with exactly common `Ty`, `Tu` (condition "
        "number 5), on different grids, 60 dB SNR; set k resonates only in channel k, and its "
        "other two channels are proportional, so no set alone determines the factors. "
        "Congruence is the smallest |cos| between a true and the matched estimated column "
        "(`examples.factor_congruence`); 'within' means every set's median after "
        "decouple_sets is within 10 % of that set's own decoupler's (`decouple` on the set "
        "alone), or within 0.01 of it at the noise floor.",
        "",
        "| seed | congruence, decouple_sets | worst congruence, each set alone | worst-set "
        "median, decouple_sets | worst set, each set's own decouple | within |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for c in planted:
        lines.append(f"| {c.seed} | {c.congruence:.6f} | {c.own_congruence:.3f} | "
                     f"{_f(c.worst_common)} | {_f(c.worst_own)} | {'yes' if c.within else 'NO'} |")
    lost = [c.seed for c in planted if c.worst_own > 2 * c.worst_common]
    if lost:
        lines += ["", "For seed(s) " + ", ".join(str(x) for x in lost) + " a set's own fit "
                  "lands on a wrong decomposition, and its own decoupler is more than twice as "
                  "coupled as the common one."]
    ok = all(c.congruence >= 0.999 for c in planted)
    lines += ["", "Common factors recovered (congruence >= 0.999) for every seed: "
              + ("yes." if ok else "NO."), ""]
    return "\n".join(lines)


def _figure(a: AvisSets, fig_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    plot = fd.plot_sets(a.best, title=f"AVIS-like seed {a.seed}: {a.best.n_sets} payloads, "
                        "decoupled by robust_decouple_sets")
    name = "validation_sets_avis.png"
    plot.figure.savefig(fig_dir / name, dpi=60)
    plt.close(plot.figure)
    return f"figures/{name}"


def main(out_dir: str | Path | None = None) -> Path:
    """Compute everything and write ``out_dir/validation_sets.md`` and its figure."""
    out = Path(out_dir) if out_dir is not None else DOCS
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        avis = [avis_sets(seed) for seed in SEEDS]
        planted = [planted_case(seed) for seed in PLANTED_SEEDS]
    figure = _figure(avis[0], out / "figures")
    page = out / "validation_sets.md"
    page.write_text(render(avis, planted, figure) + "\n\n" + _pinned.NOTE + "\n",
                    encoding="utf-8")
    return page


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=None, metavar="DIR",
                        help="folder for validation_sets.md and figures/ (default: docs/)")
    args = parser.parse_args()
    print(f"wrote {main(args.output)}")
