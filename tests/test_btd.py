"""The generic block term decomposition: explicit Jacobian, planted ground truth, errors.

The model and its uniqueness: ../docs/method.md#9-block-decoupling
"""

import numpy as np
import pytest
import scipy.linalg

from frfdecouple import BTDResult, btd, cpd
from frfdecouple.solver import _btd


def planted(shape, blocks, seed, noise=0.0):
    rng = np.random.default_rng(seed)
    I, J, K = shape
    r = sum(blocks)
    A = rng.standard_normal((I, r))
    B = rng.standard_normal((J, r))
    X = np.zeros(shape)
    c = 0
    for L in blocks:
        D = rng.standard_normal((L, L, K))
        X += np.einsum("ia,jb,abk->ijk", A[:, c:c + L], B[:, c:c + L], D, optimize=True)
        c += L
    if noise:
        X = X + noise * np.std(X) * rng.standard_normal(X.shape)
    return X, A, B


def angle(P, Q):
    return float(np.max(scipy.linalg.subspace_angles(P, Q)))


def model(A, B, C, blocks, K):
    """The model unfolded ``(I J, K)`` from the parameters, written out term by term."""
    M = _btd._design(A, B, blocks)
    return M @ C.T


def explicit_jacobians(A, B, C, blocks):
    """Jacobians of vec(model) in (vec A, vec B) and in vec C, by central differences.

    The model is linear in each of A, B, C separately, so the differences are
    exact up to rounding.
    """
    K = C.shape[0]
    h = 1e-6
    cols_t = []
    for which, P in (("A", A), ("B", B)):
        for idx in np.ndindex(P.shape):
            Pp, Pm = P.copy(), P.copy()
            Pp[idx] += h
            Pm[idx] -= h
            if which == "A":
                d = model(Pp, B, C, blocks, K) - model(Pm, B, C, blocks, K)
            else:
                d = model(A, Pp, C, blocks, K) - model(A, Pm, C, blocks, K)
            cols_t.append((d / (2 * h)).ravel())
    cols_c = []
    for idx in np.ndindex(C.shape):
        E = np.zeros_like(C)
        E[idx] = 1.0
        cols_c.append(model(A, B, E, blocks, K).ravel())
    return np.array(cols_t).T, np.array(cols_c).T


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("blocks", [(2, 1), (1, 1, 1), (3,)])
def test_gradient_and_gramian_match_assembled_jacobian(blocks, weighted):
    rng = np.random.default_rng(7)
    I, J, K = 3, 4, 6
    X = rng.standard_normal((I, J, K))
    W = rng.uniform(0.5, 2.0, X.shape) if weighted else None
    prob = _btd._Problem(X, W, blocks)
    A = rng.standard_normal((I, sum(blocks)))
    B = rng.standard_normal((J, sum(blocks)))
    M = _btd._design(A, B, blocks)
    C, Lc = prob.project(M)
    g, S = _btd.gradient_and_gramian(prob, A, B, C, Lc)
    Jt, Jc = explicit_jacobians(A, B, C, blocks)
    w2 = np.ones(I * J * K) if W is None else (W * W).reshape(I * J, K).ravel()
    E = (M @ C.T - X.reshape(I * J, K)).ravel()
    g_ref = Jt.T @ (w2 * E)
    Gtt = Jt.T @ (w2[:, None] * Jt)
    Gtc = Jt.T @ (w2[:, None] * Jc)
    Gcc = Jc.T @ (w2[:, None] * Jc)
    S_ref = Gtt - Gtc @ np.linalg.solve(Gcc, Gtc.T)
    assert np.allclose(g, g_ref, rtol=1e-7, atol=1e-7 * np.abs(g_ref).max())
    assert np.allclose(S, S_ref, rtol=1e-6, atol=1e-7 * np.abs(S_ref).max())
    # C is the variable-projection optimum: the gradient in C vanishes
    assert np.abs(Jc.T @ (w2 * E)).max() < 1e-10 * np.abs(g_ref).max()


