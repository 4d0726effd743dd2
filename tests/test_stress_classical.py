"""Adversarial checks of the classical decouplers, the preprocessing helpers and compare().

Known answers (a static plant, a real ``Ty diag(s) Tu`` at its real frequency, the ALIGN
phase against a brute-force minimiser) and the edges that once escaped as internal
errors or RuntimeWarnings: unit ranges beyond the float range, non-finite or empty inputs,
a registered method that misbehaves, an unknown ``decouple_options`` key.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frfdecouple import (
    FRF,
    apply,
    compare,
    interaction_bound,
    real_approximation,
    static_decouple,
    svd_decouple,
)
from frfdecouple.analysis import _compare
from frfdecouple.preprocessing import (
    Butterworth,
    equilibrate,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
    strategy_weights,
    unstack_real_imag,
)


def _static_plant(seed: int = 0, n: int = 3, n_freq: int = 12) -> tuple[FRF, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = np.eye(n) + 0.5 * rng.standard_normal((n, n))
    f = np.linspace(1.0, 12.0, n_freq)
    return FRF(f, np.repeat(A[:, :, None], n_freq, axis=2).astype(complex)), A


@pytest.fixture
def registry(monkeypatch):
    """compare's registry, restored after the test (register_method writes to it)."""
    monkeypatch.setattr(_compare, "METHODS", dict(_compare.METHODS))
    return _compare.METHODS


# -- known answers ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_static_decouple_of_a_static_plant_is_its_inverse(seed):
    frf, A = _static_plant(seed)
    d = static_decouple(frf, at=5.0)
    G = d.decoupled.H
    # H Tu^-1 is diagonal at every frequency: A inv(A) up to the row scaling of Tu
    off = G - np.einsum("ij,ijf->ijf", np.eye(3), G, optimize=True)
    assert np.max(np.abs(off)) < 1e-13 * np.max(np.abs(G))
    assert np.max(interaction_bound(d.decoupled)) < 1e-13
    assert d.options["at_used"] == 5.0


def test_svd_decouple_diagonalises_a_real_non_orthogonal_plant_at_its_frequency():
    """``Ty diag(s(f)) Tu`` with real non-orthogonal factors, ``s`` real at 0 Hz: ``H(0)`` is
    real, so the SVD decoupler gives ``U^T H(0) V = diag(sigma)``, diagonal at 0 Hz only."""
    rng = np.random.default_rng(4)
    Ty = np.eye(3) + 0.6 * rng.standard_normal((3, 3))
    Tu = np.eye(3) + 0.6 * rng.standard_normal((3, 3))
    f = np.linspace(0.0, 40.0, 41)
    S = np.stack([1 / (1 + 1j * f / fc) for fc in (3.0, 11.0, 25.0)])
    frf = FRF(f, np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True))
    d = svd_decouple(frf, at=0.0)
    G0 = d.decoupled.H[:, :, 0]
    assert np.max(np.abs(G0 - np.diag(np.diag(G0)))) < 1e-13 * np.max(np.abs(G0))
    assert np.max(interaction_bound(d.decoupled)) > 1e-3  # coupled elsewhere


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_real_approximation_matches_a_brute_force_phase_search(seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((4, 5)) + 1j * rng.standard_normal((4, 5))
    R = real_approximation(M)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 20001)
    # per row: the residual of exp(1j t) Re(exp(-1j t) m) over a fine grid of phases
    Rt = np.real(np.exp(-1j * theta)[:, None, None] * M[None])
    res = np.sum(np.abs(M[None] - np.exp(1j * theta)[:, None, None] * Rt) ** 2, axis=2)
    ours = np.sum(np.abs(M - np.exp(1j * np.angle(np.sum(M * R, axis=1)))[:, None] * R) ** 2,
                  axis=1)
    assert np.all(ours <= res.min(axis=0) + 1e-12)


