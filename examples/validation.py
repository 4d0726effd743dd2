"""Write ``docs/validation.md``: AVIS-like benchmark, published protocol, robust search.

Every number on the page is computed here; nothing is typed in.
``tests/test_validation_page.py`` runs this script into a temporary folder and
checks that every number in the committed page matches, so the page cannot
drift from the code.

Usage::

    python examples/validation.py              # writes docs/validation.md, docs/figures/
    python examples/validation.py --output DIR # writes DIR/validation.md, DIR/figures/
"""

from __future__ import annotations

if __name__ == "__main__":  # rerun under the pages' pinned numerics, before numpy loads
    import _pinned

    _pinned.pin()

import argparse
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import _pinned  # examples/_pinned.py: the pages' pinned numerics
import numpy as np

import frfdecouple as fd
from frfdecouple import FRF, Butterworth, MeasureStats

#: Seeds and signal-to-noise ratios (dB) of the AVIS-like cases.
SEEDS = (0, 1, 2)
SNRS = (60.0, 40.0, 30.0)
#: Evaluation (and fit) band in Hz.
BAND = (1.0, 60.0)
#: The paper's preprocessing (IFAC SYSID 2016, section 5.2).
INTEGRATOR = 1
WEIGHTING = Butterworth(order=5, low=0.5, high=60.0)
#: Frequency of the SVD decoupling (Hz).
SVD_AT = 10.0
#: The 2x2 sub-block of the kinematically decoupled AVIS-like plant used for the protocol.
SUBBLOCK = (0, 1)
#: The case shown in the figures and the detailed table.
FIGURE_CASE = (0, 40.0)
METHODS = ("raw", "tensor", "kinematic", "svd", "static")

DOCS = Path(__file__).resolve().parent.parent / "docs"


@dataclass(frozen=True)
class AvisCase:
    seed: int
    snr_db: float
    plants: dict[str, FRF]  # method -> square 6x6 plant
    rho: dict[str, MeasureStats]
    summaries: dict[str, fd.InteractionSummary]
    cond: dict[str, tuple[float, float]]
    rigid_freq: np.ndarray
    flex_freq: np.ndarray


def _static_pinv(frf: FRF) -> fd.Decoupling:
    """Static (DC) decoupling of a non-square plant: ``H(f) pinv(H_r(f_0))``, lowest frequency."""
    Hr = fd.real_approximation(frf.H[:, :, 0])
    return fd.apply(frf, np.eye(frf.n_out), Hr, band=BAND, method="static")


def avis_case(seed: int, snr_db: float) -> AvisCase:
    a = fd.examples.avis_like(seed=seed, snr_db=snr_db)
    frf = a.frf
    decs = {
        "tensor": fd.decouple(frf, 6, band=BAND, integrator=INTEGRATOR, weighting=WEIGHTING),
        "kinematic": fd.apply(frf, a.Ty_kinematic, a.Tu_kinematic, band=BAND),
        "svd": fd.svd_decouple(frf, at=SVD_AT, band=BAND),
        "static": _static_pinv(frf),
    }
    raw = FRF(frf.freq, frf.H[:, :6], inputs=frf.inputs[:6], outputs=frf.outputs)
    plants = {"raw": raw, **{k: d.decoupled for k, d in decs.items()}}
    cond = {"raw": (1.0, 1.0),
            **{k: (d.diagnostics.cond_Ty, d.diagnostics.cond_Tu) for k, d in decs.items()}}
    summaries = {k: fd.interaction_summary(p, band=BAND) for k, p in plants.items()}
    rho = {k: s.stats["interaction_bound"] for k, s in summaries.items()}
    return AvisCase(seed, snr_db, plants, rho, summaries, cond, a.params.rigid_freq,
                    a.params.flex_freq)


@dataclass(frozen=True)
class ProtocolCase:
    label: str
    options: str
    experiment: fd.CouplingExperiment


