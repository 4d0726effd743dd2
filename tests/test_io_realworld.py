"""Files as other tools write them: MATLAB (v5 and v7.3), pyuff dataset 58, analyser CSVs.

Every file is generated here, in a temporary folder, the way the other tool
writes it (scipy.io.savemat for MATLAB v5 files, h5py with MATLAB's on-disk
conventions for v7.3, pyuff for universal files, plain text for CSV), from a
planted FRF; loading must give back exactly what was written (or, for formats
that round, within the precision the format keeps, stated per test), or a
ValueError that names the file and the variable or column.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import scipy.io

import frfdecouple as fd
from frfdecouple import load

RNG = np.random.default_rng(20240611)
N_FREQ = 37
FREQ = np.sort(RNG.uniform(0.5, 400.0, N_FREQ))
H23 = RNG.standard_normal((2, 3, N_FREQ)) + 1j * RNG.standard_normal((2, 3, N_FREQ))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# -- MATLAB v5/v7 (scipy.io.savemat writes what MATLAB's save writes) ---------------------
@pytest.mark.parametrize("h_name", ["H", "frf", "FRF", "G"])
@pytest.mark.parametrize(("f_name", "f_shape"), [("f", "row"), ("freq", "col"),
                                                ("freqs", "row"), ("Hz", "col")])
@pytest.mark.parametrize("layout", ["out_in_freq", "freq_out_in"])
def test_mat_common_names_orientations_and_layouts(tmp_path: Path, h_name: str, f_name: str,
                                                   f_shape: str, layout: str) -> None:
    # frd/frdata give H(out, in, k); tfestimate(u, y, ..., 'mimo') gives H(k, out, in)
    H = H23 if layout == "out_in_freq" else np.transpose(H23, (2, 0, 1))
    f = FREQ[None, :] if f_shape == "row" else FREQ[:, None]
    scipy.io.savemat(tmp_path / "m.mat", {h_name: H, f_name: f, "fs": 1024.0})
    back = load(tmp_path / "m.mat")  # layout "auto": the frequency count locates the axis
    assert np.array_equal(back.H, H23) and np.array_equal(back.freq, FREQ)
    assert load(tmp_path / "m.mat", layout=layout) == back


def test_mat_auto_layout_is_logged_and_explicit_layout_checked(tmp_path: Path,
                                                               caplog: Any) -> None:
    scipy.io.savemat(tmp_path / "t.mat", {"Txy": np.transpose(H23, (2, 0, 1)), "f": FREQ})
    with caplog.at_level(logging.INFO, logger="frfdecouple"):
        back = load(tmp_path / "t.mat")
    assert np.array_equal(back.H, H23)
    assert "frequencies on its first axis" in caplog.text and "freq_out_in" in caplog.text
    with pytest.raises(ValueError, match=r"t\.mat'.*'Txy'.*37 frequencies are on its first axis"
                                         r".*pass layout='freq_out_in'"):
        load(tmp_path / "t.mat", H="Txy", layout="out_in_freq")
    scipy.io.savemat(tmp_path / "o.mat", {"H": H23, "f": FREQ})
    with pytest.raises(ValueError, match="on its last axis.*pass layout='out_in_freq'"):
        load(tmp_path / "o.mat", layout="freq_out_in")


def test_mat_auto_layout_prefers_out_in_freq_when_both_ends_match(tmp_path: Path) -> None:
    # 3 outputs and 3 frequencies: both readings fit; the documented default wins
    H = RNG.standard_normal((3, 2, 3)) + 0j
    scipy.io.savemat(tmp_path / "a.mat", {"H": H, "f": [1.0, 2.0, 3.0]})
    assert np.array_equal(load(tmp_path / "a.mat").H, H)
    assert np.array_equal(load(tmp_path / "a.mat", layout="freq_out_in").H,
                          np.transpose(H, (1, 2, 0)))


@pytest.mark.parametrize("shape", [(N_FREQ,), (N_FREQ, 1), (1, N_FREQ)])
@pytest.mark.parametrize("layout", ["auto", "out_in_freq", "freq_out_in"])
def test_mat_siso_vector(tmp_path: Path, shape: tuple[int, ...], layout: str) -> None:
    h = H23[0, 0]
    scipy.io.savemat(tmp_path / "s.mat", {"Txy": h.reshape(shape), "f": FREQ}, oned_as="column")
    back = load(tmp_path / "s.mat", H="Txy", layout=layout)
    assert back.H.shape == (1, 1, N_FREQ) and np.array_equal(back.H[0, 0], h)


def test_mat_single_precision_values_are_kept(tmp_path: Path) -> None:
    H32, f32 = H23.astype(np.complex64), FREQ.astype(np.float32)
    scipy.io.savemat(tmp_path / "s.mat", {"H": H32, "f": f32})
    back = load(tmp_path / "s.mat")
    assert back.H.dtype == np.complex128 and np.array_equal(back.H, H32.astype(np.complex128))
    assert np.array_equal(back.freq, f32.astype(np.float64))


def test_mat_struct_fields(tmp_path: Path) -> None:
    meas = {"H": H23, "f": FREQ[:, None], "InputName": np.array(["a", "b", "c"], dtype=object),
            "info": {"operator": "jd", "fs": 2048.0}}
    scipy.io.savemat(tmp_path / "s.mat", {"meas": meas, "comment": "lab"})
    back = load(tmp_path / "s.mat")
    assert np.array_equal(back.H, H23) and np.array_equal(back.freq, FREQ)
    assert back.inputs == ("a", "b", "c")  # the names beside H in the struct
    assert load(tmp_path / "s.mat", H="meas.H", freq="meas.f") == back
    variables = fd.io._mat.read_mat_variables(tmp_path / "s.mat")
    assert variables["meas.info.fs"].item() == 2048.0 and variables["comment"] == ["lab"]


def test_mat_struct_and_top_level_candidates_are_ambiguous(tmp_path: Path) -> None:
    scipy.io.savemat(tmp_path / "s.mat", {"H": H23, "f": FREQ, "raw": {"f": FREQ, "H": H23}})
    with pytest.raises(ValueError, match=r"s\.mat': several variables could be the frequency "
                                         r"vector: \['f', 'raw\.f'\]; pass freq='NAME'"):
        load(tmp_path / "s.mat")
    back = load(tmp_path / "s.mat", H="raw.H", freq="raw.f")
    assert np.array_equal(back.H, H23)


def test_mat_struct_array_is_listed_not_read(tmp_path: Path) -> None:
    runs = np.empty((1, 2), dtype=[("H", object), ("f", object)])
    for k in range(2):
        runs[0, k] = (H23, FREQ)
    scipy.io.savemat(tmp_path / "s.mat", {"runs": runs})
    with pytest.raises(ValueError, match=r"cannot tell which variable holds the frequencies.*"
                                         r"runs \(1x2 struct array\)"):
        load(tmp_path / "s.mat")


def test_mat_rad_per_s_only_when_told(tmp_path: Path) -> None:
    w = 2 * np.pi * FREQ
    scipy.io.savemat(tmp_path / "w.mat", {"resp": H23, "w": w})
    with pytest.raises(ValueError, match="looks like angular frequency; pass omega='w'"):
        load(tmp_path / "w.mat")
    back = load(tmp_path / "w.mat", omega="w")
    assert np.allclose(back.freq, FREQ, rtol=1e-15, atol=0.0)
    assert np.array_equal(back.H, H23)
    assert np.array_equal(load(tmp_path / "w.mat", freq="w").freq, w)  # "w is in Hz": as told
    scipy.io.savemat(tmp_path / "sw.mat", {"sys": {"resp": H23, "w": w}})
    assert np.array_equal(load(tmp_path / "sw.mat", omega="sys.w").H, H23)


# -- MATLAB v7.3 (HDF5 as MATLAB writes it) ---------------------------------------------
_CLASS = {np.dtype("float64"): "double", np.dtype("float32"): "single",
          np.dtype("int16"): "int16", np.dtype("int32"): "int32", np.dtype("uint8"): "uint8"}


def _h5_put(group: Any, refs: Any, name: str, value: Any) -> None:
    """One MATLAB variable (or struct field): column-major, so axes reversed in HDF5."""
    if isinstance(value, dict):  # scalar struct: a group of fields
        sub = group.create_group(name)
        sub.attrs["MATLAB_class"] = np.bytes_("struct")
        for key, v in value.items():
            _h5_put(sub, refs, key, v)
        return
    if isinstance(value, str):
        ds = group.create_dataset(name, data=np.array([[ord(c)] for c in value], np.uint16))
        ds.attrs["MATLAB_class"] = np.bytes_("char")
        ds.attrs["MATLAB_int_decode"] = np.int32(2)
        return
    if isinstance(value, list):  # cellstr 1 x n
        arr = np.empty((len(value), 1), dtype=h5py.ref_dtype)
        for k, text in enumerate(value):
            d = refs.create_dataset(f"{name}_{k}_{id(value)}",
                                    data=np.array([[ord(c)] for c in text], np.uint16))
            d.attrs["MATLAB_class"] = np.bytes_("char")
            d.attrs["MATLAB_int_decode"] = np.int32(2)
            arr[k, 0] = d.ref
        ds = group.create_dataset(name, data=arr)
        ds.attrs["MATLAB_class"] = np.bytes_("cell")
        return
    arr = np.asarray(value)
    if arr.ndim < 2:  # MATLAB has no 1-D arrays: a vector is 1 x n
        arr = arr.reshape(1, -1)
    if np.iscomplexobj(arr):
        part = arr.real.dtype
        data = np.empty(arr.shape, dtype=[("real", part), ("imag", part)])
        data["real"], data["imag"] = arr.real, arr.imag
        cls = _CLASS[np.dtype(part)]
    else:
        data, cls = arr, _CLASS[arr.dtype]
    ds = group.create_dataset(name, data=data.T)
    ds.attrs["MATLAB_class"] = np.bytes_(cls)


def write_matlab_v73(path: Path, variables: dict[str, Any]) -> None:
    """A v7.3 MAT-file as MATLAB's ``save -v7.3`` lays it out, independently of frfdecouple."""
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        for name, value in variables.items():
            _h5_put(f, refs, name, value)
    header = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Tue Jun 11 09:00:00 2024 "
              b"HDF5 schema 1.00 .").ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM"
    with open(path, "r+b") as fh:
        fh.write(header)


