"""Block-diagonal decoupling on planted plants with known answers, the convention, save/load.

The model, its uniqueness and the convention: ../docs/method.md#9-block-decoupling
"""

import warnings

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF, BlockDecoupling, decouple_blocks, load_block_decoupling
from frfdecouple.examples import largest_block_angle, planted_block_system

CASES = [(5, 5, (2, 2, 1)), (5, 5, (3, 1, 1)), (3, 3, (2, 1)),
         (6, 5, (2, 2, 1)), (6, 5, (3, 1, 1)), (6, 5, (2, 1))]


def floor_offblock(p):
    """Off-block energy of the noisy plant under the *true* transforms: the noise level."""
    true = fd.decoupling._blocks.apply_blocks(p.frf, p.Ty, p.Tu, p.blocks)
    return true.diagnostics.offblock_energy[0]


@pytest.mark.parametrize("n_out, n_in, blocks", CASES)
def test_exact_planted_blocks_recovered(n_out, n_in, blocks):
    p = planted_block_system(n_out, n_in, blocks=blocks, n_freq=400, seed=3)
    d = decouple_blocks(p.frf, blocks)
    assert isinstance(d, BlockDecoupling)
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-6
    assert d.rel_error < 1e-10
    assert d.diagnostics.offblock_energy[1] < 1e-10
    assert [S.H.shape for S in d.block_frfs] == [(L, L, 400) for L in d.blocks]
    assert d.decoupled.H.shape == (sum(blocks), sum(blocks), 400)


@pytest.mark.parametrize("n_out, n_in, blocks", CASES)
def test_noisy_planted_blocks_recovered_to_the_noise_level(n_out, n_in, blocks):
    p = planted_block_system(n_out, n_in, blocks=blocks, n_freq=400, noise=1e-3, seed=3)
    d = decouple_blocks(p.frf, blocks)
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-2
    # the off-block energy is that of the true transforms on the same noisy data
    assert d.diagnostics.offblock_energy[0] < 1.5 * floor_offblock(p)


def test_blocks_in_any_order_are_matched():
    p = planted_block_system(5, blocks=(2, 2, 1), n_freq=300, seed=8)
    d = decouple_blocks(p.frf, (1, 2, 2))
    assert d.blocks == (1, 2, 2)
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-6
    # a wrong structure is not matched to the truth
    assert largest_block_angle((p.Ty, p.Tu, p.blocks), (d.Ty, d.Tu, (2, 2, 1))) > 0.1


def test_convention_orthonormal_blocks_and_most_diagonal_rotation():
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=300, noise=1e-4, seed=2)
    d = decouple_blocks(p.frf, (2, 1, 1))
    for s in d.slices:
        assert np.allclose(d.Ty[:, s].T @ d.Ty[:, s], np.eye(s.stop - s.start), atol=1e-12)
        assert np.allclose(d.Tu[s] @ d.Tu[s].T, np.eye(s.stop - s.start), atol=1e-12)
    for m in range(d.rank):  # largest entries positive
        assert d.Ty[np.argmax(np.abs(d.Ty[:, m])), m] > 0
        assert d.Tu[m, np.argmax(np.abs(d.Tu[m]))] > 0
    S = d.block_frfs[0].H

    def diag_energy(G):
        return float(np.sum(np.abs(G[0, 0]) ** 2 + np.abs(G[1, 1]) ** 2))

    best = diag_energy(S)
    assert np.sum(np.abs(S[0, 0]) ** 2) >= np.sum(np.abs(S[1, 1]) ** 2)  # ordered by energy
    rng = np.random.default_rng(0)
    for _ in range(20):  # any other rotation inside the block is less diagonal
        a, b = rng.uniform(-0.3, 0.3, 2)
        U = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        V = np.array([[np.cos(b), -np.sin(b)], [np.sin(b), np.cos(b)]])
        assert diag_energy(np.einsum("ap,abf,bq->pqf", U, S, V, optimize=True)) <= best * (
            1 + 1e-9)


def test_one_block_over_a_square_plant_is_the_most_diagonal_rotation():
    # an already diagonal plant under one block: Ty = Tu = I up to the order by energy
    f = np.linspace(1.0, 50.0, 200)
    s = 2j * np.pi * f
    H = np.zeros((3, 3, f.size), complex)
    for i, (g, wn) in enumerate(((1.0, 5.0), (3.0, 20.0), (0.5, 40.0))):
        w = 2 * np.pi * wn
        H[i, i] = g * w**2 / (s**2 + 0.1 * w * s + w**2)
    d = decouple_blocks(FRF(f, H), (3,))
    energy = np.sum(np.abs(H[[0, 1, 2], [0, 1, 2]]) ** 2, axis=1)
    order = np.argsort(-energy)
    assert np.allclose(d.Ty, np.eye(3)[:, order], atol=1e-6)
    assert np.allclose(d.Tu, np.eye(3)[order], atol=1e-6)
    assert d.rel_error < 1e-12
    assert np.allclose(d.block_frfs[0].H, H[np.ix_(order, order)], atol=1e-6 * np.abs(H).max())


def test_one_block_rotation_is_orthogonal_on_a_coupled_plant():
    p = planted_block_system(2, blocks=(1, 1), n_freq=200, seed=1)
    d = decouple_blocks(p.frf, (2,))
    assert np.allclose(d.Ty.T @ d.Ty, np.eye(2)) and np.allclose(d.Tu @ d.Tu.T, np.eye(2))
    assert d.rel_error < 1e-12
    assert d.diagnostics.block_interaction == (0.0, 0.0)