def test_at_between_two_grid_points_takes_the_nearest():
    frf, _ = _static_plant()
    assert static_decouple(frf, at=3.4).options["at_used"] == 3.0
    assert svd_decouple(frf, at=3.6).options["at_used"] == 4.0
    assert static_decouple(frf, at=3.5).options["at_used"] == 3.0  # midway: the lower one
    assert svd_decouple(frf, at=12.0 + 1e-12).options["at_used"] == 12.0  # rounding past the end
    with pytest.raises(ValueError, match=r"at = 0.5 Hz lies outside the data"):
        svd_decouple(frf, at=0.5)


# -- real_approximation: a result beyond the float range -------------------------------------
def test_real_approximation_refuses_a_result_beyond_the_float_range():
    M = np.array([[1.7e308 + 1.7e308j, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"real approximation of M overflows.*row 0"):
            real_approximation(M)
    # the largest representable alignment still works
    big = np.array([[1e308 + 1e308j]])
    assert real_approximation(big)[0, 0] == pytest.approx(np.sqrt(2) * 1e308, rel=1e-15)


# -- equilibrate -----------------------------------------------------------------------------
@pytest.mark.parametrize("dtype, value", [(np.float32, 3e38), (np.float32, 1e-44),
                                          (np.float16, 6e4), (np.complex64, 1e30 + 1e30j)])
def test_equilibrate_of_single_precision_data_does_not_warn(dtype, value):
    H = np.full((2, 3, 4), value, dtype=dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d_out, d_in = equilibrate(H)
    M = float(np.abs(H[0, 0, 0].astype(np.complex128)))  # the value as stored
    assert np.allclose(d_out[:, None] * d_in[None, :] * M, 1.0, rtol=1e-6)


def test_equilibrate_refuses_scalings_beyond_the_float_range():
    H = np.array([[5e-324, 1.7e308]])[:, :, None]  # balancing needs a factor of e^733
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"equilibrate: the scalings that balance H"):
            equilibrate(H)


def test_equilibrate_is_idempotent_and_invariant_under_prior_scalings():
    rng = np.random.default_rng(5)
    H = rng.standard_normal((3, 4, 6)) + 1j * rng.standard_normal((3, 4, 6))
    H[1, 2] = 0  # an all-zero entry takes no part
    d_out, d_in = equilibrate(H)
    E = d_out[:, None, None] * H * d_in[None, :, None]
    e_out, e_in = equilibrate(E)
    np.testing.assert_allclose(e_out[:, None] * e_in[None, :], 1.0, rtol=1e-13)
    S1, S2 = np.exp(8 * rng.standard_normal(3)), np.exp(8 * rng.standard_normal(4))
    f_out, f_in = equilibrate(S1[:, None, None] * H * S2[None, :, None])
    F = f_out[:, None, None] * S1[:, None, None] * H * S2[None, :, None] * f_in[None, :, None]
    np.testing.assert_allclose(F, E, rtol=1e-12, atol=0)


# -- weighting -------------------------------------------------------------------------------
def test_frequency_weight_accepts_a_list_of_frequencies():
    w = frequency_weight([1.0, 5.0, 100.0], Butterworth(order=2, low=2.0, high=50.0))
    assert w.shape == (3,) and w[1] == pytest.approx(
        float(Butterworth(order=2, low=2.0, high=50.0)(5.0)))


def test_frequency_weight_of_an_empty_grid_is_a_named_error():
    with pytest.raises(ValueError, match="freq must not be empty"):
        frequency_weight(np.array([]), Butterworth())


@pytest.mark.parametrize("ret, what", [(None, "NoneType"), ("a", "str"),
                                       (np.array([object()] * 4), "object")])
def test_frequency_weight_names_a_non_numeric_return(ret, what):
    f = np.linspace(1.0, 4.0, 4)
    with pytest.raises(TypeError, match=rf"weighting must return real numbers.*{what}"):
        frequency_weight(f, lambda x: ret)


@pytest.mark.parametrize("freq, p", [(1e300, 4), (1e-300, -4), (1e100, 4), (1e-100, 4),
                                     (1e-200, 2)])
def test_integrator_factor_refuses_a_factor_beyond_the_float_range(freq, p):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"integrator={p}: \(j 2 pi f\)\^{p} .* float range"):
            integrator_factor(np.array([1.0, freq]), p)


def test_integrator_factor_refuses_non_finite_frequencies():
    with pytest.raises(ValueError, match="freq contains 1 non-finite"):
        integrator_factor(np.array([1.0, np.nan]), 1)


@pytest.mark.parametrize("name", ["slice", "relative"])
def test_a_slice_far_below_the_rest_keeps_its_weight(name):
    """A slice 1e-170 below the largest: its squares underflowed to 0, and its weight with
    them ("slice": 0 where it should be the largest; "relative": the floor, 0.1 of the
    slice's rms, lost); now formed as for the rest."""
    f = np.geomspace(1.0, 100.0, 9)
    rng = np.random.default_rng(7)
    H0 = rng.standard_normal((2, 2, 9)) + 1j * rng.standard_normal((2, 2, 9))
    H0[0, 0, 4] *= 1e-4  # below the "relative" floor of its slice (lost with the rms)
    H = H0.copy()
    H[:, :, 4] *= 1e-170
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        W = strategy_weights(FRF(f, H), name, window=0.0)
        W0 = strategy_weights(FRF(f, H0), name, window=0.0)
    # against slice 0: the weights of slice 4 grow by exactly the factor its data shrank by
    np.testing.assert_allclose((W[:, :, 4] / W[:, :, :1]) / (W0[:, :, 4] / W0[:, :, :1]),
                               1e170, rtol=1e-12)


@pytest.mark.parametrize("name", ["slice", "relative", "coherence"])
def test_weights_beyond_the_float_range_are_refused_by_name(name):
    """Slices from 1e-200 to 1e200 (or rows 1e600 apart): weights 1 / |H| in one scale are
    no floats; they came out 0 (data silently unweighted) or inf with a RuntimeWarning."""
    f = np.geomspace(1.0, 100.0, 20)
    rng = np.random.default_rng(2)
    H = (rng.standard_normal((2, 2, 20)) + 1j) * np.geomspace(1e-200, 1e200, 20)
    frf = FRF(f, H, coherence=np.full((2, 20), 0.9))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"weighting strategy '{name}': \|H\| spans too "
                                             r"many decades .* decades below the largest"):
            strategy_weights(frf, name)
    if name != "coherence":
        return
    rows = (rng.standard_normal((2, 2, 3)) + 1j) * np.array([1e-300, 1e300])[:, None, None]
    with pytest.raises(ValueError, match=r"'coherence': .*\(at 1 Hz an entry lies 60\d decades"):
        strategy_weights(FRF(f[:3], rows, coherence=np.full((2, 3), 0.9)), "coherence")