@pytest.mark.parametrize("precision", [np.float64, np.float32])
@pytest.mark.parametrize("layout", ["out_in_freq", "freq_out_in"])
def test_v73_complex_compound_orientation(tmp_path: Path, precision: type,
                                          layout: str) -> None:
    ctype = np.complex128 if precision is np.float64 else np.complex64
    H = H23.astype(ctype)
    Hm = H if layout == "out_in_freq" else np.transpose(H, (2, 0, 1))
    write_matlab_v73(tmp_path / "m.mat", {"FRF": Hm, "freq": FREQ.astype(precision)[:, None],
                                          "OutputName": ["s1", "s2"]})
    with h5py.File(tmp_path / "m.mat", "r") as f:  # what MATLAB's layout looks like on disk
        assert f["FRF"].shape == Hm.shape[::-1] and f["FRF"].dtype.names == ("real", "imag")
    back = load(tmp_path / "m.mat")
    assert np.array_equal(back.H, H.astype(np.complex128))  # (2, 3, n): not transposed
    assert np.array_equal(back.freq, FREQ.astype(precision).astype(np.float64))
    assert back.outputs == ("s1", "s2")


def test_v73_struct_group(tmp_path: Path) -> None:
    write_matlab_v73(tmp_path / "m.mat", {
        "test": {"G": H23, "Hz": FREQ, "inputs": ["x", "y", "z"], "meta": {"note": "run 3"}}})
    back = load(tmp_path / "m.mat")
    assert np.array_equal(back.H, H23) and np.array_equal(back.freq, FREQ)
    assert back.inputs == ("x", "y", "z")
    variables = fd.io._mat.read_mat_variables(tmp_path / "m.mat")
    assert variables["test.meta.note"] == ["run 3"]