def test_gramian_null_space_is_the_block_freedom():
    # the objective is invariant under A_k -> A_k M_k, B_k -> B_k N_k: S annihilates them
    rng = np.random.default_rng(3)
    blocks = (2, 1)
    X, A, B = planted((4, 4, 30), blocks, seed=3)
    prob = _btd._Problem(X, None, blocks)
    M = _btd._design(A, B, blocks)
    C, Lc = prob.project(M)
    _, S = _btd.gradient_and_gramian(prob, A, B, C, Lc)
    Mk = np.zeros((3, 3))
    Mk[:2, :2] = rng.standard_normal((2, 2))
    direction = np.concatenate([(A @ Mk).ravel(), np.zeros(B.size)])
    assert np.linalg.norm(S @ direction) < 1e-10 * np.linalg.norm(S) * np.linalg.norm(direction)


@pytest.mark.parametrize("shape, blocks", [((4, 5, 60), (2, 1)), ((6, 6, 200), (2, 2, 1, 1)),
                                           ((6, 5, 300), (3, 1, 1)), ((3, 3, 40), (2, 1)),
                                           ((5, 5, 80), (2, 2, 1))])
@pytest.mark.parametrize("init", ["gevd", "cpd", "auto"])
def test_exact_planted_block_subspaces_recovered(shape, blocks, init):
    if init == "cpd" and max(blocks) > 2:
        pytest.skip("the grouped-CPD start is a heuristic for blocks of two: a 3x3 block with "
                    "a full third mode has CP rank up to 5, so a rank-3 CPD does not see it")
    X, A, B = planted(shape, blocks, seed=sum(shape))
    res = btd(X, blocks, init=init)
    assert isinstance(res, BTDResult)
    assert res.rel_error < 1e-12 and res.converged
    assert res.blocks == blocks
    c = 0
    for k, L in enumerate(blocks):
        Ak, Bk, Dk = res.factors[k]
        assert Ak.shape == (shape[0], L) and Dk.shape == (L, L, shape[2])
        assert np.allclose(Ak.T @ Ak, np.eye(L), atol=1e-12)
        if all(b == L for b in blocks[k:k + 1]) and blocks.count(L) == 1:
            assert angle(A[:, c:c + L], Ak) < 1e-8
            assert angle(B[:, c:c + L], Bk) < 1e-8
        c += L
    assert np.allclose(res.reconstruct(), X, atol=1e-11 * np.abs(X).max())


def test_noisy_planted_and_weighted_uniform_agree():
    blocks = (2, 2, 1)
    X, A, B = planted((5, 6, 400), blocks, seed=11, noise=1e-3)
    a = btd(X, blocks)
    b = btd(X, blocks, weights=np.full(X.shape, 3.0))
    assert a.rel_error < 2e-3
    assert abs(a.rel_error - b.rel_error) < 1e-8 * a.rel_error
    assert angle(A[:, 4:], a.factors[2][0]) < 1e-2
    hist = np.array(a.history)
    assert np.all(np.diff(hist) <= 1e-15)  # Levenberg-Marquardt never accepts an increase


def test_weights_change_the_fit_towards_the_trusted_entries():
    blocks = (2, 1)
    X, A, B = planted((4, 4, 100), blocks, seed=5)
    rng = np.random.default_rng(0)
    bad = X.copy()
    bad[0] += 0.3 * np.std(X) * rng.standard_normal(bad[0].shape)  # one corrupted output
    W = np.ones(X.shape)
    W[0] = 1e-4
    plain = btd(bad, blocks)
    weighted = btd(bad, blocks, weights=W)
    err = [angle(A[1:, 2:], r.factors[1][0][1:]) for r in (plain, weighted)]
    assert err[1] < 0.1 * err[0]