@dataclass(frozen=True)
class AblationCase:
    """Where the gap between the tensor and the SVD decoupling comes from (one seed)."""

    seed: int
    rigid: dict[str, float]  # method -> median rho, noise-free plant without flexible modes
    flex: dict[str, float]  # method -> median rho, noise-free plant with the flexible modes
    flex_bands: dict[str, list[float]]  # method -> median rho per SUB_BANDS, with flexible modes
    floor: dict[float, float]  # SNR -> median rho of the noise-free fit applied to the noisy plant
    fitted: dict[float, float]  # SNR -> median rho of the tensor fit on the noisy plant
    flex_amplitude: float  # RMS |flexible mode shape| at the module points, times sqrt(mass)


#: Sub-bands (Hz) of the ablation table; the last edge is the band's upper edge.
SUB_BANDS = ((1.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 60.0))


def _median_rho(frf: FRF, lo: float = BAND[0], hi: float = BAND[1]) -> float:
    return float(np.median(fd.interaction_bound(frf.band(lo, hi))))


def _tensor_and_svd(frf: FRF) -> dict[str, fd.Decoupling]:
    return {"tensor": fd.decouple(frf, 6, band=BAND, integrator=INTEGRATOR, weighting=WEIGHTING),
            "svd": fd.svd_decouple(frf, at=SVD_AT, band=BAND)}


def ablation_case(seed: int) -> AblationCase:
    """Remove the noise, then the flexible modes, and measure tensor and SVD again."""
    rigid_plant = fd.examples.avis_like(seed=seed, snr_db=np.inf, n_flex=0)
    flex_plant = fd.examples.avis_like(seed=seed, snr_db=np.inf)
    rigid = {k: _median_rho(d.decoupled) for k, d in _tensor_and_svd(rigid_plant.frf).items()}
    decs = _tensor_and_svd(flex_plant.frf)
    flex = {k: _median_rho(d.decoupled) for k, d in decs.items()}
    bands = {k: [_median_rho(d.decoupled, lo, hi) for lo, hi in SUB_BANDS]
             for k, d in decs.items()}
    clean = decs["tensor"]
    floor, fitted = {}, {}
    for snr in SNRS:
        noisy = fd.examples.avis_like(seed=seed, snr_db=snr).frf
        floor[snr] = _median_rho(fd.apply(noisy, clean.Ty, clean.Tu).decoupled)
        fitted[snr] = _median_rho(_tensor_and_svd(noisy)["tensor"].decoupled)
    shapes = flex_plant.params.flex_shapes  # (n_flex, 4, 3)
    amp = float(np.sqrt(np.mean(np.sum(shapes**2, axis=2))) * np.sqrt(flex_plant.params.mass))
    return AblationCase(seed, rigid, flex, bands, floor, fitted, amp)


def protocol_cases() -> list[ProtocolCase]:
    opts = {"integrator": INTEGRATOR, "weighting": WEIGHTING}
    out = []
    i, j = SUBBLOCK
    for seed in SEEDS:
        for snr in SNRS:
            a = fd.examples.avis_like(seed=seed, snr_db=snr)
            kin = fd.apply(a.frf, a.Ty_kinematic, a.Tu_kinematic).decoupled
            idx = [i, j]
            G = FRF(kin.freq, kin.H[np.ix_(idx, idx)], inputs=[kin.inputs[i], kin.inputs[j]],
                    outputs=[kin.outputs[i], kin.outputs[j]])
            e = fd.coupling_experiment(G, band=BAND, decouple_options=opts)
            out.append(ProtocolCase(f"AVIS-like seed {seed}, {snr:g} dB",
                                    "integrator 1, Butterworth", e))
    bt = fd.examples.beam_tank()
    P = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)
    Gbt = FRF(bt.freq, np.einsum("ik,klf,lj->ijf", P, bt.H, P),
              inputs=["u_sym", "u_anti"], outputs=["y_sym", "y_anti"])
    out.append(ProtocolCase("beam-tank, P H P", "none (band fit)",
                            fd.coupling_experiment(Gbt, band=BAND)))
    out.append(ProtocolCase("beam-tank, P H P", "Butterworth",
                            fd.coupling_experiment(Gbt, band=BAND,
                                                   decouple_options={"weighting": WEIGHTING})))
    return out


