"""``frfdecouple._linalg.perron_vectors`` against LAPACK (``np.linalg.eig``) and closed forms.

Reference values: the dominant eigenpair from ``np.linalg.eig`` (right and left), closed
forms for cyclic (periodic) and block-triangular (reducible) matrices.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from frfdecouple._linalg import PERRON_RTOL, perron_vectors


def _eig_pair(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dominant root and right / left vectors (largest entry 1) by ``np.linalg.eig``."""
    k = np.arange(A.shape[0])
    w, V = np.linalg.eig(A)
    j = np.argmax(w.real, axis=1)
    wl, Vl = np.linalg.eig(np.swapaxes(A, 1, 2))
    jl = np.argmax(wl.real, axis=1)
    u, v = np.abs(V[k, :, j]), np.abs(Vl[k, :, jl])
    return w.real[k, j], u / u.max(axis=1, keepdims=True), v / v.max(axis=1, keepdims=True)


def _residuals(A: np.ndarray, rho: np.ndarray, u: np.ndarray, v: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Normwise relative residuals ``||A u - rho u|| / (rho ||u||)`` and the left one."""
    ru = np.max(np.abs(np.einsum("kij,kj->ki", A, u) - rho[:, None] * u), axis=1)
    rv = np.max(np.abs(np.einsum("kji,kj->ki", A, v) - rho[:, None] * v), axis=1)
    return ru / (rho * u.max(axis=1)), rv / (rho * v.max(axis=1))


def _assert_stated_residual(A: np.ndarray, u: np.ndarray, v: np.ndarray, rtol: float) -> None:
    """``||B x - theta x||_inf <= rtol theta`` with ``theta = x^T B x / x^T x`` (``max x = 1``)."""
    for x, B in ((u, A), (v, np.swapaxes(A, 1, 2))):
        Bx = np.einsum("kij,kj->ki", B, x)
        theta = np.sum(x * Bx, axis=1) / np.sum(x * x, axis=1)
        assert np.all(np.max(np.abs(Bx - theta[:, None] * x), axis=1) <= rtol * theta)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 17])
def test_random_nonnegative_matrices_match_eig(n):
    rng = np.random.default_rng(n)
    A = np.abs(rng.standard_normal((200, n, n))) * np.exp(2.0 * rng.standard_normal((200, n, n)))
    rho, u, v = perron_vectors(A)
    ref, ur, vr = _eig_pair(A)
    assert rho.shape == (200,) and u.shape == v.shape == (200, n)
    np.testing.assert_allclose(rho, ref, rtol=1e-12, atol=0)
    # positive matrices: the vectors are unique; the residual is at the stated tolerance
    np.testing.assert_allclose(u, ur, atol=1e-8)
    np.testing.assert_allclose(v, vr, atol=1e-8)
    ru, rv = _residuals(A, rho, u, v)
    assert np.all(ru <= 1e-9) and np.all(rv <= 1e-9)
    _assert_stated_residual(A, u, v, PERRON_RTOL)
    assert np.all(u >= 0) and np.all(v >= 0)
    np.testing.assert_array_equal(u.max(axis=1), 1.0)


@pytest.mark.parametrize("n", [3, 6, 12])
def test_zero_diagonal_interaction_like_matrices(n):
    # |E| of a nearly decoupled plant: zero diagonal, small off-diagonal entries
    rng = np.random.default_rng(100 + n)
    A = 1e-3 * np.abs(rng.standard_normal((150, n, n)))
    A[:, np.arange(n), np.arange(n)] = 0.0
    rho, u, v = perron_vectors(A)
    ref, ur, vr = _eig_pair(A)
    np.testing.assert_allclose(rho, ref, rtol=1e-12)
    np.testing.assert_allclose(u, ur, atol=1e-8)
    np.testing.assert_allclose(v, vr, atol=1e-8)


@pytest.mark.parametrize("rtol", [1e-4, 1e-8])
def test_tolerance_is_the_stated_one(rtol):
    rng = np.random.default_rng(7)
    A = np.abs(rng.standard_normal((100, 6, 6)))
    rho, u, v = perron_vectors(A, rtol=rtol)
    ref, _, _ = _eig_pair(A)
    _assert_stated_residual(A, u, v, rtol)
    # the two-sided quotient is second order: the root far below the vectors' tolerance
    np.testing.assert_allclose(rho, ref, rtol=max(rtol**1.5, 1e-12))


@pytest.mark.parametrize("n,weights", [(2, [4.0, 1.0]), (3, [1.0, 1.0, 8.0]),
                                       (5, [3.0, 0.5, 2.0, 1.0, 0.25])])
def test_periodic_cyclic_matrices(n, weights):
    # A e_i = w_i e_{i+1}: the spectrum is rho times the n-th roots of unity, all of modulus rho
    A = np.zeros((n, n))
    for i, w in enumerate(weights):
        A[(i + 1) % n, i] = w
    expected = float(np.prod(weights)) ** (1.0 / n)
    rho, u, v = perron_vectors(A)
    assert float(rho) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(A @ u, expected * u, rtol=0, atol=1e-11 * expected)
    np.testing.assert_allclose(A.T @ v, expected * v, rtol=0, atol=1e-11 * expected)
    assert np.all(u > 0) and np.all(v > 0)


def test_two_by_two_periodic_closed_form():
    rho, u, v = perron_vectors(np.array([[0.0, 4.0], [1.0, 0.0]]))
    assert float(rho) == pytest.approx(2.0, rel=1e-14)
    np.testing.assert_allclose(u, [1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(v, [0.5, 1.0], atol=1e-12)


def test_reducible_with_a_simple_root_gives_the_derivative():
    # block upper triangular [[A1, C], [0, A2]], rho(A1) = 3 > rho(A2) = 1: u = (u1, 0),
    # v positive; the derivative v^T dA u / v^T u matches finite differences
    A1 = np.array([[1.0, 2.0], [2.0, 1.0]])  # rho 3
    A2 = np.array([[0.5, 0.5], [0.5, 0.5]])  # rho 1
    A = np.block([[A1, np.ones((2, 2))], [np.zeros((2, 2)), A2]])
    rho, u, v = perron_vectors(A)
    assert float(rho) == pytest.approx(3.0, rel=1e-13)
    np.testing.assert_allclose(u, [1.0, 1.0, 0.0, 0.0], atol=10 * PERRON_RTOL)
    assert np.all(v[2:] > 0.1)
    grad = np.outer(v, u) / (v @ u)
    rng = np.random.default_rng(3)
    dA = np.abs(rng.standard_normal((4, 4)))  # nonnegative: A + h dA stays nonnegative
    h = 1e-7
    fd = (perron_vectors(A + 2 * h * dA)[0] - perron_vectors(A + h * dA)[0]) / h
    fd0 = (perron_vectors(A + h * dA)[0] - perron_vectors(A)[0]) / h
    assert float(np.sum(grad * dA)) == pytest.approx(float(2 * fd0 - fd), rel=1e-6)


def test_defective_root_is_flagged_by_orthogonal_vectors():
    # [[B, C], [0, B]] with C > 0: a defective double root, v^T u = 0 (no derivative)
    B = np.array([[0.0, 1.0], [1.0, 0.0]])
    A = np.block([[B, np.ones((2, 2))], [np.zeros((2, 2)), B]])
    rho, u, v = perron_vectors(A, max_iter=50)
    assert float(rho) == pytest.approx(1.0, rel=1e-6)
    cosine = (u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))
    assert cosine < 1e-6


def test_block_diagonal_equal_roots_give_a_convex_combination():
    # diag(B, B): a semisimple double root; the formula gives a convex combination of the
    # blocks' derivatives (a valid subgradient within the block pattern)
    B = np.array([[0.0, 2.0], [0.5, 0.0]])  # rho 1
    A = np.block([[B, np.zeros((2, 2))], [np.zeros((2, 2)), B]])
    rho, u, v = perron_vectors(A)
    assert float(rho) == pytest.approx(1.0, rel=1e-13)
    vu = float(v @ u)
    assert vu > 0.1
    grad = np.outer(v, u) / vu
    # the diagonal blocks of grad are multiples of the block derivative, weights summing to 1
    _, ub, vb = perron_vectors(B)
    dB = np.outer(vb, ub) / (vb @ ub)
    a = grad[:2, :2].ravel() @ dB.ravel() / (dB.ravel() @ dB.ravel())
    b = grad[2:, 2:].ravel() @ dB.ravel() / (dB.ravel() @ dB.ravel())
    np.testing.assert_allclose(grad[:2, :2], a * dB, atol=1e-12)
    np.testing.assert_allclose(grad[2:, 2:], b * dB, atol=1e-12)
    assert a >= 0 and b >= 0 and a + b == pytest.approx(1.0, rel=1e-12)


def test_zero_and_nilpotent_matrices():
    rho, u, v = perron_vectors(np.zeros((3, 4, 4)))
    np.testing.assert_array_equal(rho, 0.0)
    nil = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    rho, u, v = perron_vectors(nil, max_iter=20)  # defective at 0: the eig fallback
    assert float(rho) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(nil @ u, 0.0, atol=1e-6)


def test_eig_fallback_after_max_iter_is_still_correct():
    rng = np.random.default_rng(11)
    A = np.abs(rng.standard_normal((50, 7, 7)))
    rho, u, v = perron_vectors(A, max_iter=1)  # nothing converges in one step
    ref, ur, vr = _eig_pair(A)
    np.testing.assert_allclose(rho, ref, rtol=1e-12)
    np.testing.assert_allclose(u, ur, atol=1e-10)
    np.testing.assert_allclose(v, vr, atol=1e-10)


def test_warm_start_agrees_with_the_cold_one_and_is_deterministic():
    rng = np.random.default_rng(5)
    A = np.abs(rng.standard_normal((80, 6, 6)))
    rho, u, v = perron_vectors(A)
    B = A * (1.0 + 0.05 * rng.standard_normal(A.shape)) ** 2  # a nearby stack
    cold = perron_vectors(B)
    warm = perron_vectors(B, start=(u, v))
    again = perron_vectors(B, start=(u, v))
    np.testing.assert_allclose(warm[0], cold[0], rtol=1e-12)
    np.testing.assert_allclose(warm[1], cold[1], atol=1e-9)
    np.testing.assert_allclose(warm[2], cold[2], atol=1e-9)
    for a, b in zip(warm, again, strict=True):
        np.testing.assert_array_equal(a, b)
    # a start with zeros is floored (every positive vector gives valid bounds)
    z = np.zeros_like(u)
    z[:, 0] = 1.0
    np.testing.assert_allclose(perron_vectors(B, start=(z, z))[0], cold[0], rtol=1e-12)


def test_batch_shape_and_empty_stacks():
    rng = np.random.default_rng(2)
    A = np.abs(rng.standard_normal((3, 4, 5, 5)))
    rho, u, v = perron_vectors(A)
    assert rho.shape == (3, 4) and u.shape == v.shape == (3, 4, 5)
    flat = perron_vectors(A.reshape(-1, 5, 5))
    np.testing.assert_array_equal(rho.ravel(), flat[0])
    rho0, u0, v0 = perron_vectors(np.zeros((0, 3, 3)))
    assert rho0.shape == (0,) and u0.shape == v0.shape == (0, 3)


@pytest.mark.parametrize("bad,match", [
    (np.ones((2, 3)), "square"),
    (-np.ones((3, 3)), "nonnegative"),
    (np.full((3, 3), np.nan), "finite"),
])
def test_refuses_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        perron_vectors(bad)


@pytest.mark.parametrize("kwargs,match", [
    ({"rtol": 0.0}, "rtol"), ({"rtol": 1.5}, "rtol"), ({"max_iter": 0}, "max_iter"),
    ({"max_iter": True}, "max_iter"), ({"start": (np.ones(3),)}, "pair"),
    ({"start": (np.ones(2), np.ones(3))}, "start u"),
    ({"start": (np.ones(3), -np.ones(3))}, "start v"),
])
def test_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        perron_vectors(np.ones((3, 3)), **kwargs)


_mats = arrays(np.float64, (4, 4), elements=st.floats(0.0, 10.0, allow_subnormal=False))


@settings(max_examples=60, deadline=None)
@given(_mats, st.floats(1e-3, 1e3), st.permutations(range(4)))
def test_scaling_and_permutation_invariance(A, c, perm):
    A = A + 0.1  # positive: a unique, simple Perron root and vectors
    rho, u, v = perron_vectors(A)
    P = np.eye(4)[list(perm)]
    rs, us, vs = perron_vectors(c * A)
    assert float(rs) == pytest.approx(c * float(rho), rel=1e-11)
    np.testing.assert_allclose(us, u, atol=1e-9)
    rp, up, vp = perron_vectors(P @ A @ P.T)
    assert float(rp) == pytest.approx(float(rho), rel=1e-11)
    np.testing.assert_allclose(up, P @ u, atol=1e-9)
    np.testing.assert_allclose(vp, P @ v, atol=1e-9)
    # the Collatz-Wielandt bracket of the returned vector holds the root
    ratio = (A @ u) / u
    assert ratio.min() * (1 - 1e-12) <= float(rho) <= ratio.max() * (1 + 1e-12)
