"""Loops across blocks (issue 16): check_loops with a block-diagonal controller.

The verdicts on the data are compared with the eigenvalues of a modal block
model's closed loop (negative feedback, proportional block controller).
"""

from __future__ import annotations

import numpy as np
import pytest
from _loops_models import Model, closed_loop_eigs, eig_stable

import frfdecouple as fd
from frfdecouple.decoupling._blocks import apply_blocks

GRID = np.geomspace(0.1, 3000.0, 2000)
BLOCKS = (2, 1)


def block_model(coupling: float, *, seed: int = 0) -> tuple[Model, np.ndarray]:
    """``H = Ty G Tu`` with ``G = blockdiag(S_1, S_2) + coupling C(s)``, all modal.

    ``S_1`` (2x2): four lightly damped modes (4-60 Hz) with random residues;
    ``S_2``: one mode at 20 Hz; ``C``: two modes (8, 30 Hz) coupling block 2's
    input to block 1's output and back. Returns the model and the internal
    ``G(0)`` (the static gain the test controller inverts per block).
    """
    rng = np.random.default_rng(seed)
    modes: list[tuple[float, float, np.ndarray, np.ndarray]] = []
    for fn in (4.0, 11.0, 25.0, 60.0):
        c = np.r_[rng.standard_normal(2), 0.0]
        b = np.r_[rng.standard_normal(2), 0.0]
        modes.append((fn, rng.uniform(0.03, 0.08), c, b))
    modes.append((20.0, 0.05, np.r_[0.0, 0.0, 1.0], np.r_[0.0, 0.0, 1.0]))
    if coupling:
        modes.append((8.0, 0.05, coupling * np.r_[1.0, -0.5, 0.0], np.r_[0.0, 0.0, 1.0]))
        modes.append((30.0, 0.05, coupling * np.r_[0.0, 0.0, 1.0], np.r_[0.7, 0.4, 0.0]))
    Ty = np.eye(3) + 0.3 * rng.uniform(-1, 1, (3, 3))
    Tu = np.eye(3) + 0.3 * rng.uniform(-1, 1, (3, 3))
    n = 2 * len(modes)
    A = np.zeros((n, n))
    Bi = np.zeros((n, 3))
    Ci = np.zeros((3, n))
    G0 = np.zeros((3, 3))
    for m, (fn, zeta, c, b) in enumerate(modes):
        w = 2 * np.pi * fn
        A[2 * m:2 * m + 2, 2 * m:2 * m + 2] = [[0.0, 1.0], [-w * w, -2 * zeta * w]]
        Bi[2 * m + 1] = w * w * b
        Ci[:, 2 * m] = c
        G0 += np.outer(c, b)
    return Model(A=A, B=Bi @ Tu, C=Ty @ Ci, Ty=Ty, Tu=Tu), G0


def block_controller(G0: np.ndarray, gain: float, n_freq: int) -> np.ndarray:
    """``Kd = gain blockdiag(G0_jj^-1)``, constant over the grid."""
    Kd = np.zeros((3, 3))
    Kd[:2, :2] = np.linalg.inv(G0[:2, :2])
    Kd[2, 2] = 1.0 / G0[2, 2]
    return np.repeat((gain * Kd)[:, :, None], n_freq, axis=2).astype(complex)


def _raw(bd, Kd0: np.ndarray) -> np.ndarray:
    return bd.input_transform @ Kd0 @ bd.output_transform


def _truth(model: Model, bd, Kd: np.ndarray) -> bool:
    empty = np.zeros((0, 0))
    Dk = _raw(bd, Kd[:, :, 0].real)
    eigs = closed_loop_eigs(model, empty, np.zeros((0, 3)), np.zeros((3, 0)), Dk)
    return eig_stable(eigs)


@pytest.fixture(scope="module")
def coupled():
    model, G0 = block_model(0.15)
    frf = model.frf(GRID)
    return model, G0, frf, apply_blocks(frf, model.Ty, model.Tu, BLOCKS)


def test_planted_block_system_with_a_stabilising_block_controller_certifies() -> None:
    p = fd.examples.planted_block_system(5, blocks=(2, 2, 1), n_freq=1500, noise=1e-4, seed=3)
    bd = fd.decouple_blocks(p.frf, p.blocks)
    Kd = np.zeros((5, 5, p.frf.n_freq), complex)
    for sl, S in zip(bd.slices, bd.block_frfs, strict=True):
        Kd[sl, sl] = 0.01 * np.linalg.inv(S.H[:, :, 0].real)[:, :, None]
    chk = fd.check_loops(p.frf, fd.FRF(p.frf.freq, Kd), decoupling=bd)
    assert chk.blocks == (2, 2, 1)
    assert chk.stable is True and chk.winding == 0
    assert chk.certified and chk.verdict == "certified"
    assert all(v is True for v in chk.siso_stable) and len(chk.siso_stable) == 3
    assert chk.rho_block is not None and np.all(chk.rho_block < 1.0)
    # the block certificate bounds rho(E T~) from above
    assert np.all(chk.rho_ET <= chk.rho_block * (1 + 1e-9) + 1e-15)
    np.testing.assert_allclose(chk.margin, 1.0 - chk.rho_block)
    assert chk.worst_margin == pytest.approx(float(np.min(chk.margin)))
    assert chk.loop is not None and chk.loop.H.shape[:2] == (5, 5)
    text = chk.summary()
    assert text.splitlines()[0] == "Verdict: certified"
    assert "blocks (2, 2, 1)" in text and "b3 yes" in text