# -- rendering -------------------------------------------------------------------------------
def _f3(x: float) -> str:
    return f"{x:.3f}"


def _yes(b: bool) -> str:
    return "yes" if b else "**no**"


def render(cases: list[AvisCase], ablation: list[AblationCase], protocol: list[ProtocolCase],
           figures: dict[str, str]) -> str:
    lo, hi = BAND
    L = []
    L.append("# Validation: the AVIS-like benchmark and the published experimental protocol")
    L.append("")
    L.append("Written by `examples/validation.py` (every number computed, nothing typed in); "
             "`tests/test_validation_page.py` reruns it and fails when any number here differs.")
    L.append("")
    L.append("Comparison criterion: `rho(|E|)` (`frfdecouple.interaction_bound`, the Perron root "
             "of the interaction matrix, invariant to scaling of inputs and outputs; see "
             "[method, section 2](method.md#the-comparison-criterion)), "
             f"its median and 90th percentile (p90) over the {lo:g}-{hi:g} Hz band "
             "(all grid frequencies in the band, edges inclusive).")
    L.append("")
    L.append("## (a) AVIS-like benchmark, full 6x8 plant")
    L.append("")
    rig = np.concatenate([c.rigid_freq for c in cases])
    flex = np.concatenate([c.flex_freq for c in cases])
    grid = cases[0].plants["raw"].freq
    L.append("Plant: `frfdecouple.examples.avis_like(seed, snr_db)` (its docstring documents the "
             "physics): a rigid payload on four isolator modules, 8 force actuators, 6 "
             f"geophones; over these seeds the suspension modes lie at {rig.min():.2f}-"
             f"{rig.max():.2f} Hz and the {len(cases[0].flex_freq)} flexible payload modes per "
             f"plant at {flex.min():.1f}-{flex.max():.1f} Hz; complex noise at the stated "
             f"per-output SNR; {grid.size} bins linearly spaced {grid[0]:g}-{grid[-1]:g} Hz "
             f"({grid[1] - grid[0]:g} Hz resolution).")
    L.append("")
    L.append("Methods (each yields a square 6x6 plant):")
    L.append("")
    L.append("- **raw**: the collocated 6x6 sub-plant `H[:, :6]` (each geophone paired with the "
             "actuator on the same module along the same axis; the raw 6x8 plant itself has no "
             "diagonal).")
    L.append(f"- **tensor**: `decouple(frf, 6, band=({lo:g}, {hi:g}), integrator={INTEGRATOR}, "
             f"weighting=Butterworth(order={WEIGHTING.order}, low={WEIGHTING.low:g}, "
             f"high={WEIGHTING.high:g}))`.")
    L.append("- **kinematic**: `apply(frf, Ty_kinematic, Tu_kinematic)`, the Jacobians of the "
             "nominal geometry.")
    L.append(f"- **svd**: `svd_decouple(frf, at={SVD_AT:g})` (works on the non-square plant: "
             "`Ty = U`, `Tu = V^T` of the 6 leading singular vectors).")
    L.append("- **static**: `static_decouple` needs a square plant, so for the 6x8 plant the "
             "static (DC) decoupler is its pseudo-inverse form `H(f) pinv(H_r(f0))` with "
             "`H_r(f0) = real_approximation(H(f0))` at the lowest frequency (0.25 Hz), i.e. "
             "`apply(frf, I, H_r(f0))`. (Applying `static_decouple` to the kinematically "
             "input-reduced plant `H pinv(Tu_kinematic)` differs only by the part of "
             "`pinv(H_r)` in the null space of `H_r`, which the plant nearly annihilates.)")
    L.append("")
    L.append(f"Median `rho(|E|)` over {lo:g}-{hi:g} Hz (p90 in brackets):")
    L.append("")
    L.append("| seed | SNR (dB) | " + " | ".join(METHODS) + " |")
    L.append("| ---: | ---: | " + " | ".join("---:" for _ in METHODS) + " |")
    for c in cases:
        cells = [f"{_f3(c.rho[m].median)} ({_f3(c.rho[m].p90)})" for m in METHODS]
        L.append(f"| {c.seed} | {c.snr_db:g} | " + " | ".join(cells) + " |")
    L.append("")
    L.append("The targets set for this benchmark, case by case: the tensor decoupling's median "
             "is no worse than the kinematic decoupling's, and below half of the SVD's and of "
             "the static decoupler's. Ratios are tensor median / other median.")
    L.append("")
    L.append("| seed | SNR (dB) | tensor/kinematic | <= 1 | tensor/svd | < 0.5 | tensor/static "
             "| < 0.5 |")
    L.append("| ---: | ---: | ---: | :---: | ---: | :---: | ---: | :---: |")
    n_kin = n_svd = n_static = 0
    for c in cases:
        t = c.rho["tensor"].median
        rk = t / c.rho["kinematic"].median
        rs = t / c.rho["svd"].median
        rt = t / c.rho["static"].median
        n_kin += rk <= 1
        n_svd += rs < 0.5
        n_static += rt < 0.5
        L.append(f"| {c.seed} | {c.snr_db:g} | {_f3(rk)} | {_yes(rk <= 1)} | {_f3(rs)} | "
                 f"{_yes(rs < 0.5)} | {_f3(rt)} | {_yes(rt < 0.5)} |")
    n = len(cases)
    n_better = sum(c.rho["tensor"].median < c.rho["svd"].median for c in cases)
    fig_case = next(c for c in cases if (c.seed, c.snr_db) == FIGURE_CASE)
    sus = {m: float(np.median(fd.interaction_bound(fig_case.plants[m].band(1.0, 5.0))))
           for m in METHODS}
    L.append("")
    L.append(f"Summary over the {n} cases: no worse than kinematic in {n_kin} of {n}; below half "
             f"of svd in {n_svd} of {n}; below half of static in {n_static} of {n}.")
    L.append("")
    if n_svd < n:
        L.append("Where the half-of-SVD part fails, the reason is physical: above the suspension "
                 "modes the rigid-body FRF is the mass line `C M^-1 B / s`, a single gain shape, "
                 f"which any static decoupler that is exact at one frequency in that range (the "
                 f"SVD at {SVD_AT:g} Hz) decouples almost exactly; on the linear grid "
                 f"{_f3(_fraction_above(cases[0].plants['raw'].freq, SVD_AT))} of the bins of "
                 f"the {lo:g}-{hi:g} Hz band lie above {SVD_AT:g} Hz, so the median is taken "
                 "where the SVD is at its best. Around the suspension modes the tensor "
                 f"decoupling wins clearly (median over 1-5 Hz, seed {FIGURE_CASE[0]}, "
                 f"{FIGURE_CASE[1]:g} dB: tensor {_f3(sus['tensor'])}, svd {_f3(sus['svd'])}, "
                 f"kinematic {_f3(sus['kinematic'])}); its median over the band is below the "
                 f"SVD's in {n_better} of {n} cases. The quasi-static contribution of the "
                 "flexible modes (which no static transform decouples) and the noise set a "
                 "floor common to all methods.")
        L.append("")
    L.extend(_render_ablation(ablation))
    fig_seed, fig_snr = FIGURE_CASE
    L.append(f"![rho(|E|) against frequency, seed {fig_seed}, {fig_snr:g} dB]"
             f"({figures['avis']})")
    L.append("")
    case = next(c for c in cases if (c.seed, c.snr_db) == FIGURE_CASE)
    L.append(f"All measures for seed {fig_seed}, {fig_snr:g} dB, over {lo:g}-{hi:g} Hz "
             "(median / p90; Gershgorin ratios are the worst row or column per frequency, and "
             "depend on the scaling of the decoupled channels, unlike `rho(|E|)`):")
    L.append("")
    L.append("| method | rho(\\|E\\|) | Gershgorin row | Gershgorin column | cond(Ty) | cond(Tu) |")
    L.append("| --- | ---: | ---: | ---: | ---: | ---: |")
    for m in METHODS:
        st = case.summaries[m].stats
        cells = [f"{_f3(st[k].median)} / {_f3(st[k].p90)}"
                 for k in ("interaction_bound", "gershgorin_row", "gershgorin_column")]
        cy, cu = case.cond[m]
        L.append(f"| {m} | " + " | ".join(cells) + f" | {cy:.2f} | {cu:.2f} |")
    L.append("")
    L.append("## (b) The published experimental protocol")
    L.append("")
    L.append("`coupling_experiment(G, band=(1, 60), decouple_options=...)`: a nearly decoupled "
             "plant `G` is coupled as `H = L G R` with the paper's `L = [[1, 0.07], [0.031, 1]]`, "
             "`R = [[1, 0.1], [0.05, 1]]` ([method, section 4]"
             "(method.md#the-published-experimental-protocol)), decoupled by the tensor method, "
             "its channels matched to `G`'s and scaled (real least squares); the relative "
             "difference of channel i is `||scale_i s_p(i) - g_ii|| / ||g_ii||` over the band.")
    L.append("")
    L.append(f"- AVIS-like: `G` is the 2x2 sub-block (channels {SUBBLOCK[0] + 1} and "
             f"{SUBBLOCK[1] + 1}: x and y translation) of the kinematically decoupled plant, with "
             "the paper's preprocessing (integrator removal, Butterworth 0.5-60 Hz).")
    L.append("- Beam-tank: the measured 2x2 FRF (`examples.beam_tank()`) made nearly decoupled "
             "by the symmetric/antisymmetric transform `G = P H P`, `P = [[1, 1], [1, -1]] / "
             "sqrt(2)`; band fit without weighting (the published method) and with the "
             "Butterworth weighting.")
    L.append("")
    L.append("| plant | preprocessing | rel. diff. ch 1 (%) | rel. diff. ch 2 (%) | rho G | "
             "rho H | rho decoupled |")
    L.append("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for p in protocol:
        e = p.experiment
        L.append(f"| {p.label} | {p.options} | {100 * e.rel_diff[0]:.2f} | "
                 f"{100 * e.rel_diff[1]:.2f} | {_f3(e.rho_G.median)} | {_f3(e.rho_H.median)} | "
                 f"{_f3(e.rho_decoupled.median)} |")
    avis_max = max(float(np.max(p.experiment.rel_diff)) for p in protocol
                   if p.label.startswith("AVIS"))
    bts = [p.experiment for p in protocol if p.label.startswith("beam")]
    L.append("")
    L.append(f"Largest relative difference on the simulated plant: {100 * avis_max:.2f} %. "
             "(`rho` columns: median `rho(|E|)` over the band.)")
    if all(e.rho_decoupled.median < e.rho_G.median for e in bts):
        L.append("On the beam-tank data `G = P H P` is itself far from decoupled (median "
                 f"`rho(|E|)` {_f3(bts[0].rho_G.median)}), and the decoupling of `L G R` "
                 "returns a plant *more* decoupled than `G` (medians "
                 + ", ".join(_f3(e.rho_decoupled.median) for e in bts)
                 + "), so there the relative difference measures how far the best static "
                 "decoupling lies from the symmetric/antisymmetric one, not a recovery error.")
    L.append("")
    L.append(f"![Recovered channels against G]({figures['protocol']})")
    L.append("")
    return "\n".join(L)


def _render_ablation(ablation: list[AblationCase]) -> list[str]:
    lo, hi = BAND
    L = ["### Where the gap to the SVD comes from", ""]
    L.append("The same plants decoupled the same way, with the noise removed "
             "(`avis_like(seed, snr_db=inf)`) and then also the flexible modes "
             f"(`n_flex=0`); median `rho(|E|)` over {lo:g}-{hi:g} Hz:")
    L.append("")
    L.append("| seed | rigid body only: tensor | svd | tensor/svd | with flexible modes: tensor "
             "| svd | tensor/svd |")
    L.append("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for a in ablation:
        L.append(f"| {a.seed} | {_f3(a.rigid['tensor'])} | {_f3(a.rigid['svd'])} | "
                 f"{_f3(a.rigid['tensor'] / a.rigid['svd'])} | {_f3(a.flex['tensor'])} | "
                 f"{_f3(a.flex['svd'])} | {_f3(a.flex['tensor'] / a.flex['svd'])} |")
    L.append("")
    shown = next(a for a in ablation if a.seed == FIGURE_CASE[0])
    L.append(f"Per sub-band (seed {shown.seed}, noise-free, with the flexible modes; median "
             "`rho(|E|)`):")
    L.append("")
    L.append("| method | " + " | ".join(f"{a:g}-{b:g} Hz" for a, b in SUB_BANDS) + " |")
    L.append("| --- | " + " | ".join("---:" for _ in SUB_BANDS) + " |")
    for m in ("tensor", "svd"):
        L.append(f"| {m} | " + " | ".join(_f3(v) for v in shown.flex_bands[m]) + " |")
    L.append("")
    L.append("Noise: the transforms fitted on the noise-free plant, applied to the noisy plant "
             "(*floor*), against the fit on the noisy plant itself (*fitted*), median "
             "`rho(|E|)`:")
    L.append("")
    L.append("| seed | " + " | ".join(f"{snr:g} dB floor | {snr:g} dB fitted" for snr in SNRS)
             + " |")
    L.append("| ---: | " + " | ".join("---: | ---:" for _ in SNRS) + " |")
    for a in ablation:
        L.append(f"| {a.seed} | " + " | ".join(f"{_f3(a.floor[snr])} | {_f3(a.fitted[snr])}"
                                              for snr in SNRS) + " |")
    L.append("")
    r_rigid = [a.rigid["tensor"] / a.rigid["svd"] for a in ablation]
    r_flex = [a.flex["tensor"] / a.flex["svd"] for a in ablation]
    gap = max(abs(a.fitted[snr] - a.floor[snr]) for a in ablation for snr in SNRS)
    amps = [a.flex_amplitude for a in ablation]
    L.append(f"On the rigid-body physics alone the claim holds with a wide margin (tensor/svd "
             f"{_f3(min(r_rigid))}-{_f3(max(r_rigid))}). The flexible modes add a quasi-static, "
             "frequency-dependent coupling, growing like `(f / f_k)^2` toward the top of the "
             "band, that no static transform removes. It lifts both methods, most in the top "
             f"sub-band, and leaves tensor/svd at {_f3(min(r_flex))}-{_f3(max(r_flex))} "
             "without any noise. Noise then adds a floor: the noise-free transforms applied to "
             "the noisy plant give the same median as the fit on the noisy data (largest "
             f"difference {gap:.4f}): the noise does not mislead the fit, it adds interaction "
             "that no static transform removes. "
             "The flexible modes are not exaggerated: their mass-normalised shapes have an RMS "
             f"amplitude of {min(amps):.2f}-{max(amps):.2f}/sqrt(m) at the module points, "
             "against 2/sqrt(m) at the free ends of a uniform free-free beam (the textbook "
             "normalisation, e.g. R. D. Blevins, *Formulas for Natural Frequency and Mode "
             "Shape*). Whether the claim holds on the real AVIS therefore depends on how "
             f"strongly its payload modes couple below {hi:g} Hz, which only the AVIS "
             "measurements can tell; they are not available here.")
    L.append("")
    return L


def _fraction_above(freq: np.ndarray, f0: float) -> float:
    m = (freq >= BAND[0]) & (freq <= BAND[1])
    return float(np.mean(freq[m] > f0))


# -- figures ---------------------------------------------------------------------------------
def _figures(cases: list[AvisCase], protocol: list[ProtocolCase], fig_dir: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    names = {"avis": "validation_avis_rho.png", "protocol": "validation_protocol.png"}
    case = next(c for c in cases if (c.seed, c.snr_db) == FIGURE_CASE)
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for m in METHODS:
        p = case.plants[m]
        sel = p.freq <= 200.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fd.DecouplingWarning)
            ax.loglog(p.freq[sel], fd.interaction_bound(p)[sel], label=m, lw=1)
    ax.axvspan(*BAND, color="0.9", zorder=0)
    ax.axhline(1.0, color="k", lw=0.5, ls=":")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("rho(|E|)")
    ax.set_title(f"AVIS-like, seed {case.seed}, {case.snr_db:g} dB (band shaded)")
    ax.legend(ncol=5, fontsize=8)
    fig.tight_layout()
    fig.savefig(fig_dir / names["avis"], dpi=90)
    plt.close(fig)

    fig_label = f"AVIS-like seed {FIGURE_CASE[0]}, {FIGURE_CASE[1]:g} dB"
    shown = [next(pc for pc in protocol if pc.label == fig_label), protocol[-2]]
    fig, axes = plt.subplots(len(shown), 2, figsize=(8, 5.5), squeeze=False)
    for row, pc in zip(axes, shown, strict=True):
        e = pc.experiment
        sel = e.G.freq <= 200.0
        f = e.G.freq[sel]
        for ch in range(2):
            ax = row[ch]
            ax.loglog(f, np.abs(e.G.H[ch, ch][sel]), label="G", lw=1.5)
            ax.loglog(f, np.abs(e.aligned.H[ch, ch][sel]), "--", label="recovered", lw=1)
            ax.loglog(f, np.abs(e.H.H[ch, ch][sel]), ":", label="H = L G R", lw=1)
            ax.axvspan(*BAND, color="0.92", zorder=0)
            ax.set_title(f"{pc.label}: channel {ch + 1}", fontsize=9)
            ax.set_xlabel("frequency (Hz)", fontsize=8)
        row[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(fig_dir / names["protocol"], dpi=90)
    plt.close(fig)
    return {k: f"figures/{v}" for k, v in names.items()}


def _robust_section() -> str:
    """The robust-search section, computed by ``examples/robust_table.py``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_robust_table", Path(__file__).with_name("robust_table.py"))
    if spec is None or spec.loader is None:  # pragma: no cover
        raise ImportError("examples/robust_table.py not found next to validation.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return str(module.robust_section())


def main(out_dir: str | Path | None = None) -> Path:
    """Compute everything and write ``out_dir/validation.md`` and ``out_dir/figures/``."""
    out = Path(out_dir) if out_dir is not None else DOCS
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        cases = [avis_case(seed, snr) for seed in SEEDS for snr in SNRS]
        ablation = [ablation_case(seed) for seed in SEEDS]
        protocol = protocol_cases()
        robust = _robust_section()
    figures = _figures(cases, protocol, out / "figures")
    page = out / "validation.md"
    text = (render(cases, ablation, protocol, figures) + "\n\n" + robust + "\n\n"
            + _pinned.NOTE + "\n")
    page.write_text(text, encoding="utf-8")
    return page


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=None, metavar="DIR",
                        help="folder for validation.md and figures/ (default: docs/)")
    args = parser.parse_args()
    print(f"wrote {main(args.output)}")
