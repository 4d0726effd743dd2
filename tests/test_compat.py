"""Old spellings keep working and warn; result files of the 0.1.0 release keep loading.

The fixtures in ``tests/data/results`` were written by the 0.1.0 code (see
their README); they store the tensor method's solver as ``options["method"]``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import paper_example
from frfdecouple.io import read_result

DATA = Path(__file__).parent / "data" / "results"


@pytest.fixture(scope="module")
def frf60() -> fd.FRF:
    return paper_example(n_freq=60).frf


# -- result files of the 0.1.0 release --------------------------------------------------
def test_a_010_tensor_result_loads_with_the_solver_renamed(frf60) -> None:
    raw = json.loads((DATA / "tensor_0.1.0.json").read_text())
    assert raw["version"] == "0.1.0" and raw["options"]["method"] == "gn"
    rec = fd.load_decoupling(DATA / "tensor_0.1.0.json")
    assert isinstance(rec, fd.LoadedDecoupling) and rec.method == "tensor"
    assert rec.options["solver"] == "gn" and "method" not in rec.options
    assert np.array_equal(rec.Ty, np.array(raw["Ty"])) and rec.band == (0.1, 1000.0)
    # the stored transforms still decouple the plant they came from (the paper's, exact)
    dec = rec.apply(frf60)
    assert isinstance(dec, fd.Decoupling) and dec.method == "tensor"
    assert dec.rel_error < 1e-12 and rec.rel_error < 1e-12


def test_a_010_npz_result_loads_with_its_arrays(frf60) -> None:
    rec = fd.load_decoupling(DATA / "tensor_0.1.0.npz")
    js = fd.load_decoupling(DATA / "tensor_0.1.0.json")
    assert np.array_equal(rec.Ty, js.Ty) and np.array_equal(rec.Tu, js.Tu)
    assert rec.options == js.options
    assert rec.siso is not None and rec.siso.shape == (2, 60)
    # the stored grid is np.logspace of the machine that wrote the file: numpy's SIMD pow
    # differs by up to 1 ulp between CPUs (an AVX2 AMD against the AVX-512 Intel here)
    assert rec.decoupled is not None
    assert np.allclose(rec.freq, frf60.freq, rtol=2 * np.finfo(float).eps, atol=0.0)
    # the stored decoupled plant is the one the transforms give today, to rounding: the
    # products run in another order now, so entries far below the largest (1e-7 of it here)
    # agree to eps relative to the largest, not to their own size
    stored, today = rec.decoupled.H, rec.apply(frf60).decoupled.H
    assert np.allclose(stored, today, rtol=1e-12, atol=1e-13 * np.abs(stored).max())


def test_a_010_robust_result_loads_with_the_solver_renamed_in_its_decouple_options() -> None:
    raw = json.loads((DATA / "robust_0.1.0.json").read_text())
    assert raw["options"]["decouple_options"]["method"] == "gn"
    rec = fd.load_decoupling(DATA / "robust_0.1.0.json")
    assert rec.method == "robust" and rec.options["method"] == "robust"
    assert rec.options["decouple_options"]["solver"] == "gn"
    assert "method" not in rec.options["decouple_options"]


def test_new_results_store_solver_and_read_back_as_written(tmp_path: Path, frf60) -> None:
    dec = fd.decouple(frf60, solver="als", max_iter=50)
    assert dec.options["solver"] == "als" and "method" not in dec.options
    dec.save(tmp_path / "r.json")
    dec.save(tmp_path / "r.npz")
    for name in ("r.json", "r.npz"):
        res = read_result(tmp_path / name)
        assert res.meta == json.loads(json.dumps(dec.to_dict()))
        assert fd.load_decoupling(tmp_path / name).options["solver"] == "als"


def test_to_dict_is_strict_json(frf60) -> None:
    d = fd.apply(frf60, np.eye(2), np.eye(2))
    meta = d.to_dict()
    assert meta["format"] == "frfdecouple-result/1" and meta["version"] == fd.__version__
    text = json.dumps(meta, allow_nan=False)
    assert json.loads(text)["Ty"] == [[1.0, 0.0], [0.0, 1.0]]


# -- load_decoupling(path, frf) ----------------------------------------------------------
def test_load_decoupling_with_frf_warns_and_keeps_the_evaluation(frf60) -> None:
    with pytest.warns(DeprecationWarning, match=r"use load_decoupling\(path\)\.apply\(frf\)"):
        rec = fd.load_decoupling(DATA / "tensor_0.1.0.json", frf60)
    assert isinstance(rec, fd.LoadedDecoupling)
    assert isinstance(rec.evaluated, fd.Decoupling)
    now = fd.load_decoupling(DATA / "tensor_0.1.0.json").apply(frf60)
    assert np.array_equal(rec.evaluated.decoupled.H, now.decoupled.H)
    assert rec.decoupled is not None and np.array_equal(rec.decoupled.H, now.decoupled.H)
    assert np.array_equal(rec.siso, now.siso)


def test_loaded_apply_refuses_a_plant_of_another_shape() -> None:
    rec = fd.load_decoupling(DATA / "tensor_0.1.0.json")
    f = np.linspace(1.0, 10.0, 5)
    with pytest.raises(ValueError, match=r"frf has 3 outputs x 2 inputs but the result in .* "
                                         r"is for 2 x 2"):
        rec.apply(fd.FRF(f, np.ones((3, 2, 5))))


# -- method= (the solver) ----------------------------------------------------------------
def test_decouple_method_is_solver_with_a_deprecation_warning(frf60) -> None:
    new = fd.decouple(frf60, solver="als", max_iter=40)
    with pytest.warns(DeprecationWarning, match=r"decouple\(method=\.\.\.\) is deprecated.*"
                                                r"solver='als'"):
        old = fd.decouple(frf60, method="als", max_iter=40)
    assert np.array_equal(old.Ty, new.Ty) and np.array_equal(old.Tu, new.Tu)
    assert old.options == new.options and old.method == "tensor"


def test_decouple_without_solver_or_method_does_not_warn(frf60) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        d = fd.decouple(frf60)
    assert d.options["solver"] == "gn"


def test_robust_decouple_options_method_is_solver_with_a_warning(frf60) -> None:
    band = (1.0, 1000.0)
    kw = {"band": band, "restarts": 0, "refine": False, "classical": False,
          "strategies": ("none",)}
    new = fd.robust_decouple(frf60, decouple_options={"solver": "als", "max_iter": 30}, **kw)
    with pytest.warns(DeprecationWarning, match=r"decouple_options\['method'\] is deprecated"):
        old = fd.robust_decouple(frf60, decouple_options={"method": "als", "max_iter": 30},
                                 **kw)
    assert old.best.options["decouple_options"] == new.best.options["decouple_options"]
    assert new.best.options["decouple_options"]["solver"] == "als"
    assert np.array_equal(old.best.Ty, new.best.Ty)
    with pytest.raises(ValueError, match="holds both 'solver' and the deprecated 'method'"):
        fd.robust_decouple(frf60, decouple_options={"method": "als", "solver": "gn"}, **kw)
    with pytest.raises(ValueError, match=r"decouple_options\['solver'\] must be 'gn' or 'als'"):
        fd.robust_decouple(frf60, decouple_options={"solver": "lm"}, **kw)


def test_compare_decouple_options_method_warns_once_and_is_not_a_row_warning(frf60) -> None:
    with pytest.warns(DeprecationWarning, match=r"decouple_options\['method'\]"):
        c = fd.compare(frf60, methods=("tensor",), decouple_options={"method": "als",
                                                                     "max_iter": 30})
    assert c.results["tensor"].options["solver"] == "als"
    assert not any("deprecated" in w for w in c.row("tensor").warnings)


# -- moved names stay importable ---------------------------------------------------------
def test_the_interaction_measures_are_importable_from_their_old_homes() -> None:
    import frfdecouple.analysis as analysis
    import frfdecouple.analysis._interaction as old
    import frfdecouple.interaction as interaction

    for name in interaction.__all__:
        if name in ("criterion_values", "criterion_stats", "criterion_band_stats",
                    "block_interaction_bound", "offblock_energy"):
            continue  # born in the interaction layer, never in analysis
        assert getattr(analysis, name) is getattr(interaction, name) is getattr(old, name)
    assert fd.interaction_summary is interaction.interaction_summary


def test_boundary_checks_live_in_data_and_keep_their_old_path() -> None:
    import frfdecouple.data as data
    from frfdecouple.decoupling import _result

    assert _result._coerce_frf is data._coerce_frf
    assert _result._check_band is data._check_band


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [("rel_error", "0.1", "rel_error must be a number, got '0.1'"),
     ("rel_error", True, "rel_error must be a number"),
     ("options", 3, "'options' must be a JSON object, got int"),
     ("diagnostics", [1, 2], "'diagnostics' must be a JSON object, got list"),
     ("frf", "x", "'frf' must be a JSON object, got str")])
def test_load_decoupling_refuses_result_fields_of_the_wrong_type(
        tmp_path: Path, frf60, key, value, match) -> None:
    path = tmp_path / "r.json"
    fd.decouple(frf60).save(path)
    meta = json.loads(path.read_text())
    meta[key] = value
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=match):
        fd.load_decoupling(path)


def test_robust_candidates_are_tensor_and_the_old_cpd_name_warns(frf60) -> None:
    res = fd.robust_decouple(frf60, band=(1.0, 60.0))
    names = [c.name for c in res.candidates]
    assert "tensor/none" in names and not any(n.startswith("cpd/") for n in names)
    with pytest.warns(DeprecationWarning, match="now called 'tensor/none'"):
        old = res.candidate("cpd/none")
    assert old is res.candidate("tensor/none")