# -- universal files (pyuff writes dataset 58 as the analysers do) ---------------------------
def _uff_header_sets() -> list[dict[str, Any]]:
    """Datasets an analyser writes before its FRFs: header 151, units 164, nodes 15."""
    import pyuff

    return [
        pyuff.prepare_151(model_name="plate", description="MIMO test", db_app="Testlab",
                          date_db_created="11-Jun-24", time_db_created="09:00:00",
                          version_db1=1, version_db2=1, file_type=0,
                          date_db_saved="11-Jun-24", time_db_saved="09:00:00",
                          program="Testlab", date_db_written="11-Jun-24",
                          time_db_written="09:00:00"),
        pyuff.prepare_164(units_code=1, units_description="SI", temp_mode=1, length=1.0,
                          force=1.0, temp=1.0, temp_offset=273.15),
        pyuff.prepare_15(node_nums=[1, 2, 3, 101, 102], def_cs=[0] * 5, disp_cs=[0] * 5,
                         color=[1] * 5, x=[0.0, 1.0, 2.0, 3.0, 4.0], y=[0.0] * 5, z=[0.0] * 5),
    ]


RSP = [(101, 3), (102, -2)]  # response node, direction: outputs
REF = [(1, 3), (2, -3), (3, 1)]  # reference node, direction: inputs


