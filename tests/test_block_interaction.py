"""Block interaction measures: reduction to the diagonal case, invariances and their absence.

Definitions: ../docs/method.md#9-block-decoupling
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple import FRF, block_interaction_bound, interaction_bound, offblock_energy
from frfdecouple.interaction._blocks import block_norms

BLOCKS = st.sampled_from([(2, 1), (1, 2), (2, 2), (3, 1), (2, 1, 1), (1, 1, 1), (2, 2, 1)])


def random_plant(rng, n, n_freq=4):
    H = rng.standard_normal((n, n, n_freq)) + 1j * rng.standard_normal((n, n, n_freq))
    return FRF(np.arange(1.0, n_freq + 1), H)


def blockdiag(mats):
    n = sum(m.shape[0] for m in mats)
    out = np.zeros((n, n), dtype=mats[0].dtype)
    c = 0
    for m in mats:
        L = m.shape[0]
        out[c:c + L, c:c + L] = m
        c += L
    return out


def transformed(frf, left=None, right=None):
    H = frf.H
    if left is not None:
        H = np.einsum("ab,bjf->ajf", left, H)
    if right is not None:
        H = np.einsum("ibf,bj->ijf", H, right)
    return FRF(frf.freq, H)


def orthogonal(rng, L):
    Q, R = np.linalg.qr(rng.standard_normal((L, L)))
    return Q * np.sign(np.diag(R))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(1, 5))
def test_blocks_of_one_give_the_diagonal_perron_root(seed, n):
    frf = random_plant(np.random.default_rng(seed), n)
    assert np.allclose(block_interaction_bound(frf, (1,) * n), interaction_bound(frf),
                       rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), blocks=BLOCKS)
def test_perron_root_invariant_to_block_input_transforms(seed, blocks):
    rng = np.random.default_rng(seed)
    frf = random_plant(rng, sum(blocks))
    N = blockdiag([rng.standard_normal((L, L)) + 2 * np.eye(L) for L in blocks])
    assert np.allclose(block_interaction_bound(transformed(frf, right=N), blocks),
                       block_interaction_bound(frf, blocks), rtol=1e-8)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), blocks=BLOCKS)
def test_perron_root_invariant_to_scaled_orthogonal_output_transforms(seed, blocks):
    rng = np.random.default_rng(seed)
    frf = random_plant(rng, sum(blocks))
    M = blockdiag([rng.uniform(0.1, 10.0) * orthogonal(rng, L) for L in blocks])
    assert np.allclose(block_interaction_bound(transformed(frf, left=M), blocks),
                       block_interaction_bound(frf, blocks), rtol=1e-8)


def test_perron_root_not_invariant_to_general_output_block_transforms():
    # the decomposition's own freedom: a non-orthogonal transform inside an output block
    rng = np.random.default_rng(0)
    frf = random_plant(rng, 3, n_freq=20)
    M = blockdiag([np.array([[1.0, 3.0], [0.0, 0.2]]), np.eye(1)])
    before = block_interaction_bound(frf, (2, 1))
    after = block_interaction_bound(transformed(frf, left=M), (2, 1))
    assert np.max(np.abs(after / before - 1)) > 0.3


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), blocks=BLOCKS, scale=st.floats(1e-3, 1e3))
def test_offblock_energy_invariant_to_block_orthogonal_and_scalar(seed, blocks, scale):
    rng = np.random.default_rng(seed)
    frf = random_plant(rng, sum(blocks))
    Q = blockdiag([orthogonal(rng, L) for L in blocks])
    P = blockdiag([orthogonal(rng, L) for L in blocks])
    got = offblock_energy(transformed(frf, left=scale * Q, right=P), blocks)
    assert np.allclose(got, offblock_energy(frf, blocks), rtol=1e-9)


def test_offblock_energy_not_invariant_to_block_input_transforms():
    rng = np.random.default_rng(1)
    frf = random_plant(rng, 3, n_freq=20)
    N = blockdiag([np.array([[5.0, 0.0], [2.0, 1.0]]), 0.1 * np.eye(1)])
    before = offblock_energy(frf, (2, 1))
    after = offblock_energy(transformed(frf, right=N), (2, 1))
    assert np.max(np.abs(after / before - 1)) > 0.3
    # while the Perron root does not move
    assert np.allclose(block_interaction_bound(transformed(frf, right=N), (2, 1)),
                       block_interaction_bound(frf, (2, 1)), rtol=1e-9)


def test_known_values_and_edge_cases():
    G = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.5, 0.0, 4.0]])[:, :, None]
    frf = FRF([1.0], G)
    N = block_norms(frf, (2, 1))[:, :, 0]
    # E_12 = G_12 / 4 = [0.25, 0]; E_21 = G_21 G_11^-1 = [0.25, 0]
    assert np.allclose(N, [[0.0, 0.25], [0.25, 0.0]])
    assert np.allclose(block_interaction_bound(frf, (2, 1)), 0.25)
    assert np.allclose(offblock_energy(frf, (2, 1)), np.sqrt(1.25) / np.sqrt(24.0))
    assert block_interaction_bound(frf, (3,)).tolist() == [0.0]
    # a singular diagonal block: the measure is infinite there
    S = FRF([1.0, 2.0], np.stack([np.eye(3), np.diag([1.0, 0.0, 1.0])], axis=2))
    assert np.isinf(block_interaction_bound(S, (2, 1))[1])
    assert block_interaction_bound(S, (2, 1))[0] == 0.0
    Z = FRF([1.0], np.array([[0.0, 1.0], [1.0, 0.0]])[:, :, None])
    assert np.isinf(offblock_energy(Z, (1, 1))[0])


@pytest.mark.parametrize("fn", [block_interaction_bound, offblock_energy])
def test_errors(fn):
    frf = FRF([1.0, 2.0], np.ones((3, 3, 2)))
    with pytest.raises(ValueError, match=r"sum to 4, but the plant has 3 channels"):
        fn(frf, (2, 2))
    with pytest.raises(TypeError, match="sequence of block sizes"):
        fn(frf, 3)
    with pytest.raises(ValueError, match="blocks entry must be >= 1"):
        fn(frf, (3, 0))
    with pytest.raises(ValueError, match="needs a square plant"):
        fn(FRF([1.0], np.ones((3, 2, 1))), (2, 1))
    with pytest.raises(TypeError, match="frf must be an FRF"):
        fn(np.ones((3, 3, 2)), (2, 1))
