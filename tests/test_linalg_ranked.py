"""``perron_root_ranked``: Perron roots exact only at the order statistics asked for.

Reference: :func:`perron_root` on the whole stack; the wanted order statistics (and so
``np.median`` / ``np.quantile`` reading them) must be equal bit for bit, every other entry
must lie on the correct side of each of them.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple._linalg import perron_root, perron_root_ranked


def _interaction_like(rng: np.random.Generator, N: int, n: int, spread: float) -> np.ndarray:
    A = rng.random((N, n, n)) * np.exp(spread * rng.standard_normal((N, 1, 1)))
    A[:, np.arange(n), np.arange(n)] = 0.0
    return A


def _ranks(N: int) -> set[int]:
    return {N // 2 - 1, N // 2, int(np.floor(0.9 * (N - 1))), int(np.floor(0.9 * (N - 1))) + 1}


@pytest.mark.parametrize(("N", "n", "spread"), [(500, 3, 0.5), (2000, 8, 1.0), (300, 16, 0.01),
                                                (1000, 6, 0.0)])
def test_order_statistics_are_bit_identical_to_the_full_roots(N, n, spread):
    rng = np.random.default_rng(N + n)
    A = _interaction_like(rng, N, n, spread)
    full = perron_root(A)
    ranked = perron_root_ranked(A, _ranks(N))
    assert np.median(ranked) == np.median(full)
    assert np.quantile(ranked, 0.9) == np.quantile(full, 0.9)
    for k in _ranks(N):
        assert np.sort(ranked)[k] == np.sort(full)[k]


def test_other_entries_are_ranked_correctly_not_exact():
    rng = np.random.default_rng(3)
    A = _interaction_like(rng, 3000, 5, 1.0)
    full = perron_root(A)
    k = 1500
    ranked = perron_root_ranked(A, [k])
    pivot = np.sort(full)[k]
    # every entry is on the same side of the wanted order statistic as its exact root
    np.testing.assert_array_equal(np.sign(ranked - pivot), np.sign(full - pivot))
    assert not np.array_equal(ranked, full)  # most are only bounded, not computed


def test_reducible_and_periodic_members():
    rng = np.random.default_rng(5)
    A = _interaction_like(rng, 400, 4, 0.3)
    A[::7, 2:, :2] = 0.0  # reducible: block triangular
    A[1::11] = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                         [2.0, 0.0, 0.0, 0.0]])  # a 4-cycle, periodic
    full = perron_root(A)
    ranked = perron_root_ranked(A, range(0, 400, 37))
    np.testing.assert_array_equal(np.sort(ranked)[::37], np.sort(full)[::37])


@pytest.mark.parametrize("n", [1, 2])
def test_closed_form_sizes_are_the_full_roots(n):
    A = np.random.default_rng(n).random((100, n, n))
    np.testing.assert_array_equal(perron_root_ranked(A, [50]), perron_root(A))


def test_small_stacks_are_computed_whole():
    A = np.random.default_rng(9).random((20, 5, 5))
    np.testing.assert_array_equal(perron_root_ranked(A, [3]), perron_root(A))


@settings(max_examples=30, deadline=None)
@given(st.integers(40, 400), st.integers(3, 7), st.integers(0, 2**31 - 1),
       st.floats(0.0, 0.999))
def test_property_any_rank_is_exact(N, n, seed, q):
    A = _interaction_like(np.random.default_rng(seed), N, n, 0.7)
    k = int(q * N)
    assert np.sort(perron_root_ranked(A, [k]))[k] == np.sort(perron_root(A))[k]


@pytest.mark.parametrize(("A", "ranks", "match"), [
    (np.ones((40, 3, 3)), [40], r"ranks must lie in 0 \.\. 39, got 40 \.\. 40"),
    (np.ones((40, 3, 3)), [-1, 2], r"ranks must lie in 0 \.\. 39, got -1"),
    (np.ones((3, 3)), [0], r"A must be a stack \(N, n, n\), got shape \(3, 3\)"),
    (-np.ones((40, 3, 3)), [0], "A must be nonnegative"),
    (np.ones((40, 3, 4)), [0], "A must be a stack of square matrices"),
])
def test_refuses_bad_input(A, ranks, match):
    with pytest.raises(ValueError, match=match):
        perron_root_ranked(A, ranks)