def test_weights_of_all_zero_slices_and_rows_stay_zero():
    f = np.geomspace(1.0, 100.0, 6)
    rng = np.random.default_rng(8)
    H = rng.standard_normal((2, 3, 6)) + 1j * rng.standard_normal((2, 3, 6))
    H[:, :, 2] = 0
    H[1, :, 4] = 0
    frf = FRF(f, H, coherence=np.full((2, 6), 0.9))
    for name in ("slice", "relative", "coherence"):
        W = strategy_weights(frf, name, window=0.0)
        assert np.all(np.isfinite(W)) and np.all(W[:, :, 2] == 0)
    assert np.all(strategy_weights(frf, "coherence")[1, :, 4] == 0)


# -- stacking --------------------------------------------------------------------------------
def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


@pytest.mark.parametrize("layout", ["c", "f", "transposed", "strided", "reversed"])
def test_stack_unstack_round_trip_is_exact_to_the_bit(layout):
    rng = np.random.default_rng(6)
    base = rng.standard_normal((3, 4, 5)) + 1j * rng.standard_normal((3, 4, 5))
    base.flat[:6] = [complex(-0.0, -0.0), complex(0.0, -0.0), complex(-0.0, 1.0),
                     complex(5e-324, -5e-324), complex(1.0, np.inf), complex(-np.inf, np.nan)]
    H = {"c": base, "f": np.asfortranarray(base), "transposed": base.transpose(2, 0, 1),
         "strided": base[:, ::2, 1::2], "reversed": base[::-1, :, ::-1]}[layout]
    X = stack_real_imag(H)
    n = H.shape[-1]
    C = np.moveaxis(X, -1, 0).reshape(2 * n, -1)
    back = np.moveaxis(unstack_real_imag(C, n).reshape((n,) + H.shape[:-1]), 0, -1)
    assert _bits(back) == _bits(H)


