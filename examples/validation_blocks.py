"""Write ``docs/validation_blocks.md``: block decoupling of planted, gyroscopic, AVIS-like plants.

Every number on the page is computed here; nothing is typed in.
``tests/test_validation_blocks_page.py`` runs this script into a temporary
folder and checks that every number in the committed page matches, so the
page cannot drift from the code.

Usage::

    python examples/validation_blocks.py              # writes docs/validation_blocks.md
    python examples/validation_blocks.py --output DIR # writes DIR/validation_blocks.md
"""

from __future__ import annotations

if __name__ == "__main__":  # rerun under the pages' pinned numerics, before numpy loads
    import _pinned

    _pinned.pin()

import argparse
import sys
import warnings
from pathlib import Path

import _pinned  # examples/_pinned.py: the pages' pinned numerics

import frfdecouple as fd
from frfdecouple.decoupling._blocks import apply_blocks
from frfdecouple.examples import avis_like, gyroscopic_plant, planted_block_system

#: The planted cases: (n_out, n_in, blocks).
PLANTED = ((5, 5, (2, 2, 1)), (5, 5, (3, 1, 1)), (3, 3, (2, 1)),
           (6, 5, (2, 2, 1)), (6, 5, (3, 1, 1)), (6, 5, (2, 1)))
NOISES = (0.0, 1e-3)
PLANTED_SEED = 3
N_FREQ = 400
#: AVIS-like: seeds, SNR and the paper's preprocessing over 1-60 Hz.
AVIS_SEEDS = (0, 1, 2)
AVIS_SNR = 40.0
BAND = (1.0, 60.0)
INTEGRATOR = 1
WEIGHTING = fd.Butterworth(order=5, low=0.5, high=60.0)
#: Values below this are rounding, printed as such (their digits depend on the BLAS).
ROUNDING = 1e-10

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _g(x: float) -> str:
    return f"< {ROUNDING:g}" if abs(x) < ROUNDING else f"{x:.3g}"


