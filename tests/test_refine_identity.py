"""The faster refinement (``decoupling._refine``, with the Perron iteration of ``_linalg``)
against the one it replaced, kept verbatim in ``tests/_refine_reference.py``: the same
transforms, objective values and iteration counts, bit for bit.

The refinement is a capped L-BFGS whose end point moves with the last bits of its
evaluations (and the robust search's pages and chosen medians with it), so its speed-up had
to leave every bit as it was: square plants from 3x3 to 16x16 (the subset rule applying),
non-square transforms, an active conditioning hinge, a band with reducible ``|E|`` (zero
couplings: the masked phase, roots that are not simple, the ``eig`` fallback), a zero
diagonal, the 2x2 closed form and a frequency-last view of the band.
"""

from __future__ import annotations

import numpy as np
import pytest
from _refine_reference import perron_root as perron_root_reference
from _refine_reference import refine_transforms as refine_reference

from frfdecouple.decoupling._refine import _stacked_transposed, perron_root, refine_transforms


def _plant(seed: int, nf: int, r: int, coupling: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    G = coupling * (rng.standard_normal((nf, r, r)) + 1j * rng.standard_normal((nf, r, r)))
    G[:, np.arange(r), np.arange(r)] += (1.0 + rng.random((nf, r))) * np.exp(
        1j * rng.uniform(-1, 1, (nf, r)))
    P = np.eye(r) + 0.15 * rng.standard_normal((r, r))
    Q = np.eye(r) + 0.15 * rng.standard_normal((r, r))
    return P @ G @ Q


def _reducible(seed: int, nf: int, r: int) -> np.ndarray:
    # block upper-triangular |E| at every third frequency (zero couplings below the blocks)
    # and one frequency with a defective double root (as in test_refine.py)
    G = _plant(seed, nf, r, 0.2)
    h = r // 2
    G[::3, h:, :h] = 0.0
    G[1, :4, :4] = [[1.0, 1.0, 0.5, 0.5], [1.0, 1.0, 0.5, 0.5], [0.0, 0.0, 1.0, 1.0],
                    [0.0, 0.0, 1.0, 1.0]]
    G[1, 4:, :] = 0.0
    G[1, :, 4:] = 0.0
    G[1, np.arange(4, r), np.arange(4, r)] = 1.0
    return G


def _case(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int]:
    """``G0, Ty0, Tu0, max_cond, max_iter`` of a named case."""
    rng = np.random.default_rng(99)
    if name == "2x2":
        return _plant(1, 300, 2, 0.3), np.eye(2), np.eye(2), 100.0, 30
    if name.startswith("square"):
        r = int(name[6:])
        nf = {3: 200, 4: 120, 5: 900, 8: 400, 16: 120, 32: 60}[r]  # 5, 8, 16: the subset rule
        return _plant(r, nf, r, 0.3), np.eye(r), np.eye(r), 100.0, {16: 12, 32: 6}.get(r, 40)
    if name == "non-square":
        G0 = _plant(6, 150, 4, 0.3)
        return G0, rng.standard_normal((7, 4)), rng.standard_normal((4, 5)), 100.0, 30
    if name == "hinge":  # the conditioning bound below the planted mixing's: the hinge acts
        return _plant(7, 150, 4, 0.3), np.eye(4), np.eye(4), 1.2, 30
    if name == "reducible":
        return _reducible(8, 150, 6), np.eye(6), np.eye(6), 100.0, 30
    if name == "zero-diagonal":  # the frequency is left out of the fit (rho = inf)
        G0 = _plant(9, 150, 4, 0.3)
        G0[17, 2, 2] = 0.0
        return G0, np.eye(4), np.eye(4), 100.0, 30
    raise AssertionError(name)


CASES = ["2x2", "square3", "square4", "square5", "square8", "square16", "square32", "non-square",
         "hinge", "reducible", "zero-diagonal"]


@pytest.mark.parametrize("name", CASES)
def test_refinement_equals_the_reference_bit_for_bit(name: str) -> None:
    G0, Ty0, Tu0, max_cond, max_iter = _case(name)
    new = refine_transforms(G0, Ty0, Tu0, max_cond=max_cond, max_iter=max_iter)
    ref = refine_reference(G0, Ty0, Tu0, max_cond=max_cond, max_iter=max_iter)
    assert new.n_iter == ref.n_iter and new.message == ref.message
    assert new.objective_start == ref.objective_start
    assert new.objective_end == ref.objective_end
    for a in ("x", "Ty", "Tu"):
        assert np.array_equal(getattr(new, a), getattr(ref, a)), a
    assert np.any(new.x != 0)  # the premise: the refinement moved


def test_a_frequency_last_view_equals_the_reference() -> None:
    # refined_candidate's layout above REFINE_DIRECT_MAX (frequency-last products)
    G0 = _plant(10, 700, 5, 0.3)
    view = np.moveaxis(np.ascontiguousarray(np.moveaxis(G0, 0, 2)), 2, 0)
    new = refine_transforms(view, np.eye(5), np.eye(5), max_cond=100.0, max_iter=20)
    ref = refine_reference(view, np.eye(5), np.eye(5), max_cond=100.0, max_iter=20)
    assert np.array_equal(new.x, ref.x) and new.objective_end == ref.objective_end


@pytest.mark.parametrize("name", ["2x2", "square5", "reducible", "zero-diagonal"])
def test_perron_root_and_gradient_equal_the_reference(name: str) -> None:
    G = _case(name)[0]
    rho, Gamma = perron_root(G, gradient=True)
    rho_ref, Gamma_ref = perron_root_reference(G, gradient=True)
    assert np.array_equal(rho, rho_ref)
    assert Gamma is not None and Gamma_ref is not None and np.array_equal(Gamma, Gamma_ref)
    # the sign of zero too (the gradient's zeros: not simple, zero diagonal, zero couplings)
    assert np.array_equal(np.signbit(Gamma.real), np.signbit(Gamma_ref.real))
    assert np.array_equal(np.signbit(Gamma.imag), np.signbit(Gamma_ref.imag))
    if name == "reducible":  # the premise: a frequency with a zero gradient (not simple)
        assert np.all(Gamma[1] == 0)


def test_stacked_transposed_is_the_transposed_concatenation() -> None:
    Z = _plant(11, 13, 6, 0.5)
    ref = np.concatenate([Z.real, Z.imag], axis=0).transpose(1, 0, 2).reshape(6, -1)
    got = _stacked_transposed(Z).reshape(6, -1)
    assert got.flags["C_CONTIGUOUS"] and np.array_equal(got, ref)


def test_the_cond_bound_implies_the_exact_hinge_test() -> None:
    # _log_cond_bounded_below may skip _log_cond_below's SVD only where that test would
    # pass: random transforms (tall, square; conditioning 1..1e3, unbalanced columns),
    # perturbations up to the bound's reach and limits on both sides of the bound
    from frfdecouple.decoupling._refine import (
        _cond_bound_start,
        _log_cond_below,
        _log_cond_bounded_below,
    )

    rng = np.random.default_rng(21)
    fired = decided = 0
    for trial in range(400):
        n_out, r = [(3, 3), (5, 3), (8, 8), (12, 6), (32, 32)][trial % 5]
        U, _ = np.linalg.qr(rng.standard_normal((n_out, r)))
        V, _ = np.linalg.qr(rng.standard_normal((r, r)))
        T0 = (U * np.logspace(0, rng.uniform(0, 3), r)) @ V
        T0 *= np.logspace(-2, 2, r)[rng.permutation(r)]  # column norms spanning decades
        X = rng.standard_normal((r, r)) * 10.0 ** rng.uniform(-6, -0.3)
        start = _cond_bound_start(T0)
        assert start is not None
        A = np.eye(r) + X
        for limit in start[1] + np.array([-0.5, 0.0, 0.01, 0.1, 0.5, 2.0]):
            if _log_cond_bounded_below(A - np.eye(r), start, float(limit)):
                fired += 1
                assert _log_cond_below(T0, A, float(limit))
            decided += 1
    assert fired >= 20 and decided == 2400  # the premise: cases where the bound decides
    assert _cond_bound_start(np.array([[1.0, 0.0], [2.0, 0.0]])) is None  # a zero column
    assert not _log_cond_bounded_below(np.full((2, 2), np.nan), (np.ones(2), 0.0), 10.0)


@pytest.mark.parametrize("nf, r", [(700, 5), (1030, 3), (33, 16)])
def test_frequency_first_magnitudes_of_a_frequency_last_view(nf: int, r: int) -> None:
    # the band's start magnitudes written tile by tile (sizes not multiples of the tile)
    from frfdecouple.decoupling._refine import _interaction_only, _magnitudes_frequency_first

    G = _plant(12, nf, r, 0.3)
    view = np.moveaxis(np.ascontiguousarray(np.moveaxis(G, 0, 2)), 2, 0)
    got = _magnitudes_frequency_first(view)
    assert got.flags["C_CONTIGUOUS"] and np.array_equal(got, np.abs(G))
    ok, E = _interaction_only(view)
    ok_ref, E_ref = _interaction_only(G)
    assert E.flags["C_CONTIGUOUS"] and np.array_equal(E, E_ref) and np.array_equal(ok, ok_ref)
