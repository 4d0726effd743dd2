"""Batched kernels of ``frfdecouple._linalg`` against LAPACK (``np.linalg.eigvals`` / ``inv``).

Reference values: the spectral radius from ``np.linalg.eigvals`` (accurate to about
``n eps ||A||`` for these well-conditioned Perron roots), closed forms for cyclic and
block-diagonal matrices.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from frfdecouple._linalg import (
    PERRON_RTOL,
    inverse_stack,
    perron_bounds,
    perron_root,
    relative_gain_stack,
)


def _rho(A: np.ndarray) -> np.ndarray:
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


# -- Perron root ----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 17])
def test_random_nonnegative_matrices_match_eigvals(n):
    rng = np.random.default_rng(n)
    A = np.abs(rng.standard_normal((300, n, n))) * np.exp(2.0 * rng.standard_normal((300, n, n)))
    got = perron_root(A)
    assert got.shape == (300,)
    np.testing.assert_allclose(got, _rho(A), rtol=10 * PERRON_RTOL, atol=0)


@pytest.mark.parametrize("n", [3, 6, 12])
def test_zero_diagonal_interaction_like_matrices(n):
    # |E| of a nearly decoupled plant: zero diagonal, small off-diagonal entries
    rng = np.random.default_rng(100 + n)
    A = 1e-3 * np.abs(rng.standard_normal((200, n, n)))
    A[:, np.arange(n), np.arange(n)] = 0.0
    np.testing.assert_allclose(perron_root(A), _rho(A), rtol=10 * PERRON_RTOL)


def test_tolerance_is_the_stated_one():
    rng = np.random.default_rng(7)
    A = np.abs(rng.standard_normal((100, 6, 6)))
    loose = perron_root(A, rtol=1e-4)
    exact = _rho(A)
    err = np.abs(loose - exact) / exact
    assert np.all(err <= 0.5e-4 * (1 + 1e-9))
    assert np.any(err > 1e-12)  # the loose tolerance did stop early somewhere


@pytest.mark.parametrize("n,weights", [(2, [4.0, 1.0]), (3, [1.0, 1.0, 8.0]),
                                       (5, [3.0, 0.5, 2.0, 1.0, 0.25])])
def test_periodic_cyclic_matrices(n, weights):
    # a weighted n-cycle: eigenvalues are the n-th roots of prod(w), all of one modulus,
    # so an unshifted power iteration would oscillate forever
    A = np.zeros((n, n))
    for i in range(n):
        A[i, (i + 1) % n] = weights[i]
    expected = float(np.prod(weights)) ** (1.0 / n)
    assert perron_root(A) == pytest.approx(expected, rel=10 * PERRON_RTOL)
    assert perron_root(A) == pytest.approx(float(_rho(A)), rel=1e-10)


def test_bipartite_periodic_matrix():
    # period 2 on a 2 + 3 bipartite graph: spectrum symmetric about 0
    rng = np.random.default_rng(3)
    A = np.zeros((5, 5))
    A[:2, 2:] = rng.random((2, 3))
    A[2:, :2] = rng.random((3, 2))
    ev = np.linalg.eigvals(A)
    assert np.isclose(np.max(ev.real), -np.min(ev.real))
    assert perron_root(A) == pytest.approx(float(_rho(A)), rel=10 * PERRON_RTOL)


def test_reducible_matrices():
    rng = np.random.default_rng(11)
    diag = np.diag([1.0, 2.0, 3.0, 4.0])  # Perron vector e_4: zeros elsewhere
    upper = np.triu(rng.random((4, 4)))  # triangular: rho is the largest diagonal entry
    lower_first = np.triu(rng.random((4, 4)))
    lower_first[0, 0] = 9.0  # dominant block first: the other entries of x decay to 0
    blocks = np.zeros((4, 4))
    blocks[0, 1] = blocks[1, 0] = 1.0
    blocks[2, 3] = blocks[3, 2] = 5.0  # two periodic irreducible blocks
    nilpotent = np.triu(rng.random((4, 4)), k=1)  # rho = 0
    zero = np.zeros((4, 4))
    A = np.stack([diag, upper, lower_first, blocks, nilpotent, zero])
    got = perron_root(A)
    np.testing.assert_allclose(got[:4], [4.0, np.max(np.diag(upper)), 9.0, 5.0],
                               rtol=10 * PERRON_RTOL)
    np.testing.assert_allclose(got[4:], 0.0, atol=1e-12)


def test_defective_perron_root_falls_back_to_eigvals():
    # a Jordan block at the Perron root: the bounds close only like 1/k, so the
    # iteration stops at max_iter and eigvals finishes the matrix
    A = np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 1.0], [0.0, 0.0, 2.0]])
    assert perron_root(A, max_iter=5) == pytest.approx(2.0, rel=1e-12)


def test_batch_shape_is_kept():
    rng = np.random.default_rng(5)
    A = rng.random((2, 3, 4, 4))
    got = perron_root(A)
    assert got.shape == (2, 3)
    np.testing.assert_allclose(got, _rho(A), rtol=10 * PERRON_RTOL)
    assert perron_root(np.zeros((0, 3, 3))).shape == (0,)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(1, 6), st.integers(1, 6))
              .map(lambda s: (s[0], s[1], s[1])),
              elements=st.floats(0.0, 1e3, allow_subnormal=False)))
def test_property_matches_eigvals_and_scales(A):
    exact = _rho(A)
    got = perron_root(A)
    scale = np.max(A, axis=(1, 2))
    np.testing.assert_allclose(got, exact, rtol=1e-9, atol=1e-9 * np.max(scale, initial=0.0))
    # homogeneous of degree 1 and invariant under a diagonal similarity
    d = np.array([2.0 ** (k % 3) for k in range(A.shape[-1])])
    similar = A * d[None, :, None] / d[None, None, :]
    np.testing.assert_allclose(perron_root(similar), got, rtol=1e-9,
                               atol=1e-9 * np.max(scale, initial=0.0))
    np.testing.assert_allclose(perron_root(4.0 * A), 4.0 * got, rtol=1e-9,
                               atol=4e-9 * np.max(scale, initial=0.0))


@pytest.mark.parametrize("bad,match", [
    (np.ones((3, 2)), r"stack of square matrices \(\.\.\., n, n\), got shape \(3, 2\)"),
    (np.ones(3), r"stack of square matrices"),
    (-np.eye(3), r"nonnegative, got a smallest entry -1"),
    (np.full((3, 3), np.nan), r"finite, got NaN or Inf"),
])
def test_perron_root_refuses_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        perron_root(bad)


@pytest.mark.parametrize("kwargs,match", [({"rtol": 0.0}, r"rtol must be a number in \(0, 1\)"),
                                          ({"rtol": 2.0}, r"rtol must be a number in \(0, 1\)"),
                                          ({"max_iter": 0}, r"max_iter must be an integer >= 1"),
                                          ({"max_iter": 2.5}, r"max_iter must be an integer")])
def test_perron_root_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        perron_root(np.ones((3, 3)), **kwargs)


# -- inverses and the relative gain ------------------------------------------------------------
def test_inverse_stack_matches_inv_and_flags_singular_members():
    rng = np.random.default_rng(2)
    G = rng.standard_normal((50, 4, 4)) + 1j * rng.standard_normal((50, 4, 4))
    G[7] = np.outer([1.0, 2.0, 3.0, 4.0j], [1.0, -1.0, 2.0, 0.5])  # rank one
    G[9, :, 3] = G[9, :, 0] * (1 + 1e-17)  # singular to working precision
    inv, regular = inverse_stack(G)
    assert regular.shape == (50,)
    assert not regular[7] and not regular[9] and regular.sum() == 48
    assert np.all(np.isnan(inv[7])) and np.all(np.isnan(inv[9]))
    np.testing.assert_allclose(inv[regular], np.linalg.inv(G[regular]), rtol=1e-10, atol=1e-12)


def test_inverse_stack_with_an_exactly_singular_member():
    G = np.stack([np.eye(3), np.zeros((3, 3)), 2.0 * np.eye(3)])
    inv, regular = inverse_stack(G)
    assert regular.tolist() == [True, False, True]
    np.testing.assert_allclose(inv[2], 0.5 * np.eye(3))
    assert np.all(np.isnan(inv[1]))


def test_singularity_threshold_is_the_singular_value_one():
    # smallest singular value just above / below n eps times the largest
    n = 3
    eps = np.finfo(float).eps
    U, _ = np.linalg.qr(np.random.default_rng(4).standard_normal((n, n)))
    mats = [U @ np.diag([1.0, 1.0, f * n * eps]) @ U.T for f in (4.0, 0.25)]
    _, regular = inverse_stack(np.stack(mats))
    assert regular.tolist() == [True, False]


def test_relative_gain_rows_and_columns_sum_to_one():
    rng = np.random.default_rng(6)
    G = rng.standard_normal((40, 5, 5)) + 1j * rng.standard_normal((40, 5, 5))
    gain, regular = relative_gain_stack(G)
    assert regular.all()
    np.testing.assert_allclose(gain.sum(axis=-1), 1.0, atol=1e-10)
    np.testing.assert_allclose(gain.sum(axis=-2), 1.0, atol=1e-10)
    np.testing.assert_allclose(gain, G * np.swapaxes(np.linalg.inv(G), -1, -2), rtol=1e-10)


def test_relative_gain_of_a_triangular_matrix_is_identity():
    G = np.array([[2.0, 0.0, 0.0], [1.0, 3.0, 0.0], [4.0, -1.0, 1.0]])
    gain, regular = relative_gain_stack(G)
    assert bool(regular)
    np.testing.assert_allclose(gain, np.eye(3), atol=1e-15)


def test_inverse_stack_refuses_non_square():
    with pytest.raises(ValueError, match=r"G must be a stack of square matrices"):
        inverse_stack(np.ones((2, 3)))


# -- perron_bounds ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_perron_bounds_enclose_the_root_and_tighten(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.random((50, 6, 6)) * (rng.random((50, 6, 6)) < 0.6)  # some reducible
    ref = _rho(A)
    prev = None
    for steps in (0, 3, 30):
        lo, up = perron_bounds(A, steps)
        assert np.all(lo <= ref * (1 + 1e-12)) and np.all(up >= ref * (1 - 1e-12))
        if prev is not None:
            assert np.all(up - lo <= prev + 1e-15)
        prev = up - lo
    # step 0: the smallest and largest row sums
    lo0, up0 = perron_bounds(A, 0)
    np.testing.assert_allclose(up0, A.sum(axis=2).max(axis=1))
    np.testing.assert_allclose(lo0, A.sum(axis=2).min(axis=1))


def test_perron_bounds_periodic_matrix_closes() -> None:
    A = np.array([[0.0, 4.0, 0.0], [0.0, 0.0, 1.0], [2.0, 0.0, 0.0]])  # 3-cycle, rho = 2
    lo, up = perron_bounds(A, 60)
    assert lo <= 2.0 <= up and up - lo < 1e-8


@pytest.mark.parametrize("scale", [2.0 ** -1022, 1e-300, 1e300, 1.7e308 / 4])
def test_perron_root_holds_at_the_ends_of_the_float_range(scale):
    # all-equal 2x2 and 3x3 blocks: the root is n * scale (b c underflowed to 0 at 2^-1022)
    for n in (2, 3):
        got = perron_root(np.full((n, n), scale))
        assert got == pytest.approx(n * scale, rel=1e-12)