def planted_section() -> list[str]:
    lines = [
        "## (a) Planted block plants",
        "",
        f"`planted_block_system(n_out, n_in, blocks=..., n_freq={N_FREQ}, noise=..., "
        f"seed={PLANTED_SEED})`: each block of two or more channels is a sum of `2 L` modes "
        "with random rank-one residues, so no static transform diagonalises it; mixed by random "
        "`Ty`, `Tu` (condition number 10). Fitted by `decouple_blocks(frf, blocks)`. *angle*: "
        "the largest principal angle (rad) between the true and the recovered block column "
        "spaces of `Ty` and row spaces of `Tu`, blocks matched in any order "
        "(`largest_block_angle`); *off-block*: median off-block energy ratio of the decoupled "
        "plant; *floor*: the same for the true transforms applied to the same noisy plant.",
        "",
        "| plant | blocks | noise | angle | rel. error | off-block | floor | block rho median |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    worst = {0.0: 0.0, 1e-3: 0.0}
    for n_out, n_in, blocks in PLANTED:
        for noise in NOISES:
            p = planted_block_system(n_out, n_in, blocks=blocks, n_freq=N_FREQ, noise=noise,
                                     seed=PLANTED_SEED)
            d = fd.decouple_blocks(p.frf, blocks)
            ang = p.largest_angle(d.Ty, d.Tu, d.blocks)
            floor = apply_blocks(p.frf, p.Ty, p.Tu, p.blocks).diagnostics.offblock_energy[0]
            worst[noise] = max(worst[noise], ang)
            lines.append(
                f"| {n_out}x{n_in} | {blocks} | {noise:g} | {_g(ang)} | {_g(d.rel_error)} | "
                f"{_g(d.diagnostics.offblock_energy[0])} | {_g(floor)} | "
                f"{_g(d.diagnostics.block_interaction[0])} |")
    lines += [
        "",
        f"Largest angle over the exact cases: {_g(worst[0.0])} rad (required below 1e-06); "
        f"over the noisy cases: {_g(worst[1e-3])} rad (required below 0.01). With noise the "
        "off-block energy is that of the true transforms on the same data: the noise level.",
        "",
    ]
    return lines


def _suggestion_table(s: fd.BlockSuggestion) -> list[str]:
    out = ["| blocks | block rho median | p90 | off-block | rel. error | earned |",
           "| --- | ---: | ---: | ---: | ---: | :---: |",
           f"| diagonal (tensor) | {_g(s.diagonal_interaction)} | | | "
           f"{_g(s.diagonal.rel_error)} | reference |"]
    for c in s.candidates:
        mark = ("**proposed**" if c.blocks == s.blocks else "yes") if c.earned else "no"
        out.append(f"| {c.blocks} | {_g(c.block_interaction)} | {_g(c.block_interaction_p90)} | "
                   f"{_g(c.offblock_energy)} | {_g(c.rel_error)} | {mark} |")
    return out


def gyroscopic_section() -> list[str]:
    g = gyroscopic_plant()
    s = fd.suggest_blocks(g.frf)
    lines = [
        "## (b) A gyroscopic rotor inside a larger plant",
        "",
        f"`gyroscopic_plant()`: {g.description}; two bearing planes whose tilt pairs are "
        "coupled by the gyroscopic term (forward and backward whirl), an axial and a torsional "
        "SISO channel, mixed into 6 sensors and 6 actuators, complex noise 1e-3 of the mean "
        f"magnitude. `suggest_blocks(frf)` with the default gain {s.gain:g}:",
        "",
        *_suggestion_table(s),
        "",
        f"Proposed: {s.blocks}, because the {s.reason}.",
        "",
    ]
    if s.decoupling is not None:
        d = s.decoupling
        floor = apply_blocks(g.frf, g.Ty, g.Tu, g.blocks).diagnostics.offblock_energy[0]
        lines.append(
            f"Largest principal angle to the planted blocks: "
            f"{_g(g.largest_angle(d.Ty, d.Tu, d.blocks))} rad. Median off-block energy of the "
            f"block decoupling {_g(d.diagnostics.offblock_energy[0])}, of the true transforms "
            f"on the same data {_g(floor)}.")
        pairs = [ch for ch in s.channels if len(ch) == 2]
        txt = "; ".join(f"c{i + 1}-c{j + 1}: {_g(s.pair_interaction[i, j])}" for i, j in pairs)
        lines += ["", "The diagonal decoupling's median pairwise interaction "
                  f"`sqrt(|E_ij E_ji|)` inside the merged pairs stays high ({txt}), "
                  "where the block decoupling's off-block measure is at the noise level.", ""]
    g0 = gyroscopic_plant(spin_hz=0.0)
    s0 = fd.suggest_blocks(g0.frf)
    lines += [f"At standstill (`spin_hz=0`) each tilt axis is its own SISO channel: "
              f"`suggest_blocks` proposes {s0.blocks} ({s0.reason}).", ""]
    return lines


def avis_section() -> list[str]:
    lines = [
        "## (c) AVIS-like plants: block and diagonal results side by side",
        "",
        f"`avis_like(seed, snr_db={AVIS_SNR:g})` (6x8), band {BAND[0]:g}-{BAND[1]:g} Hz, "
        "integrator removal and the paper's Butterworth weighting; "
        "`suggest_blocks(frf, band, integrator=1, weighting=...)`. *diagonal*: median "
        "`rho(|E|)` of the tensor decoupling; *best block*: the candidate structure with the "
        "lowest median block interaction, and how many times lower it is; *cos*: the largest "
        "|cosine| between two channels of the diagonal decoupling (above 0.99: nearly "
        "proportional channels, the warning the demo gives).",
        "",
        "| seed | diagonal | cos | best block | its block rho | lower by | proposed |",
        "| ---: | ---: | ---: | --- | ---: | ---: | --- |",
    ]
    for seed in AVIS_SEEDS:
        a = avis_like(seed=seed, snr_db=AVIS_SNR)
        s = fd.suggest_blocks(a.frf, BAND, integrator=INTEGRATOR, weighting=WEIGHTING,
                              seed=0)
        best = min(s.candidates, key=lambda c: c.block_interaction)
        cos = s.diagonal.diagnostics.max_channel_cosine
        lines.append(f"| {seed} | {_g(s.diagonal_interaction)} | "
                     f"{'-' if cos is None else f'{cos:.4f}'} | {best.blocks} | "
                     f"{_g(best.block_interaction)} | "
                     f"{_g(s.diagonal_interaction / best.block_interaction)} | {s.blocks} |")
    lines += [
        "",
        "A block measure always favours coarser blocks, so every structure scores somewhat "
        "lower than the diagonal decoupling; none removes most of the interaction, because "
        "what is left (the flexible modes' quasi-static part and the noise) is spread over all "
        "channels rather than concentrated in a non-separable pair. The nearly proportional "
        "pair is separable, and no block is proposed for it.",
        "",
    ]
    return lines


def render() -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        body = planted_section() + gyroscopic_section() + avis_section()
    head = [
        "# Validation: block-diagonal decoupling",
        "",
        "Written by `examples/validation_blocks.py` (every number computed, nothing typed in); "
        "`tests/test_validation_blocks_page.py` reruns it and fails when any number here "
        "differs. The method: `docs/method.md`, section 9 (block decoupling).",
        "",
    ]
    return "\n".join(head + body).rstrip() + "\n"


def main(output: Path | None = None) -> Path:
    out = DOCS if output is None else Path(output)
    out.mkdir(parents=True, exist_ok=True)
    page = out / "validation_blocks.md"
    page.write_text(render() + "\n" + _pinned.NOTE + "\n", encoding="utf-8")
    return page


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default=None, help="folder to write into (default docs/)")
    args = ap.parse_args()
    print(f"wrote {main(None if args.output is None else Path(args.output))}", file=sys.stderr)
