"""robust_decouple: never worse than raw, at least the best single strategy, invariances.

The search runs every single strategy itself, on the channel-equilibrated plant (so that its
choice does not depend on the units of the signals); it must be at least as good as the best of
those single-strategy fits, exactly. :func:`frfdecouple.decouple` with ``weights=name`` in the
data's own units solves the same weighted problem in other units and can stop in another local
optimum of a not exactly decouplable plant (measured within about 1 % of the search's fit of
the same strategy); the tests compare with it only where a target states a margin.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.decoupling import IDENTITY_NOTE
from frfdecouple.interaction import criterion_values
from frfdecouple.preprocessing import equilibrate


def _median_rho(dec: fd.Decoupling, band: tuple[float, float]) -> float:
    m = dec.frf.band_mask(*band)
    G = FRF(dec.frf.freq[m], dec.decoupled.H[:, :, m])
    return float(np.median(criterion_values(G, "interaction_bound")))


def _singles(frf: FRF, band: tuple[float, float], **opts) -> dict[str, float]:  # type: ignore[no-untyped-def]
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in fd.weighting_strategies():
            if (name == "std" and frf.std is None) or (name == "coherence" and
                                                       frf.coherence is None):
                continue
            d = fd.decouple(frf, band=band, weights=name, **opts)
            if max(d.diagnostics.cond_Ty, d.diagnostics.cond_Tu) <= 100:
                out[name] = _median_rho(d, band)
    return out


def _search(frf: FRF, band, **kw):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fd.robust_decouple(frf, band=band, **kw)


def _check_case(res: fd.RobustResult, singles: dict[str, float], square: bool) -> None:
    best = res.chosen_candidate
    # the returned Decoupling is the chosen candidate (its criterion recomputed independently)
    assert _median_rho(res.best, res.band) == pytest.approx(best.median, rel=1e-9, abs=1e-15)
    if square:
        assert best.median <= res.raw_median
    # at least as good as the best single strategy, each run by the search
    single = [c.median for c in res.candidates
              if c.strategy in singles and c.admissible and c.name == f"tensor/{c.strategy}"]
    assert single and best.median <= min(single)
    # and no admissible candidate of the table beats it
    assert best.median <= min(c.median for c in res.candidates if c.admissible)


# -- beam-tank (measured) ---------------------------------------------------------
@pytest.fixture(scope="module")
def beam_tank() -> FRF:
    return fd.examples.beam_tank()


def test_beam_tank_1_60_hz(beam_tank: FRF) -> None:
    band = (1.0, 60.0)
    res = _search(beam_tank, band)
    singles = _singles(beam_tank, band)
    _check_case(res, singles, square=True)
    # the target: the best single weighting reached about 0.17 there
    assert res.chosen_candidate.median <= 0.19
    # the published (unweighted) fit is clearly worse than the search on this data
    assert res.chosen_candidate.median < 0.75 * singles["none"]
    names = {c.name for c in res.candidates}
    assert {"identity", "tensor/none", "tensor/slice", "tensor/relative", "tensor/std",
            "tensor/coherence"} <= names
    assert res.best.method == "robust"
    assert res.best.options["chosen"] == res.chosen
    assert any(res.chosen in n for n in res.best.diagnostics.notes)


# -- AVIS-like (simulated, 6x8) ---------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(("seed", "snr"), [(0, 40.0), (1, 30.0), (2, 50.0)])
def test_avis_like(seed: int, snr: float) -> None:
    a = fd.examples.avis_like(seed=seed, snr_db=snr, n_freq=700)
    band = (1.0, 60.0)
    res = _search(a.frf, band, decouple_options={"rank": 6})
    singles = _singles(a.frf, band, rank=6)
    _check_case(res, singles, square=False)
    assert not any(c.name == "identity" for c in res.candidates)
    assert any("identity is not a candidate" in n for n in res.best.diagnostics.notes)
    kin = fd.apply(a.frf, a.Ty_kinematic, a.Tu_kinematic)
    assert res.chosen_candidate.median <= _median_rho(kin, band)


# -- realistic simulated plants ------------------------------------------------------
@pytest.mark.parametrize("kind", list(fd.examples.REALISTIC_KINDS))
@pytest.mark.parametrize("seed", [0, 1])
def test_realistic_family(kind: str, seed: int) -> None:
    p = fd.examples.realistic_plant(kind, seed=seed, n_freq=300)
    res = _search(p.frf, p.band)
    _check_case(res, _singles(p.frf, p.band), square=p.frf.n_out == p.frf.n_in)
    if kind in ("nearly_decoupled", "coupled", "vanishing_diagonal"):
        # not exactly decouplable, but far better than raw
        assert res.chosen_candidate.median < 0.5 * res.raw_median


def _heteroscedastic_planted(seed: int) -> tuple[fd.examples.PlantedSystem, FRF]:
    """Exactly decouplable 3x3 plant plus complex noise whose level differs 100x between entries."""
    p = fd.examples.planted_system(3, n_freq=300, cond=5.0, f_range=(1.0, 100.0), seed=seed)
    rng = np.random.default_rng(100 + seed)
    rms = np.sqrt(np.mean(np.abs(p.frf.H) ** 2, axis=2, keepdims=True))
    level = 10.0 ** rng.uniform(-3.0, -1.0, (3, 3, 1))
    std = np.broadcast_to(level * rms * np.sqrt(1 + 10.0 / p.frf.freq), p.frf.H.shape)
    noise = (rng.standard_normal(std.shape) + 1j * rng.standard_normal(std.shape)) / np.sqrt(2)
    return p, FRF(p.frf.freq, p.frf.H + std * noise, std=std)


@pytest.mark.parametrize("seed", [0, 1])
def test_weighted_candidates_recover_planted_factors(seed: int) -> None:
    p, frf = _heteroscedastic_planted(seed)
    res = _search(frf, (1.0, 100.0), restarts=0, refine=False)
    std = res.candidate("tensor/std")
    # the maximum-likelihood weighting recovers the planted transforms, at least as well as
    # the unweighted fit (measured: 1 - congruence about 1e-5 for std, 1e-4 for none)
    assert p.congruence(std.Ty, std.Tu) > 0.9999
    none = res.candidate("tensor/none")
    assert p.congruence(std.Ty, std.Tu) >= p.congruence(none.Ty, none.Tu) - 1e-6
    # the relative weighting ignores the noise level but still finds the planted structure
    rel = res.candidate("tensor/relative")
    assert p.congruence(rel.Ty, rel.Tu) > 0.98
    # the weighted candidate is the converged weighted fit: the same optimum as a fit of the
    # std-weighted problem from the algebraic start in the data's units (1/std weights make
    # it unit-independent)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = fd.decouple(frf, band=(1.0, 100.0), weights="std")
    assert fd.examples.factor_congruence((d.Ty, d.Tu.T), (std.Ty, std.Tu.T)) > 1 - 1e-8


def test_weighted_gauss_newton_budget() -> None:
    from frfdecouple.decoupling._candidates import _weighted_gn_too_costly

    # the AVIS-like 6x8 plant over 1-60 Hz (237 bins, 474 stacked): a few MiB, Gauss-Newton
    assert _weighted_gn_too_costly(6, 8, 474, 6) is None
    # 16x16 with 2000 band frequencies: K P^2 r = 4000 * 512^2 * 16 = 1.7e10 flops, within
    assert _weighted_gn_too_costly(16, 16, 4000, 16) is None
    # 16x16 with 5000: 10^4 * 512^2 * 16 = 4.2e10 flops for the assembled Schur complement
    why = _weighted_gn_too_costly(16, 16, 10_000, 16)
    assert why is not None and "4.2e+10 flops" in why
    # 32x32 (P = 2048 > DENSE_MAX_PARAMS): matrix-free PCG, 30 * 6 * 1024 * 2000 * 32 = 1.2e10
    assert _weighted_gn_too_costly(32, 32, 2000, 32) is None


def test_weighted_fit_budget_plan() -> None:
    from frfdecouple.decoupling._candidates import (
        WEIGHTED_FIT_MAX_FLOPS,
        WEIGHTED_GN_MAX_FLOPS,
        _weighted_gn_flops,
        weighted_plan,
    )

    # the AVIS-like 6x8 plant of the validation page (237 bins, 474 stacked, rank 6): one
    # Gauss-Newton iteration 474 * 84^2 * 6 = 2.0e7 flops, 49 of them in the budget (the page's
    # slowest weighted fit converged in 46)
    plan = weighted_plan(6, 8, 474, 6, 500, 1e-12)
    assert not isinstance(plan, str)
    assert plan[0] == {"solver": "gn", "max_iter": 49, "tol": 1e-12}
    assert 49 * _weighted_gn_flops(6, 8, 474, 6) <= WEIGHTED_FIT_MAX_FLOPS
    assert 50 * _weighted_gn_flops(6, 8, 474, 6) > WEIGHTED_FIT_MAX_FLOPS
    # the user's cap wins when it is lower
    plan = weighted_plan(6, 8, 474, 6, 7, 1e-12)
    assert not isinstance(plan, str) and plan[0]["max_iter"] == 7
    # 8x8 x 2000: one Gauss-Newton iteration (4000 * 128^2 * 8 = 5.2e8 flops)
    plan = weighted_plan(8, 8, 4000, 8, 500, 1e-12)
    assert not isinstance(plan, str) and plan[0] == {"solver": "gn", "max_iter": 1, "tol": 1e-12}
    assert "1 weighted Gauss-Newton iteration of about 5.2e+08 flops" in plan[1]
    # 16x16 x 2000: a Gauss-Newton iteration (1.7e10) is over the budget, one ALS sweep
    # (3 * 256 * 4000 * 256 = 7.9e8) is not
    plan = weighted_plan(16, 16, 4000, 16, 500, 1e-12)
    assert not isinstance(plan, str)
    assert plan[0] == {"solver": "als", "max_iter": 1, "tol": 1e-8}
    assert "1 weighted ALS sweep of about 7.9e+08 flops" in plan[1]
    # 16x16 x 4000: the dense Gauss-Newton iteration (3.4e10) is over WEIGHTED_GN_MAX_FLOPS and
    # costs 21 sweeps; the sweep's temporaries (5 * 8 * 256 * 8000 + the Gramians, 0.13 GB)
    # are within WEIGHTED_ALS_MAX_BYTES: one sweep over the whole band, no subset
    plan = weighted_plan(16, 16, 8000, 16, 500, 1e-12)
    assert not isinstance(plan, str)
    assert plan[0] == {"solver": "als", "max_iter": 1, "tol": 1e-8}
    assert "1 weighted ALS sweep of about 1.6e+09 flops" in plan[1]
    # 24x24 x 2000: the iteration runs PCG and costs 2.5 sweeps (< WEIGHTED_GN_SWEEPS): the
    # iteration, over the whole band, and the note says why not the sweep
    plan = weighted_plan(24, 24, 4000, 24, 500, 1e-12)
    assert not isinstance(plan, str) and plan[0] == {"solver": "gn", "max_iter": 1, "tol": 1e-12}
    assert "a weighted ALS sweep, about 4e+09 flops, would cost more than 1/4" in plan[1]
    # 32x32 x 10^4: an ALS sweep (6.3e10 flops) would hold 1.2 GB of temporaries: one
    # matrix-free Gauss-Newton iteration instead, which over the whole band would cost 1.2e11
    # flops: on the 10^4 * 2e10 / 1.2e11 = 1695 evenly spaced band frequencies whose
    # iteration fits in WEIGHTED_GN_MAX_FLOPS
    plan = weighted_plan(32, 32, 20_000, 32, 500, 1e-12)
    assert not isinstance(plan, str)
    assert plan[0] == {"solver": "gn", "max_iter": 1, "tol": 1e-12, "subset": 1695}
    assert _weighted_gn_flops(32, 32, 2 * 1695, 32) <= WEIGHTED_GN_MAX_FLOPS
    assert _weighted_gn_flops(32, 32, 2 * 1696, 32) > WEIGHTED_GN_MAX_FLOPS
    assert "1.2 GB of temporaries" in plan[1] and "on 1695 evenly spaced of the 10000" in plan[1]
    # a band whose full iteration fits: the whole band, as before
    plan = weighted_plan(32, 32, 2000, 32, 500, 1e-12)
    assert not isinstance(plan, str) and "subset" not in plan[0]
    # 64x64 x 10^4: a single sweep would cost 1e12 flops: not fitted, and why
    why = weighted_plan(64, 64, 20_000, 64, 500, 1e-12)
    assert isinstance(why, str) and "1e+12 flops" in why


def test_budgeted_weighted_candidates_say_so_and_keep_their_quality(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import frfdecouple.decoupling._candidates as robust

    p, frf = _heteroscedastic_planted(0)
    full = _search(frf, (1.0, 100.0), restarts=0, refine=False)
    assert not any("budget stopped" in n for n in full.best.diagnostics.notes)
    # a budget of two Gauss-Newton iterations of this plant
    monkeypatch.setattr(robust, "WEIGHTED_FIT_MAX_FLOPS",
                        2 * robust._weighted_gn_flops(3, 3, 2 * 300, 3))
    res = _search(frf, (1.0, 100.0), restarts=0, refine=False)
    notes = " ".join(res.best.diagnostics.notes)
    assert "the budget stopped tensor/std before convergence: at most 2 weighted " \
           "Gauss-Newton iterations" in notes
    std, std_full = res.candidate("tensor/std"), full.candidate("tensor/std")
    assert p.congruence(std.Ty, std.Tu) > 0.9999
    assert std.median <= std_full.median * 1.01
    # no Gauss-Newton iteration allowed, and a sweep worth taking whatever it costs against
    # an iteration: weighted ALS sweeps from the unweighted fit
    monkeypatch.setattr(robust, "WEIGHTED_GN_MAX_FLOPS", 0.0)
    monkeypatch.setattr(robust, "WEIGHTED_GN_SWEEPS", 0.0)
    res = _search(frf, (1.0, 100.0), restarts=0, refine=False)
    notes = " ".join(res.best.diagnostics.notes)
    assert "weighted ALS sweep" in notes and "from the unweighted fit" in notes
    std = res.candidate("tensor/std")
    assert p.congruence(std.Ty, std.Tu) > 0.999
    # a single step over its cap: the candidate is a row that was not fitted, and the notes
    # say why
    monkeypatch.setattr(robust, "WEIGHTED_STEP_MAX_FLOPS", 0.0)
    res = _search(frf, (1.0, 100.0), restarts=0, refine=False)
    row = res.candidate("tensor/std")
    assert row.rejected is not None and row.rejected.startswith("not fitted: one weighted ALS")
    assert row.Ty is None and math.isnan(row.median)
    assert any(n.startswith("tensor/std was not fitted") for n in res.best.diagnostics.notes)


def test_every_restart_runs_and_is_listed() -> None:
    """Random restarts never repeat an earlier fit's start: all of them run, each has its
    own row, and the progress total counts them."""
    frf = fd.examples.planted_system(4, 4, 300, noise=1e-3, seed=3).frf
    seen: list[tuple[int, int, str]] = []
    res = fd.robust_decouple(frf, restarts=3, strategies=("none", "slice"), refine=False,
                             progress=lambda d, t, n: seen.append((d, t, n)))
    names = [c.name for c in res.candidates]
    assert {f"tensor/{s}#{k}" for s in ("none", "slice") for k in (1, 2, 3)} <= set(names)
    seeds = [c.seed for c in res.candidates if c.name.startswith("tensor/none")]
    assert seeds == [0, 1, 2, 3]
    assert seen[-1][0] == seen[-1][1] == len(res.candidates)


def test_diagonal_plant_returns_the_identity_and_says_so() -> None:
    p = fd.examples.realistic_plant("diagonal", n_freq=200)
    res = _search(p.frf, p.band)
    assert res.chosen == "identity"
    assert np.array_equal(res.best.Ty, np.eye(3)) and np.array_equal(res.best.Tu, np.eye(3))
    assert any(IDENTITY_NOTE in n for n in res.best.diagnostics.notes)
    assert IDENTITY_NOTE in str(res)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.floats(0.05, 0.5))
def test_property_diagonal_plant_gives_identity(seed: int, zeta: float) -> None:
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 100.0, 60)
    fn = rng.uniform(2.0, 50.0, 3)
    g = rng.uniform(0.1, 10.0, 3)
    H = np.zeros((3, 3, f.size), complex)
    for i in range(3):
        H[i, i] = g[i] / (1 - (f / fn[i]) ** 2 + 2j * zeta * f / fn[i])
    res = _search(FRF(f, H), (1.0, 100.0), restarts=0)
    assert res.chosen == "identity"
    assert np.array_equal(res.best.Ty, np.eye(3))


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6))
def test_property_channel_scaling_does_not_change_the_choice(logs: list[float]) -> None:
    p = fd.examples.realistic_plant("coupled", seed=2, n_freq=120)
    s_out = 10.0 ** np.array(logs[:3])
    s_in = 10.0 ** np.array(logs[3:])
    scale = s_out[:, None, None] * s_in[None, :, None]
    scaled = FRF(p.frf.freq, p.frf.H * scale, std=p.frf.std * scale, coherence=p.frf.coherence)
    a = _search(p.frf, p.band, restarts=1)
    b = _search(scaled, p.band, restarts=1)
    assert b.chosen == a.chosen
    assert b.chosen_candidate.median == pytest.approx(a.chosen_candidate.median, rel=1e-6)
    assert b.chosen_candidate.p90 == pytest.approx(a.chosen_candidate.p90, rel=1e-6)
    # every candidate, the warm-started weighted fits included, is unit-independent
    assert [c.name for c in b.candidates] == [c.name for c in a.candidates]
    for ca, cb in zip(a.candidates, b.candidates, strict=True):
        assert cb.median == pytest.approx(ca.median, rel=1e-6, nan_ok=True), ca.name


def test_equilibration_is_exactly_equivariant() -> None:
    rng = np.random.default_rng(0)
    H = rng.standard_normal((3, 4, 50)) + 1j * rng.standard_normal((3, 4, 50))
    H[0, 2] = 0.0
    d1, d2 = equilibrate(H)
    s1, s2 = rng.uniform(0.01, 100, 3), rng.uniform(0.01, 100, 4)
    e1, e2 = equilibrate(H * s1[:, None, None] * s2[None, :, None])
    Hb = H * (d1[:, None] * d2[None, :])[:, :, None]
    Hb2 = H * ((s1 * e1)[:, None] * (s2 * e2)[None, :])[:, :, None]
    assert np.allclose(Hb, Hb2, rtol=1e-10)


@pytest.mark.slow
def test_same_seed_same_result_and_seed_is_used() -> None:
    p = fd.examples.realistic_plant("vanishing_diagonal", seed=3, n_freq=200)
    a = _search(p.frf, p.band, seed=5)
    b = _search(p.frf, p.band, seed=5)
    assert a.chosen == b.chosen
    assert np.array_equal(a.best.Ty, b.best.Ty) and np.array_equal(a.best.Tu, b.best.Tu)
    assert [(c.name, c.median, c.p90) for c in a.candidates] == \
        [(c.name, c.median, c.p90) for c in b.candidates]
    assert a.candidate("tensor/none").seed == 5 and a.candidate("tensor/none#1").seed == 6


def test_refinement_is_kept_only_when_it_helps() -> None:
    p = fd.examples.realistic_plant("coupled", seed=1, n_freq=300)
    with_ref = _search(p.frf, p.band)
    without = _search(p.frf, p.band, refine=False)
    assert not any(c.strategy == "refine" for c in without.candidates)
    ref = next(c for c in with_ref.candidates if c.strategy == "refine")
    start = without.chosen_candidate
    if ref.admissible:
        assert with_ref.chosen == ref.name
        assert ref.median < start.median and ref.p90 <= start.p90
    else:
        assert with_ref.chosen == without.chosen
    assert with_ref.chosen_candidate.median <= start.median


@pytest.mark.slow
def test_ill_conditioned_candidates_are_rejected() -> None:
    p = fd.examples.realistic_plant("coupled", seed=0, n_freq=200)
    res = _search(p.frf, p.band, max_cond=1.0 + 1e-9, classical=False)
    for c in res.candidates:
        if c.strategy not in ("identity", "refine"):
            assert c.rejected is not None and "max_cond" in c.rejected
    assert res.chosen == "identity"
    # orthogonal transforms (the SVD decoupler) have cond 1 and stay admissible
    res = _search(p.frf, p.band, max_cond=1.0 + 1e-9, restarts=0)
    svd = next(c for c in res.candidates if c.strategy == "svd")
    assert svd.admissible and svd.cond_Ty == pytest.approx(1.0)
    # the same with a generous bound: something better than raw is found
    assert _search(p.frf, p.band).chosen != "identity"


def test_nonsquare_all_rejected_is_an_error() -> None:
    p = fd.examples.realistic_plant("nonsquare", n_freq=150)
    # without the classical decouplers: the SVD's orthogonal transforms have cond 1 to
    # rounding, above or at 1.0 by the CPU's last bit (rejected on an AVX-512 Intel, admitted
    # on an AVX2 AMD); the tensor fits' cond 1.13-1.14 is clearly above the bound
    with pytest.raises(ValueError, match="every candidate was rejected"):
        _search(p.frf, p.band, max_cond=1.0, refine=False, classical=False)


def test_table_exports_and_str(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=150)
    res = _search(p.frf, p.band, restarts=0)
    text = res.table()
    assert "(raw plant)" in text and "tensor/std" in text
    star = [line for line in text.splitlines() if line.startswith("*")]
    assert len(star) == 1 and res.chosen in star[0]
    assert "chosen:" in str(res)
    res.to_csv(tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].startswith("name,strategy,seed,median,p90")
    assert len(lines) == 1 + len(res.candidates)
    res.to_json(tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["chosen"] == res.chosen and len(data["candidates"]) == len(res.candidates)
    with pytest.raises(FileExistsError):
        res.to_json(tmp_path / "t.json", force=False)
    with pytest.raises(KeyError, match="no candidate"):
        res.candidate("nope")
    res.best.save(tmp_path / "best.json")  # options are JSON-serialisable


def test_summary_reports_the_table_the_choice_and_every_note() -> None:
    p = fd.examples.realistic_plant("coupled", n_freq=150)
    res = _search(p.frf, p.band, restarts=1)
    text = res.summary()
    assert text == str(res)
    lines = text.splitlines()
    assert lines[: len(res.table().splitlines())] == res.table().splitlines()
    c = res.chosen_candidate
    assert f"chosen: {res.chosen} (median {c.median:.4g}, p90 {c.p90:.4g})" in text
    for note in res.best.diagnostics.notes:
        assert f"note: {note}" in lines
    # every candidate has its own row, the chosen one starred
    for cand in res.candidates:
        assert any(cand.name in line for line in lines)
    assert sum(line.startswith("*") for line in lines) == 1


@pytest.mark.parametrize(("kwargs", "exc", "match"), [
    ({"criterion": "bogus"}, ValueError, "criterion must be one of"),
    ({"strategies": ("none", "bogus")}, ValueError, "unknown weighting strategy 'bogus'"),
    ({"strategies": ("none", "none")}, ValueError, "must not repeat"),
    ({"restarts": -1}, ValueError, "restarts"),
    ({"max_cond": 0.5}, ValueError, "max_cond must be >= 1"),
    ({"refine": "yes"}, TypeError, "refine must be True or False"),
    ({"classical": 1}, TypeError, "classical must be True or False"),
    ({"decouple_options": {"band": (1, 2)}}, ValueError, "must not contain 'band'"),
    ({"decouple_options": {"seed": 1}}, ValueError, "must not contain 'seed'"),
    ({"decouple_options": {"weights": "std"}}, ValueError, "must not contain 'weights'"),
    ({"decouple_options": {"bogus": 1}}, ValueError, "unknown decouple_options"),
    ({"decouple_options": {"rank": 9}}, ValueError, "rank"),
    ({"decouple_options": [1]}, TypeError, "must be a mapping"),
    ({"band": (1000.0, 2000.0)}, ValueError, "outside the data"),
])
def test_errors(kwargs, exc, match) -> None:  # type: ignore[no-untyped-def]
    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=60)
    kw = {"band": p.band, **kwargs}
    with pytest.raises(exc, match=match):
        fd.robust_decouple(p.frf, **kw)


def test_strategy_needing_missing_data_is_an_error() -> None:
    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=60)
    bare = FRF(p.frf.freq, p.frf.H)
    with pytest.raises(ValueError, match="strategy 'std' needs frf.std"):
        fd.robust_decouple(bare, band=p.band, strategies=("std",))
    with pytest.raises(ValueError, match="strategy 'coherence' needs frf.coherence"):
        fd.robust_decouple(bare, band=p.band, strategies=("coherence",))
    # by default only the applicable strategies run
    res = _search(bare, p.band, restarts=0)
    assert {c.strategy for c in res.candidates} >= {"none", "slice", "relative"}
    assert not {"std", "coherence"} & {c.strategy for c in res.candidates}


def test_other_criterion_is_used_for_the_choice() -> None:
    p = fd.examples.realistic_plant("coupled", seed=0, n_freq=150)
    res = _search(p.frf, p.band, criterion="offdiagonal_energy", restarts=0)
    m = p.frf.band_mask(*p.band)
    vals = criterion_values(FRF(p.frf.freq[m], res.best.decoupled.H[:, :, m]),
                            "offdiagonal_energy")
    assert float(np.median(vals)) == pytest.approx(res.chosen_candidate.median, rel=1e-9)
    assert res.chosen_candidate.median <= res.raw_median


def test_compare_has_the_robust_method() -> None:
    p = fd.examples.realistic_plant("coupled", seed=0, n_freq=150)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fd.compare(p.frf, band=p.band, methods=("robust", "tensor", "none"))
    assert c.row("robust").value("interaction_bound") <= c.row("none").value("interaction_bound")
    assert c.results["robust"].method == "robust"


def test_cli_decouple_uses_the_search(tmp_path, cli) -> None:  # type: ignore[no-untyped-def]
    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=150)
    path = tmp_path / "p.npz"
    fd.save(p.frf, path)
    out = cli("decouple", path, "--band", "1", "60")
    assert out.returncode == 0, out.stderr
    assert "candidates (interaction_bound over 1-60 Hz" in out.stdout
    assert "Decoupling (robust)" in out.stdout


def _one_gain_shape(M: np.ndarray) -> FRF:
    f = np.geomspace(1.0, 100.0, 40)
    return FRF(f, M[:, :, None] * (1 / (1 + 1j * f / 10))[None, None, :])


def test_classical_candidates_share_the_classical_singularity_threshold() -> None:
    """The search's static and SVD candidates are _classical.py's: one singularity threshold."""
    band = (1.0, 100.0)
    kw = {"strategies": (), "restarts": 0, "refine": False}
    # an exactly singular real gain: both the decoupler and the candidate refuse it
    singular = _one_gain_shape(np.array([[1.0, 1.0], [1.0, 1.0]]))
    res = _search(singular, band, **kw)
    static = next(c for c in res.candidates if c.strategy == "static")
    svd = next(c for c in res.candidates if c.strategy == "svd")
    assert static.rejected is not None and static.rejected.endswith("is singular")
    assert svd.rejected is not None and svd.rejected.endswith("is rank deficient")
    f0 = float(static.name.split("@")[1].split()[0])
    with pytest.raises(ValueError, match="is singular"):
        fd.static_decouple(singular, at=f0)
    # nearly singular (s_min / s_max ~ 1e-15, above n eps): computed by both, and the
    # candidate is then rejected for its conditioning, not as singular
    nearly = _one_gain_shape(np.array([[1.0, 1.0], [1.0, 1.0 + 1e-14]]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fd.static_decouple(nearly, at=f0)
    res = _search(nearly, band, **kw)
    static = next(c for c in res.candidates if c.strategy == "static")
    assert static.rejected is not None and static.rejected.startswith("cond(Ty) = ")


def test_weighted_step_on_a_frequency_subset_reports_the_subset(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Over WEIGHTED_GN_MAX_FLOPS (and an ALS sweep over its memory) the one weighted
    Gauss-Newton iteration runs on evenly spaced band frequencies: the notes say so and that
    the error is the one on those frequencies (C and the error are those of the subset, not
    projected on the whole band: the transforms depend on A, B only), and the candidate stays
    close to the planted one."""
    import frfdecouple.decoupling._candidates as robust
    from frfdecouple.decoupling._tensor import stack_for_fit
    from frfdecouple.preprocessing import strategy_weights
    from frfdecouple.solver._gn import WeightedData

    p, frf = _heteroscedastic_planted(0)
    monkeypatch.setattr(robust, "WEIGHTED_ALS_MAX_BYTES", 0.0)
    per = robust._weighted_gn_flops(3, 3, 2 * 300, 3)
    monkeypatch.setattr(robust, "WEIGHTED_GN_MAX_FLOPS", per / 2)  # half the band fits
    monkeypatch.setattr(robust, "WEIGHTED_SUBSET_MIN_FREQ", 8)
    plan = robust.weighted_plan(3, 3, 600, 3, 500, 1e-12)
    assert not isinstance(plan, str) and plan[0]["subset"] == 150
    state = robust.SearchState(frf, None, "interaction_bound", 100.0)
    notes: list[str] = []
    kw = {"rank": 3, "base_weighting": None, "solver_chosen": False, "seed": 0, "restarts": 0,
          "fit_kw": {"integrator": 0, "solver": "gn", "max_iter": 500, "tol": 1e-12}}
    fitted: dict[str, object] = {}  # the fits' results (the search keeps only their status)
    fit_one = robust._fit_one

    def spy(state_: object, name: str, *args: object, **kwargs: object) -> object:
        fit = fit_one(state_, name, *args, **kwargs)  # type: ignore[arg-type]
        fitted[name] = fit.res
        return fit

    monkeypatch.setattr(robust, "_fit_one", spy)
    robust.tensor_candidates(state, "none", notes=notes, **kw)
    robust.tensor_candidates(state, "std", notes=notes, **kw)
    note = next(n for n in notes if "on 150 evenly spaced of the 300 band frequencies" in n)
    assert "weighted relative error" in note and "on those frequencies after 1 iteration" in note
    assert "projected" not in note
    res = fitted["tensor/std"]
    assert state.fits["tensor/std"] == robust.FitStatus(res.n_iter, res.converged)
    A, B, C = res.factors
    assert C.shape == (300, 3)  # the subset's 150 frequencies, real and imaginary parts
    sub = stack_for_fit(state.frf_eq, 3, band=None, integrator=0, weighting=None,
                        entry_weights=strategy_weights(state.frf_eq, "std"),
                        freq_index=robust._subset_index(300, 150))
    assert sub.W is not None
    data = WeightedData(sub.X, sub.W)
    np.testing.assert_allclose(C, data.project_C(A, B), rtol=1e-8, atol=1e-10)
    assert res.rel_error == pytest.approx(
        np.sqrt(data.residual_norm2(A, B, C) / data.norm2), rel=1e-10)
    assert f"weighted relative error {res.rel_error:.3g} on those" in note
    std = state.rows[-1]
    assert std.name == "tensor/std" and p.congruence(std.Ty, std.Tu) > 0.999