# -- compare ---------------------------------------------------------------------------------
def _pair() -> FRF:
    f = np.geomspace(1.0, 100.0, 30)
    return FRF(f, np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * f / 10))


def test_compare_names_an_unknown_decouple_options_key():
    with pytest.raises(ValueError, match=r"unknown decouple_options \['rankk'\].*allowed: "
                                         r"\['rank', "):
        compare(_pair(), decouple_options={"rankk": 2})
    with pytest.raises(ValueError, match=r"unknown decouple_options \['restarts'\]"):
        compare(_pair(), methods=("robust",), decouple_options={"restarts": 1})


def test_compare_passes_unknown_keys_to_a_registered_method(registry):
    seen = {}

    def custom(frf, *, band, at, options):
        seen.update(options)
        return apply(frf, np.eye(2), np.eye(2), band=band, method="custom")

    _compare.register_method("custom", custom)
    compare(_pair(), methods=("custom", "svd"), decouple_options={"gain": 3})
    assert seen == {"gain": 3}


def test_compare_row_of_a_value_error_without_a_message(registry):
    def silent(frf, **kw):
        raise ValueError("")

    def leading(frf, **kw):
        raise ValueError("\n  the reason\nmore")

    _compare.register_method("silent", silent)
    _compare.register_method("leading", leading)
    c = compare(_pair(), methods=("none", "silent", "leading"))
    assert c.row("silent").error == "ValueError"
    assert c.row("leading").error == "the reason"
    assert c.best == "none"
    assert "silent: not run: ValueError" in c.summary()


def test_compare_names_a_method_that_returns_no_decoupling(registry):
    _compare.register_method("five", lambda frf, **kw: 5)
    with pytest.raises(TypeError, match=r"method 'five' returned int, not a Decoupling"):
        compare(_pair(), methods=("none", "five"))


@pytest.mark.parametrize("name", ["   ", " none", "a\nb", "tab\tname", "a,b"])
def test_register_method_refuses_a_bad_name(registry, name):
    with pytest.raises(ValueError, match="method name must be"):
        _compare.register_method(name, lambda frf, **kw: None)


def test_register_method_refuses_a_function_of_the_wrong_signature(registry):
    def one(frf):
        return None

    with pytest.raises(TypeError, match=r"func must accept \(frf, \*, band, at, options\)"):
        _compare.register_method("one", one)


def test_compare_names_methods_and_criterion_of_the_wrong_type():
    with pytest.raises(TypeError, match=r"methods must be a sequence of method names"):
        compare(_pair(), methods=[["none"]])
    with pytest.raises(TypeError, match=r"criterion must be a string"):
        compare(_pair(), criterion=["interaction_bound"])


def test_compare_ties_go_to_the_earlier_method(registry):
    def ident(frf, *, band, at, options):
        return apply(frf, np.eye(2), np.eye(2), band=band, method="ident")

    _compare.register_method("ident", ident)
    assert compare(_pair(), methods=("ident", "none")).best == "ident"
    assert compare(_pair(), methods=("none", "ident")).best == "none"