def test_all_blocks_of_one_is_the_cpd():
    X, A, B = planted((4, 4, 50), (1, 1, 1), seed=2, noise=1e-2)
    a = btd(X, (1, 1, 1))
    c = cpd(X, 3)
    assert abs(a.rel_error - c.rel_error) < 1e-6 * c.rel_error


def test_deterministic_for_a_seed_and_given_start():
    X, A, B = planted((5, 5, 60), (2, 1, 1), seed=4, noise=1e-3)
    a = btd(X, (2, 1, 1), seed=3)
    b = btd(X, (2, 1, 1), seed=3)
    assert np.array_equal(a.A, b.A) and a.rel_error == b.rel_error
    g = btd(X, (2, 1, 1), init=(a.A, a.B))
    assert g.init == "given" and g.rel_error <= a.rel_error * (1 + 1e-9)
    assert "BTD in rank-(L, L, .) blocks (2, 1, 1)" in str(a)


def test_groupings_enumerates_each_assignment_once():
    units = [[0], [1], [2], [3]]
    got = list(_btd._groupings(units, (2, 2)))
    assert len(got) == 3  # {01|23}, {02|13}, {03|12}
    got = list(_btd._groupings(units, (2, 1, 1)))
    assert len(got) == 6  # choose the pair; the two singles are interchangeable
    pair = [[0, 1], [2], [3]]
    got = list(_btd._groupings(pair, (2, 1, 1)))
    assert got == [[[0, 1], [2], [3]]]  # a conjugate pair is never split over two blocks


def test_large_data_are_scaled_exactly():
    X, A, B = planted((3, 3, 40), (2, 1), seed=1)
    a = btd(X, (2, 1))
    b = btd(X * 2.0**700, (2, 1))
    assert b.rel_error < 1e-12
    assert np.allclose(b.factors[0][2], a.factors[0][2] * 2.0**700, rtol=1e-8,
                       atol=1e-8 * 2.0**700 * np.abs(a.factors[0][2]).max())


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"X": np.zeros((3, 3))}, ValueError, "3-way"),
    ({"X": np.zeros((3, 3, 4))}, ValueError, "all zero"),
    ({"blocks": (2, 2)}, ValueError, r"sum L_k = 4 <= min\(I, J\) = 3"),
    ({"blocks": 2}, TypeError, "sequence of block sizes"),
    ({"blocks": ()}, TypeError, "sequence of block sizes"),
    ({"blocks": (2, 0)}, ValueError, "block size must be >= 1"),
    ({"init": "svd"}, ValueError, "init must be"),
    ({"init": (np.ones((3, 2)), np.ones((3, 3)))}, ValueError, "init factors must have shapes"),
    ({"init": (np.ones((3, 3)),)}, ValueError, "pair"),
    ({"weights": np.ones((3, 3, 5))}, ValueError, "weights must have the shape"),
    ({"weights": -np.ones((3, 3, 4))}, ValueError, "non-negative"),
    ({"weights": np.zeros((3, 3, 4))}, ValueError, "nothing to fit"),
    ({"max_iter": 0}, ValueError, "max_iter must be >= 1"),
    ({"tol": -1.0}, ValueError, "tol must be >= 0"),
    ({"seed": -1}, ValueError, "seed must be >= 0"),
])
def test_errors(kwargs, exc, match):
    X, _, _ = planted((3, 3, 4), (2, 1), seed=0)
    args = {"X": X, "blocks": (2, 1)} | kwargs
    with pytest.raises(exc, match=match):
        btd(args.pop("X"), args.pop("blocks"), **args)


def test_nan_refused_and_memory_limit_named(monkeypatch):
    X, _, _ = planted((3, 3, 10), (2, 1), seed=0)
    Y = X.copy()
    Y[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="X contains 1 non-finite"):
        btd(Y, (2, 1))
    monkeypatch.setattr(_btd, "MAX_WORK_BYTES", 10)
    with pytest.raises(ValueError, match="MiB per iteration"):
        btd(X, (2, 1))
