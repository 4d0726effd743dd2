"""Adversarial inputs to the many-sets, batch and blocks API: the defects they found, fixed.

Each test fails on the code before its fix (a RuntimeWarning turned into an error by
``filterwarnings``, an undocumented exception, or a wrong number).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.cli import main
from frfdecouple.decoupling._blocks import apply_blocks
from frfdecouple.preprocessing._strategies import slice_weighting, strategy_weights

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

TY = np.array([[1.0, 0.3], [0.2, 1.0]])
TU = np.array([[1.0, -0.4], [0.1, 1.0]])


def _plant(f: np.ndarray, poles: tuple[float, float], scale: float = 1.0) -> FRF:
    s = 2j * np.pi * np.asarray(f, dtype=float)
    S = np.stack([1 / (s**2 + 0.6 * w * s + w**2) for w in 2 * np.pi * np.asarray(poles)])
    return FRF(f, scale * np.einsum("im,mf,mj->ijf", TY, S, TU, optimize=True))


def _pair(scale_a: float = 1.0, scale_b: float = 1.0, n: int = 40) -> tuple[FRF, FRF]:
    return (_plant(np.linspace(1, 50, n), (5, 20), scale_a),
            _plant(np.linspace(2, 60, n - 5), (8, 30), scale_b))


def _diagonal(n: int = 40) -> FRF:
    f = np.linspace(1, 50, n)
    s = 2j * np.pi * f
    H = np.zeros((2, 2, n), complex)
    H[0, 0], H[1, 1] = 1 / (s + 10), 1 / (s + 100)
    return FRF(f, H)


# -- weighting strategies in any units (preprocessing) ------------------------------------
@pytest.mark.parametrize("name", ["slice", "relative"])
@pytest.mark.parametrize("unit", [1e300, 1e-300])
def test_strategy_weights_do_not_depend_on_the_units(name: str, unit: float) -> None:
    a, _ = _pair()
    ref = strategy_weights(a, name)
    got = strategy_weights(FRF(a.freq, a.H * unit), name)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_slice_weighting_in_units_of_1e300() -> None:
    a, _ = _pair()
    ref = slice_weighting(a, None)(a.freq)
    np.testing.assert_allclose(slice_weighting(FRF(a.freq, a.H * 1e300), None)(a.freq), ref,
                               rtol=1e-12)


@pytest.mark.parametrize("unit", [1e300, 1e-300])
def test_decouple_sets_relative_weights_in_extreme_units(unit: float) -> None:
    a, b = _pair()
    ref = fd.decouple_sets([a, b], weights="relative")
    got = fd.decouple_sets([FRF(a.freq, a.H * unit), FRF(b.freq, b.H * unit)],
                           weights="relative")
    assert got.worst_median < 1e-8
    np.testing.assert_allclose(got.Ty, ref.Ty, atol=1e-8)


# -- robust_decouple_sets ---------------------------------------------------------------------
@pytest.mark.parametrize("units", [(1e-300, 1.0), (1e300, 1.0), (1e300, 1e300)])
def test_robust_decouple_sets_on_sets_in_very_different_units(units: tuple[float, float]
                                                               ) -> None:
    a, b = _pair(*units)
    r = fd.robust_decouple_sets([a, b], classical=False, nominal_search=False)
    assert r.best.worst_median < 1e-8
    assert np.all(np.isfinite(r.best.set_norms)) and np.all(r.best.set_norms > 0)


def test_robust_search_on_exactly_diagonal_sets_does_not_warn() -> None:
    d = _diagonal()
    r = fd.robust_decouple_sets([d, d], classical=False, nominal_search=False)
    assert r.chosen == "identity" and r.best.worst_median == 0.0
    assert fd.robust_decouple(d, band=(1, 50), classical=False).chosen == "identity"


def test_robust_decouple_sets_on_one_channel_skips_the_refinement() -> None:
    d = _diagonal()
    o = FRF(d.freq, d.H[:1, :1])
    r = fd.robust_decouple_sets([o, o], classical=False)
    assert r.chosen == "identity"
    assert not any(c.name.startswith("refined") for c in r.candidates)


def test_robust_decouple_sets_argument_types() -> None:
    a, b = _pair()
    for name in ("classical", "nominal_search", "refine"):
        with pytest.raises(TypeError, match=f"{name} must be True or False, got 'no'"):
            fd.robust_decouple_sets([a, b], **{name: "no"})
    with pytest.raises(TypeError, match="strategies must be a sequence of names.*'none'"):
        fd.robust_decouple_sets([a, b], strategies="none")
    with pytest.raises(TypeError, match="decouple_options must be a mapping.*got int"):
        fd.robust_decouple_sets([a, b], decouple_options=5)  # type: ignore[arg-type]


def test_robust_decouple_sets_solver_option_is_not_a_deprecated_call() -> None:
    a, b = _pair()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        r = fd.robust_decouple_sets([a, b], decouple_options={"method": "als"},
                                    classical=False, refine=False)
    assert r.best.worst_median < 1e-6


# -- compare_sets ---------------------------------------------------------------------------
def test_compare_sets_argument_checks() -> None:
    a, b = _pair()
    with pytest.raises(TypeError, match="methods must be a sequence of names.*'sets'"):
        fd.compare_sets([a, b], methods="sets")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"decouple_options may hold .*seed; got \['foo'\]"):
        fd.compare_sets([a, b], decouple_options={"foo": 1})
    with pytest.raises(TypeError, match="decouple_options must be a mapping.*got int"):
        fd.compare_sets([a, b], decouple_options=3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"decouple_options\['seed'\] must be an integer, got 'x'"):
        fd.compare_sets([a, b], decouple_options={"seed": "x"})
    with pytest.raises(TypeError, match="transforms must be a mapping.*got int"):
        fd.compare_sets([a, b], transforms=3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"transforms\['k'\] must be a pair \(Ty, Tu\)"):
        fd.compare_sets([a, b], transforms={"k": 1.0})  # type: ignore[dict-item]


def test_compare_sets_non_finite_transforms_give_a_clear_error_row() -> None:
    a, b = _pair()
    c = fd.compare_sets([a, b], methods=(),
                        transforms={"k": (np.full((2, 2), np.nan), np.eye(2))})
    assert c.row("k").error is not None
    assert "transforms['k'] Ty contains 4 non-finite" in c.row("k").error


def test_compare_sets_without_rows_has_a_table() -> None:
    a, b = _pair()
    c = fd.compare_sets([a, b], methods=())
    assert c.rows == () and "set 1  set 2  worst" in c.table()


def test_compare_sets_solver_option_is_not_a_deprecated_call() -> None:
    a, b = _pair()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        c = fd.compare_sets([a, b], methods=("sets", "nominal", "per_set"),
                            decouple_options={"method": "als", "seed": 1})
    assert all(r.error is None and r.worst < 1e-6 for r in c.rows)


# -- labels ----------------------------------------------------------------------------------
def test_labels_must_be_distinct_names() -> None:
    a, b = _pair()
    with pytest.raises(TypeError, match="labels must be a sequence of names.*'ab'"):
        fd.decouple_sets([a, b], labels="ab")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"labels must be distinct .*\['x'\] more than once"):
        fd.compare_sets([a, b], methods=("sets",), labels=["x", "x"])
    c = fd.compare_sets([a, b], methods=("sets",), labels=["x", "y"])
    assert {"median[x]", "median[y]"} <= set(c.to_dicts()[0])


def test_cli_sets_labels_files_with_the_same_stem_apart(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    a, b = _pair()
    (tmp_path / "sub").mkdir()
    fa, fb = tmp_path / "a.npz", tmp_path / "sub" / "a.npz"
    fd.save(a, fa)
    fd.save(b, fb)
    js = tmp_path / "r.json"
    assert main(["decouple", str(fa), str(fb), str(fa), "--sets", "--method", "tensor",
                 "--json", str(js)]) == 0
    capsys.readouterr()
    import json

    labels = json.loads(js.read_text())["labels"]
    assert labels == [str(fa), str(fb), f"{fa} #2"]


# -- decouple_sets init ---------------------------------------------------------------------
def test_non_finite_start_is_refused() -> None:
    a, b = _pair()
    bad = np.full((2, 2), np.nan)
    with pytest.raises(ValueError, match="init Ty contains 4 non-finite"):
        fd.decouple_sets([a, b], init=(bad, np.eye(2)))
    X = np.random.default_rng(0).standard_normal((3, 3, 12))
    with pytest.raises(ValueError, match="init A contains 9 non-finite"):
        fd.cpd(X, 3, init=(np.full((3, 3), np.inf), np.eye(3)))
    with pytest.raises(ValueError, match="init B contains 9 non-finite"):
        fd.btd(X, (2, 1), init=(np.eye(3), np.full((3, 3), np.nan)))


# -- btd ---------------------------------------------------------------------------------------
def test_btd_weighted_size_limit_names_the_weights() -> None:
    X = np.ones((3, 3, 420_000))
    with pytest.raises(ValueError, match=r"3x3x420000 tensor \(weighted\) needs about"):
        fd.btd(X, (3,), weights=np.ones(X.shape))


@pytest.mark.parametrize("unit", [1e-300, 1e300])
def test_btd_weights_and_data_in_extreme_units(unit: float) -> None:
    X = np.random.default_rng(0).standard_normal((3, 3, 12))
    ref = fd.btd(X, (2, 1), weights=np.ones(X.shape))
    got = fd.btd(X * unit, (2, 1), weights=np.ones(X.shape) * unit)
    assert got.rel_error == pytest.approx(ref.rel_error, rel=1e-9)


def test_btd_callback_must_be_callable() -> None:
    X = np.random.default_rng(0).standard_normal((3, 3, 12))
    with pytest.raises(TypeError, match="callback must be callable.*got int"):
        fd.btd(X, (2, 1), callback=3)  # type: ignore[arg-type]


# -- decouple_blocks on singular blocks -------------------------------------------------------
def test_block_statistics_with_singular_blocks_are_inf_not_nan() -> None:
    rng = np.random.default_rng(0)
    G = rng.standard_normal((4, 4, 60)) + 1j * rng.standard_normal((4, 4, 60))
    G[:2, :2, 20:] = 0.0  # the first diagonal block singular at two thirds of the band
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        d = apply_blocks(FRF(np.linspace(1, 60, 60), G), np.eye(4), np.eye(4), (2, 2))
    assert d.diagnostics.block_interaction == (np.inf, np.inf)
    assert np.isfinite(d.diagnostics.offblock_energy[0])


# -- decouple_many ------------------------------------------------------------------------------
def test_empty_batch_has_a_table() -> None:
    run = fd.decouple_many([], max_workers=0)
    assert len(run) == 0 and "med before" in run.table() and "0 items" in run.summary()


def test_batch_options_must_be_a_mapping() -> None:
    a, _ = _pair()
    with pytest.raises(TypeError, match="options must be a mapping.*got str"):
        fd.decouple_many([a], options="band", max_workers=0)  # type: ignore[arg-type]


@pytest.mark.parametrize("band", [(10.01, 10.02), (1e6, 1e7)])
def test_batch_classical_band_without_frequencies_is_a_value_error(band: tuple[float, float]
                                                                   ) -> None:
    a, _ = _pair()
    run = fd.decouple_many([a], method="svd", options={"band": band}, max_workers=0)
    assert run[0].error is not None and run[0].error.startswith("ValueError: band (")


# -- plots -------------------------------------------------------------------------------------
def test_plot_flags_and_figure_are_checked() -> None:
    import matplotlib

    matplotlib.use("Agg")
    a, _ = _pair()
    r = fd.decouple_sets([a])
    with pytest.raises(TypeError, match="decoupled must be True or False, got 'no'"):
        fd.plot_sets(r, decoupled="no")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="phase must be True or False, got 'no'"):
        fd.plot_sets(r, phase="no")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="fig must be a matplotlib Figure.*got int"):
        fd.plot_sets(r, fig=3)
    b = fd.decouple_blocks(a, (1, 1))
    with pytest.raises(TypeError, match="phase must be True or False, got 1"):
        fd.plot_block_bode(b, phase=1)  # type: ignore[arg-type]


def test_degenerate_given_starts() -> None:
    a, b = _pair()
    with pytest.raises(ValueError, match="init Ty has an all-zero column 1"):
        fd.decouple_sets([a, b], init=(np.array([[1.0, 0.0], [0.0, 0.0]]), np.eye(2)))
    with pytest.raises(ValueError, match="init Tu has an all-zero row 0"):
        fd.decouple_sets([a, b], init=(np.eye(2), np.array([[0.0, 0.0], [0.0, 1.0]])))
    X = np.random.default_rng(0).standard_normal((3, 3, 12))
    with pytest.raises(ValueError, match="init B has an all-zero column 2"):
        fd.cpd(X, 3, init=(np.eye(3), np.diag([1.0, 1.0, 0.0])))
    # a start's scale is the model's own freedom: 1e300 overflowed, 1e-300 did not move
    ref = fd.decouple_sets([a, b], init=(np.eye(2), np.eye(2)))
    for unit in (1e300, 1e-300):
        got = fd.decouple_sets([a, b], init=(unit * np.eye(2), unit * np.eye(2)))
        assert got.worst_median < 1e-8
        np.testing.assert_allclose(got.Ty, ref.Ty, atol=1e-10)


def test_robust_decouple_sets_refuses_a_set_that_is_zero_over_the_band() -> None:
    a, _ = _pair()
    zero = FRF(a.freq, np.zeros(a.H.shape))
    with pytest.raises(ValueError, match=r"frfs\[1\] is zero over the band 1-50 Hz"):
        fd.robust_decouple_sets([a, zero])


def test_compare_sets_worst_is_inf_when_a_set_is_inf() -> None:
    a, _ = _pair()
    H = a.H.copy()
    H[1] = 0.0  # output 2 never measured in this set: its raw rho(|E|) is inf
    c = fd.compare_sets([a, FRF(a.freq, H)], methods=("none",))
    row = c.row("none")
    assert np.isinf(row.median[1]) and row.worst == np.inf
    assert c.to_dicts()[0]["worst"] == "inf"


# -- weighted block fits ------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_weighted_block_fit_recovers_exact_planted_blocks(seed: int) -> None:
    from frfdecouple.examples import planted_block_system

    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=100, seed=seed)
    d = fd.decouple_blocks(p.frf, (2, 1, 1), weights="relative")
    assert d.rel_error < 1e-10  # was 0.17 (seed 0), 0.34 (seed 1): a local minimum
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 1e-8


def test_weighted_block_fit_on_noisy_planted_blocks() -> None:
    from frfdecouple.examples import planted_block_system

    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=200, noise=1e-3, seed=1)
    d = fd.decouple_blocks(p.frf, (2, 1, 1), weights="relative")
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 0.02  # was 1.49 rad


def test_uniform_weights_keep_the_unweighted_fit() -> None:
    rng = np.random.default_rng(3)
    A, B = rng.standard_normal((4, 3)), rng.standard_normal((4, 3))
    X = (np.einsum("ia,jb,abk->ijk", A[:, :2], B[:, :2], rng.standard_normal((2, 2, 50)))
         + np.einsum("ia,jb,abk->ijk", A[:, 2:], B[:, 2:], rng.standard_normal((1, 1, 50))))
    X += 1e-3 * rng.standard_normal(X.shape)
    a = fd.btd(X, (2, 1))
    b = fd.btd(X, (2, 1), weights=np.full(X.shape, 2.0))
    assert b.init in ("gevd", "cpd") and abs(a.rel_error - b.rel_error) < 1e-8 * a.rel_error


def test_compare_sets_methods_from_a_generator() -> None:
    a, b = _pair()
    c = fd.compare_sets([a, b], methods=(m for m in ("sets", "none")))
    assert [r.method for r in c.rows] == ["sets", "none"]  # was no row at all


def test_solver_option_is_named_as_given() -> None:
    a, b = _pair()
    msg = r"decouple_options\['method'\] must be 'gn' or 'als', got 'x'"
    with pytest.raises(ValueError, match=msg):
        fd.robust_decouple_sets([a, b], decouple_options={"method": "x"})
    with pytest.raises(ValueError, match=msg):
        fd.compare_sets([a, b], decouple_options={"method": "x"})


def test_weighted_grouping_scores_stay_within_their_budget(monkeypatch) -> None:
    """A weighted start whose groupings would cost more than GROUPING_MAX_FLOPS to score on
    the weighted objective is scored on the unweighted problem (2000 groupings of a 12 x 12
    x 1000 plant in blocks (4, 4, 4) took 550 s), and still recovers planted blocks."""
    from frfdecouple.examples import planted_block_system
    from frfdecouple.solver import _btd

    p = planted_block_system(6, blocks=(2, 2, 2), n_freq=120, noise=1e-4, seed=2)
    ref = fd.decouple_blocks(p.frf, (2, 2, 2), weights="relative")
    scored: list[bool] = []
    orig = _btd._scoring_problem

    def spy(prob, T, n):  # type: ignore[no-untyped-def]
        out = orig(prob, T, n)
        scored.append(out is prob)
        return out

    monkeypatch.setattr(_btd, "_scoring_problem", spy)
    fd.decouple_blocks(p.frf, (2, 2, 2), weights="relative")
    assert scored and all(scored)  # below the budget: the weighted objective, as before
    scored.clear()
    monkeypatch.setattr(_btd, "GROUPING_MAX_FLOPS", 0.0)
    d = fd.decouple_blocks(p.frf, (2, 2, 2), weights="relative")
    assert scored and not any(scored)  # above it: the unweighted problem of the start
    assert p.largest_angle(d.Ty, d.Tu, d.blocks) < 0.01
    assert d.rel_error <= ref.rel_error * (1 + 1e-6)


def test_the_sets_search_keeps_no_refinement_for_a_rounding_level_change() -> None:
    """Two exact sets: robust_decouple_sets kept "refined (nominal/robust)" for a worst-set
    median of 2.504e-15 -> 2.131e-15, the rounding of its transforms (no absolute margin);
    it now applies robust_decouple's rule (a gain of at least 1e-15 as well)."""
    rng = np.random.default_rng(2)
    Ty, Tu = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    f = np.linspace(1.0, 100.0, 60)
    sets = []
    for _ in range(2):
        p = rng.uniform(2.0, 80.0, 3)
        S = 1.0 / (1.0 + 1j * f[None, :] / p[:, None])
        sets.append(fd.FRF(f, np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)))
    r = fd.robust_decouple_sets(sets)
    assert r.chosen == "nominal/robust"
    assert max(r.best.median) < 1e-13
