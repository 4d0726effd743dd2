"""Adversarial checks of the block decouplers: known answers, edges, honesty, units.

The model and its convention: ../docs/method.md#9-block-decoupling. Each test that guards a
fixed defect says what it was.
"""

import warnings

import numpy as np
import pytest
import scipy.linalg

import frfdecouple as fd
from frfdecouple import FRF, decouple_blocks
from frfdecouple.decoupling._units import _unit_scalings
from frfdecouple.examples import planted_block_system


def _balanced_angle(frf, p, d):
    """Largest principal angle between the true and fitted block subspaces of ``Ty`` and
    ``Tu``, both taken in the units that balance the plant's channels (blocks matched by
    position: the fit keeps the order of the sizes given)."""
    d_out, d_in = _unit_scalings(frf, None)
    worst = 0.0
    for s in d.slices:
        true_y = [t for t in (slice(0, 2), slice(2, 3), slice(3, 4))
                  if t.stop - t.start == s.stop - s.start]
        worst = max(worst, min(
            max(np.max(scipy.linalg.subspace_angles(d_out[:, None] * d.Ty[:, s],
                                                    d_out[:, None] * p[0][:, t])),
                np.max(scipy.linalg.subspace_angles((d.Tu[s] * d_in[None, :]).T,
                                                    (p[1][t] * d_in[None, :]).T)))
            for t in true_y))
    return worst


# -- channels in units far apart --------------------------------------------------------------
@pytest.mark.parametrize("side", ["output", "input"])
@pytest.mark.parametrize("e", [8, 15, 30, 50, 150, 250])
def test_one_channel_in_units_far_apart_is_fitted_exactly(side, e):
    """One output (input) of an exact planted plant in units 10^e apart from the others.

    Before the fix: the rotation that makes each block as diagonal as possible was found
    from differences of energies that cancel, and returned as an angle resolved to 1e-16
    near 0 or 90 degrees, where the optimum lies 10^-g away for a block whose rows lie g
    orders apart: rel_error 6.6e-4 (e = 30) and 0.94 (e = 50) for an exact plant, the block's
    two columns of Ty nearly parallel in balanced units (cond 1e14 .. 3e16); and from
    e = 200 the triangular factors' units (1e200) overflowed the rotations' Gram matrix
    (a RuntimeWarning; at 1e300 a LinAlgError 'SVD did not converge'). And the block's
    orthonormal columns, formed row by row, were orthonormal only to 1e-9 (e = 8), 3e-3
    (e = 15) and not at all from e = 30 (Q'Q - I of 1.07)."""
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=150, seed=3)
    D = np.ones(4)
    D[1] = 10.0**e
    H = p.frf.H * (D[:, None, None] if side == "output" else D[None, :, None])
    frf = FRF(p.frf.freq, H)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = decouple_blocks(frf, (2, 1, 1))
    assert d.rel_error < 1e-13
    assert np.all(np.isfinite(d.Ty)) and np.all(np.isfinite(d.Tu))
    assert any("units far apart" in n for n in d.diagnostics.notes)
    for s in d.slices:  # the convention holds in the data's units
        L = s.stop - s.start
        np.testing.assert_allclose(d.Ty[:, s].T @ d.Ty[:, s], np.eye(L), atol=1e-13)
        np.testing.assert_allclose(d.Tu[s] @ d.Tu[s].T, np.eye(L), atol=1e-13)
    if e <= 150:  # beyond, the small rows of an orthonormal Ty_k lie near the underflow
        truth = ((D[:, None] * p.Ty, p.Tu) if side == "output"
                 else (p.Ty, p.Tu * D[None, :]))
        assert _balanced_angle(frf, truth, d) < 1e-12


# -- block result files ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def fitted():
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=80, noise=1e-3, seed=1)
    return p, decouple_blocks(p.frf, (2, 1, 1), band=(2.0, 500.0))