def _write_uff_2x3(path: Path, x: np.ndarray, H: np.ndarray, *, ord_type: int, even: bool,
                   binary: bool = False, order: str = "rsp", extra: bool = True,
                   func_type: int = 4, x_type: int = 18) -> None:
    import pyuff

    pairs = [(a, b) for a in range(2) for b in range(3)]
    if order == "ref":
        pairs = [(a, b) for b in range(3) for a in range(2)]
    sets = _uff_header_sets() if extra else []
    for a, b in pairs:
        sets.append(pyuff.prepare_58(
            binary=int(binary), func_type=func_type, rsp_node=RSP[a][0], rsp_dir=RSP[a][1],
            ref_node=REF[b][0], ref_dir=REF[b][1], data=H[a, b], x=x, id1="FRF",
            ord_data_type=ord_type, abscissa_spacing=int(even), abscissa_spec_data_type=x_type,
            ordinate_spec_data_type=12, orddenom_spec_data_type=13))
    # force_double=False keeps ordinate data type 5 (single precision, 6E13.5 fields)
    pyuff.UFF(str(path)).write_sets(sets, mode="add", force_double=ord_type in (4, 6))


# stated precision: ASCII double E20.11 -> 5e-12 relative per value; ASCII single E13.5
# -> 5e-6 relative per value (relative to max |H|: 1e-11 and 1e-5); binary double exact
UFF_CASES = [("double-even", 6, True, False, 1e-11), ("double-uneven", 6, False, False, 1e-11),
             ("single-even", 5, True, False, 1e-5), ("single-uneven", 5, False, False, 1e-5),
             ("binary-double-uneven", 6, False, True, 0.0),
             ("binary-double-even", 6, True, True, 0.0)]


@pytest.mark.parametrize(("ord_type", "even", "binary", "tol"), [c[1:] for c in UFF_CASES],
                         ids=[c[0] for c in UFF_CASES])
def test_uff_2x3_mimo_with_other_datasets(tmp_path: Path, ord_type: int, even: bool,
                                         binary: bool, tol: float) -> None:
    x = np.arange(1, N_FREQ + 1) * 0.25 if even else FREQ  # 0.25 Hz: exact in E13.5
    _write_uff_2x3(tmp_path / "t.uff", x, H23, ord_type=ord_type, even=even, binary=binary)
    back = load(tmp_path / "t.uff")
    assert back.outputs == ("101:+Z", "102:-Y") and back.inputs == ("1:+Z", "2:-Z", "3:+X")
    assert back.H.shape == (2, 3, N_FREQ)
    assert _rel(back.H, H23) <= tol
    # uneven ASCII abscissae are E13.5: 6 significant digits (5e-6 relative)
    assert np.allclose(back.freq, x, rtol=0.0 if binary or even else 5e-6, atol=0.0)


def test_uff_reference_major_record_order_gives_the_same_matrix(tmp_path: Path) -> None:
    x = np.arange(1, N_FREQ + 1) * 0.25
    _write_uff_2x3(tmp_path / "a.uff", x, H23, ord_type=6, even=True, binary=True)
    _write_uff_2x3(tmp_path / "b.uff", x, H23, ord_type=6, even=True, binary=True, order="ref")
    a, b = load(tmp_path / "a.uff"), load(tmp_path / "b.uff")
    assert a == b and np.array_equal(a.H, H23)


def test_uff_real_ordinate_is_refused(tmp_path: Path) -> None:
    x = np.arange(1, N_FREQ + 1) * 0.25
    _write_uff_2x3(tmp_path / "m.uff", x, np.abs(H23), ord_type=4, even=True)
    with pytest.raises(ValueError, match=r"m\.uff': record 1 \(101:\+Z / 1:\+Z\) holds real "
                                         r"ordinates \(ordinate data type 4, real double\)"):
        load(tmp_path / "m.uff")


def test_uff_time_abscissa_is_refused(tmp_path: Path) -> None:
    x = np.arange(1, N_FREQ + 1) * 0.25
    _write_uff_2x3(tmp_path / "t.uff", x, H23, ord_type=6, even=True, x_type=17)
    with pytest.raises(ValueError, match=r"record 1 .* has abscissa data type 17 \(time\)"):
        load(tmp_path / "t.uff")


