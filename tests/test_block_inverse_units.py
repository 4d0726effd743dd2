"""The inverses of block transforms for a plant whose channels are in units far apart (the
blocks helper's found-not-fixed item, session 15).

The block convention gives each block orthonormal columns in the data's units: with one
output ``10^15`` (or more) above the others the columns of a block lie along the large and
the small output, and the entries that carry the small channel's direction sit ``10^-15``
below the others on the large output's row. The inverse of the transform alone lost them
(an exact plant fitted to ``rel_error`` 5.7e-15 showed off-block energies of 1.1); the
inverses are now taken in the units that balance the data's channels
(:func:`frfdecouple.decoupling._blocks.block_inverses`). Further apart (``10^50``) the
balanced transform's columns are ``10^50`` apart too, each with an entry on a row another
column dominates: ``transform_inverse`` scaled the rows first and found it singular; it now
tries the columns first as well, and keeps the better-conditioned scaling.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frfdecouple import FRF, apply_blocks, decouple_blocks, load_block_decoupling
from frfdecouple.decoupling._result import transform_inverse
from frfdecouple.examples import planted_block_system


def _plant(scale: float) -> FRF:
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=150, seed=3)
    return FRF(p.frf.freq, p.frf.H * np.array([1.0, scale, 1.0, 1.0])[:, None, None])


@pytest.mark.parametrize("scale", [1e15, 1e50, 1e-40])
def test_an_exact_block_plant_in_units_far_apart_is_block_diagonal(scale: float) -> None:
    frf = _plant(scale)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ill-conditioned in the data's units, as it is
        d = decouple_blocks(frf, (2, 1, 1))
    assert d.rel_error < 1e-13
    assert max(d.diagnostics.offblock_energy) < 1e-12


def test_the_inverse_properties_apply_and_a_saved_file_agree(tmp_path) -> None:  # type: ignore[no-untyped-def]
    frf = _plant(1e15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = decouple_blocks(frf, (2, 1, 1))
        again = apply_blocks(frf, d.Ty, d.Tu, d.blocks)
        d.save(tmp_path / "b.json")
        loaded = load_block_decoupling(tmp_path / "b.json").apply(frf)
    for other in (again, loaded):
        assert np.array_equal(other.decoupled.H, d.decoupled.H)
    G = np.einsum("ab,bcf,cd->adf", d.output_transform, frf.H, d.input_transform,
                  optimize=True)
    np.testing.assert_allclose(G, d.decoupled.H, rtol=1e-12, atol=0.0)


def test_ordinary_block_transforms_keep_pinv() -> None:
    """Units near each other: the inverses are ``transform_inverse``'s, that is ``pinv``."""
    frf = _plant(1.0)
    d = decouple_blocks(frf, (2, 1, 1))
    assert np.array_equal(d.output_transform, np.linalg.pinv(d.Ty))
    assert np.array_equal(d.input_transform, np.linalg.pinv(d.Tu))


def test_columns_far_apart_under_a_shared_row_are_inverted() -> None:
    """``T = Te diag(u)`` with columns 1 and 3 ``2^-166`` below column 2 and a zero in row 2
    of column 2: scaled by rows first, row 2 went to 1 and rows 1 and 3 kept entries
    ``2^-166`` in columns 1 and 3 (singular to rounding, so ``pinv`` of ``T``, which drops
    those columns); scaled by columns first it is ``Te``, whose inverse is exact to
    rounding: ``inv(T) = diag(u)^-1 inv(Te)``."""
    Te = np.array([[0.47, 1.4, -1.17],
                   [1.05, 0.0, 0.47],
                   [-1.17, -1.4, 0.35]])
    u = np.array([2.0**-166, 1.0, 2.0**-166])
    T = Te * u[None, :]
    inv = transform_inverse(T)
    np.testing.assert_allclose(inv * u[:, None], np.linalg.inv(Te), rtol=1e-13, atol=1e-15)


def test_a_graded_but_regular_diagonal_block_is_inverted() -> None:
    """A diagonal block with rows 1e17 apart has singular values as far apart (below ``L
    eps`` of the largest) though it is regular: its block interaction read inf (the
    blocks helper's reproducer; the true value is 0, block (1, 2) being zero). A block
    singular in any units stays inf."""
    from frfdecouple import block_interaction_bound

    G = np.eye(3, dtype=complex)[:, :, None].repeat(2, axis=2)
    G[0, 0], G[0, 1], G[1, 0], G[1, 1], G[2, 0] = 1e17, 2e17, 1.0, 3.0, 1e-3
    assert np.array_equal(block_interaction_bound(FRF([1.0, 2.0], G), (2, 1)), [0.0, 0.0])
    G[0, 1] = 3e17  # rows proportional: singular
    assert np.all(np.isinf(block_interaction_bound(FRF([1.0, 2.0], G), (2, 1))))


def test_suggest_blocks_finds_the_planted_blocks_of_a_plant_in_units_far_apart() -> None:
    from frfdecouple import suggest_blocks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = suggest_blocks(_plant(1e15))
    assert s.blocks == (2, 1, 1)
