"""Tests of the bundled, measured beam-tank example (records and estimated 2x2 FRF)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import BeamTankRecords, beam_tank, beam_tank_records
from frfdecouple.examples._beam_tank import RUNS, SHA256, _sha256

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "beam-tank"
P = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)  # symmetric / antisymmetric transform


@pytest.fixture(scope="module")
def records() -> BeamTankRecords:
    return beam_tank_records()


@pytest.fixture(scope="module")
def frf() -> fd.FRF:
    return beam_tank()


def test_records_are_the_original_arrays(records):
    # SHA-256 of every original array, computed from the MATLAB files by tools/pack_beam_tank.py
    assert _sha256(records) == SHA256


@pytest.mark.skipif(not SHARED.is_dir(), reason="original .mat files not available here")
def test_records_bit_exact_against_the_mat_files(records):
    import scipy.io as sio

    for run in records.runs:
        mat = sio.loadmat(SHARED / f"{run.name}.mat")
        for ours, key in ((run.times[None, :], "times"), (run.u, "inputvalues"),
                          (run.y, "outputvalues")):
            orig = mat[key]
            assert ours.dtype == orig.dtype == np.float64
            assert ours.shape == orig.shape
            assert np.array_equal(ours, orig)  # exact float64 equality


def test_records_layout(records):
    assert [r.name for r in records.runs] == list(RUNS)
    assert records.fs == 1000.0
    for r in records.runs:
        assert r.times.shape == (120000,) and r.u.shape == r.y.shape == (120001, 2)
        assert not r.u.flags.writeable and not r.y.flags.writeable
        # the excitation directions the names promise
        sign = 1.0 if r.excitation == "symmetric" else -1.0
        np.testing.assert_allclose(r.u[:, 1], sign * r.u[:, 0], atol=1e-12)
        # 12-bit card: outputs are whole multiples of 10 V / 2048
        q = r.y / (10.0 / 2048)
        assert np.array_equal(q, np.round(q))
    with pytest.raises(ValueError, match="no beam-tank run 'sym'"):
        records.run("sym")
    assert "fs = 1000 Hz" in str(records)


def test_shipped_files_and_size():
    data = resources.files("frfdecouple.examples").joinpath("_data")
    names = {p.name for p in data.iterdir()}
    assert {"beam_tank.npz", "BEAM_TANK_LICENSE", "BEAM_TANK_README.md"} <= names
    licence = data.joinpath("BEAM_TANK_LICENSE").read_text(encoding="utf-8")
    assert "Copyright (c) 2015, Flávio Ribeiro" in licence and "Redistributions" in licence
    readme = data.joinpath("BEAM_TANK_README.md").read_text(encoding="utf-8")
    assert "d66b3c4cdbc2e08adaefd99aa60be2d146b71520" in readme and "BSD-2-Clause" in readme
    with resources.as_file(data.joinpath("beam_tank.npz")) as p:
        assert p.stat().st_size < 4_000_000


def test_frf_shape_names_and_grid(frf):
    assert frf.H.shape[:2] == (2, 2)
    assert frf.inputs == ("piezo1", "piezo2") and frf.outputs == ("sensor1", "sensor2")
    np.testing.assert_allclose(np.diff(frf.freq), 1000.0 / 16384)
    assert frf.freq[0] > 0 and frf.freq[-1] == 500.0
    assert frf.std is not None and frf.coherence is not None
    band = frf.band(1.0, 60.0)
    assert (band.freq < 2.0).sum() >= 10  # well resolved near the lower band edge
    # a good measurement in the band: high multiple coherence, small relative error
    assert np.median(band.coherence) > 0.95
    assert np.median(band.std / np.abs(band.H)) < 0.05


def test_frf_equals_estimate_from_records(frf, records):
    direct = fd.estimate_frf(records.experiments(), records.fs, nperseg=16384)
    np.testing.assert_array_equal(direct.H, frf.H)
    np.testing.assert_array_equal(direct.std, frf.std)


def test_repeats_agree_within_a_few_percent(records):
    # Each run excites one direction d; its H1 estimate is H d (per sensor). The data's
    # README: repeats agree to about 5 % (median relative difference). Measured with
    # nperseg 16384 over 1-60 Hz: 2-5 %.
    for a, b in (("symexc_1", "symexc_2"), ("asymexc_1", "asymexc_2")):
        ea, eb = (fd.estimate_frf((records.run(n).u[:, :1], records.run(n).y), records.fs,
                                  nperseg=16384).band(1.0, 60.0) for n in (a, b))
        rel = np.abs(ea.H - eb.H) / np.abs(ea.H)
        med = np.median(rel, axis=-1).ravel()
        assert np.all(med < 0.08), (a, med)


def test_symmetric_antisymmetric_transform_is_nearly_decoupling(frf):
    # Physics: the symmetric layout makes P H P much closer to diagonal than H.
    band = frf.band(1.0, 60.0)
    sa = fd.FRF(band.freq, np.einsum("ij,jkf,kl->ilf", P, band.H, P))
    raw = np.median(fd.interaction_bound(band))
    transformed = np.median(fd.interaction_bound(sa))
    assert transformed < 0.7 * raw, (raw, transformed)


def test_runs_subset_and_errors():
    two = beam_tank(runs=("symexc_1", "asymexc_2"), nperseg=4096)
    assert two.H.shape == (2, 2, 2048)
    with pytest.raises(ValueError, match="excite only the symmetric input direction"):
        beam_tank(runs=["symexc_1", "symexc_2"])
    with pytest.raises(ValueError, match=r"unknown beam-tank run\(s\) \['sym'\]"):
        beam_tank(runs=["sym", "asymexc_1"])
    with pytest.raises(ValueError, match="must not repeat"):
        beam_tank(runs=["symexc_1", "symexc_1", "asymexc_1"])
    with pytest.raises(TypeError, match="sequence of run names"):
        beam_tank(runs="symexc_1")
    with pytest.raises(ValueError, match="nperseg must be >= 16"):
        beam_tank(nperseg=8)
    with pytest.raises(TypeError, match="nperseg must be an integer"):
        beam_tank(nperseg=4096.0)