def test_weighted_and_preprocessed_fit():
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=300, noise=1e-3, seed=5)
    # (a band that cuts off a block's modes would leave its dynamics nearly proportional to
    # the others' static tails there: then no method can tell the blocks apart)
    d = decouple_blocks(p.frf, (2, 1, 1), band=(1.0, 1000.0), integrator=1,
                        weighting=fd.Butterworth(order=2, low=0.5, high=2000.0),
                        weights=np.ones(p.frf.H.shape))
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-2
    assert d.band == (1.0, 1000.0) and d.options["integrator"] == 1
    assert d.options["weights"] == "array"


def test_summary_save_and_load(tmp_path):
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=120, noise=1e-4, seed=6)
    d = decouple_blocks(p.frf, (2, 1, 1), band=(2.0, 800.0))
    text = d.summary()
    assert "blocks (2, 1, 1) (c1 c2), (c3), (c4)" in text and "off-block energy" in text
    assert str(d) == text
    for name in ("r.json", "r.npz"):
        d.save(tmp_path / name)
        rec = load_block_decoupling(tmp_path / name)
        assert np.array_equal(rec.Ty, d.Ty) and np.array_equal(rec.Tu, d.Tu)
        assert rec.blocks == d.blocks and rec.band == d.band
        assert "Block decoupling (btd) read from" in rec.summary()
        again = rec.apply(p.frf)
        assert isinstance(again, BlockDecoupling)
        assert abs(again.rel_error - d.rel_error) < 1e-9 * max(d.rel_error, 1e-12) + 1e-15
    with pytest.raises(ValueError, match="use .json or .npz"):
        d.save(tmp_path / "r.txt")
    fd.decouple(p.frf, band=(2.0, 800.0)).save(tmp_path / "diag.json")
    with pytest.raises(ValueError, match="a diagonal result: read it with load_decoupling"):
        load_block_decoupling(tmp_path / "diag.json")
    with pytest.raises(ValueError, match="is for 4 x 4"):
        load_block_decoupling(tmp_path / "r.json").apply(FRF(p.frf.freq, p.frf.H[:3, :3]))
    # the transforms export like a Decoupling's
    paths = fd.export_transforms(d, tmp_path / "axis")
    assert np.array_equal(fd.load_transforms(tmp_path / "axis")[0], d.Ty) and len(paths) == 4


def test_reconstruct_and_transforms():
    p = planted_block_system(6, 5, blocks=(2, 1), n_freq=100, seed=9)
    d = decouple_blocks(p.frf, (2, 1))
    assert np.allclose(d.reconstruct(), p.frf.H, atol=1e-10 * np.abs(p.frf.H).max())
    assert np.allclose(d.output_transform @ d.Ty, np.eye(3), atol=1e-10)
    assert np.allclose(d.Tu @ d.input_transform, np.eye(3), atol=1e-10)


def test_ill_conditioned_transforms_warn():
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=100, cond=1e3, seed=2)
    with pytest.warns(fd.DecouplingWarning, match="ill-conditioned transforms"):
        d = decouple_blocks(p.frf, (2, 1, 1))
    assert d.diagnostics.warnings


@pytest.mark.parametrize("blocks, kwargs, exc, match", [
    ((3, 2), {}, ValueError, r"sum 5 > min\(n_out, n_in\) = 4"),
    ("2,1", {}, TypeError, "sequence of block sizes"),
    ((2, 0), {}, ValueError, "blocks entry must be >= 1"),
    ((2, 1), {"init": "svd"}, ValueError, "init must be"),
    ((2, 1), {"band": (1e5, 2e5)}, ValueError, "lies outside the data"),
    ((2, 1), {"weighting": 3.0}, TypeError, "weighting must be"),
    ((2, 1), {"weights": np.ones((2, 2, 2))}, ValueError, "weights must have the shape of H"),
    ((2, 1), {"integrator": 9}, ValueError, "integrator must be <= 4"),
    ((2, 1), {"seed": -2}, ValueError, "seed must be >= 0"),
])
def test_errors(blocks, kwargs, exc, match):
    p = planted_block_system(4, blocks=(2, 1), n_freq=50, seed=0)
    with pytest.raises(exc, match=match):
        decouple_blocks(p.frf, blocks, **kwargs)


def test_zero_weight_everywhere_refused():
    p = planted_block_system(3, blocks=(2, 1), n_freq=50, seed=0)
    with pytest.raises(ValueError, match="zero weight to every frequency"):
        decouple_blocks(p.frf, (2, 1), weighting=lambda f: np.zeros_like(f))
    with pytest.raises(TypeError, match="frf must be an FRF"):
        decouple_blocks(p.frf.H, (2, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        decouple_blocks(p.frf, (2, 1))  # a clean fit issues no warning


def test_bad_block_result_files_are_refused_by_name(tmp_path):
    import json

    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="bad.json.*not valid JSON"):
        load_block_decoupling(bad)
    p = planted_block_system(3, blocks=(2, 1), n_freq=40, seed=0)
    d = decouple_blocks(p.frf, (2, 1))
    meta = d.to_dict()
    meta["blocks"] = [1, 1]
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(meta), encoding="utf-8")
    with pytest.raises(ValueError, match=r"blocks \(1, 1\) disagree on the number of channels"):
        load_block_decoupling(wrong)
    del meta["Ty"]
    wrong.write_text(json.dumps(meta), encoding="utf-8")
    with pytest.raises(ValueError, match=r"lacks \['Ty'\]"):
        load_block_decoupling(wrong)
    (tmp_path / "x.txt").write_text("1", encoding="utf-8")
    with pytest.raises(ValueError, match="use .json or .npz"):
        load_block_decoupling(tmp_path / "x.txt")
