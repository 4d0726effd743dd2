"""Round trips of every FRF file format, files written by other tools, results and transforms.

Tolerances (relative to max |H|): NPZ, MAT v5/v7.3, CSV Re/Im and binary UFF
are exact (float64 bits preserved); CSV magnitude/phase within 1e-12 (one
exp/angle rounding); ASCII UFF keeps 12 significant digits of each real and
imaginary part (E20.11 -> |error| <= 5e-12 relative per value) and 6 of the
frequency (E13.5 -> 5e-6 relative), the precision the format prescribes.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple import FRF, apply, export_transforms, load, load_decoupling, load_transforms, save
from frfdecouple.io._atomic import atomic_path, check_output_path


def _frf(n_out: int = 2, n_in: int = 3, n_freq: int = 9, *, extras: bool = True,
         seed: int = 0, names: bool = True) -> FRF:
    rng = np.random.default_rng(seed)
    f = np.concatenate([[0.0], np.sort(rng.uniform(0.5, 500.0, n_freq - 1))])
    H = rng.standard_normal((n_out, n_in, n_freq)) + 1j * rng.standard_normal((n_out, n_in,
                                                                               n_freq))
    kw: dict = {}
    if names:
        kw = {"inputs": [f"act{j}" for j in range(n_in)], "outputs": [f"sen{i}" for i in
                                                                      range(n_out)]}
    if extras:
        kw["std"] = 0.01 * np.abs(H) + 1e-3
        kw["coherence"] = rng.uniform(0.0, 1.0, (n_out, n_freq))
    return FRF(f, H, **kw)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# -- round trips ----------------------------------------------------------------------
EXACT = [
    ("x.npz", {}, {}),
    ("x.npz", {"layout": "freq_out_in"}, {"layout": "freq_out_in"}),
    ("x.mat", {}, {}),
    ("x.mat", {"layout": "freq_out_in"}, {"layout": "freq_out_in"}),
    ("x.mat", {"version": "7.3"}, {}),
    ("x.mat", {"version": "7.3", "layout": "freq_out_in"}, {"layout": "freq_out_in"}),
    ("x.mat", {"H": "G", "freq": "f_hz"}, {"H": "G", "freq": "f_hz"}),
    ("x.csv", {}, {}),
    ("x.csv", {"delimiter": ";"}, {}),
]


@pytest.mark.parametrize(("name", "wopts", "ropts"), EXACT,
                         ids=[f"{n}-{w}" for n, w, _ in EXACT])
def test_round_trip_exact(tmp_path: Path, name: str, wopts: dict, ropts: dict) -> None:
    frf = _frf()
    path = tmp_path / name
    save(frf, path, **wopts)
    back = load(path, **ropts)
    assert back == frf  # bit-identical arrays, names, std and coherence


def test_round_trip_csv_magphase(tmp_path: Path) -> None:
    frf = _frf()
    save(frf, tmp_path / "m.csv", form="magphase")
    back = load(tmp_path / "m.csv")
    assert np.array_equal(back.freq, frf.freq)
    assert _rel(back.H, frf.H) < 1e-12
    assert back.std is not None and np.array_equal(back.std, frf.std)
    assert back.inputs == frf.inputs and back.outputs == frf.outputs


def test_round_trip_uff_binary_exact(tmp_path: Path) -> None:
    frf = _frf(extras=False)
    save(frf, tmp_path / "b.uff", binary=True)
    assert load(tmp_path / "b.uff") == frf


def test_round_trip_uff_ascii_to_the_digits_kept(tmp_path: Path) -> None:
    frf = _frf(extras=False)
    save(frf, tmp_path / "a.unv")
    back = load(tmp_path / "a.unv")
    assert back.inputs == frf.inputs and back.outputs == frf.outputs
    # E20.11: 12 significant digits per real/imaginary part
    err = np.maximum(np.abs(back.H.real - frf.H.real) / np.abs(frf.H.real),
                     np.abs(back.H.imag - frf.H.imag) / np.abs(frf.H.imag))
    assert np.max(err) <= 5.0000001e-12
    assert _rel(back.H, frf.H) > 0  # it is rounded: the test is not vacuous
    # E13.5: 6 significant digits of the frequency (0 Hz exact)
    nz = frf.freq > 0
    assert np.max(np.abs(back.freq[nz] - frf.freq[nz]) / frf.freq[nz]) <= 5.0000001e-6
    assert back.freq[0] == 0.0


def test_uff_node_names_written_as_nodes(tmp_path: Path) -> None:
    import pyuff

    frf = _frf(2, 2, 6, extras=False, names=False).replace(
        outputs=["101:+Z", "102:-Y"], inputs=["1:+X", "7"])
    save(frf, tmp_path / "n.uff")
    recs = pyuff.UFF(str(tmp_path / "n.uff")).read_sets()
    nodes = {(r["rsp_node"], r["rsp_dir"], r["ref_node"], r["ref_dir"]) for r in recs}
    assert nodes == {(101, 3, 1, 1), (101, 3, 7, 0), (102, -2, 1, 1), (102, -2, 7, 0)}
    assert load(tmp_path / "n.uff").outputs == ("101:+Z", "102:-Y")


def test_frf_python_control_round_trip() -> None:
    control = pytest.importorskip("control")
    frf = _frf(2, 3, 9, extras=False)
    sys_ = frf.to_control()
    assert isinstance(sys_, control.FrequencyResponseData)
    assert np.allclose(sys_.omega, 2 * np.pi * frf.freq, rtol=1e-15, atol=0)
    assert list(sys_.input_labels) == list(frf.inputs)
    assert list(sys_.output_labels) == list(frf.outputs)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)  # no deprecated attribute used
        back = FRF.from_control(sys_)
    assert np.array_equal(back.H, frf.H)
    assert np.max(np.abs(back.freq - frf.freq) / np.maximum(frf.freq, 1.0)) < 1e-15
    assert back.inputs == frf.inputs and back.outputs == frf.outputs
    # a SISO FRD built by python-control itself, in rad/s
    w = np.array([1.0, 10.0, 100.0])
    siso = FRF.from_control(control.frd(np.array([1.0, 0.5j, -0.1]), w))
    assert siso.H.shape == (1, 1, 3)
    assert np.allclose(siso.freq, w / (2 * np.pi), rtol=1e-15)


def test_decouple_and_apply_accept_an_frd() -> None:
    pytest.importorskip("control")
    frf = _frf(2, 2, 30, extras=False)
    dec = apply(frf.to_control(), np.eye(2), np.eye(2))
    assert np.array_equal(dec.frf.H, frf.H)
    assert fd.decouple(frf.to_control()).Ty.shape == (2, 2)


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n_out=st.integers(1, 3), n_in=st.integers(1, 3), n_freq=st.integers(1, 6),
       seed=st.integers(0, 10_000), ext=st.sampled_from(["npz", "csv", "mat"]))
def test_round_trip_property(tmp_path: Path, n_out: int, n_in: int, n_freq: int, seed: int,
                             ext: str) -> None:
    frf = _frf(n_out, n_in, n_freq, seed=seed)
    path = tmp_path / f"p{seed}_{n_out}{n_in}{n_freq}.{ext}"
    save(frf, path)
    assert load(path) == frf


# -- files written by the other tool ------------------------------------------------------
def test_scipy_savemat_out_in_freq_autodetect(tmp_path: Path) -> None:
    frf = _frf(extras=False, names=False)
    # MATLAB-style: f as a row vector, H(out, in, k), names as a cell array
    cell = np.empty((1, 3), dtype=object)
    cell[0, :] = ["a", "b", "c"]
    scipy.io.savemat(tmp_path / "s.mat", {"f": frf.freq[None, :], "frf": frf.H,
                                         "InputName": cell, "note": "measured"})
    back = load(tmp_path / "s.mat")
    assert np.array_equal(back.H, frf.H) and np.array_equal(back.freq, frf.freq)
    assert back.inputs == ("a", "b", "c")


def test_scipy_savemat_freq_out_in_and_omega(tmp_path: Path) -> None:
    frf = _frf(extras=False, names=False)
    w = 2 * np.pi * frf.freq
    scipy.io.savemat(tmp_path / "s.mat", {"w": w[:, None], "resp": np.transpose(frf.H, (2, 0, 1))},
                     format="5", do_compression=False)
    back = load(tmp_path / "s.mat", omega="w", layout="freq_out_in")
    assert np.array_equal(back.H, frf.H)
    assert np.allclose(back.freq, frf.freq, rtol=1e-15, atol=1e-300)


def test_scipy_savemat_v4_single_input_frequency_first(tmp_path: Path) -> None:
    # MATLAB drops the trailing singleton: H(k, out, 1) is stored as (k, out)
    frf = _frf(2, 1, 7, extras=False, names=False)
    scipy.io.savemat(tmp_path / "v4.mat", {"freq": frf.freq, "H": frf.H[:, 0, :].T}, format="4")
    back = load(tmp_path / "v4.mat", layout="freq_out_in")
    assert back.H.shape == (2, 1, 7) and np.array_equal(back.H, frf.H)


def test_mat_autodetect_single_3d_array(tmp_path: Path) -> None:
    frf = _frf(extras=False, names=False)
    scipy.io.savemat(tmp_path / "s.mat", {"frequency": frf.freq, "Txy_measured": frf.H,
                                         "gain": np.eye(2)})
    assert np.array_equal(load(tmp_path / "s.mat").H, frf.H)


def _write_matlab_v73(path: Path, variables: dict) -> None:
    """Write an HDF5 MAT-file the way MATLAB does (independently of frfdecouple's writer).

    512-byte userblock with the 128-byte MATLAB header, every array stored with its
    axes reversed (column-major), complex as a compound of ``real``/``imag``, the
    class in the ``MATLAB_class`` attribute, cell arrays as object references into
    ``#refs#``, char arrays as uint16 code points.
    """
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        for name, value in variables.items():
            if isinstance(value, list):  # cellstr, MATLAB 1 x n
                ref_arr = np.empty((len(value), 1), dtype=h5py.ref_dtype)
                for k, s in enumerate(value):
                    d = refs.create_dataset(f"{name}{k}", data=np.array([[ord(c)] for c in s],
                                                                       dtype=np.uint16))
                    d.attrs["MATLAB_class"] = np.bytes_("char")
                    d.attrs["MATLAB_int_decode"] = np.int32(2)
                    ref_arr[k, 0] = d.ref
                ds = f.create_dataset(name, data=ref_arr)
                ds.attrs["MATLAB_class"] = np.bytes_("cell")
            elif isinstance(value, str):
                ds = f.create_dataset(name, data=np.array([[ord(c)] for c in value], np.uint16))
                ds.attrs["MATLAB_class"] = np.bytes_("char")
                ds.attrs["MATLAB_int_decode"] = np.int32(2)
            else:
                arr = np.asarray(value)
                if np.iscomplexobj(arr):
                    data = np.zeros(arr.shape, dtype=[("real", "<f8"), ("imag", "<f8")])
                    data["real"], data["imag"] = arr.real, arr.imag
                else:
                    data = arr.astype("<f8")
                ds = f.create_dataset(name, data=data.transpose())
                ds.attrs["MATLAB_class"] = np.bytes_("double")
        meta = f.create_group("settings")  # a struct: listed, not converted
        meta.attrs["MATLAB_class"] = np.bytes_("struct")
    header = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  6 10:00:00 2025 "
              b"HDF5 schema 1.00 .").ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM"
    with open(path, "r+b") as fh:
        fh.write(header)


def test_matlab_v73_file(tmp_path: Path) -> None:
    frf = _frf(2, 3, 8, extras=False, names=False)
    path = tmp_path / "m73.mat"
    _write_matlab_v73(path, {"H": frf.H, "freq": frf.freq[:, None], "inputs": ["x", "y", "z"],
                             "outputs": ["p", "q"], "comment": "lab test"})
    assert scipy.io.matlab.matfile_version(str(path))[0] == 2  # a genuine v7.3 header
    back = load(path)
    assert np.array_equal(back.H, frf.H) and np.array_equal(back.freq, frf.freq)
    assert back.inputs == ("x", "y", "z") and back.outputs == ("p", "q")
    # frequency-first layout, and the axis reversal is what makes (k, out, in) come back right
    path2 = tmp_path / "m73b.mat"
    _write_matlab_v73(path2, {"Hf": np.transpose(frf.H, (2, 0, 1)), "f": frf.freq[None, :]})
    back2 = load(path2, H="Hf", layout="freq_out_in")
    assert np.array_equal(back2.H, frf.H)


def test_our_v73_file_has_matlab_header(tmp_path: Path) -> None:
    frf = _frf()
    save(frf, tmp_path / "o.mat", version="7.3")
    assert scipy.io.matlab.matfile_version(str(tmp_path / "o.mat")) == (2, 0)
    with h5py.File(tmp_path / "o.mat", "r") as f:
        assert f.userblock_size == 512
        assert f["H"].shape == (frf.n_freq, frf.n_in, frf.n_out)  # reversed axes
        assert f["H"].dtype.names == ("real", "imag")
        assert f["H"].attrs["MATLAB_class"] == b"double"


def test_uff_written_by_pyuff(tmp_path: Path) -> None:
    import pyuff

    rng = np.random.default_rng(3)
    x = np.arange(1.0, 11.0) * 0.5  # even spacing, exactly representable
    rsp = [(101, 3), (102, -2)]
    ref = [(1, 3), (2, 1)]
    H = rng.standard_normal((2, 2, x.size)) + 1j * rng.standard_normal((2, 2, x.size))
    sets = []
    for i, (rn, rd) in enumerate(rsp):
        for j, (fn, fdir) in enumerate(ref):
            sets.append(pyuff.prepare_58(
                binary=0, func_type=4, rsp_node=rn, rsp_dir=rd, ref_node=fn, ref_dir=fdir,
                data=H[i, j], x=x, id1="Testlab FRF", rsp_ent_name="NONE", ref_ent_name="NONE",
                abscissa_spacing=1, abscissa_spec_data_type=18, ordinate_spec_data_type=12,
                orddenom_spec_data_type=13))
    # a coherence record is ignored (function type 6)
    sets.append(pyuff.prepare_58(
        binary=0, func_type=6, rsp_node=101, rsp_dir=3, ref_node=1, ref_dir=3,
        data=np.ones(x.size), x=x, id1="coh", abscissa_spacing=1, abscissa_spec_data_type=18,
        ordinate_spec_data_type=0, orddenom_spec_data_type=0))
    pyuff.UFF(str(tmp_path / "t.uff")).write_sets(sets, mode="add")
    back = load(tmp_path / "t.uff")
    assert back.outputs == ("101:+Z", "102:-Y") and back.inputs == ("1:+Z", "2:+X")
    assert np.allclose(back.freq, x, rtol=1e-12)
    assert _rel(back.H, H) < 1e-11


# -- results ------------------------------------------------------------------------------
def _decoupling():
    frf = _frf(3, 2, 40, extras=False)
    Ty = np.array([[1.0, 0.2], [0.1, 0.9], [0.3, -0.4]])
    Tu = np.array([[0.8, 0.1], [-0.2, 1.1]])
    return frf, apply(frf, Ty, Tu, band=(1.0, 400.0), method="kinematic")


def test_json_result_round_trip_exact(tmp_path: Path) -> None:
    frf, dec = _decoupling()
    dec.save(tmp_path / "r.json")
    rec = load_decoupling(tmp_path / "r.json")
    assert isinstance(rec, fd.LoadedDecoupling)
    assert np.array_equal(rec.Ty, dec.Ty) and np.array_equal(rec.Tu, dec.Tu)
    assert rec.rel_error == dec.rel_error and rec.method == "kinematic"
    assert rec.band == dec.band and rec.rank == 2 and rec.version == fd.__version__
    assert rec.diagnostics["cond_Ty"] == dec.diagnostics.cond_Ty
    assert rec.outputs == frf.outputs and rec.inputs == frf.inputs
    assert rec.siso is None and rec.decoupled is None
    assert "kinematic" in str(rec)
    again = rec.apply(frf)
    assert isinstance(again, fd.Decoupling) and again.method == "kinematic"
    assert np.array_equal(again.decoupled.H, dec.decoupled.H)
    assert again.rel_error == dec.rel_error
    # the old spelling still gives the evaluated Decoupling, as .evaluated, and warns
    with pytest.warns(DeprecationWarning, match=r"load_decoupling\(path\)\.apply\(frf\)"):
        old = load_decoupling(tmp_path / "r.json", frf=frf)
    assert isinstance(old, fd.LoadedDecoupling) and isinstance(old.evaluated, fd.Decoupling)
    assert np.array_equal(old.Ty, dec.Ty) and old.evaluated.rel_error == dec.rel_error
    assert old.decoupled is not None and np.array_equal(old.decoupled.H, dec.decoupled.H)
    assert rec.evaluated is None


def test_npz_result_round_trip(tmp_path: Path) -> None:
    _, dec = _decoupling()
    dec.save(tmp_path / "r.npz")
    rec = load_decoupling(tmp_path / "r.npz")
    assert np.array_equal(rec.Ty, dec.Ty) and np.array_equal(rec.Tu, dec.Tu)
    assert rec.siso is not None and np.array_equal(rec.siso, dec.siso)
    assert rec.decoupled is not None and np.array_equal(rec.decoupled.H, dec.decoupled.H)
    assert np.array_equal(rec.freq, dec.frf.freq)


def test_result_non_finite_values_survive(tmp_path: Path) -> None:
    _, dec = _decoupling()
    text = json.loads(Path(_save(dec, tmp_path)).read_text())
    text["diagnostics"]["cond_Ty"] = "inf"
    (tmp_path / "inf.json").write_text(json.dumps(text))
    assert load_decoupling(tmp_path / "inf.json").diagnostics["cond_Ty"] == float("inf")


def _save(dec, tmp_path: Path) -> str:
    p = tmp_path / "base.json"
    dec.save(p)
    return str(p)


def test_result_from_decouple(tmp_path: Path) -> None:
    f = np.linspace(1.0, 100.0, 60)
    s = 2j * np.pi * f
    S = np.stack([1 / (s**2 + 2 * 0.05 * w * s + w**2) for w in 2 * np.pi * np.array([5.0, 30.0])])
    H = np.einsum("ik,kf,kj->ijf", np.array([[1.0, 0.3], [0.2, 1.0]]), S,
                  np.array([[1.0, -0.4], [0.1, 1.0]]))
    dec = fd.decouple(FRF(f, H))
    dec.save(tmp_path / "d.json")
    rec = load_decoupling(tmp_path / "d.json")
    assert np.array_equal(rec.Ty, dec.Ty) and rec.method == dec.method
    assert rec.diagnostics["n_iter"] == dec.diagnostics.n_iter


def test_export_transforms_exact_and_no_overwrite(tmp_path: Path) -> None:
    frf, dec = _decoupling()
    paths = export_transforms(dec, tmp_path / "axis")
    assert [p.name for p in paths] == ["axis_Ty.csv", "axis_Tu.csv", "axis_Ty_pinv.csv",
                                       "axis_Tu_pinv.csv"]
    Ty, Tu = load_transforms(tmp_path / "axis")
    assert np.array_equal(Ty, dec.Ty) and np.array_equal(Tu, dec.Tu)
    from frfdecouple.io._results import read_matrix_csv

    M, rows, cols = read_matrix_csv(tmp_path / "axis_Tu_pinv.csv")
    assert rows == list(frf.inputs) and cols == ["c1", "c2"]
    assert np.array_equal(M, np.linalg.pinv(dec.Tu))
    with pytest.raises(FileExistsError, match="exists"):
        export_transforms(dec, tmp_path / "axis")
    export_transforms(load_decoupling(_save(dec, tmp_path)), tmp_path / "axis", force=True)


# -- atomic writes -------------------------------------------------------------------------
def test_atomic_path_leaves_nothing_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "out.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"partial")
        raise RuntimeError("boom")
    assert target.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["out.npz"]


def test_failed_save_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import frfdecouple.io._npz as npz_mod

    def broken(fh, **arrays):
        fh.write(b"PK partial")
        raise OSError("disk full")

    monkeypatch.setattr(npz_mod.np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        save(_frf(), tmp_path / "x.npz")
    assert os.listdir(tmp_path) == []


def test_check_output_path(tmp_path: Path) -> None:
    inp = tmp_path / "in.npz"
    inp.write_bytes(b"x")
    assert check_output_path(tmp_path / "new.json") == tmp_path / "new.json"
    with pytest.raises(ValueError, match="same file as the input"):
        check_output_path(tmp_path / "." / "in.npz", force=True, inputs=(inp,))
    with pytest.raises(FileExistsError, match="--force"):
        check_output_path(inp)
    with pytest.raises(IsADirectoryError, match="is a folder"):
        check_output_path(tmp_path, force=True)
