"""Tensor decoupling end to end: the published example, planted systems, invariances."""

import json
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple import FRF, Butterworth, Decoupling, DecouplingWarning, decouple
from frfdecouple.decoupling._result import offdiagonal_ratio
from frfdecouple.examples import paper_example, planted_system, swamp_system
from frfdecouple.solver._diagnostics import congruence


@pytest.fixture(scope="module")
def paper():
    return paper_example()


@pytest.fixture(scope="module")
def paper_dec(paper):
    return decouple(paper.frf)


def test_paper_example_reproduced(paper, paper_dec):
    """The paper's section 5.1, [method, section 4](../docs/method.md#the-published-simulation):
    factors equal to the published ones up to permutation and scaling, off-diagonals at the
    numerical floor."""
    d = paper_dec
    assert isinstance(d, Decoupling)
    assert 1 - congruence(paper.Ty, d.Ty) <= 1e-9
    assert 1 - congruence(paper.Tu.T, d.Tu.T) <= 1e-9
    assert d.rel_error <= 1e-12
    assert offdiagonal_ratio(d.decoupled.H) <= 1e-10
    np.testing.assert_allclose(d.reconstruct(), paper.frf.H, rtol=0, atol=1e-12)


def test_paper_siso_shapes_recovered(paper, paper_dec):
    # each recovered channel is a scaled copy of one true SISO FRF (magnitudes are not
    # identifiable: the scaling ambiguity)
    for m in range(2):
        s = paper_dec.siso[m]
        cos = [abs(np.vdot(t, s)) / (np.linalg.norm(t) * np.linalg.norm(s)) for t in paper.siso]
        assert max(cos) > 1 - 1e-12


