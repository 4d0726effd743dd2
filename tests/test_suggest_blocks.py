"""Choosing the block structure: a gyroscopic rotor is found, a near-proportional pair is not.

The criterion: ../docs/method.md#9-block-decoupling
"""

import warnings

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import suggest_blocks
from frfdecouple.decoupling._blocks import apply_blocks
from frfdecouple.decoupling._suggest import BLOCK_GAIN, _partitions
from frfdecouple.examples import avis_like, gyroscopic_plant, planted_block_system


@pytest.fixture(scope="module")
def gyro():
    g = gyroscopic_plant(noise=1e-3, n_freq=600)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        return g, suggest_blocks(g.frf)


def test_gyroscopic_rotor_gives_its_two_tilt_blocks(gyro):
    g, s = gyro
    assert s.blocks == (2, 2, 1, 1) and not s.is_diagonal
    d = s.decoupling
    assert g.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-2
    # the block decoupling's off-block energy is at the noise level: that of the true
    # transforms on the same noisy data
    floor = apply_blocks(g.frf, g.Ty, g.Tu, g.blocks).diagnostics.offblock_energy[0]
    assert d.diagnostics.offblock_energy[0] < 1.5 * floor
    assert d.diagnostics.block_interaction[0] <= s.diagonal_interaction / BLOCK_GAIN
    # while the diagonal decoupling leaves a large interaction inside each merged pair
    for ch in s.channels:
        if len(ch) == 2:
            assert s.pair_interaction[ch[0], ch[1]] > 0.5
    assert "lower the median interaction" in s.reason and "merged: channels" in s.reason
    assert "<- proposed" in s.table() and s.summary().startswith("suggested blocks (2, 2, 1, 1)")


def test_no_spin_no_block():
    # without the gyroscopic term every tilt axis is its own SISO channel: separable
    g = gyroscopic_plant(spin_hz=0.0, noise=1e-3, n_freq=400)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = suggest_blocks(g.frf)
    assert s.blocks == (1,) * 6 and s.is_diagonal and s.decoupling is None
    assert "keep the diagonal decoupling" in s.reason


def test_planted_pair_found_and_never_worse_than_diagonal():
    p = planted_block_system(3, blocks=(2, 1), n_freq=300, noise=1e-4, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = suggest_blocks(p.frf)
    assert s.blocks == (2, 1)
    assert s.decoupling.diagnostics.block_interaction[0] < s.diagonal_interaction
    assert [c.blocks for c in s.candidates] == [(2, 1)]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_avis_like_near_proportional_pair_is_not_a_block(seed):
    a = avis_like(seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = suggest_blocks(a.frf, band=(1.0, 60.0), integrator=1,
                           weighting=fd.Butterworth(order=5, low=0.5, high=60.0))
    assert s.is_diagonal, s.summary()
    assert not any(c.earned for c in s.candidates)
    if seed == 0:  # the pair the diagonal decoupling warns about is nearly proportional
        assert s.diagonal.diagnostics.max_channel_cosine > 0.99
        assert "nearly proportional" in s.reason


def test_partitions():
    assert list(_partitions(4, 2)) == [(2, 2), (2, 1, 1), (1, 1, 1, 1)]
    assert len(list(_partitions(6, 3))) == 7


@pytest.mark.parametrize("kwargs, match", [
    ({"gain": 1.0}, "gain must be > 1"),
    ({"max_block": 1}, "max_block must be >= 2"),
    ({"band": (1e6, 2e6)}, "lies outside the data"),
])
def test_errors(kwargs, match):
    p = planted_block_system(3, blocks=(2, 1), n_freq=50, seed=0)
    with pytest.raises(ValueError, match=match):
        suggest_blocks(p.frf, **kwargs)
    with pytest.raises(ValueError, match="at least 2 channels"):
        suggest_blocks(fd.FRF(p.frf.freq, p.frf.H[:1, :1]))


def test_two_channels_have_no_coarser_structure_to_try():
    p = planted_block_system(2, blocks=(2,), n_freq=100, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = suggest_blocks(p.frf)
    assert s.blocks == (1, 1) and s.candidates == ()
    assert np.isfinite(s.diagonal_interaction)


@pytest.mark.slow
def test_robust_decouple_blocks_auto_on_the_gyroscopic_rotor():
    g = gyroscopic_plant(noise=1e-3, n_freq=300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        res = fd.robust_decouple(g.frf, blocks="auto", restarts=0)
    assert res.blocks.blocks == (2, 2, 1, 1)
    d = res.block_decoupling
    assert d is not None and d.blocks == (2, 2, 1, 1)
    assert g.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-2
    assert isinstance(res.best, fd.Decoupling)  # the diagonal result stays where it was
    assert "blocks='auto' found blocks (2, 2, 1, 1)" in res.block_reason
    assert res.block_reason in str(res)


@pytest.mark.slow
def test_robust_decouple_blocks_auto_keeps_a_separable_plant_diagonal():
    p = planted_block_system(3, blocks=(1, 1, 1), n_freq=200, noise=1e-4, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        res = fd.robust_decouple(p.frf, blocks="auto", restarts=0)
        plain = fd.robust_decouple(p.frf, restarts=0)
    assert res.block_decoupling is None and res.blocks.is_diagonal
    assert res.block_reason.startswith("blocks='auto' kept the diagonal result")
    assert np.array_equal(res.best.Ty, plain.best.Ty)
    assert plain.blocks is None and plain.block_reason == ""


def test_robust_decouple_blocks_refuses_sizes():
    p = planted_block_system(3, blocks=(2, 1), n_freq=50, seed=0)
    with pytest.raises(ValueError, match="blocks must be None or 'auto'"):
        fd.robust_decouple(p.frf, blocks=(2, 1))
