"""coupling_experiment and its CLI: the paper's protocol, [method, section 4]
(../docs/method.md#the-published-experimental-protocol)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF, Butterworth, coupling_experiment
from frfdecouple.analysis._experiment import PAPER_L, PAPER_R
from frfdecouple.examples import avis_like

PAPER_OPTIONS = {"integrator": 1, "weighting": Butterworth(order=5, low=0.5, high=60.0)}


def _diag_plant(n: int = 2, n_freq: int = 300) -> FRF:
    f = np.linspace(1.0, 100.0, n_freq)
    s = 2j * np.pi * f
    wn = 2 * np.pi * np.array([5.0, 30.0, 70.0, 12.0])[:n]
    g = np.stack([w**2 / (s**2 + 0.2 * w * s + w**2) for w in wn])
    return FRF(f, np.einsum("kf,kl->klf", g, np.eye(n)))


def test_paper_matrices() -> None:
    # ../docs/method.md#the-published-experimental-protocol (our reading of the printed matrices)
    np.testing.assert_array_equal(PAPER_L, [[1, 0.07], [0.031, 1]])
    np.testing.assert_array_equal(PAPER_R, [[1, 0.1], [0.05, 1]])


def test_exactly_diagonal_plant_is_recovered() -> None:
    G = _diag_plant()
    e = coupling_experiment(G)
    assert e.rel_diff.shape == (2,)
    assert np.all(e.rel_diff < 1e-8), e.rel_diff
    np.testing.assert_array_equal(e.L, PAPER_L)
    np.testing.assert_allclose(e.H.H, np.einsum("ik,klf,lj->ijf", PAPER_L, G.H, PAPER_R))
    assert e.rho_G.median == 0.0
    # rho(|E|) of the coupled 2x2 plant: sqrt(|h12 h21| / |h11 h22|)
    # (../docs/method.md#the-comparison-criterion)
    Hb = e.H.H
    expect = np.sqrt(np.abs(Hb[0, 1] * Hb[1, 0]) / np.abs(Hb[0, 0] * Hb[1, 1]))
    assert e.rho_H.median == pytest.approx(np.median(expect), rel=1e-9)
    assert e.rho_decoupled.median < 1e-8
    np.testing.assert_allclose(np.abs(e.aligned.H[0, 0]), np.abs(G.H[0, 0]), rtol=1e-7)
    assert sorted(e.permutation) == [0, 1]
    text = str(e)
    assert "relative difference" in text and "rho(|E|)" in text


def test_permutation_and_scaling_are_undone() -> None:
    # a coupling that also swaps and scales the channels: alignment must undo it
    G = _diag_plant()
    L = np.array([[0.1, 2.0], [1.5, 0.2]])
    R = np.array([[0.05, -3.0], [0.7, 0.1]])
    e = coupling_experiment(G, L, R)
    assert np.all(e.rel_diff < 1e-8)
    np.testing.assert_allclose(e.aligned.H[[0, 1], [0, 1]], G.H[[0, 1], [0, 1]], rtol=1e-7)


def test_three_by_three_with_band() -> None:
    G = _diag_plant(3)
    rng = np.random.default_rng(1)
    L = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    R = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    e = coupling_experiment(G, L, R, band=(2.0, 90.0))
    assert e.band == (2.0, 90.0)
    assert np.all(e.rel_diff < 1e-8)
    assert e.rho_H.median > 0.05
    d = e.to_dict()
    json.dumps(d)
    assert d["band"] == [2.0, 90.0] and len(d["rel_diff"]) == 3


def test_std_is_propagated() -> None:
    G = _diag_plant()
    G = G.replace(std=np.full(G.H.shape, 0.01))
    e = coupling_experiment(G)
    assert e.H.std is not None
    expect = 0.01 * np.sqrt(np.einsum("ik,lj->ij", PAPER_L**2, PAPER_R**2))
    np.testing.assert_allclose(e.H.std[:, :, 0], expect)


def test_avis_sub_block_is_recovered_to_a_few_per_cent() -> None:
    # the paper's protocol on the first 2x2 sub-block (x, y) of the kinematically decoupled
    # AVIS-like plant, with the paper's preprocessing
    a = avis_like(seed=0, snr_db=40.0)
    kin = fd.apply(a.frf, a.Ty_kinematic, a.Tu_kinematic).decoupled
    G = FRF(kin.freq, kin.H[:2, :2], inputs=kin.inputs[:2], outputs=kin.outputs[:2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        e = coupling_experiment(G, band=(1.0, 60.0), decouple_options=PAPER_OPTIONS)
    assert np.all(e.rel_diff < 0.03), e.rel_diff
    assert e.rho_decoupled.median < 0.5 * e.rho_H.median
    assert e.permutation == (0, 1)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"L": np.eye(3)}, ValueError, r"L must be a real 2x2 matrix .* shape \(3, 3\)"),
        ({"R": [[1.0, 1.0], [1.0, 1.0]]}, ValueError, "R must be invertible"),
        ({"L": np.eye(2) * 1j}, TypeError, "L must be real"),
        ({"L": [[np.nan, 0], [0, 1]]}, ValueError, "L contains 1 non-finite"),
        ({"decouple_options": {"band": (1, 2)}}, ValueError, "must not contain 'band'"),
        ({"decouple_options": {"rank": 1}}, ValueError, "rank must be n = 2"),
        ({"decouple_options": [1]}, TypeError, "decouple_options must be a mapping"),
        ({"band": (500.0, 600.0)}, ValueError, "lies outside the data"),
    ],
)
def test_errors(kwargs: dict, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        coupling_experiment(_diag_plant(), **kwargs)


def test_errors_on_plant() -> None:
    G3 = _diag_plant(3)
    with pytest.raises(ValueError, match="L is required for a 3x3 plant"):
        coupling_experiment(G3)
    with pytest.raises(ValueError, match="R is required for a 3x3 plant"):
        coupling_experiment(G3, L=np.eye(3))
    f = np.linspace(1, 10, 5)
    with pytest.raises(ValueError, match="needs a square nearly decoupled plant"):
        coupling_experiment(FRF(f, np.ones((2, 3, 5))))
    with pytest.raises(ValueError, match="at least a 2x2 plant"):
        coupling_experiment(FRF(f, np.ones((1, 1, 5))))
    with pytest.raises(TypeError, match="frf must be an FRF"):
        coupling_experiment(np.ones((2, 2, 5)))


# -- CLI ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plant_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("exp") / "G.npz"
    fd.save(_diag_plant(), path)
    return path


def test_cli_experiment(plant_file: Path, tmp_path: Path, cli) -> None:
    out = tmp_path / "exp.json"
    r = cli("experiment", str(plant_file), "--band", "2", "90", "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "relative difference" in r.stdout
    d = json.loads(out.read_text())
    assert max(d["rel_diff"]) < 1e-8
    assert d["L"] == PAPER_L.tolist() and d["band"] == [2.0, 90.0]
    # the same as the API
    e = coupling_experiment(fd.load(plant_file), band=(2.0, 90.0))
    np.testing.assert_allclose(d["rel_diff"], e.rel_diff, atol=1e-12)
    # refuses to overwrite without --force
    r = cli("experiment", str(plant_file), "--json", str(out))
    assert r.returncode == 2 and "exists" in r.stderr
    r = cli("experiment", str(plant_file), "--json", str(out), "--force",
             "--L", "1", "0.2", "0.1", "1", "--R", "1", "0", "0.3", "1", "--integrator", "1")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["L"] == [[1.0, 0.2], [0.1, 1.0]]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--L", "1", "2", "3"], "--L needs n\\*n numbers"),
        (["--R", "1", "0", "0", "1", "0", "0", "0", "0", "1"], "R must be a real 2x2 matrix"),
        (["--L", "1", "1", "1", "1"], "L must be invertible"),
    ],
)
def test_cli_errors(plant_file: Path, extra: list[str], match: str, cli) -> None:
    import re

    r = cli("experiment", str(plant_file), *extra)
    assert r.returncode == 2
    assert re.search(match, r.stderr), r.stderr
    assert r.stderr.startswith("error:")


def test_cli_missing_file(tmp_path: Path, cli) -> None:
    r = cli("experiment", str(tmp_path / "nope.npz"))
    assert r.returncode == 2 and r.stderr.startswith("error:")