def test_uff_other_function_type_only_when_asked(tmp_path: Path) -> None:
    x = np.arange(1, N_FREQ + 1) * 0.25
    _write_uff_2x3(tmp_path / "t.uff", x, H23, ord_type=6, even=True, func_type=0)
    with pytest.raises(ValueError, match=r"function types present: \['0 \(general\)'\]"
                                         ": pass function_type="):
        load(tmp_path / "t.uff")
    assert _rel(load(tmp_path / "t.uff", function_type=0).H, H23) <= 1e-11


# -- CSV as analysers and spreadsheets export it ------------------------------------------
def _csv_text(H: np.ndarray, f: np.ndarray, *, form: str, delim: str = ",",
              decimal: str = ".", preamble: str = "", siso_bare: bool = False) -> str:
    parts = {"reim": ("Real", "Imag"), "magphase_deg": ("Magnitude", "Phase [deg]"),
             "db_deg": ("Magnitude (dB)", "Phase (deg)"), "magphase_rad": ("Mag", "Phase_rad")}
    a_name, b_name = parts[form]
    header = ["Frequency [Hz]"]
    cols = [f]
    for a in range(H.shape[0]):
        for b in range(H.shape[1]):
            h = H[a, b]
            suffix = "" if siso_bare else f" H[y{a + 1},u{b + 1}]"
            header += [a_name + suffix, b_name + suffix]
            if form == "reim":
                cols += [h.real, h.imag]
            elif form == "magphase_rad":
                cols += [np.abs(h), np.angle(h)]
            else:
                mag = 20 * np.log10(np.abs(h)) if form == "db_deg" else np.abs(h)
                cols += [mag, np.rad2deg(np.angle(h))]
    quote = '"' if delim == "," else ""
    lines = [delim.join(quote + c + quote if "," in c else c for c in header)]
    for row in np.stack(cols, axis=1):
        cells = [repr(float(v)) for v in row]
        if decimal == ",":
            cells = [c.replace(".", ",") for c in cells]
        lines.append(delim.join(cells))
    return preamble + "\n".join(lines) + "\n"


PREAMBLE = ("Project;plate test\nDate;11.06.2024\nAnalyser;FFT 3000, 8 channels\n"
            "Averages;40\n\n")


@pytest.mark.parametrize("form", ["reim", "magphase_deg", "db_deg", "magphase_rad"])
@pytest.mark.parametrize(("delim", "decimal"), [(",", "."), (";", "."), ("\t", "."),
                                                (";", ","), ("\t", ",")])
def test_csv_analyser_export(tmp_path: Path, form: str, delim: str, decimal: str) -> None:
    text = _csv_text(H23, FREQ, form=form, delim=delim, decimal=decimal,
                     preamble=PREAMBLE.replace(";", delim))
    (tmp_path / "x.csv").write_text(text, encoding="utf-8")
    back = load(tmp_path / "x.csv", decimal=decimal)
    assert back.outputs == ("y1", "y2") and back.inputs == ("u1", "u2", "u3")
    assert np.array_equal(back.freq, FREQ)  # repr text of float64: exact
    # Re/Im exact; polar forms one exp/log rounding (1e-13 relative to max |H|)
    assert _rel(back.H, H23) <= (0.0 if form == "reim" else 1e-13)


def test_csv_siso_export_without_matrix_names(tmp_path: Path) -> None:
    h = H23[:1, :1]
    (tmp_path / "s.csv").write_text(_csv_text(h, FREQ, form="db_deg", siso_bare=True))
    back = load(tmp_path / "s.csv")
    assert back.H.shape == (1, 1, N_FREQ) and _rel(back.H, h) <= 1e-13


def test_csv_phase_without_unit_is_refused(tmp_path: Path) -> None:
    (tmp_path / "p.csv").write_text("freq,Magnitude,Phase\n1.0,2.0,30.0\n")
    with pytest.raises(ValueError, match=r"p\.csv': column 3 header 'Phase' .*a phase column "
                                         r"must give its unit"):
        load(tmp_path / "p.csv")


