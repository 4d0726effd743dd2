"""Adversarial checks of the example generators and of ``coupling_experiment``.

Every parameter beyond its range gives a documented ``TypeError`` / ``ValueError`` naming the
parameter (never NumPy's or Python's own error, a RuntimeWarning or a NaN plant), and the
documented guarantees hold (planted factors give the data, congruence invariances, seeds).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frfdecouple import FRF, coupling_experiment
from frfdecouple.examples import (
    avis_like,
    beam_tank,
    beam_tank_records,
    factor_congruence,
    gyroscopic_plant,
    largest_block_angle,
    modal_system,
    paper_example,
    planted_block_system,
    planted_sets,
    planted_system,
    realistic_plant,
)


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


# -- generators: bad parameters ---------------------------------------------------------

@pytest.mark.parametrize("kwargs, exc, match", [
    ({"f_min": "a"}, TypeError, "f_min must be a real number"),
    ({"f_min": None}, TypeError, "f_min must be a real number"),
    ({"f_max": float("inf")}, ValueError, "f_max must be finite"),
    ({"f_min": 1j}, TypeError, "f_min must be a real number"),
    ({"f_min": -1.0}, ValueError, "f_min must be > 0"),
])
def test_paper_example_checks_the_grid_edges(kwargs, exc, match):
    # a string edge raised "'<' not supported between 'int' and 'str'"; an inf edge gave a
    # NaN grid with a RuntimeWarning
    with pytest.raises(exc, match=match):
        paper_example(**kwargs)


@pytest.mark.parametrize("call, name", [
    (lambda v: planted_system(2, damping=v), "damping"),
    (lambda v: planted_system(2, f_range=v), "f_range"),
    (lambda v: modal_system(2, modes=v), "modes"),
    (lambda v: modal_system(2, damping=v), "damping"),
    (lambda v: modal_system(2, f_range=v), "f_range"),
    (lambda v: planted_block_system(4, blocks=(2, 1), f_range=v), "f_range"),
])
@pytest.mark.parametrize("value", [None, 10.0, (1.0,), (1.0, 2.0, 3.0), "ab"])
def test_pair_parameters_must_be_pairs(call, name, value):
    # they raised "too many values to unpack" or "'NoneType' object is not iterable"
    with pytest.raises(TypeError, match=f"{name} must be a pair"):
        call(value)


@pytest.mark.parametrize("blocks", [2, None, "22"])
def test_planted_block_system_blocks_must_be_a_sequence(blocks):
    with pytest.raises(TypeError, match="blocks must be a sequence"):
        planted_block_system(4, blocks=blocks)


@pytest.mark.parametrize("call, match", [
    (lambda: planted_system(3, separation=1e200), "separation=1e\\+200"),
    (lambda: planted_system(3, f_range=(1.0, 1e308)), "f_range"),
    (lambda: planted_system(3, f_range=(1e-308, 1e-300)), "f_range"),
    (lambda: modal_system(2, weak=1e308), "weak=1e\\+308"),
    (lambda: modal_system(2, f_range=(1.0, 1e308)), "f_range"),
    (lambda: planted_block_system(4, blocks=(2, 1), f_range=(1e-300, 1e-299)), "f_range"),
    (lambda: avis_like(n_freq=10, f_max=1e160), "f_max=1e\\+160"),
    (lambda: avis_like(n_freq=10, cog_shift=(1e200, 0.0, 0.0)), "cog_shift=\\(1e\\+200"),
])
def test_extreme_parameters_give_an_error_not_a_nan_plant(call, match):
    # legal by their documented ranges, they overflowed: RuntimeWarnings and a NaN/inf plant
    with pytest.raises(ValueError, match=f"{match}.*non-finite"):
        call()


@pytest.mark.parametrize("call, match", [
    (lambda: paper_example(n_freq=10**10), "n_freq=10000000000"),
    (lambda: planted_system(2, n_freq=10**10), "n_freq=10000000000"),
    (lambda: planted_system(10**6, 10**6, 2), "n_out=1000000, n_in=1000000"),
    (lambda: modal_system(10**5, 2), "n=100000"),
    (lambda: planted_block_system(2, n_freq=10**12, blocks=(1,)), "n_freq=10{12}"),
    (lambda: gyroscopic_plant(n_freq=10**9), "n_freq=1000000000"),
    (lambda: avis_like(n_freq=10**9), "n_freq=1000000000"),
    (lambda: realistic_plant(n_freq=10**9), "n_freq=1000000000"),
])
def test_a_huge_plant_is_refused_before_it_is_allocated(call, match):
    # NumPy tried to allocate it (a MemoryError naming no parameter, or swapping)
    with pytest.raises(ValueError, match=f"{match}.*more than the 2,147,483,648"):
        call()


@pytest.mark.parametrize("call", [
    lambda: planted_sets(snr_db=-1e4),
    lambda: avis_like(snr_db=-1e4, n_freq=10),
    lambda: realistic_plant(snr_db=-1e4),
])
def test_snr_far_below_zero_is_a_value_error(call):
    # Python's float power raised OverflowError (34, 'Numerical result out of range')
    with pytest.raises(ValueError, match="snr_db must be >= -5000 dB.*got -10000"):
        call()


def test_snr_at_the_limit_is_finite():
    # -5000 dB: noise 1e250 times the signal, still finite (-6100 dB overflowed H to inf)
    p = planted_sets(2, snr_db=-5000.0)
    assert all(np.all(np.isfinite(f.H)) for f in p.frfs)
    with pytest.raises(ValueError, match="snr_db must be >= -5000 dB"):
        planted_sets(2, snr_db=-6100.0)


@pytest.mark.parametrize("kw, name", [
    ({"cog_shift": "abc"}, "cog_shift"), ({"cog_shift": (1j, 0, 0)}, "cog_shift"),
    ({"stiffness_scale": "x"}, "stiffness_scale"), ({"inertia_scale": (1j, 1, 1)},
                                                    "inertia_scale"),
])
def test_avis_like_vectors_name_themselves(kw, name):
    # "could not convert string to float: 'abc'", "float() argument must be ... not 'complex'"
    with pytest.raises(TypeError, match=f"{name} must be real numbers"):
        avis_like(n_freq=10, **kw)


def test_realistic_plant_and_modal_grid_non_string():
    with pytest.raises(ValueError, match="kind must be one of"):
        realistic_plant(["coupled"])  # was TypeError: unhashable type: 'list'
    with pytest.raises(ValueError, match="grid must be one of"):
        modal_system(2, grid=np.array(["log", "x"]))  # was NumPy's ambiguous truth value


def test_beam_tank_runs_checks():
    with pytest.raises(TypeError, match="runs must be a sequence of run names, got 3"):
        beam_tank(runs=3)  # 'int' object is not iterable
    with pytest.raises(ValueError, match="runs is empty"):
        beam_tank(runs=[])  # "excite only the no input direction"
    with pytest.raises(TypeError, match="names must be a sequence of run names"):
        beam_tank_records().experiments("symexc_1")  # "no beam-tank run 's'"


# -- scoring functions ------------------------------------------------------------------

def test_factor_congruence_bad_input():
    A = np.eye(3)[:, :2]
    with pytest.raises(ValueError, match="true has no columns"):
        factor_congruence([np.zeros((3, 0))], [np.zeros((3, 0))])  # NumPy's zero-size error
    with pytest.raises(TypeError, match=r"true\[0\] must be real"):
        factor_congruence([A * 1j], [A])  # a ComplexWarning, the imaginary part dropped
    with pytest.raises(TypeError, match=r"estimated\[0\] must be numeric"):
        factor_congruence([A], [[["a", "b"]] * 3])
    with pytest.raises(TypeError, match="true must be a sequence"):
        factor_congruence(None, [A])  # "object of type 'NoneType' has no len()"


@pytest.mark.parametrize("unit", [1e200, 1e-200, 1e-310])
def test_factor_congruence_of_identical_factors_far_from_one(unit):
    # the product of the column norms overflowed (or underflowed): identical factors scored 0
    A = np.random.default_rng(0).standard_normal((5, 3))
    assert factor_congruence([A * unit], [A * unit]) == pytest.approx(1.0, abs=1e-12)
    assert factor_congruence([A * unit], [A]) == pytest.approx(1.0, abs=1e-12)


def test_factor_congruence_documented_invariances():
    rng = np.random.default_rng(3)
    A, B = rng.standard_normal((6, 4)), rng.standard_normal((5, 4))
    assert factor_congruence([A, B], [A, B]) == pytest.approx(1.0, abs=1e-15)
    p, d = rng.permutation(4), np.array([-3.0, 0.5, 2.0, -1e-3])
    # a joint permutation and any non-zero scaling of each column score 1
    assert factor_congruence([A, B], [(A * d)[:, p], (B / d)[:, p]]) == pytest.approx(1.0,
                                                                                    abs=1e-15)
    # different permutations of the two factors do not
    q = np.roll(p, 1)
    assert factor_congruence([A, B], [A[:, p], B[:, q]]) < 0.99
    # extra estimated columns are allowed; NaN (a diverged fit) scores 0
    assert factor_congruence([A], [np.column_stack([A, B[:6 - 1].sum() * np.ones(6)])]) \
        == pytest.approx(1.0, abs=1e-15)
    assert factor_congruence([A], [np.full_like(A, np.nan)]) == 0.0


def test_largest_block_angle_bad_input():
    eye = np.eye(3)
    with pytest.raises(ValueError, match="sum to the 3 columns"):
        # the blocks covered 4 columns of 3: empty slices scored 0, a perfect match
        largest_block_angle((eye, eye, (2, 2)), (eye, eye, (2, 2)))
    with pytest.raises(ValueError, match="must be non-empty"):
        largest_block_angle((eye, eye, ()), (eye, eye, ()))
    with pytest.raises(ValueError, match="true blocks entry must be >= 1"):
        largest_block_angle((eye, eye, (-1, 4)), (eye, eye, (4, -1)))
    with pytest.raises(TypeError, match="true must be a triple"):
        largest_block_angle((eye, eye), (eye, eye, (3,)))  # IndexError
    with pytest.raises(ValueError, match="same outputs and inputs"):
        largest_block_angle((eye, eye, (2, 1)), (np.eye(2), np.eye(2), (2,)))
    with pytest.raises(ValueError, match="estimated Ty contains"):
        largest_block_angle((eye, eye, (3,)), (np.full((3, 3), np.nan), eye, (3,)))


# -- generators: documented guarantees --------------------------------------------------

def test_planted_factors_give_the_data_to_rounding():
    p = planted_system(4, 3, 64, rank=2, seed=5)
    H = np.einsum("im,mf,mj->ijf", p.Ty, p.siso, p.Tu, optimize=True)
    np.testing.assert_allclose(p.frf.H, H, rtol=0, atol=1e-14 * np.abs(H).max())
    b = planted_block_system(5, 4, blocks=(2, 1), n_freq=40, seed=1)
    Hb = sum(np.einsum("ia,abf,bj->ijf", b.Ty[:, s], S, b.Tu[s], optimize=True)
             for s, S in zip((slice(0, 2), slice(2, 3)), b.block_frfs, strict=True))
    np.testing.assert_allclose(b.frf.H, Hb, rtol=0, atol=1e-14 * np.abs(Hb).max())
    m = modal_system(3, 50, noise=0.0, seed=2)
    Hm = np.einsum("im,mf,mj->ijf", m.Ty, m.siso, m.Tu, optimize=True)
    np.testing.assert_allclose(m.frf.H, Hm, rtol=0, atol=1e-14 * np.abs(Hm).max())


def test_planted_mixing_has_the_documented_condition_and_seed_determinism():
    p = planted_system(5, 5, 20, cond=30.0, seed=4)
    s = np.linalg.svd(p.Ty, compute_uv=False)
    assert s[0] == pytest.approx(1.0) and s[0] / s[-1] == pytest.approx(30.0)
    q = planted_system(5, 5, 20, cond=30.0, seed=4)
    assert np.array_equal(p.frf.H, q.frf.H) and np.array_equal(p.Tu, q.Tu)
    assert not np.array_equal(p.frf.H, planted_system(5, 5, 20, cond=30.0, seed=5).frf.H)


# -- coupling_experiment ------------------------------------------------------------------

def _diagonal_plant(n_freq: int = 120, scale: float = 1.0, std: float | None = None) -> FRF:
    f = np.linspace(1.0, 100.0, n_freq)
    s = 2j * np.pi * f
    g = np.stack([1 / (s**2 + 5 * s + 4e3), 1 / (s**2 + 40 * s + 2e5)])
    H = scale * np.einsum("kf,kl->klf", g, np.eye(2))
    return FRF(f, H, std=None if std is None else np.full(H.shape, std))


@pytest.mark.parametrize("scale, std", [(1e-170, 1e-172), (1e160, 1e165)])
def test_coupling_experiment_propagates_a_tiny_or_huge_std(scale, std):
    # std**2 underflowed to 0 (H's std came out exactly 0) or overflowed (RuntimeWarning, inf)
    e = coupling_experiment(_diagonal_plant(scale=scale, std=std))
    L, R = np.asarray(e.L), np.asarray(e.R)
    want = std * np.sqrt(np.einsum("ik,lj->ij", L**2, R**2))  # the same std on every entry
    np.testing.assert_allclose(e.H.std[:, :, 0], want, rtol=1e-14)
    assert np.all(e.rel_diff < 1e-8)


def test_coupling_experiment_rank_option_not_an_integer():
    G = _diagonal_plant()
    with pytest.raises(TypeError, match="decouple_options rank must be an integer"):
        coupling_experiment(G, decouple_options={"rank": np.array([2, 2])})  # ambiguous truth
    with pytest.raises(ValueError, match="decouple_options rank must be n = 2"):
        coupling_experiment(G, decouple_options={"rank": 1})


def test_coupling_experiment_permuted_scaled_coupling_known_answer():
    # L a signed, scaled permutation: the decoupled channels are G's up to that permutation
    # and scaling, recovered exactly; the coupled H has a zero diagonal (rho = inf)
    f = np.linspace(1.0, 100.0, 150)
    s = 2j * np.pi * f
    g = np.stack([1 / (s**2 + 5 * s + (2 * np.pi * fn) ** 2) for fn in (5.0, 20.0, 60.0)])
    G = FRF(f, np.einsum("kf,kl->klf", g, np.eye(3)))
    L = np.eye(3)[[2, 0, 1]] * np.array([[-2.0], [3.0], [0.5]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the coupled H's zero diagonal, announced
        e = coupling_experiment(G, L, np.eye(3))
    assert np.all(e.rel_diff < 1e-12)
    assert e.rho_H.median == np.inf and e.rho_decoupled.max < 1e-12
    idx = np.arange(3)
    np.testing.assert_allclose(e.aligned.H[idx, idx], G.H[idx, idx], rtol=1e-12,
                               atol=1e-14 * np.abs(G.H).max())


def test_planted_natural_frequencies_where_documented():
    # inside the inner 70 % of the decades, jitter <= a quarter spacing; two channels may
    # reach 2.5 % of the decades past the grid (seed 4: 1001 Hz on 1-1000 Hz), as documented
    for seed in range(6):
        for r in (1, 2, 3, 6):
            lg = np.log10(planted_system(r, n_freq=8, seed=seed).natural_freq)
            step = 2.1 / (r - 1) if r > 1 else 0.0
            assert np.all(lg >= 0.45 - step / 4 - 1e-12) and np.all(lg <= 2.55 + step / 4 + 1e-12)
            assert np.unique(lg).size == r
            if r == 2:
                assert np.all((lg >= -0.075 - 1e-12) & (lg <= 3.075 + 1e-12))
    assert planted_system(2, n_freq=8, seed=4).natural_freq.max() > 1000.0
    assert planted_system(1, n_freq=8).natural_freq[0] == pytest.approx(10**0.45)


def test_congruence_methods_refuse_complex_or_text_factors():
    # np.asarray(Ty, float): a ComplexWarning and the imaginary part dropped; text: NumPy's
    # "could not convert string to float"
    p = planted_system(3, n_freq=8, seed=1)
    with pytest.raises(TypeError, match="Ty must be real"):
        p.congruence(p.Ty * 1j, p.Tu)
    with pytest.raises(TypeError, match="Tu must be numeric"):
        p.congruence(p.Ty, [["a"] * 3] * 3)
    with pytest.raises(ValueError, match="must be 2-D"):
        p.congruence(p.Ty[:, 0], p.Tu)
    ps = planted_sets(2, seed=0)
    with pytest.raises(TypeError, match="Ty must be real"):
        ps.congruence(ps.Ty + 1j, ps.Tu)
    assert ps.congruence(-2.0 * ps.Ty, ps.Tu) == pytest.approx(1.0, abs=1e-15)


def test_paper_example_on_a_grid_to_1e300_hz():
    # s**2 overflowed with a RuntimeWarning; the response there is 0 to float64 (finite)
    p = paper_example(10, 1.0, 1e300)
    assert np.all(np.isfinite(p.frf.H)) and p.frf.H[0, 0, -1] == 0


def test_experiment_summary_prints_a_negative_zero_as_zero() -> None:
    """An entry -0.0 of L or R printed as "-0.0000" (the helper's cosmetic item)."""
    from frfdecouple.examples import paper_example

    G = paper_example(n_freq=50).frf
    e = coupling_experiment(G, L=np.array([[1.0, -0.0], [0.0, 1.0]]),
                            R=np.array([[1.0, 0.0], [-0.0, 1.0]]))
    text = e.summary()
    assert "-0.0000" not in text and "[+1.0000 +0.0000]" in text