def test_normalisation_convention(paper_dec):
    d = paper_dec
    np.testing.assert_allclose(np.linalg.norm(d.Ty, axis=0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(d.Tu, axis=1), 1.0, rtol=1e-14)
    # square: channel m matched to loop m; matched entries positive
    assert np.all(np.diag(d.Ty) > 0) and np.all(np.diag(d.Tu) > 0)


def test_result_fields_and_summary(paper_dec, tmp_path):
    d = paper_dec
    assert d.siso.shape == (2, 2000) and d.decoupled.H.shape == (2, 2, 2000)
    assert d.method == "tensor" and d.options["rank"] == 2
    assert d.diagnostics.core_consistency == pytest.approx(100.0, abs=1e-6)
    assert d.diagnostics.converged
    assert d.diagnostics.warnings == ()
    text = d.summary()
    assert "Ty =" in text and "cond(Ty)" in text
    d.save(tmp_path / "r.json")
    data = json.loads((tmp_path / "r.json").read_text())
    np.testing.assert_array_equal(np.array(data["Ty"]), d.Ty)
    assert data["rank"] == 2 and data["version"] == fd.__version__
    assert data["options"]["band"] is None


def test_frozen(paper_dec):
    with pytest.raises(AttributeError):
        paper_dec.Ty = np.eye(2)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        paper_dec.Ty[0, 0] = 3.0


CASES = [
    # (n_out, n_in, rank, cond, seed)
    (2, 2, 2, 100.0, 1), (3, 3, 3, 30.0, 2), (4, 6, 4, 10.0, 3), (6, 4, 4, 100.0, 4),
    (5, 5, 3, 10.0, 5), (10, 10, 10, 100.0, 6), (8, 3, 2, 50.0, 7), (3, 9, 1, 1.0, 8),
    (7, 7, 7, 100.0, 9),
]


@pytest.mark.filterwarnings("ignore:ill-conditioned transforms")
@pytest.mark.parametrize("n_out, n_in, rank, cond, seed", CASES)
def test_planted_exact_recovered(n_out, n_in, rank, cond, seed):
    p = planted_system(n_out, n_in, 400, rank=rank, cond=cond, seed=seed)
    d = decouple(p.frf, rank=rank)
    assert d.Ty.shape == (n_out, rank) and d.Tu.shape == (rank, n_in)
    assert 1 - p.congruence(d.Ty, d.Tu) <= 1e-8
    assert d.rel_error <= 1e-10


def test_diagonal_plant_gives_identity():
    f = np.logspace(0, 2, 300)
    s = 2j * np.pi * f
    H = np.zeros((3, 3, 300), complex)
    for m, (wn, g) in enumerate(((10.0, 1.0), (40.0, 0.3), (150.0, 2.0))):
        w = 2 * np.pi * wn
        H[m, m] = g * w**2 / (s**2 + 0.1 * w * s + w**2)
    d = decouple(FRF(f, H))
    np.testing.assert_allclose(d.Ty, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(d.Tu, np.eye(3), atol=1e-12)


def test_swamp_recovered():
    sw = swamp_system(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        d = decouple(sw.frf)
    assert sw.congruence(d.Ty, d.Tu) >= 0.999
    # nearly proportional channels are reported
    assert d.diagnostics.max_channel_cosine > 0.9


def test_weighting_and_integrator_leave_exact_data_exact(paper):
    for kw in ({"integrator": 1}, {"integrator": 2},
               {"weighting": Butterworth(order=5, low=0.5, high=60.0)},
               {"integrator": 1, "weighting": Butterworth(order=5, low=0.5, high=60.0)},
               {"band": (5.0, 200.0), "integrator": 1},
               {"weighting": lambda f: 1.0 / (1.0 + f)}):
        d = decouple(paper.frf, **kw)
        assert 1 - congruence(paper.Ty, d.Ty) <= 1e-9, kw
        assert 1 - congruence(paper.Tu.T, d.Tu.T) <= 1e-9, kw
        assert offdiagonal_ratio(d.decoupled.H) <= 1e-9, kw


def test_entry_weights_exact_data_exact(paper):
    rng = np.random.default_rng(0)
    W = rng.uniform(0.5, 2.0, paper.frf.H.shape)
    d = decouple(paper.frf, weights=W)
    assert 1 - congruence(paper.Ty, d.Ty) <= 1e-9
    assert d.rel_error < 1e-10


def test_zero_hz_bin_with_integrator():
    p = paper_example(n_freq=200)
    f = np.r_[0.0, p.frf.freq]
    H = np.concatenate([p.frf.H[:, :, :1], p.frf.H], axis=2)  # DC ~ the lowest bin
    d = decouple(FRF(f, H), integrator=1)
    assert 1 - congruence(p.Ty, d.Ty) <= 1e-9
    assert d.siso.shape == (2, 201)


def test_control_frd_accepted():
    pytest.importorskip("control")
    p = paper_example(n_freq=200)
    d = decouple(p.frf.to_control())
    assert 1 - congruence(p.Ty, d.Ty) <= 1e-9


def test_noisy_planted_diagnostics_and_lower_rank():
    p = planted_system(4, 4, 600, rank=2, noise=1e-3, seed=3)
    d = decouple(p.frf, rank=2)
    assert p.congruence(d.Ty, d.Tu) > 0.999
    assert d.rel_error < 5e-3


def test_nonconverged_fit_warns():
    p = planted_system(5, 5, 300, noise=1e-2, seed=2)
    with pytest.warns(DecouplingWarning, match="did not converge"):
        d = decouple(p.frf, max_iter=1)
    assert not d.diagnostics.converged
    assert any("did not converge" in w for w in d.diagnostics.warnings)


def test_ill_conditioned_transform_warns():
    p = planted_system(3, 3, 300, cond=1e4, seed=1)
    with pytest.warns(DecouplingWarning, match="ill-conditioned"):
        decouple(p.frf)


# -- property tests -----------------------------------------------------------------

SYSTEM = planted_system(3, 4, 200, rank=3, cond=20.0, seed=12)
BASE = decouple(SYSTEM.frf)


def _channel_set(d):
    """Decoupled SISO channels as normalised shapes, sorted (scale/sign/order-free)."""
    out = []
    for s in d.siso:
        k = np.argmax(np.abs(s))
        v = s / s[k]
        out.append(v)
    return sorted(out, key=lambda v: float(np.abs(v).sum()))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(po=st.permutations(range(3)), pi=st.permutations(range(4)))
def test_permuting_signals_permutes_factors(po, pi):
    po, pi = list(po), list(pi)
    H = SYSTEM.frf.H[np.ix_(po, pi, range(SYSTEM.frf.n_freq))]
    d = decouple(FRF(SYSTEM.frf.freq, H))
    # rows of Ty and columns of Tu follow the permutation (up to channel order/sign)
    assert congruence(BASE.Ty[po], d.Ty) > 1 - 1e-9
    assert congruence(BASE.Tu[:, pi].T, d.Tu.T) > 1 - 1e-9
    for a, b in zip(_channel_set(BASE), _channel_set(d), strict=False):
        np.testing.assert_allclose(a, b, atol=1e-8)


@settings(max_examples=15, deadline=None)
@given(scale=st.floats(min_value=1e-6, max_value=1e6).filter(lambda x: abs(x) > 0),
       phase=st.floats(min_value=-np.pi, max_value=np.pi))
def test_scaling_data_scales_only_siso(scale, phase):
    c = scale * np.exp(1j * phase) if abs(phase) > 0 else scale
    d = decouple(FRF(SYSTEM.frf.freq, SYSTEM.frf.H * c))
    np.testing.assert_allclose(d.Ty, BASE.Ty, atol=1e-9)
    np.testing.assert_allclose(d.Tu, BASE.Tu, atol=1e-9)
    np.testing.assert_allclose(d.siso, BASE.siso * c, rtol=1e-8, atol=1e-12 * abs(scale))


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**31))
def test_same_seed_identical(seed):
    p = planted_system(4, 4, 150, noise=1e-3, seed=5)
    a = decouple(p.frf, seed=seed)
    b = decouple(p.frf, seed=seed)
    np.testing.assert_array_equal(a.Ty, b.Ty)
    np.testing.assert_array_equal(a.Tu, b.Tu)
    np.testing.assert_array_equal(a.siso, b.siso)


# -- errors ----------------------------------------------------------------------------

FRF22 = paper_example(n_freq=50).frf


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"rank": 3}, ValueError, "rank must be <= 2"),
        ({"rank": 0}, ValueError, "rank must be >= 1"),
        ({"rank": "2"}, TypeError, "rank must be an integer"),
        ({"band": (2000.0, 3000.0)}, ValueError, "lies outside the data"),
        ({"band": (10.0, 10.5)}, ValueError, "the fit needs at least 2"),
        ({"band": (10.0, 5.0)}, ValueError, "low < high"),
        ({"band": 5.0}, TypeError, "band must be a pair"),
        ({"band": ("a", 5.0)}, TypeError, "band low edge must be a real number"),
        ({"integrator": 0.5}, TypeError, "integrator must be an integer"),
        ({"integrator": 9}, ValueError, "integrator must be <= 4"),
        ({"weighting": "butter"}, TypeError, "weighting must be a Butterworth"),
        ({"weighting": lambda f: np.zeros_like(f)}, ValueError, "weights no data"),
        ({"weighting": lambda f: -np.ones_like(f)}, ValueError, "non-negative"),
        ({"weighting": lambda f: np.ones(3)}, ValueError, "one real weight per frequency"),
        ({"weights": np.ones((2, 2))}, ValueError, "weights must have the shape of H"),
        ({"weights": -np.ones((2, 2, 50))}, ValueError, "non-negative"),
        ({"weights": np.zeros((2, 2, 50))}, ValueError, "zero wherever"),
        ({"seed": -3}, ValueError, "seed must be >= 0"),
        ({"method": "lbfgs"}, ValueError, "method must be"),
        ({"solver": "lbfgs"}, ValueError, r"solver must be one of \['gn', 'als'\], got 'lbfgs'"),
        ({"solver": "als", "method": "gn"}, ValueError, "pass the solver once"),
    ],
)
def test_decouple_errors(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        decouple(FRF22, **kwargs)


def test_decouple_rejects_non_frf():
    with pytest.raises(TypeError, match="frf must be an FRF"):
        decouple(np.ones((2, 2, 10)))


def test_decouple_all_zero_data():
    with pytest.raises(ValueError, match="all zero"):
        decouple(FRF(np.arange(1.0, 11.0), np.zeros((2, 2, 10))))


def test_negative_integrator_with_zero_hz():
    with pytest.raises(ValueError, match="undefined at the 0 Hz bin"):
        decouple(FRF(np.arange(0.0, 10.0), np.ones((2, 2, 10))), integrator=-1)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"order": 0}, "order must be >= 1"), ({"low": 0.0}, "must be positive"),
     ({"low": 10.0, "high": 5.0}, "0 < low < high"), ({"order": 2.5}, "must be an integer"),
     ({"low": "a"}, "must be a real number")],
)
def test_butterworth_errors(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        Butterworth(**kwargs)


def test_apply_errors():
    with pytest.raises(ValueError, match="Ty must have n_out = 2 rows"):
        fd.apply(FRF22, np.eye(3), np.eye(2))
    with pytest.raises(ValueError, match="Tu must have n_in = 2 columns"):
        fd.apply(FRF22, np.eye(2), np.eye(3))
    with pytest.raises(ValueError, match="Ty has 2 columns but Tu has 1 rows"):
        fd.apply(FRF22, np.eye(2), np.ones((1, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        fd.apply(FRF22, np.full((2, 2), np.nan), np.eye(2))
    with pytest.raises(ValueError, match="all zero"):
        fd.apply(FRF22, np.zeros((2, 2)), np.eye(2))


def test_apply_identity_is_raw():
    d = fd.apply(FRF22, np.eye(2), np.eye(2))
    np.testing.assert_array_equal(d.decoupled.H, FRF22.H)
    assert d.diagnostics.n_iter is None and d.diagnostics.core_consistency is None
