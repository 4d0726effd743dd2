"""The faster ``perron_vectors`` (and its unchecked entry for the refinement) against the
iteration it replaced, kept verbatim in ``tests/_perron_reference.py``: equal bit for bit.

The refinement is a capped L-BFGS whose end point moves with the last bits of its
evaluations, so the speed-up had to leave every bit of the roots and vectors as it was:
cold and warm starts, random and structured stacks, reducible matrices (the ``eig``
fallback), and a warm-started stack in which one Noda solve is exactly singular (that step
sends every vector of the solve's stack to the power step, the one coupling between the
matrices of a stack).
"""

from __future__ import annotations

import numpy as np
import pytest
from _perron_reference import perron_vectors_reference

from frfdecouple._linalg import perron_vectors, perron_vectors_unchecked
from frfdecouple.decoupling._refine import REFINE_PERRON_MAX_ITER, REFINE_PERRON_RTOL


def _same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return all(x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y)
               for x, y in zip(a, b, strict=True))


def _stacks() -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(12)
    out = []
    for n, N in ((3, 40), (5, 200), (8, 374), (16, 60), (32, 20)):
        A = rng.random((N, n, n)) ** 3  # entries spanning decades
        A[:, np.arange(n), np.arange(n)] = 0.0  # as the refinement's |E|
        out.append((f"random{n}", A))
        B = A * (rng.random((N, n, n)) < 0.4)  # sparse: some reducible, some periodic
        out.append((f"sparse{n}", B))
    big = rng.random((30, 6, 6)) * np.logspace(-200, 200, 30)[:, None, None]  # scaled
    out.append(("scaled", big))
    edge = rng.random((4, 4, 4)) * np.array([1e-310, 1e-300, 1e300, 1e307])[:, None, None]
    out.append(("extreme", edge))  # the scaling's exponent clipped (subnormal, near overflow)
    return out


@pytest.mark.parametrize("name, A", _stacks())
@pytest.mark.parametrize("rtol, max_iter", [(1e-12, 300), (REFINE_PERRON_RTOL,
                                                            REFINE_PERRON_MAX_ITER), (1e-6, 3)])
def test_cold_and_warm_equal_the_reference(name: str, A: np.ndarray, rtol: float,
                                           max_iter: int) -> None:
    ref = perron_vectors_reference(A, rtol=rtol, max_iter=max_iter)
    assert _same(perron_vectors(A, rtol=rtol, max_iter=max_iter), ref)
    assert _same(perron_vectors_unchecked(A, rtol=rtol, max_iter=max_iter), ref)
    # warm start from the vectors of the stack, on a perturbed stack (as the refinement)
    rng = np.random.default_rng(3)
    A2 = A * (1.0 + 1e-3 * rng.standard_normal(A.shape)) ** 2
    start = (ref[1], ref[2])
    ref2 = perron_vectors_reference(A2, rtol=rtol, max_iter=max_iter, start=start)
    assert _same(perron_vectors(A2, rtol=rtol, max_iter=max_iter, start=start), ref2)
    assert _same(perron_vectors_unchecked(A2, rtol=rtol, max_iter=max_iter, start=start), ref2)


def test_singular_noda_solve_couples_the_stack_as_before() -> None:
    # diag(2, [[0, 1], [1, 0]]) from (1, 1, 0.5): the upper bound is the root 2 exactly, so
    # 2 I - A is singular and the whole warm-started step falls back to power steps
    rng = np.random.default_rng(5)
    A = rng.random((9, 3, 3))
    A[4] = [[2.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
    u0 = np.ones((9, 3))
    u0[4] = [1.0, 1.0, 0.5]
    start = (u0, np.ones((9, 3)))
    ref = perron_vectors_reference(A, start=start, max_iter=40)
    with pytest.raises(np.linalg.LinAlgError):  # the premise: that step's solve is singular
        np.linalg.solve(2.0 * np.eye(3) - A[4], u0[4])
    assert _same(perron_vectors(A, start=start, max_iter=40), ref)
    assert _same(perron_vectors_unchecked(A, rtol=1e-12, max_iter=40, start=start), ref)


def test_batched_shapes_and_empty_stack_equal_the_reference() -> None:
    A = np.random.default_rng(1).random((2, 3, 4, 4))
    assert _same(perron_vectors(A), perron_vectors_reference(A))
    assert _same(perron_vectors(np.zeros((0, 3, 3))), perron_vectors_reference(np.zeros((0, 3, 3))))
    assert _same(perron_vectors_unchecked(np.zeros((0, 3, 3)), rtol=1e-12, max_iter=10),
                 perron_vectors_reference(np.zeros((0, 3, 3))))
    z = np.zeros((5, 4, 4))  # zero matrices: Ax = 0, no Noda step at all
    assert _same(perron_vectors(z, start=(np.ones((5, 4)), np.ones((5, 4)))),
                 perron_vectors_reference(z, start=(np.ones((5, 4)), np.ones((5, 4)))))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_unchecked_entry_still_rejects_non_finite(bad: float) -> None:
    A = np.ones((4, 3, 3))
    A[2, 1, 0] = bad
    with pytest.raises(ValueError, match="finite"):
        perron_vectors_unchecked(A, rtol=1e-12, max_iter=10)


@pytest.mark.parametrize("entries, message", [
    ([[1.0, -2.0], [np.nan, 1.0]], "finite"),  # NaN and a negative entry: NaN is named first
    ([[1.0, -np.inf], [1.0, 1.0]], "finite"),
    ([[1.0, 2.0], [3.0, np.inf]], "finite"),
    ([[1.0, -0.5], [1.0, 1.0]], r"nonnegative, got a smallest entry -0.5"),
])
def test_input_check_messages_keep_their_order(entries: list[list[float]], message: str) -> None:
    from frfdecouple._linalg import perron_root

    A = np.array(entries)
    for f in (perron_root, perron_vectors, perron_vectors_reference):
        with pytest.raises(ValueError, match=message):
            f(A)


@pytest.mark.parametrize("n", [3, 8, 16, 32])
def test_premise_batched_kernels_do_not_depend_on_the_stack(n: int) -> None:
    # the iteration compacts its working stack after every step: that leaves the bits as
    # they were because np.matmul, the einsum row dots and np.linalg.solve of one matrix
    # give the same result in any stack (checked here, subsets down to a single matrix)
    rng = np.random.default_rng(n)
    S, x = rng.random((40, n, n)) ** 3, rng.random((40, n))

    def step(S: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, ...]:
        Ax = np.matmul(S, x[:, :, None])[:, :, 0]
        th = np.einsum("ij,ij->i", x, Ax) / np.einsum("ij,ij->i", x, x)
        y = np.linalg.solve(th[:, None, None] * np.eye(n) - S, x[:, :, None])[:, :, 0]
        return Ax, th, y

    full = step(S, x)
    for sel in (np.arange(1), np.array([7]), np.arange(3, 40, 3), np.arange(20, 40)):
        assert all(np.array_equal(a[sel], b) for a, b in zip(full, step(S[sel], x[sel]),
                                                           strict=True))