def test_svd_decouple_says_when_only_the_units_make_h_rank_deficient():
    """Channels 1e150 apart: the SVD in those units is rounding at every frequency, so
    "choose another 'at'" sent the user in circles; the message names the units now."""
    A = np.array([[1.0, 0.3, 0.1], [0.2, 1.0, 0.4], [0.5, 0.1, 1.0]])
    f = np.geomspace(1.0, 100.0, 8)
    H = (np.diag([1.0, 1e150, 1.0]) @ A)[:, :, None] / (1 + 1j * f / 10)
    with pytest.raises(ValueError, match=r"svd_decouple: .* rank deficient in the units of its "
                                         r"channels .* regular once its rows and columns"):
        svd_decouple(FRF(f, H), at=10.0)
    # truly rank deficient: the old advice stays
    B = A.copy()
    B[2] = B[0] + B[1]
    with pytest.raises(ValueError, match=r"is rank deficient \(singular .*choose another 'at'"):
        svd_decouple(FRF(f, B[:, :, None] * np.ones(8)), at=10.0)


def test_comparison_row_value_names_an_unknown_measure_or_statistic():
    c = compare(_pair(), methods=("none",))
    r = c.row("none")
    assert r.value("interaction_bound", "max") == r.summary.stats["interaction_bound"].max
    with pytest.raises(ValueError, match=r"measure must be one of \['interaction_bound'"):
        r.value("bogus")
    with pytest.raises(ValueError, match=r"stat must be one of \['median', 'p90', 'max'\], "
                                         r"got 'mean'"):
        r.value("interaction_bound", "mean")


def test_butterworth_names_frequencies_that_are_not_numbers():
    w = Butterworth(order=3, low=1.0, high=10.0)
    assert w(3.0) == w(np.array([3.0]))[0] and w([3, 4]).shape == (2,)
    with pytest.raises(TypeError, match=r"freq must be numeric, got an array of dtype <U1"):
        w("a")
    with pytest.raises(TypeError, match=r"freq must be real, got a complex array"):
        w(np.array([1.0 + 1j]))


def test_equilibrate_refuses_an_entry_whose_magnitude_overflows():
    H = np.array([[[1.7e308 + 1.7e308j, 1.0]]])  # finite parts, |H| above 1.8e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"H\[0, 0, 0\] = .* magnitude beyond the float"):
            equilibrate(H)


def test_applicable_strategies_names_a_non_frf():
    from frfdecouple.preprocessing import applicable_strategies

    with pytest.raises(TypeError, match="frf must be an FRF, got ndarray"):
        applicable_strategies(np.ones((2, 2, 3)))


def test_compare_names_unknown_keys_of_mixed_types():
    with pytest.raises(ValueError, match=r"unknown decouple_options \['x', 1\]"):
        compare(_pair(), decouple_options={1: 2, "x": 3, "rank": 2})


def test_summary_says_a_tie_and_names_at_only_where_it_is_used(registry):
    def ident(frf, *, band, at, options):
        return apply(frf, np.eye(2), np.eye(2), band=band, method="ident")

    _compare.register_method("ident", ident)
    text = compare(_pair(), methods=("none", "ident")).summary()
    assert "best: none (median interaction_bound 0.245), tied with ident" in text
    assert "svd/static at" in text  # a registered method is given 'at'
    text = compare(_pair(), methods=("tensor", "none")).summary()
    assert text.splitlines()[0] == ("Comparison over all frequencies; criterion: median "
                                    "interaction_bound")
    assert "tied" not in text
    assert "svd/static at" in compare(_pair(), methods=("svd", "none")).summary()


def _odd_plants() -> dict[str, FRF]:
    rng = np.random.default_rng(9)
    f = np.geomspace(1.0, 100.0, 16)
    H = rng.standard_normal((2, 3, 16)) + 1j * rng.standard_normal((2, 3, 16))
    std = np.abs(rng.standard_normal((2, 3, 16))) + 0.1
    coh = rng.uniform(0.2, 0.99, (2, 16))
    zero_out, zero_in = H.copy(), H.copy()
    zero_out[1], zero_in[:, 2] = 0, 0
    units = H * np.array([1e-150, 1e150])[:, None, None]
    plants = {"zero output": zero_out, "zero input": zero_in, "units 1e300 apart": units,
              "tiny": H * 1e-300, "huge": H * 1e300}
    out = {k: FRF(f, v, std=std, coherence=coh) for k, v in plants.items()}
    out["one frequency"] = FRF(f[:1], H[:, :, :1], std=std[:, :, :1], coherence=coh[:, :1])
    return out