@pytest.mark.parametrize("seed", [0, 2])
def test_exactly_block_diagonal_plant_has_E_zero_and_certifies_with_stable_blocks(
        seed: int) -> None:
    model, G0 = block_model(0.0, seed=seed)
    frf = model.frf(GRID)
    bd = apply_blocks(frf, model.Ty, model.Tu, BLOCKS)
    seen = set()
    for gain in np.geomspace(0.01, 30.0, 8):
        Kd = block_controller(G0, gain, GRID.size)
        chk = fd.check_loops(frf, fd.FRF(GRID, Kd), decoupling=bd)
        assert chk.rho_block is not None
        assert float(np.max(chk.rho_block)) < 1e-9 and float(np.max(chk.rho_ET)) < 1e-9
        truth = _truth(model, bd, Kd)
        blocks_decided = all(v is not None for v in chk.siso_stable)
        if blocks_decided:
            # E = 0: certified exactly when every block loop is stable, as the model says
            assert chk.certified == all(chk.siso_stable) == truth, gain
        if chk.certified:
            assert truth
        seen.add(chk.certified)
    assert seen == {True, False}  # the sweep reaches both sides


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_certified_is_never_true_for_an_unstable_closed_loop(seed: int) -> None:
    model, G0 = block_model(0.15, seed=seed)
    frf = model.frf(GRID)
    bd = apply_blocks(frf, model.Ty, model.Tu, BLOCKS)
    outcomes = []
    for gain in np.geomspace(0.01, 30.0, 10):
        Kd = block_controller(G0, float(gain), GRID.size)
        chk = fd.check_loops(frf, fd.FRF(GRID, Kd), decoupling=bd)
        truth = _truth(model, bd, Kd)
        if chk.certified:
            assert truth, gain
        if chk.stable is not None:
            assert chk.stable == truth, gain
        outcomes.append((chk.certified, truth))
    assert (True, True) in outcomes and any(not t for _, t in outcomes)
    assert float(np.max(chk.rho_block)) > 0.0  # the coupling is seen: E != 0


def test_block_errors(coupled) -> None:
    model, G0, frf, bd = coupled
    Kd = block_controller(G0, 0.05, GRID.size)
    with pytest.raises(ValueError, match=r"shape \(r, r\) = \(3, 3\)"):
        fd.check_loops(frf, fd.FRF(GRID, Kd[:2, :2]), decoupling=bd)
    bad = Kd.copy()
    bad[0, 2] = 0.1
    with pytest.raises(ValueError, match=r"not block diagonal for blocks \(2, 1\).*K\[0, 2\]"):
        fd.check_loops(frf, fd.FRF(GRID, bad), decoupling=bd)
    with pytest.raises(ValueError, match="on the plant's grid"):
        fd.check_loops(frf, fd.FRF(GRID[:-1], Kd[:, :, :-1]), decoupling=bd)
    with pytest.raises(TypeError, match="decoupling must be a BlockDecoupling"):
        fd.check_loops(frf, fd.FRF(GRID, Kd), decoupling="blocks")
    with pytest.raises(TypeError, match="controller must be a block-diagonal controller FRF"):
        fd.check_loops(frf, Kd, decoupling=bd)
    other = fd.FRF(GRID, frf.H[:2])
    with pytest.raises(ValueError, match="block decoupling is of a 3 x 3 plant"):
        fd.check_loops(other, fd.FRF(GRID, Kd), decoupling=bd)
    with pytest.raises(ValueError, match="open_loop_rhp_poles"):
        fd.check_loops(frf, fd.FRF(GRID, Kd), decoupling=bd, open_loop_rhp_poles=-1)


def test_stated_rhp_poles_withhold_the_block_certificate(coupled) -> None:
    model, G0, frf, bd = coupled
    chk = fd.check_loops(frf, fd.FRF(GRID, block_controller(G0, 0.05, GRID.size)),
                         decoupling=bd, open_loop_rhp_poles=1)
    assert not chk.certified and "not stated stable" in chk.certificate_reason
