"""decouple_sets, compare_sets, robust_decouple_sets, plot_sets (issue 15).

Ground truth: the planted family of ``examples.planted_sets`` (common ``Ty``,
``Tu``; each set alone rank deficient); see
[method, section 10](../docs/method.md#10-many-sets).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple import FRF, DecouplingWarning
from frfdecouple.examples import planted_sets

TY = np.array([[1.0, 0.3], [0.2, 1.0]])
TU = np.array([[1.0, -0.4], [0.1, 1.0]])


def _plant(f: np.ndarray, f1: float, f2: float, gain: float = 1.0, **kw: object) -> FRF:
    s = 2j * np.pi * f
    S = np.stack([1 / (s**2 + 0.4 * w * s + w**2) for w in 2 * np.pi * np.array([f1, f2])])
    return FRF(f, gain * np.einsum("im,mf,mj->ijf", TY, S, TU, optimize=True), **kw)  # type: ignore[arg-type]


def _exact_pair() -> list[FRF]:
    return [_plant(np.linspace(1, 50, 200), 5, 20), _plant(np.linspace(2, 80, 150), 8, 30)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planted_family_common_factors_recovered(seed: int) -> None:
    p = planted_sets(3, seed=seed)
    r = fd.decouple_sets(p.frfs)
    assert p.congruence(r.Ty, r.Tu) >= 0.999
    # each set alone is rank deficient: its own CPD does not find the common factors
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        own = [fd.decouple(h) for h in p.frfs]
    assert min(p.congruence(d.Ty, d.Tu) for d in own) < 0.99
    # the common decoupler is within 10 % of each set's own optimum, or within 0.01 of
    # it at the noise floor (60 dB: rho(|E|) ~ 0.01-0.03)
    for k, d in enumerate(own):
        best = d.diagnostics.interaction_after.stats["interaction_bound"].median
        assert r.median[k] <= max(1.1 * best, best + 0.01), (k, r.median[k], best)


def test_exact_sets_on_different_grids() -> None:
    r = fd.decouple_sets(_exact_pair(), labels=["low", "high"])
    assert r.n_sets == 2 and r.labels == ("low", "high")
    assert np.allclose(np.abs(r.Ty), np.abs(TY / np.linalg.norm(TY, axis=0)), atol=1e-10)
    assert np.allclose(np.abs(r.Tu), np.abs(TU / np.linalg.norm(TU, axis=1)[:, None]),
                       atol=1e-10)
    assert r.worst_median < 1e-10 and r.rel_error < 1e-12
    assert [s.shape for s in r.siso] == [(2, 200), (2, 150)]
    assert [d.n_freq for d in r.decoupled] == [200, 150]
    assert r.worst_set == int(np.argmax(r.median))
    text = r.summary()
    assert "worst set" in text and "high" in text and "Ty =" in text


def test_result_is_frozen_and_serialisable(tmp_path) -> None:
    r = fd.decouple_sets(_exact_pair(), band=(2.0, 40.0))
    with pytest.raises(AttributeError):
        r.Ty = np.eye(2)  # type: ignore[misc]
    with pytest.raises(ValueError):
        r.Ty[0, 0] = 2.0
    r.save(tmp_path / "sets.json")
    data = json.loads((tmp_path / "sets.json").read_text())
    assert data["format"] == "frfdecouple-sets/1" and np.allclose(data["Ty"], r.Ty)
    assert len(data["median"]) == 2
    assert data["band"] == [2.0, 40.0] and data["options"]["band"] == [2.0, 40.0]


def test_dominance_warning_and_normalise_sets() -> None:
    a, b = _exact_pair()
    big = FRF(b.freq, 1e3 * b.H)
    with pytest.warns(DecouplingWarning, match=r"set 2 dominates the common fit.*normalise_sets"):
        r = fd.decouple_sets([a, big], normalise_sets=False)
    assert r.set_norms[1] > 100 * r.set_norms[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        fd.decouple_sets([a, big])  # equalised: no warning


def test_normalise_sets_makes_the_fit_scale_invariant() -> None:
    # noisy planted family: rescaling one set changes nothing when the sets are equalised
    p = planted_sets(3, seed=4)
    frfs = list(p.frfs)
    r1 = fd.decouple_sets(frfs)
    frfs[1] = FRF(frfs[1].freq, 1e4 * frfs[1].H)
    r2 = fd.decouple_sets(frfs)
    assert np.allclose(r1.Ty, r2.Ty, atol=1e-9) and np.allclose(r1.Tu, r2.Tu, atol=1e-9)


@settings(max_examples=8, deadline=None)
@given(st.permutations([0, 1, 2]))
def test_set_order_does_not_change_the_decoupler(order: list[int]) -> None:
    p = planted_sets(3, seed=5)
    ref = fd.decouple_sets(p.frfs)
    r = fd.decouple_sets([p.frfs[k] for k in order])
    assert np.allclose(r.Ty, ref.Ty, atol=1e-7) and np.allclose(r.Tu, ref.Tu, atol=1e-7)
    assert np.allclose(r.median, ref.median[order], rtol=1e-5)


def test_weights_by_name_and_by_array() -> None:
    a, b = _exact_pair()
    a = FRF(a.freq, a.H, std=0.01 * np.abs(a.H) + 1e-9)
    b = FRF(b.freq, b.H, std=0.01 * np.abs(b.H) + 1e-9)
    r = fd.decouple_sets([a, b], weights="std")
    assert r.worst_median < 1e-8 and r.options["weights"] == "std"
    r2 = fd.decouple_sets([a, b], weights=[np.ones(a.H.shape), np.ones(b.H.shape)])
    assert r2.worst_median < 1e-8 and r2.options["weights"] == "arrays"
    r3 = fd.decouple_sets([a, b], band=(5, 40), integrator=1,
                          weighting=fd.Butterworth(order=2, low=2.0, high=40.0))
    assert r3.band == (5.0, 40.0) and r3.worst_median < 1e-8


def test_errors() -> None:
    a, b = _exact_pair()
    with pytest.raises(TypeError, match="sequence of FRFs"):
        fd.decouple_sets(a)
    with pytest.raises(ValueError, match="frfs is empty"):
        fd.decouple_sets([])
    with pytest.raises(TypeError, match=r"frfs\[1\]: frf must be an FRF"):
        fd.decouple_sets([a, "b.npz"])
    three = FRF(b.freq, np.ones((3, 2, b.n_freq)))
    msg = r"frfs\[1\] has 3 outputs x 2 inputs, frfs\[0\] has 2 x 2"
    with pytest.raises(ValueError, match=msg):
        fd.decouple_sets([a, three])
    renamed = FRF(b.freq, b.H, inputs=["f1", "f2"])
    with pytest.raises(ValueError, match=r"frfs\[1\] names its inputs \['f1', 'f2'\].*same order"):
        fd.decouple_sets([a, renamed])
    with pytest.raises(ValueError, match="labels must have 2 entries"):
        fd.decouple_sets([a, b], labels=["x"])
    with pytest.raises(ValueError, match=r"frfs\[0\]: band \(60, 70\) Hz lies outside"):
        fd.decouple_sets([a, b], band=(60, 70))
    with pytest.raises(ValueError, match="rank must be <= 2"):
        fd.decouple_sets([a, b], rank=3)
    with pytest.raises(ValueError, match=r"weights='std' needs frf.std on every set; frfs\[0\]"):
        fd.decouple_sets([a, b], weights="std")
    with pytest.raises(ValueError, match="strategy name or a sequence of 2 arrays"):
        fd.decouple_sets([a, b], weights=[np.ones(a.H.shape)])
    with pytest.raises(ValueError, match=r"weights\[1\] must have the shape of frfs\[1\].H"):
        fd.decouple_sets([a, b], weights=[np.ones(a.H.shape), np.ones(a.H.shape)])
    with pytest.raises(ValueError, match=r"weights\[0\] must be non-negative"):
        fd.decouple_sets([a, b], weights=[-np.ones(a.H.shape), np.ones(b.H.shape)])
    with pytest.raises(ValueError, match="must be one of"):
        fd.decouple_sets([a, b], weights="bogus")
    zero = FRF(b.freq, np.zeros(b.H.shape))
    with pytest.raises(ValueError, match=r"frfs\[1\] is zero over the fit band"):
        fd.decouple_sets([a, zero])
    with pytest.raises(TypeError, match="normalise_sets must be True or False"):
        fd.decouple_sets([a, b], normalise_sets="yes")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="weighting must be a Butterworth"):
        fd.decouple_sets([a, b], weighting=3)  # type: ignore[arg-type]


def test_compare_sets_columns_and_rows() -> None:
    p = planted_sets(3, seed=0)
    c = fd.compare_sets(p.frfs, methods=("sets", "nominal", "none", "per_set", "svd", "static"),
                        transforms={"truth": (p.Ty, p.Tu)}, labels=["a", "b", "c"])
    assert c.labels == ("a", "b", "c")
    sets, truth, none = c.row("sets"), c.row("truth"), c.row("none")
    assert sets.median.shape == (3,) and sets.worst < 0.05 and truth.worst < 0.05
    assert none.worst > 10 * sets.worst
    # the nominal set alone does not determine the common factors
    assert c.row("nominal").worst > sets.worst
    rows = c.to_dicts()
    assert rows[0]["method"] == "sets" and "median[b]" in rows[0] and "worst" in rows[0]
    text = c.table()
    assert "worst" in text and "truth" in text
    with pytest.raises(KeyError, match="no method 'x'"):
        c.row("x")
    with pytest.raises(ValueError, match="unknown method 'bogus'"):
        fd.compare_sets(p.frfs, methods=("bogus",))
    with pytest.raises(ValueError, match="criterion must be one of"):
        fd.compare_sets(p.frfs, criterion="x")
    with pytest.raises(ValueError, match="nominal must be <= 2"):
        fd.compare_sets(p.frfs, nominal=3)
    with pytest.raises(ValueError, match="must not hold band or weights"):
        fd.compare_sets(p.frfs, decouple_options={"band": (1, 2)})


def test_compare_sets_failed_method_gives_an_error_row() -> None:
    p = planted_sets(2, seed=0)
    c = fd.compare_sets(p.frfs, methods=("sets",), transforms={"bad": (np.eye(3), np.eye(2))})
    bad = c.row("bad")
    assert bad.error is not None and "do not fit 2 x 2" in bad.error
    assert np.isnan(bad.worst) and "error:" in c.table()


def test_robust_decouple_sets_never_worse_than_the_nominal_decoupler() -> None:
    p = planted_sets(3, seed=2)
    r = fd.robust_decouple_sets(p.frfs, band=(3, 90), labels=["a", "b", "c"])
    chosen, ref = r.candidate(r.chosen), r.candidate(r.reference)
    assert r.reference == "nominal/robust"
    assert chosen.worst <= ref.worst
    assert chosen.worst <= r.candidate("nominal/cpd").worst
    assert "sets/" in r.chosen  # only a common fit (or its refinement) separates the channels
    assert p.congruence(r.best.Ty, r.best.Tu) >= 0.999
    assert r.best.method == "robust_sets" and "chosen" in r.best.notes[0]
    assert "r " in r.table() or "r  nominal" in r.table()
    assert r.to_dict()["chosen"] == r.chosen
    m = fd.robust_decouple_sets(p.frfs, band=(3, 90), score="median", nominal_search=False,
                                classical=False, strategies=("none",), refine=False)
    assert [c.name for c in m.candidates] == ["identity", "nominal/cpd", "sets/none"]
    assert m.candidate(m.chosen).median_of_sets <= m.candidate("nominal/cpd").median_of_sets


def test_robust_refinement_is_kept_only_when_it_lowers_the_score() -> None:
    from frfdecouple.examples import avis_like

    frfs = [avis_like(seed=0, n_freq=400, f_max=100.0, noise_seed=k, cog_shift=(0.03 * k, 0, 0))
            .frf for k in range(3)]
    r = fd.robust_decouple_sets(frfs, band=(1, 60), nominal_search=False, classical=False,
                                strategies=("none",))
    refined = [c for c in r.candidates if c.name.startswith("refined (")]
    assert len(refined) == 1 and "refinement" in " ".join(r.best.notes)
    start = r.candidate(refined[0].name[len("refined ("):-1])
    if refined[0].rejected is None:
        assert refined[0].worst < start.worst and r.chosen == refined[0].name
    else:
        assert r.chosen != refined[0].name
    assert r.candidate(r.chosen).worst <= r.candidate(r.reference).worst


def test_robust_decouple_sets_without_band_uses_the_span_every_set_covers() -> None:
    p = planted_sets(2, seed=3)
    a = p.frfs[0]
    # the second set, trimmed at both ends: the common span is narrower than either grid
    f1, H1 = p.frfs[1].freq, p.frfs[1].H
    b = fd.FRF(f1[5:-5], H1[:, :, 5:-5])
    kw = {"nominal_search": False, "classical": False, "strategies": ("none",), "refine": False}
    auto = fd.robust_decouple_sets([a, b], **kw)
    span = (max(float(a.freq[0]), float(f1[5])), min(float(a.freq[-1]), float(f1[-6])))
    given = fd.robust_decouple_sets([a, b], band=span, **kw)
    assert auto.band == given.band == span
    assert [c.name for c in auto.candidates] == [c.name for c in given.candidates]
    np.testing.assert_array_equal(auto.best.Ty, given.best.Ty)
    np.testing.assert_array_equal(auto.best.Tu, given.best.Tu)


def test_robust_decouple_sets_errors() -> None:
    p = planted_sets(2, seed=0)
    far = fd.FRF(p.frfs[0].freq + 1e3, p.frfs[0].H)
    with pytest.raises(ValueError, match="frequency ranges do not overlap"):
        fd.robust_decouple_sets([p.frfs[0], far])
    with pytest.raises(ValueError, match="score must be 'worst' or 'median'"):
        fd.robust_decouple_sets(p.frfs, band=(3, 90), score="mean")
    with pytest.raises(ValueError, match="strategy 'std' needs frf.std on every set"):
        fd.robust_decouple_sets(p.frfs, band=(3, 90), strategies=("std",))
    with pytest.raises(ValueError, match="unknown strategy 'x'"):
        fd.robust_decouple_sets(p.frfs, band=(3, 90), strategies=("x",))
    with pytest.raises(ValueError, match="decouple_options may hold"):
        fd.robust_decouple_sets(p.frfs, band=(3, 90), decouple_options={"seed": 1})
    with pytest.raises(ValueError, match="max_cond must be >= 1"):
        fd.robust_decouple_sets(p.frfs, band=(3, 90), max_cond=0.5)


def test_plot_sets() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = fd.decouple_sets(_exact_pair(), labels=["low", "high"])
    p = fd.plot_sets(r, phase=True)
    assert p.axes.shape == (4, 2) and len(p.lines) == 2
    legend = [t.get_text() for t in p.axes[0, 0].get_legend().get_texts()]
    assert any("(worst)" in t for t in legend)
    raw = fd.plot_sets(r, decoupled=False, labels=["x", "y"])
    assert raw.lines[0][0].get_ydata().size == 200
    plt.close("all")
    with pytest.raises(TypeError, match="result must be a SetDecoupling"):
        fd.plot_sets(r.sets[0])  # type: ignore[arg-type]


# -- a sets result read back as a decoupling ------------------------------------------------------
def _two_exact_sets() -> list[FRF]:
    return list(planted_sets(3, seed=3).frfs)[:2]


def test_a_sets_result_reads_back_its_per_set_statistics(tmp_path):
    """load_decoupling of a sets file dropped its per-set figures (labels, medians, p90s, the
    worst set, the set norms); they are now its ``sets``, equal to the saved ones, and
    summary() lists them with the worst set marked."""
    sets = _two_exact_sets()
    r = fd.decouple_sets(sets, labels=["left", "right"])
    r.save(tmp_path / "s.json")
    rec = fd.load_decoupling(tmp_path / "s.json")
    st = rec.sets
    assert isinstance(st, fd.SetStatistics)
    assert st.labels == ("left", "right") and st.worst_set == r.worst_set
    for got, want in ((st.median, r.median), (st.p90, r.p90), (st.set_norms, r.set_norms)):
        np.testing.assert_array_equal(got, np.asarray(want, dtype=float))
        assert not got.flags.writeable
    text = rec.summary()
    assert "2 sets, median rho(|E|)" in text
    assert f"* {['left', 'right'][r.worst_set]}" in text
    # an ordinary result has none, also when its file carries an unknown entry
    r.sets[0].save(tmp_path / "one.json")
    assert fd.load_decoupling(tmp_path / "one.json").sets is None
    meta = json.loads((tmp_path / "one.json").read_text())
    meta[" set statistics"] = {"labels": 1}
    (tmp_path / "spoof.json").write_text(json.dumps(meta))
    assert fd.load_decoupling(tmp_path / "spoof.json").sets is None


@pytest.mark.parametrize("key, value, match", [
    ("median", [0.1], r"'median' of a sets result must be a list of 2 numbers"),
    ("p90", ["x", 1.0], r"'p90' of a sets result must be a list of 2 numbers"),
    ("set_norms", [1.0, True], r"'set_norms' of a sets result must be a list of 2 numbers"),
    ("labels", [1, 2], r"'labels' of a sets result must be a non-empty list of strings"),
    ("worst_set", 2, r"'worst_set' of a sets result must be an index from 0 to 1, got '2'"),
    ("worst_set", None, r"'worst_set' of a sets result must be an index"),
    ("p90", None, r"a sets result holds .* but lacks \['p90'\]"),
])
def test_a_sets_result_with_bad_statistics_is_refused(tmp_path, key, value, match):
    r = fd.decouple_sets(_two_exact_sets())
    r.save(tmp_path / "s.json")
    meta = json.loads((tmp_path / "s.json").read_text())
    if value is None and key == "p90":
        del meta[key]
    else:
        meta[key] = value
    (tmp_path / "bad.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"bad\.json': " + match):
        fd.load_decoupling(tmp_path / "bad.json")


def test_a_sets_result_reads_back_as_a_decoupling(tmp_path):
    """``decouple_sets(...).save`` (and ``decouple --sets --json``) wrote a format that
    ``load_decoupling``, ``export`` and ``loops --result`` refused; its common transforms now
    read back bit-identical, and apply to any set."""
    sets = _two_exact_sets()
    r = fd.decouple_sets(sets)
    r.save(tmp_path / "s.json")
    rec = fd.load_decoupling(tmp_path / "s.json")
    np.testing.assert_array_equal(rec.Ty, r.Ty)
    np.testing.assert_array_equal(rec.Tu, r.Tu)
    assert rec.method == r.method and rec.rel_error == pytest.approx(r.rel_error, rel=1e-15)
    assert rec.frf_info["inputs"] == list(sets[0].inputs)
    dec = rec.apply(sets[1])
    np.testing.assert_allclose(dec.decoupled.H, r.sets[1].decoupled.H, rtol=0,
                               atol=1e-12 * np.abs(r.sets[1].decoupled.H).max())
    paths = fd.export_transforms(rec, tmp_path / "axis")
    assert sorted(p.name for p in paths) == ["axis_Tu.csv", "axis_Tu_pinv.csv", "axis_Ty.csv",
                                             "axis_Ty_pinv.csv"]
    meta = json.loads((tmp_path / "s.json").read_text())
    meta["warnings"] = "none"
    (tmp_path / "bad.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"bad\.json': 'warnings' of a sets result must be a "
                                         r"list"):
        fd.load_decoupling(tmp_path / "bad.json")