def test_csv_decimal_comma_errors(tmp_path: Path) -> None:
    text = _csv_text(H23, FREQ, form="reim", delim=";", decimal=",")
    (tmp_path / "d.csv").write_text(text)
    with pytest.raises(ValueError, match=r"d\.csv' line 2, column 'Frequency \[Hz\]': .* is "
                                         r"not a number \(the decimal mark is '.'; pass "
                                         r"decimal=','"):
        load(tmp_path / "d.csv")
    with pytest.raises(ValueError, match="decimal must be '.' or ','"):
        load(tmp_path / "d.csv", decimal=";")
    with pytest.raises(ValueError, match="decimal=',' needs a delimiter other than ','"):
        load(tmp_path / "d.csv", decimal=",", delimiter=",")
    (tmp_path / "c.csv").write_text(_csv_text(H23, FREQ, form="reim"))
    with pytest.raises(ValueError, match="c.csv': decimal=',' needs a delimiter other than ','"):
        load(tmp_path / "c.csv", decimal=",")


def test_csv_preamble_without_header_names_the_first_row(tmp_path: Path) -> None:
    (tmp_path / "n.csv").write_text(PREAMBLE + "t;a;b\n1;2;3\n")
    with pytest.raises(ValueError, match=r"n\.csv': no header row whose first column is the "
                                         r"frequency.*first row 'Project;plate test'"):
        load(tmp_path / "n.csv")


# -- time records for `estimate` ------------------------------------------------------------
def _records(n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = RNG.integers(-2000, 2000, (n, 3)).astype(np.int16)  # ADC counts
    y = (u.astype(np.float64) @ RNG.standard_normal((3, 2))).astype(np.float32)
    return u, y, np.arange(n) / 1000.0


@pytest.mark.parametrize("orientation", ["samples_first", "channels_first"])
@pytest.mark.parametrize("with_time", [True, False])
def test_records_mat_v5_both_orientations(tmp_path: Path, orientation: str,
                                          with_time: bool) -> None:
    from frfdecouple.io._records import read_time_record

    u, y, t = _records()
    tr = (lambda a: a) if orientation == "samples_first" else (lambda a: a.T)
    content = {"data": {"u": tr(u), "y": tr(y)}}
    if with_time:
        content["t"] = t[:, None]
    scipy.io.savemat(tmp_path / "r.mat", content)
    rec = read_time_record(tmp_path / "r.mat", u="data.u", y="data.y",
                           time="t" if with_time else None)
    assert np.array_equal(rec.u, u.astype(np.float64))
    assert np.array_equal(rec.y, y.astype(np.float64))
    assert rec.inputs == ("data.u1", "data.u2", "data.u3")


def test_records_v73_single_precision_channels_first(tmp_path: Path) -> None:
    from frfdecouple.io._records import read_time_record

    u, y, t = _records()
    write_matlab_v73(tmp_path / "r.mat", {"u": u.T.astype(np.float32), "y": y.T, "t": t})
    rec = read_time_record(tmp_path / "r.mat", u="u", y="y", time="t")
    assert np.array_equal(rec.u, u.astype(np.float32).astype(np.float64))
    assert np.array_equal(rec.y, y.astype(np.float64)) and np.array_equal(rec.time, t)


def test_records_time_stamps_decide_a_wide_record(tmp_path: Path) -> None:
    # 3 samples of 5 channels would be read "along the longer axis" wrongly; the stamps
    # say time runs down the rows
    from frfdecouple.io._records import read_time_record

    u = RNG.standard_normal((6, 5))
    np.savez(tmp_path / "w.npz", u=u, y=u[:, :2], t=np.arange(6) / 10.0)
    rec = read_time_record(tmp_path / "w.npz", u="u", y="y", time="t")
    assert np.array_equal(rec.u, u)


def test_records_errors_name_file_and_variable(tmp_path: Path) -> None:
    from frfdecouple.io._records import read_time_record

    u, y, _ = _records()
    bad = u.astype(np.float64)
    bad[100:103, 1] = np.nan
    np.savez(tmp_path / "n.npz", u=bad, y=y)
    with pytest.raises(ValueError, match=r"n\.npz': array 'u column 2' \(--u\) has 3 NaN or Inf "
                                         r"sample\(s\), first at sample 100"):
        read_time_record(tmp_path / "n.npz", u="u", y="y")
    np.savez(tmp_path / "s.npz", u=np.ones((4, 4)), y=np.ones(4))
    with pytest.raises(ValueError, match=r"s\.npz': array 'u' \(--u\) is a square 4x4 matrix"):
        read_time_record(tmp_path / "s.npz", u="u", y="y")
    np.savez(tmp_path / "l.npz", u=u, y=y[:-10])
    with pytest.raises(ValueError, match=r"l\.npz': the inputs \(--u\) have 3000 samples but the "
                                         r"outputs \(--y\) have 2990"):
        read_time_record(tmp_path / "l.npz", u="u", y="y")