@pytest.mark.parametrize("plant", list(_odd_plants()))
def test_every_strategy_gives_finite_weights_on_odd_plants(plant):
    frf = _odd_plants()[plant]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("none", "slice", "relative", "std", "coherence"):
            W = strategy_weights(frf, name)
            assert W.shape == frf.H.shape and np.all(np.isfinite(W)) and np.all(W >= 0), name
            pos = W[W > 0]
            assert pos.size and np.median(pos) == pytest.approx(1.0), name
            if name in ("slice", "relative") and plant.startswith("zero"):
                # an all-zero channel (zero data) is never what makes a weight zero elsewhere
                assert np.all(W[np.abs(frf.H) > 0] > 0), name


@pytest.mark.parametrize("shape", [(4, 3), (2, 3)])
def test_svd_decouple_of_a_non_square_plant_is_diagonal_at_its_frequency(shape):
    """r = min(n_out, n_in) channels; the decoupled plant pinv(Ty) H pinv(Tu) at f0 is
    diag(sigma) of the real H(f0) (U^T H V with orthonormal U, V)."""
    rng = np.random.default_rng(10)
    f = np.linspace(0.0, 20.0, 11)
    M = rng.standard_normal(shape)
    H = M[:, :, None] / (1 + 1j * f / 3.0) + 0.2 * rng.standard_normal(shape)[:, :, None] \
        * (1j * f / 7.0)
    d = svd_decouple(FRF(f, H), at=0.0)
    r = min(shape)
    G0 = d.decoupled.H[:, :, 0]
    assert G0.shape == (r, r)
    assert np.max(np.abs(G0 - np.diag(np.diag(G0)))) < 1e-13 * np.max(np.abs(G0))
    np.testing.assert_allclose(np.sort(np.abs(np.diag(G0)))[::-1] / np.max(np.abs(G0)),
                               (s := np.linalg.svd(M, compute_uv=False)) / s[0], rtol=1e-12)


def test_static_decouple_is_exact_for_rows_of_any_phase():
    """H(f) = diag(d(f)) R with real R and complex row factors d: H_r = R up to row signs
    at any f0, so the decoupled plant H(f) R^-1 = diag(d(f)) is diagonal at every f."""
    rng = np.random.default_rng(11)
    R = np.eye(3) + 0.5 * rng.standard_normal((3, 3))
    f = np.linspace(1.0, 9.0, 9)
    phase = np.exp(1j * np.outer([0.4, -1.1, 2.5], f / 5.0))  # (3, n_freq): rows' phases
    H = phase[:, None, :] * R[:, :, None] * (1 + 0.3 * np.arange(9))
    d = static_decouple(FRF(f, H), at=5.0)
    k = 4
    G = d.decoupled.H[:, :, k]
    assert np.max(np.abs(G - np.diag(np.diag(G)))) < 1e-13 * np.max(np.abs(G))
    assert np.max(interaction_bound(d.decoupled)) < 1e-13


def test_a_method_that_changes_its_options_changes_nothing_else(registry):
    """compare handed every method the same dict: a registered method that popped a key took
    it from the methods after it and from the Comparison's record."""
    def greedy(frf, *, band, at, options):
        options.pop("rank", None)
        options["gain"] = 1
        return apply(frf, np.eye(2), np.eye(2), band=band, method="greedy")

    _compare.register_method("greedy", greedy)
    c = compare(_pair(), methods=("greedy", "tensor"), decouple_options={"rank": 1})
    assert c.decouple_options == {"rank": 1}
    assert c.results["tensor"].Ty.shape == (2, 1)  # rank 1 reached the tensor fit


def test_compare_of_one_frequency_says_why_the_fits_cannot_run():
    H = np.random.default_rng(12).standard_normal((2, 2, 1)) + 0j
    c = compare(FRF(np.array([5.0]), H), methods=("tensor", "robust", "static", "none"))
    assert c.row("robust").error == "the data hold 1 frequency; a rank-2 search needs at least 2"
    assert "needs at least 2" in c.row("tensor").error
    assert c.best == "static"