@pytest.mark.parametrize("ext", ["json", "npz"])
def test_saved_and_loaded_result_reproduces_the_fit_bit_for_bit(fitted, tmp_path, ext):
    p, d = fitted
    path = tmp_path / f"r.{ext}"
    d.save(path)
    rec = fd.load_block_decoupling(path)
    assert np.array_equal(rec.Ty, d.Ty) and np.array_equal(rec.Tu, d.Tu)
    assert (rec.blocks, rec.band, rec.rel_error, rec.method) == (d.blocks, d.band, d.rel_error,
                                                                 d.method)
    again = rec.apply(p.frf)
    assert np.array_equal(again.decoupled.H, d.decoupled.H)
    for a, b in zip(again.block_frfs, d.block_frfs, strict=True):
        assert np.array_equal(a.H, b.H)
    assert again.rel_error == d.rel_error
    assert again.diagnostics.block_interaction == d.diagnostics.block_interaction
    assert again.diagnostics.offblock_energy == d.diagnostics.offblock_energy


@pytest.mark.parametrize("key, value, match", [
    # before the fix each of these loaded, and apply() refused the band without naming the
    # file, or the record carried method 'None' / version '5' / a wrong shape
    ("band", [5, 1], r"band must be \[low, high\] in Hz with 0 <= low < high"),
    ("band", [5, 5], r"band must be \[low, high\] in Hz"),
    ("band", ["nan", 5], r"band must be \[low, high\] in Hz"),
    ("band", [-5, 5], r"band must be \[low, high\] in Hz"),
    ("band", [1, "inf"], r"band must be \[low, high\] in Hz"),
    ("method", None, r"'method' must be a string, got 'None'"),
    ("method", 3, r"'method' must be a string, got '3'"),
    ("version", 5, r"'version' must be a string, got '5'"),
    ("frf.n_out", 9, r"frf 'n_out' is '9', but Ty \(4, 4\) and Tu \(4, 4\) are for 4 x 4"),
    ("Ty", [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
     r"blocks \(2, 1, 1\) have 4 channels, more than min\(n_out, n_in\) = 2"),
])
@pytest.mark.parametrize("ext", ["json", "npz"])
def test_hand_edited_block_result_is_refused_naming_file_and_key(fitted, tmp_path, key, value,
                                                                 match, ext):
    import json

    _, d = fitted
    meta = d.to_dict()
    if key == "frf.n_out":
        meta["frf"]["n_out"] = value
    else:
        meta[key] = value
    if key == "Ty":
        meta["frf"]["outputs"] = ["a", "b"]
    path = tmp_path / f"edited.{ext}"
    if ext == "json":
        path.write_text(json.dumps(meta), encoding="utf-8")
    else:
        with open(path, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match=rf"edited\.{ext}'?: {match}"):
        fd.load_block_decoupling(path)


# -- robust_decouple(blocks="auto") ---------------------------------------------------------
def test_robust_blocks_auto_honours_max_cond():
    """Before the fix, a search run with max_cond=5 (every diagonal candidate above it
    rejected) returned a block decoupling with cond(Tu) = 26 in the search's equilibrated
    units (13.7 in the data's) and a reason that called it found."""
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=150, noise=1e-4, cond=50, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        strict = fd.robust_decouple(p.frf, blocks="auto", max_cond=5.0)
        loose = fd.robust_decouple(p.frf, blocks="auto")
    assert strict.blocks is not None and strict.blocks.blocks == (2, 1, 1)
    assert strict.block_decoupling is None
    assert "> max_cond = 5 (in the search's equilibrated units" in strict.block_reason
    assert strict.block_reason.startswith("blocks='auto' kept the diagonal result")
    # the default max_cond = 100 admits them: the same blocks are found
    assert loose.block_decoupling is not None and loose.block_decoupling.blocks == (2, 1, 1)
    from frfdecouple.decoupling._robust_blocks import _equilibrated_conds

    cy, cu = _equilibrated_conds(loose.block_decoupling, None)
    assert 5.0 < max(cy, cu) <= 100.0
    # judged in the search's own units: its scalings, bit for bit
    from frfdecouple.preprocessing import equilibrate
    d_out, d_in = equilibrate(p.frf.H)
    assert np.array_equal(d_out, loose.output_scaling)
    assert np.array_equal(d_in, loose.input_scaling)


def test_robust_blocks_auto_of_a_lower_rank_search_is_not_compared_across_channels():
    """Before the fix, a rank-3 search of a 5 x 5 plant got a block decoupling of all 5
    channels 'found', its block interaction compared with the rho(|E|) of 3 channels."""
    p = planted_block_system(5, blocks=(2, 1, 1, 1), n_freq=150, noise=1e-4, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        res = fd.robust_decouple(p.frf, blocks="auto", restarts=0,
                                 decouple_options={"rank": 3})
    assert res.best.Ty.shape == (5, 3)
    assert res.block_decoupling is None
    assert res.blocks is not None  # the suggestion, for reference
    assert res.block_reason == (
        "blocks='auto' kept the diagonal result: the search decoupled 3 of the 5 channels "
        "(rank 3), and the structures suggest_blocks tries cover all 5; fit blocks of 3 "
        "channels with decouple_blocks to compare them")


# -- suggest_blocks ---------------------------------------------------------------------------
def test_suggest_blocks_on_two_channels_says_that_nothing_was_tried():
    """Before the fix the reason read 'no block structure lowers the interaction of the
    diagonal decoupling ... by the factor 10', as if blocks had been fitted; none is
    tried on two channels (the single block always scores 0)."""
    p = planted_block_system(2, blocks=(2,), n_freq=100, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = fd.suggest_blocks(p.frf)
    assert s.blocks == (1, 1) and s.candidates == ()
    assert s.reason.startswith("a plant of 2 channels has no block structure to try")
    assert "decouple_blocks(frf, (2,))" in s.reason
    assert "no block structure lowers" not in s.summary()


@pytest.mark.parametrize("blocks", [(2, 1, 1), (2, 2), (3, 1), (2, 2, 1)])
def test_suggest_blocks_finds_a_planted_structure(blocks):
    p = planted_block_system(sum(blocks), blocks=blocks, n_freq=200, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        s = fd.suggest_blocks(p.frf)
    assert s.blocks == blocks
    assert p.largest_angle(s.decoupling.Ty, s.decoupling.Tu, s.decoupling.blocks) < 1e-8
    assert sorted(c for ch in s.channels for c in ch) == list(range(sum(blocks)))


def test_suggest_blocks_keeps_the_diagonal_without_structure():
    from frfdecouple.examples import planted_system

    rng = np.random.default_rng(0)
    H = rng.standard_normal((4, 4, 120)) + 1j * rng.standard_normal((4, 4, 120))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        diag = fd.suggest_blocks(planted_system(4, 4, n_freq=150, seed=1).frf)
        noise = fd.suggest_blocks(FRF(np.logspace(0, 3, 120), H), max_block=2)
    for s in (diag, noise):
        assert s.is_diagonal and s.decoupling is None and s.channels == ()
        assert not any(c.earned for c in s.candidates)


# -- the CLI's --blocks ------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["1_0", "+2,1,1", "\u0662,1,1", "2,1,1.0", "2,,1"])
def test_cli_block_sizes_are_plain_whole_numbers(text):
    """Before the fix '1_0' was read as 10, '+2' as 2 and the Arabic-Indic digit two as 2
    (int() takes them); the error then named sizes the user never wrote."""
    from frfdecouple.cli._blocks import parse_blocks
    from frfdecouple.cli._common import CLIError

    with pytest.raises(CLIError, match="--blocks must be 'auto' or block sizes separated by "
                                       "commas such as 2,1,1, got"):
        parse_blocks(text)


def test_cli_block_sizes_parse():
    from frfdecouple.cli._blocks import parse_blocks

    assert parse_blocks("2,1,1") == (2, 1, 1)
    assert parse_blocks(" 2, 1 ,1 ") == (2, 1, 1)
    assert parse_blocks("Auto") == "auto"
    from frfdecouple.cli._common import CLIError

    with pytest.raises(CLIError, match="--blocks sizes must be whole numbers >= 1"):
        parse_blocks("-1,3")


# -- blocks that carry fewer channels than their sizes ----------------------------------------
def test_blocks_above_the_plants_rank_are_reported():
    """Before the fix a rank-1 plant fitted with blocks (2, 1, 1) gave a block interaction
    of inf and not one warning (decouple warns of negligible channels); a rank-3 plant
    fitted with four channels likewise."""
    f = np.logspace(0, 2, 60)
    H = np.zeros((4, 4, 60), complex)
    H[0, 0] = 1.0 / (1.0 + 1j * f / 10.0)
    with pytest.warns(fd.DecouplingWarning, match=r"block 1 \(size 2\) carries 1; block 2 "
                                                  r"\(size 1\) carries 0; block 3 \(size 1\) "
                                                  r"carries 0 .* hold about 1 of the 4"):
        d = decouple_blocks(FRF(f, H), (2, 1, 1))
    assert d.rel_error < 1e-14
    p = planted_block_system(4, blocks=(2, 1), n_freq=100, seed=4)  # rank 3 on 4 x 4
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        decouple_blocks(p.frf, (2, 1, 1))  # also ill-conditioned: the extra channel is noise
    assert any("carries 0" in str(w.message) and "hold about 3 of the 4" in str(w.message)
               for w in caught)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        decouple_blocks(p.frf, (2, 1))  # its own rank: clean
        decouple_blocks(FRF(f, H[:1, :1]), (1,))


def test_apply_blocks_method_must_be_a_string(fitted, tmp_path):
    """Before the fix method=3 was kept, saved, and the file then refused on loading."""
    from frfdecouple.decoupling._blocks import apply_blocks

    p, d = fitted
    with pytest.raises(TypeError, match="method must be a string naming where the "
                                        "transforms came from, got 3"):
        apply_blocks(p.frf, d.Ty, d.Tu, d.blocks, method=3)
    again = apply_blocks(p.frf, d.Ty, d.Tu, d.blocks, band=d.band, method="btd")
    assert np.array_equal(again.decoupled.H, d.decoupled.H)
    again.save(tmp_path / "a.json")
    assert fd.load_block_decoupling(tmp_path / "a.json").method == "btd"


def test_block_frfs_are_the_decoupled_blocks_only_where_the_model_fits():
    """The docstring said 'for square invertible transforms, the diagonal blocks of
    decoupled'; with noise they are the least squares through Ty and Tu, not those."""
    exact = planted_block_system(4, blocks=(2, 1, 1), n_freq=80, seed=1)
    noisy = planted_block_system(4, blocks=(2, 1, 1), n_freq=80, noise=1e-2, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        de, dn = decouple_blocks(exact.frf, (2, 1, 1)), decouple_blocks(noisy.frf, (2, 1, 1))
    for d, lo, hi in ((de, 0.0, 1e-13), (dn, 1e-4, 0.1)):
        gap = max(np.abs(d.decoupled.H[s, s] - S.H).max() / np.abs(S.H).max()
                  for s, S in zip(d.slices, d.block_frfs, strict=True))
        assert lo <= gap < hi
        rel = np.linalg.norm(d.reconstruct() - d.frf.H) / np.linalg.norm(d.frf.H)
        assert rel == pytest.approx(d.rel_error, rel=1e-12)
    assert "fits exactly (or ``Ty``, ``Tu`` are orthogonal)" in fd.BlockDecoupling.__doc__


def test_loaded_result_applied_outside_its_band_names_the_file(tmp_path):
    """Before the fix apply(frf) said only 'band (100, 500) Hz lies outside the data': a
    band the caller never passed (the file's)."""
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=80, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        d = decouple_blocks(p.frf, (2, 1, 1), band=(100.0, 500.0))
    d.save(tmp_path / "r.json")
    rec = fd.load_block_decoupling(tmp_path / "r.json")
    low = FRF(p.frf.freq[:20], p.frf.H[:, :, :20])
    with pytest.raises(ValueError, match=r"the block result in '.*r\.json' is evaluated over "
                                         r"its stored band: band \(100, 500\) Hz lies outside"):
        rec.apply(low)


# -- known answers and honesty (guards, not fixes) -----------------------------------------------
@pytest.mark.parametrize("n_out, n_in, blocks, cond", [
    (5, 5, (1, 1, 1, 1, 1), 1e3), (6, 4, (2, 2), 100.0), (4, 6, (2, 1, 1), 10.0),
    (7, 7, (3, 2, 2), 10.0), (5, 5, (2, 2, 1), 1.0)])
def test_exact_plants_of_known_condition_are_recovered(n_out, n_in, blocks, cond):
    p = planted_block_system(n_out, n_in, blocks=blocks, n_freq=200, cond=cond, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)  # cond 1e3 is told
        d = decouple_blocks(p.frf, blocks)
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-11
    assert d.rel_error < 1e-13 and d.diagnostics.offblock_energy[1] < 1e-11


def test_reported_measures_are_the_public_functions_of_the_returned_plant():
    p = planted_block_system(5, blocks=(2, 2, 1), n_freq=200, noise=1e-2, seed=5)
    d = decouple_blocks(p.frf, (2, 2, 1), band=(5.0, 500.0), seed=3)
    m = p.frf.band_mask(5.0, 500.0)
    G = FRF(p.frf.freq[m], d.decoupled.H[:, :, m])
    bi = fd.block_interaction_bound(G, d.blocks)
    oe = fd.offblock_energy(G, d.blocks)
    assert d.diagnostics.block_interaction == (np.median(bi), np.percentile(bi, 90))
    assert d.diagnostics.offblock_energy == (np.median(oe), np.percentile(oe, 90))
    assert d.diagnostics.within_block_interaction == np.median(
        fd.block_interaction_bound(G, (1,) * 5))
    # pinv(Ty) H pinv(Tu) as documented, and a second fit with the seed: the same bits
    direct = np.einsum("ij,jkf,kl->ilf", np.linalg.pinv(d.Ty), p.frf.H, np.linalg.pinv(d.Tu),
                       optimize=True)
    np.testing.assert_allclose(direct, d.decoupled.H, rtol=0,
                               atol=1e-12 * np.abs(d.decoupled.H).max())
    again = decouple_blocks(p.frf, (2, 2, 1), band=(5.0, 500.0), seed=3)
    assert np.array_equal(again.Ty, d.Ty) and np.array_equal(again.Tu, d.Tu)
    assert np.array_equal(again.decoupled.H, d.decoupled.H)
    text = d.summary()
    med, p90 = d.diagnostics.block_interaction
    assert f"{med:.3g} / {p90:.3g}" in text
    assert f"{d.rel_error:.3e}" in text and "band 5-500 Hz" in text


def test_weighted_fit_in_units_far_apart_is_not_told_it_lost_channels():
    """A fit with entry weights is not fitted balanced: judged in its units, a block over
    outputs 1e15 apart 'carried 1' of its 2 channels (a false warning of the check above)."""
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=150, seed=3)
    H = p.frf.H * np.array([1.0, 1e15, 1.0, 1.0])[:, None, None]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = decouple_blocks(FRF(p.frf.freq, H), (2, 1, 1), weights="relative")
    assert d.rel_error < 1e-12
    assert not any("carry fewer channels" in str(w.message) for w in caught)
    low = planted_block_system(4, blocks=(2, 1), n_freq=100, seed=4)  # rank 3, one unit
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        decouple_blocks(low.frf, (2, 1, 1), weights="relative")
    assert any("hold about 3 of the 4" in str(w.message) for w in caught)
