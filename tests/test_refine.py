"""The direct refinement (``decoupling._refine``): its analytic gradients and its outcome.

References: central finite differences for every gradient; a planted plant
``G0 = A_true^-1 D B_true^-1`` (``D`` diagonal), whose exact refinement is known to be
diagonal, for the outcome.
"""

from __future__ import annotations

import numpy as np
import pytest

from frfdecouple.decoupling._refine import (
    SIMPLE_COSINE,
    _cond_unit,
    _log_cond_columns,
    perron_root,
    refine_transforms,
)


def _random_plant(rng: np.random.Generator, nf: int, r: int, coupling: float) -> np.ndarray:
    G = coupling * (rng.standard_normal((nf, r, r)) + 1j * rng.standard_normal((nf, r, r)))
    G[:, np.arange(r), np.arange(r)] += 1.0 + rng.random((nf, r))
    return G


def _fd_rho(G: np.ndarray, dG: np.ndarray, h: float = 1e-7) -> np.ndarray:
    return (perron_root(G + h * dG)[0] - perron_root(G - h * dG)[0]) / (2 * h)


@pytest.mark.parametrize("r", [2, 3, 6, 9])
def test_perron_root_gradient_matches_finite_differences(r):
    rng = np.random.default_rng(r)
    G = _random_plant(rng, 40, r, 0.3)
    rho, Gamma = perron_root(G, gradient=True)
    assert Gamma is not None and np.all(np.isfinite(rho))
    for _ in range(3):
        dG = rng.standard_normal(G.shape) + 1j * rng.standard_normal(G.shape)
        analytic = np.real(np.sum(np.conj(Gamma) * dG, axis=(1, 2)))
        np.testing.assert_allclose(analytic, _fd_rho(G, dG), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("r", [3, 6])
def test_perron_root_matches_eigvals(r):
    rng = np.random.default_rng(10 + r)
    G = _random_plant(rng, 60, r, 0.5)
    m = np.abs(G)
    E = m / m[:, np.arange(r), np.arange(r)][:, None, :]
    E[:, np.arange(r), np.arange(r)] = 0.0
    ref = np.max(np.abs(np.linalg.eigvals(E)), axis=1)
    np.testing.assert_allclose(perron_root(G)[0], ref, rtol=1e-12)


def test_zero_diagonal_gives_inf_and_a_zero_gradient():
    rng = np.random.default_rng(1)
    G = _random_plant(rng, 5, 4, 0.2)
    G[2, 1, 1] = 0.0
    rho, Gamma = perron_root(G, gradient=True)
    assert np.isinf(rho[2]) and np.all(np.isfinite(np.delete(rho, 2)))
    assert Gamma is not None
    np.testing.assert_array_equal(Gamma[2], 0.0)


def test_a_root_that_is_not_simple_gets_a_zero_gradient():
    # |E| = [[B, C], [0, B]] at frequency 0 (B = [[0, 1], [1, 0]], C > 0): a defective
    # double root, no derivative; the other frequencies keep theirs
    rng = np.random.default_rng(4)
    G = _random_plant(rng, 6, 4, 0.2)
    G[0] = np.array([[1.0, 1.0, 0.5, 0.5], [1.0, 1.0, 0.5, 0.5],
                     [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0]])
    rho, Gamma = perron_root(G, gradient=True)
    assert Gamma is not None
    assert rho[0] == pytest.approx(1.0, rel=1e-6)
    np.testing.assert_array_equal(Gamma[0], 0.0)
    dG = rng.standard_normal(G.shape) + 1j * rng.standard_normal(G.shape)
    analytic = np.real(np.sum(np.conj(Gamma) * dG, axis=(1, 2)))
    np.testing.assert_allclose(analytic[1:], _fd_rho(G, dG)[1:], rtol=1e-6, atol=1e-8)
    assert 0.0 < SIMPLE_COSINE <= 1e-6


@pytest.mark.parametrize("shape", [(6, 4), (4, 4), (9, 3)])
def test_log_cond_gradient_matches_finite_differences(shape):
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    T0 = rng.standard_normal(shape)
    r = shape[1]
    A = np.eye(r) + 0.3 * rng.standard_normal((r, r))
    lc, g = _log_cond_columns(T0, A)
    assert lc == pytest.approx(np.log(_cond_unit(T0 @ np.linalg.inv(A), 0)), rel=1e-12)
    h = 1e-6
    fd = np.zeros_like(A)
    for i in range(r):
        for j in range(r):
            E = np.zeros_like(A)
            E[i, j] = h
            fd[i, j] = (_log_cond_columns(T0, A + E)[0] - _log_cond_columns(T0, A - E)[0]) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)