def test_slice_weighting_checks_its_arguments_when_built():
    from frfdecouple.preprocessing import slice_weighting

    frf = _pair()
    with pytest.raises(TypeError, match="frf must be an FRF, got ndarray"):
        slice_weighting(np.asarray(frf.H), None)
    with pytest.raises(TypeError, match="base must be None, a Butterworth"):
        slice_weighting(frf, 5)
    w = slice_weighting(frf, Butterworth(order=2, low=2.0, high=50.0))
    np.testing.assert_array_equal(
        w(frf.freq), frequency_weight(frf.freq, Butterworth(order=2, low=2.0, high=50.0))
        * strategy_weights(frf, "slice")[0, 0])


@pytest.mark.parametrize("name", ["relative", "std"])
def test_a_floor_that_overflows_is_refused(name):
    """floor=1e300 on data near 1e20: fl * rms overflowed ("relative": a RuntimeWarning) and
    every weight became 1 / inf = 0 ("std": silently; not the documented median of 1)."""
    rng = np.random.default_rng(13)
    f = np.geomspace(1.0, 10.0, 5)
    H = (rng.standard_normal((2, 2, 5)) + 1j) * 1e20
    frf = FRF(f, H, std=0.01 * np.abs(H))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"floor = 1e\+300 times .* overflows the float"):
            strategy_weights(frf, name, floor=1e300)
        W = strategy_weights(frf, name, floor=1e200)  # large, representable: the floor binds
    assert np.median(W[W > 0]) == pytest.approx(1.0)


# -- transforms of channels in units far apart (the lead's fixes of this pass's "found, not
# fixed" items in decoupling/_result.py) -------------------------------------------------------
def _input_units(unit: float) -> FRF:
    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 3))
    f = np.linspace(1.0, 10.0, 10)
    H = np.repeat(A[:, :, None], f.size, axis=2) * np.array([1.0, unit, 1.0])[None, :, None]
    return FRF(f, H + 0j)


@pytest.mark.parametrize("unit", [1e-150, 1e-300])
def test_cond_of_a_transform_in_units_far_apart_is_its_condition_number(unit):
    """cond(Tu) read inf (the warning: "actuator effort by up to infx"): an SVD resolves the
    smallest singular value only to eps times the largest. It is ||Tu|| ||Tu^-1||."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the ill-conditioning warning itself
        dec = static_decouple(_input_units(unit))
    Tu = dec.Tu
    # the definition, with the inverse formed in balanced units (columns scaled exactly)
    d = np.array([1.0, 2.0 ** -np.round(np.log2(unit)), 1.0])
    inv = d[:, None] * np.linalg.inv(Tu * d[None, :])
    want = np.linalg.norm(Tu, 2) * np.linalg.norm(inv, 2)
    assert np.isfinite(dec.diagnostics.cond_Tu)
    np.testing.assert_allclose(dec.diagnostics.cond_Tu, want, rtol=1e-12)
    assert any(f"cond(Tu) = {want:.3g}" in w for w in dec.diagnostics.warnings)


def test_cond_of_ordinary_transforms_keeps_the_singular_value_ratio():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dec = static_decouple(_input_units(1e-5))
    s = np.linalg.svd(dec.Tu, compute_uv=False)
    assert dec.diagnostics.cond_Tu == float(s[0] / s[-1])  # the same bits


def test_a_transform_whose_inverse_leaves_the_float_range_is_refused():
    """Units of 1e-310 (subnormal): the inverse has entries near 1e310; it overflowed with a
    RuntimeWarning and the decoupled plant held NaN."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)
        warnings.simplefilter("error", category=RuntimeWarning)
        with pytest.raises(ValueError, match=r"^the inverse of a 3 x 3 transform leaves the "
                                             r"float range \(the power-of-two scalings"):
            static_decouple(_input_units(1e-310))