def test_frequency_subset_is_evenly_spaced_and_stacked_alone() -> None:
    # the subset's stack is built on its frequencies alone: the same values as the band's
    # stack at those frequencies (real parts, then imaginary parts), weights included
    from frfdecouple.decoupling._candidates import SearchState, _stack, _subset_index
    from frfdecouple.decoupling._tensor import stack_for_fit
    from frfdecouple.preprocessing import strategy_weights

    assert np.array_equal(_subset_index(11, 6), [0, 2, 4, 6, 8, 10])  # both ends
    assert np.array_equal(_subset_index(10, 10), np.arange(10))
    raw = fd.examples.planted_system(3, 3, 60, noise=1e-3, seed=2).frf
    band = (float(raw.freq[5]), float(raw.freq[50]))
    state = SearchState(raw, band, "interaction_bound", 100.0)
    frf = state.frf_eq  # the search stacks the equilibrated plant
    W = strategy_weights(frf, "relative")
    whole = stack_for_fit(frf, 3, band=band, integrator=1, weighting=None, entry_weights=W)
    idx = _subset_index(46, 9)
    sub = stack_for_fit(frf, 3, band=band, integrator=1, weighting=None, entry_weights=W,
                        freq_index=idx)
    cols = np.concatenate([idx, 46 + idx])
    assert whole.W is not None and sub.W is not None
    assert np.array_equal(sub.X, whole.X[:, :, cols]) and np.array_equal(sub.W, whole.W[:, :, cols])
    assert np.array_equal(sub.fit_w, whole.fit_w[:, :, idx]) and sub.X.flags.c_contiguous
    got, _, on_subset = _stack(state, 3, 1, None, W, 9)
    assert on_subset and not isinstance(got, str) and np.array_equal(got.X, sub.X)
    # too few frequencies of non-zero weight among them: the band's stack instead
    W0 = W.copy()
    band_idx = np.flatnonzero(state.mask)
    W0[:, :, band_idx[idx[1:]]] = 0.0
    got, _, on_subset = _stack(state, 3, 1, None, W0, 9)
    full = stack_for_fit(frf, 3, band=band, integrator=1, weighting=None, entry_weights=W0)
    assert not on_subset and not isinstance(got, str) and np.array_equal(got.X, full.X)