def test_log_cond_of_rows_through_the_transpose():
    # the refinement measures Tu = B^-1 Tu0 on unit rows: columns of Tu^T = Tu0^T (B^T)^-1
    rng = np.random.default_rng(8)
    Tu0 = rng.standard_normal((3, 5))
    B = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    lc, _ = _log_cond_columns(Tu0.T, B.T)
    assert lc == pytest.approx(np.log(_cond_unit(np.linalg.inv(B) @ Tu0, 1)), rel=1e-12)


def test_rank_deficient_transform_gives_inf():
    T0 = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])  # a zero column
    lc, g = _log_cond_columns(T0, np.eye(2))
    assert np.isinf(lc) and np.all(g == 0)


def _planted(seed: int, nf: int = 120, r: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``G0 = P D Q`` with ``D`` diagonal plus a little coupling and ``P, Q`` near the identity."""
    rng = np.random.default_rng(seed)
    D = np.zeros((nf, r, r), dtype=complex)
    D[:, np.arange(r), np.arange(r)] = (1.0 + rng.random((nf, r))) * np.exp(
        1j * rng.uniform(-1, 1, (nf, r)))
    D += 0.01 * (rng.standard_normal((nf, r, r)) + 1j * rng.standard_normal((nf, r, r)))
    P = np.eye(r) + 0.15 * rng.standard_normal((r, r))
    Q = np.eye(r) + 0.15 * rng.standard_normal((r, r))
    return P @ D @ Q, np.eye(r), np.eye(r)


def _median_rho(G0: np.ndarray, x: np.ndarray) -> float:
    r = G0.shape[1]
    A = np.eye(r) + x[: r * r].reshape(r, r)
    B = np.eye(r) + x[r * r:].reshape(r, r)
    return float(np.median(perron_root(A @ G0 @ B)[0]))


@pytest.mark.parametrize("seed", [0, 1])
def test_refinement_lowers_the_interaction_of_a_planted_plant(seed):
    G0, Ty0, Tu0 = _planted(seed)
    out = refine_transforms(G0, Ty0, Tu0, max_cond=100.0)
    start = _median_rho(G0, np.zeros_like(out.x))
    end = _median_rho(G0, out.x)
    assert out.objective_end < out.objective_start
    assert end < 0.5 * start  # the planted mixing is largely undone
    # the transforms returned are the ones of x: Ty = Ty0 A^-1, Tu = B^-1 Tu0
    Ty, Tu = out.at(1.0)
    np.testing.assert_allclose(Ty, out.Ty, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Tu, out.Tu, rtol=1e-12, atol=1e-14)


def test_refinement_is_deterministic():
    G0, Ty0, Tu0 = _planted(3)
    a = refine_transforms(G0, Ty0, Tu0, max_cond=100.0, max_iter=25)
    b = refine_transforms(G0, Ty0, Tu0, max_cond=100.0, max_iter=25)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.objective_end == b.objective_end and a.n_iter == b.n_iter


def test_refinement_keeps_the_conditioning_bound():
    # the planted mixing has cond about 1.4; a bound of 1.1 (a soft quadratic penalty with an
    # analytic gradient) holds the transforms near it, at the price of a higher objective
    G0, Ty0, Tu0 = _planted(5)
    tight = refine_transforms(G0, Ty0, Tu0, max_cond=1.1)
    free = refine_transforms(G0, Ty0, Tu0, max_cond=100.0)
    assert max(_cond_unit(tight.Ty, 0), _cond_unit(tight.Tu, 1)) <= 1.1 * 1.06
    assert max(_cond_unit(free.Ty, 0), _cond_unit(free.Tu, 1)) > 1.3
    assert tight.objective_end > free.objective_end


@pytest.mark.parametrize("nf", [300, 2000])
def test_start_statistics_from_ranked_roots_give_the_same_refinement(monkeypatch, nf):
    # the start's median and 90th percentile come from roots exact only at the ranks those
    # read (perron_root_ranked): the refinement must be bit for bit the one computed from
    # every root of the band (2000 frequencies of 4x4: the subset rule applies too)
    from frfdecouple import _linalg
    from frfdecouple.decoupling import _refine

    rng = np.random.default_rng(7)
    G0 = _random_plant(rng, nf, 4, 0.3)
    Ty0, Tu0 = np.eye(4), np.eye(4)
    fast = refine_transforms(G0, Ty0, Tu0, max_cond=100.0, max_iter=15)
    calls = []

    def whole(A, ranks):
        calls.append(len(A))
        return _linalg.perron_root(A)

    monkeypatch.setattr(_refine, "perron_root_ranked", whole)
    ref = refine_transforms(G0, Ty0, Tu0, max_cond=100.0, max_iter=15)
    assert calls == [nf]
    np.testing.assert_array_equal(fast.x, ref.x)
    assert fast.objective_start == ref.objective_start
    assert fast.objective_end == ref.objective_end


def test_a_frequency_last_view_of_the_band_gives_the_same_refinement():
    # refined_candidate passes a frequency-first view of frequency-last products above
    # REFINE_DIRECT_MAX: the refinement must not depend on the layout of its start
    rng = np.random.default_rng(11)
    G0 = _random_plant(rng, 900, 5, 0.3)  # 900 x 25 entries: the subset rule applies
    view = np.moveaxis(np.ascontiguousarray(np.moveaxis(G0, 0, 2)), 2, 0)
    assert not view.flags["C_CONTIGUOUS"]
    a = refine_transforms(G0, np.eye(5), np.eye(5), max_cond=100.0, max_iter=10)
    b = refine_transforms(view, np.eye(5), np.eye(5), max_cond=100.0, max_iter=10)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.objective_start == b.objective_start and a.objective_end == b.objective_end


def test_the_optimisation_runs_under_a_blas_thread_limit_sized_by_the_subset(monkeypatch):
    import contextlib

    from frfdecouple.decoupling import _refine

    sizes = []

    @contextlib.contextmanager
    def record(size):
        sizes.append(size)
        yield

    monkeypatch.setattr(_refine, "blas_threads_for", record)
    rng = np.random.default_rng(12)
    G0 = _random_plant(rng, 2000, 4, 0.3)
    refine_transforms(G0, np.eye(4), np.eye(4), max_cond=100.0, max_iter=3)
    # the real entries (two per complex one) of the 12000 // 16 = 750 fitted frequencies,
    # not of the band
    assert sizes == [2 * 750 * 16]


@pytest.mark.parametrize("max_cond", [100.0, 1.2])
def test_the_inactive_hinge_shortcut_gives_the_same_refinement(monkeypatch, max_cond):
    # _log_cond_below skips the conditioning gradient when both hinges are clearly inactive;
    # with it disabled (always "in doubt") the refinement must be bit for bit the same, with
    # the hinge inactive (max_cond 100) and often active (1.2: the planted mixing exceeds it)
    from frfdecouple.decoupling import _refine

    G0, Ty0, Tu0 = _planted(2)
    a = refine_transforms(G0, Ty0, Tu0, max_cond=max_cond, max_iter=12)
    monkeypatch.setattr(_refine, "_log_cond_below", lambda T0, A, limit: False)
    b = refine_transforms(G0, Ty0, Tu0, max_cond=max_cond, max_iter=12)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.objective_end == b.objective_end


def test_log_cond_below_decides_with_a_margin():
    from frfdecouple.decoupling._refine import _HINGE_MARGIN, _log_cond_below

    T0 = np.diag([1.0, 4.0, 1.0])
    T0[0, 1] = 1.0  # unit columns: not diagonal
    lc, _ = _log_cond_columns(T0, np.eye(3))
    assert _log_cond_below(T0, np.eye(3), lc + 2 * _HINGE_MARGIN)
    assert not _log_cond_below(T0, np.eye(3), lc + 0.5 * _HINGE_MARGIN)
    assert not _log_cond_below(T0, np.zeros((3, 3)), 10.0)  # singular A: in doubt
