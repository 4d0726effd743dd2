"""The command line as an engineer uses it, end to end, through ``main([...])``.

A planted 3x3 plant ``H = Ty diag(s) Tu`` (three discrete second-order modes,
scipy.signal) is measured in three single-direction runs with noise, written
as MAT, NPZ and CSV time records, and taken through estimate -> analyze ->
decouple (robust and tensor) -> export -> compare -> report -> experiment.
Checked: results on stdout and messages on stderr, the exit statuses, no
overwrite without --force, atomic outputs, one-line errors, the ground truth.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
import scipy.signal as ss

import frfdecouple as fd
from frfdecouple.cli import build_parser, main

FS = 500.0
N_SAMPLES = 4096
NPERSEG = 256  # 128 lines, 1.95 Hz apart
BAND = ("2", "100")
TY = np.array([[1.0, 0.3, 0.1], [0.2, 1.0, 0.25], [-0.1, 0.2, 1.0]])
TU = np.array([[1.0, 0.15, -0.2], [0.1, 1.0, 0.3], [0.2, -0.1, 1.0]])
MODES = ((8.0, 0.05), (23.0, 0.03), (61.0, 0.04))  # Hz, damping ratio


def _filters() -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for f, zeta in MODES:
        w = 2 * np.pi * f
        b, a, _ = ss.cont2discrete(([w * w], [1.0, 2 * zeta * w, w * w]), 1 / FS,
                                   method="bilinear")
        out.append((np.ravel(b), np.ravel(a)))
    return out


def true_H(freq: np.ndarray) -> np.ndarray:
    s = np.array([ss.freqz(b, a, worN=freq, fs=FS)[1] for b, a in _filters()])
    return np.einsum("ik,kf,kj->ijf", TY, s, TU)


def _matched_cosines(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """|cos| between each true column and the best matching estimated column."""
    e = est / np.linalg.norm(est, axis=0)
    t = true / np.linalg.norm(true, axis=0)
    return np.abs(t.T @ e).max(axis=1)


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """Three runs, each exciting one input (plus 5 % on the others), noisy outputs."""
    folder = tmp_path_factory.mktemp("records")
    rng = np.random.default_rng(7)
    t = np.arange(N_SAMPLES) / FS
    filters = _filters()
    runs = []
    for i, direction in enumerate(np.eye(3)):
        u = np.outer(rng.standard_normal(N_SAMPLES), direction)
        u += 0.05 * rng.standard_normal((N_SAMPLES, 3))
        v = u @ TU.T
        s = np.column_stack([ss.lfilter(b, a, v[:, k]) for k, (b, a) in enumerate(filters)])
        y = s @ TY.T + 0.01 * rng.standard_normal((N_SAMPLES, 3))
        runs.append((u, y))
        sio.savemat(folder / f"run{i}.mat", {"force": u, "accel": y, "t": t})
        np.savez(folder / f"run{i}.npz", u=u, y=y)
        with open(folder / f"run{i}.csv", "w", encoding="utf-8") as fh:
            fh.write("# shaker run\ntime,f1,f2,f3,a1,a2,a3\n")
            np.savetxt(fh, np.column_stack([t, u, y]), delimiter=",", fmt="%.17g")
    return folder, runs


@pytest.fixture(scope="module")
def plant(records, tmp_path_factory):
    """The FRF estimated by the CLI from the MAT records."""
    folder, _ = records
    out = tmp_path_factory.mktemp("plant") / "plant.npz"
    assert main(["-q", "estimate", *(str(folder / f"run{i}.mat") for i in range(3)),
                 "--u", "force", "--y", "accel", "--time", "t", "--nperseg", str(NPERSEG),
                 "-o", str(out)]) == 0
    return out


def _one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# -- estimate ---------------------------------------------------------------------------
def test_estimate_from_mat_npz_csv_agree_with_the_api_and_the_plant(records, plant, tmp_path,
                                                                   cli):
    folder, runs = records
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    code, out, _ = cli("estimate", *(folder / f"run{i}.npz" for i in range(3)),
                        "--u", "u", "--y", "y", "--fs", FS, "--nperseg", NPERSEG, "-o", a)
    assert code == 0 and "3x3 FRF from 3 record(s)" in out
    code, _, _ = cli("estimate", *(folder / f"run{i}.csv" for i in range(3)),
                      "--u", "f1,f2,f3", "--y", "a1,a2,a3", "--time", "time",
                      "--nperseg", NPERSEG, "-o", b)
    assert code == 0
    ref = fd.estimate_frf(runs, FS, nperseg=NPERSEG)
    fm, fa, fb = fd.load(plant), fd.load(a), fd.load(b)
    # the MAT time stamps give fs up to rounding; the NPZ run used --fs exactly
    np.testing.assert_array_equal(fa.H, ref.H)
    np.testing.assert_allclose(fm.H, ref.H, rtol=1e-9, atol=0)
    np.testing.assert_allclose(fb.H, ref.H, rtol=1e-9, atol=0)
    assert fb.inputs == ("f1", "f2", "f3") and fb.outputs == ("a1", "a2", "a3")
    # planted truth: 1 % noise and ~15 averages give a few per cent; a swapped channel
    # or a u/y mix-up gives errors of order one
    band = (fm.freq >= 2) & (fm.freq <= 100)
    Ht = true_H(fm.freq)
    rel = np.linalg.norm(fm.H - Ht, axis=(0, 1)) / np.linalg.norm(Ht, axis=(0, 1))
    assert np.median(rel[band]) < 0.1


# -- the whole chain --------------------------------------------------------------------
@pytest.mark.slow
def test_workflow_analyze_decouple_export_compare_report_experiment(plant, tmp_path, cli):
    w = tmp_path
    # analyze: the raw plant is coupled
    code, out, err = cli("analyze", plant, "--band", *BAND, "--json", w / "raw.json")
    assert code == 0 and "interaction_bound" in out and err == f"wrote {w / 'raw.json'}\n"
    raw = json.loads((w / "raw.json").read_text())
    raw_rho = raw["stats"]["interaction_bound"]["median"]
    assert raw_rho > 1.0

    # decouple, default robust search: result, transforms, decoupled plant, plot
    code, out, err = cli("decouple", plant, "--band", *BAND, "--json", w / "r.json",
                          "--transforms", w / "axis", "--decoupled", w / "G.npz",
                          "--plot", w / "bode.png")
    assert code == 0, err
    assert "candidates" in out and "Decoupling (robust)" in out
    written = [ln.removeprefix("wrote ") for ln in err.splitlines()]
    assert sorted(written) == sorted(str(w / n) for n in (
        "r.json", "axis_Ty.csv", "axis_Tu.csv", "axis_Ty_pinv.csv", "axis_Tu_pinv.csv",
        "G.npz", "bode.png"))
    res = json.loads((w / "r.json").read_text())
    Ty, Tu = np.array(res["Ty"]), np.array(res["Tu"])
    np.testing.assert_array_equal(fd.load_transforms(w / "axis")[0], Ty)
    np.testing.assert_array_equal(fd.load_transforms(w / "axis")[1], Tu)
    G = fd.load(w / "G.npz")
    rho_after = float(np.median(fd.interaction_bound(G.band(2.0, 100.0))))
    assert rho_after < 0.25 * raw_rho
    assert (w / "bode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # decouple, the published method with band, integrator and weighting: planted Ty, Tu
    code, out, err = cli("decouple", plant, "--method", "tensor", "--band", *BAND,
                          "--integrator", "1", "--butter", "4", "1", "100",
                          "--json", w / "cpd.json")
    assert code == 0, err
    cpd = json.loads((w / "cpd.json").read_text())
    assert cpd["options"]["integrator"] == 1 and "Butterworth" in cpd["options"]["weighting"]
    # H is exactly Ty diag(s) Tu up to estimation noise: the columns of Ty and the rows
    # of Tu are recovered (a wrong pair has |cos| <= 0.45 here)
    assert _matched_cosines(np.array(cpd["Ty"]), TY).min() > 0.99
    assert _matched_cosines(np.array(cpd["Tu"]).T, TU.T).min() > 0.99

    # export the transforms of a saved result
    code, out, err = cli("export", w / "cpd.json", w / "ctl")
    assert code == 0 and out == "" and err.count("wrote") == 4
    np.testing.assert_array_equal(fd.load_transforms(w / "ctl")[1], np.array(cpd["Tu"]))
    M = np.loadtxt(w / "ctl_Tu_pinv.csv", delimiter=",", skiprows=2, usecols=(1, 2, 3))
    np.testing.assert_allclose(M, np.linalg.pinv(np.array(cpd["Tu"])), rtol=1e-12, atol=1e-15)

    # compare (table on stdout, CSV and JSON files)
    code, out, err = cli("compare", plant, "--band", *BAND, "--methods", "tensor",
                          "svd", "none", "--csv", w / "c.csv", "--json", w / "c.json")
    assert code == 0 and "best: tensor" in out
    assert "wrote" not in out and err.count("wrote") == 2
    table = json.loads((w / "c.json").read_text())
    assert [row["method"] for row in table["rows"]] == ["tensor", "svd", "none"]

    # report: one HTML page
    code, out, err = cli("report", plant, "--band", *BAND, "--methods", "tensor",
                          "none", "-o", w / "report.html", "--title", "3x3 shaker")
    assert code == 0 and err == f"wrote {w / 'report.html'}\n"
    page = (w / "report.html").read_text(encoding="utf-8")
    assert "3x3 shaker" in page and "<img" in page

    # experiment on the decoupled (nearly diagonal) plant with a known 3x3 coupling
    L = ["1", ".1", "0", "0", "1", ".05", ".02", "0", "1"]
    R = ["1", "0", ".1", ".05", "1", "0", "0", ".1", "1"]
    code, out, err = cli("experiment", w / "G.npz", "--band", *BAND, "--L", *L,
                          "--R", *R, "--json", w / "exp.json")
    assert code == 0, err
    assert "H = L G R" in out
    exp = json.loads((w / "exp.json").read_text())
    assert np.array(exp["L"]).shape == (3, 3)
    # nothing but the files named on the command lines
    assert not list(w.glob(".*tmp*"))


def test_quiet_leaves_stderr_empty_and_flags_go_either_side(plant, tmp_path, cli):
    out_a, out_b = tmp_path / "a.json", tmp_path / "b.json"
    code, out, err = cli("-q", "decouple", plant, "--method", "tensor", "--json", out_a)
    assert code == 0 and err == "" and "Ty =" in out
    code, out2, err = cli("decouple", plant, "--method", "tensor", "--json", out_b, "-q")
    assert code == 0 and err == "" and out2 == out
    assert json.loads(out_a.read_text())["Ty"] == json.loads(out_b.read_text())["Ty"]


def test_verbose_shows_progress_and_the_library_log(plant, cli):
    code, _, err = cli("decouple", plant, "--method", "tensor", "-v")
    assert code == 0
    assert f"reading {plant}" in err and "tensor decoupling" in err
    assert "frfdecouple.solver: cpd rank 3" in err
    code, _, err = cli("-v", "analyze", plant, "-q")
    assert code == 2 and "exclude each other" in _one_error(err)


def test_warning_is_one_stderr_line(tmp_path, cli):
    f = np.linspace(1.0, 10.0, 20)
    H = np.ones((2, 2, 20), complex)
    H[0, 1] *= 0.1
    H[1, 0] *= 0.2
    H[0, 0, 5] = 0.0
    src = tmp_path / "zero.npz"
    np.savez(src, freq=f, H=H)
    code, out, err = cli("analyze", src)
    assert code == 0 and "interaction_bound" in out
    assert err.startswith("warning: interaction_summary: diagonal element (y1, u1) is zero")
    assert len(err.strip().splitlines()) == 1


# -- outputs: checked first, never overwritten, atomic -----------------------------------
@pytest.mark.parametrize(
    ("argv", "existing", "others"),
    [
        (["analyze", "{plant}", "--json", "{w}/x.json"], "x.json", []),
        pytest.param(["decouple", "{plant}", "--method", "tensor", "--plot", "{w}/b.png", "--json",
                      "{w}/x.json"], "x.json", ["b.png"], marks=pytest.mark.slow),
        (["decouple", "{plant}", "--method", "tensor", "--json", "{w}/r.json", "--transforms",
          "{w}/x"], "x_Tu_pinv.csv", ["r.json", "x_Ty.csv", "x_Tu.csv", "x_Ty_pinv.csv"]),
        (["decouple", "{plant}", "--method", "tensor", "--decoupled", "{w}/x.mat"], "x.mat", []),
        (["compare", "{plant}", "--methods", "none", "--csv", "{w}/t.csv", "--json",
          "{w}/x.json"], "x.json", ["t.csv"]),
        pytest.param(["report", "{plant}", "--methods", "none", "-o", "{w}/x.html"], "x.html", [],
                     marks=pytest.mark.slow),
        (["experiment", "{plant}", "--L", "1", "0", "0", "0", "1", "0", "0", "0", "1",
          "--R", "1", "0", "0", "0", "1", "0", "0", "0", "1", "--json", "{w}/x.json"],
         "x.json", []),
        (["estimate", "{rec}/run0.npz", "{rec}/run1.npz", "{rec}/run2.npz", "--u", "u",
          "--y", "y", "--fs", "500", "-o", "{w}/x.npz"], "x.npz", []),
    ],
)
def test_existing_output_is_kept_and_nothing_else_written(argv, existing, others, plant, records,
                                                          tmp_path, cli):
    (tmp_path / existing).write_text("keep me")
    argv = [a.format(plant=plant, w=tmp_path, rec=records[0]) for a in argv]
    code, out, err = cli(*argv)
    assert code == 2 and out == ""
    assert "exists; pass --force" in _one_error(err)
    assert (tmp_path / existing).read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == [existing]
    code, _, err = cli(*argv, "--force")
    assert code == 0, err
    assert (tmp_path / existing).read_bytes() != b"keep me"
    assert all((tmp_path / name).exists() for name in others)


def test_two_outputs_naming_one_file_are_refused(plant, tmp_path, cli):
    code, _, err = cli("decouple", plant, "--transforms", tmp_path / "t",
                        "--decoupled", tmp_path / "t_Ty.csv")
    assert code == 2 and "two outputs name the same file" in _one_error(err)
    code, _, err = cli("compare", plant, "--csv", tmp_path / "t", "--json",
                        tmp_path / "t")
    assert code == 2 and "same file" in _one_error(err)
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_failed_write_leaves_no_partial_file(plant, tmp_path, cli, monkeypatch):
    import matplotlib.figure

    def broken_savefig(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half a picture")
        raise RuntimeError("disk full (simulated)")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken_savefig)
    out = tmp_path / "b.png"
    out.write_bytes(b"old picture")
    code, _, err = cli("decouple", plant, "--method", "tensor", "--plot", out, "--force",
                        "-q")
    assert code == 1
    line = _one_error(err)
    assert "RuntimeError: disk full (simulated)" in line and "--debug" in line
    assert out.read_bytes() == b"old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.png"]


# -- errors and exit statuses -----------------------------------------------------------
@pytest.fixture(scope="module")
def mat_frf(tmp_path_factory):
    """An FRF as a MATLAB user saves it: 'frf' (n_freq, n_out, n_in) and 'w' in rad/s."""
    p = tmp_path_factory.mktemp("mat") / "measured.mat"
    f = np.linspace(1.0, 100.0, 60)
    H = true_H(f)
    sio.savemat(p, {"frf": np.moveaxis(H, 2, 0), "w": 2 * np.pi * f, "note": "x"})
    sio.savemat(p.with_name("odd.mat"), {"resp": H, "fvec": f})
    return p, f, H


def test_input_options_read_a_matlab_file(mat_frf, cli):
    path, f, H = mat_frf
    code, out, err = cli("analyze", path, "--H", "frf", "--omega", "w",
                          "--layout", "freq_out_in")
    assert code == 0, err
    assert "3 outputs x 3 inputs, 60 frequencies 1-100 Hz" in out
    frf = fd.load(path, H="frf", omega="w", layout="freq_out_in")
    np.testing.assert_allclose(frf.freq, f, rtol=1e-12)
    np.testing.assert_array_equal(frf.H, H)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["analyze", "{mat}", "--H", "nope", "--omega", "w"], "nope"),
        (["analyze", "{mat}"], "pass --omega w if it is in rad/s or --freq w if it is in Hz"),
        (["analyze", "{odd}"], "pass --freq NAME (Hz) or --omega NAME (rad/s)"),
        (["analyze", "{plant}", "--omega", "w"],
         "--omega cannot be used with the 'npz' format; it accepts --H, --freq, --layout"),
        (["analyze", "{plant}", "--freq", "f", "--omega", "w"], "not allowed with argument"),
        (["analyze", "{w}/missing.npz"], "does not exist"),
        (["analyze", "{w}/plant.dat"], "(or pass --format)"),
        (["decouple", "{plant}", "--rank", "0"], "must be a whole number >= 1"),
        (["decouple", "{plant}", "--band", "100", "2"], "low < high"),
        (["decouple", "{plant}", "--butter", "4", "100", "1"], "--butter 4 100 1"),
        (["decouple", "{plant}", "--decoupled", "{w}/G.xyz"], "the extension must be one of"),
        (["decouple", "{plant}", "--frobnicate"], "unrecognized arguments: --frobnicate"),
        (["experiment", "{plant}"], "pass --L with 3x3 numbers, row by row"),
        (["experiment", "{plant}", "--L", "1", "2", "3"], "--L needs n*n numbers"),
        (["export", "{w}/missing.json", "{w}/x"], "does not exist"),
        (["analyze"], "required: IN"),
    ],
)
def test_refused_input_is_one_line_exit_2(argv, match, plant, mat_frf, tmp_path, cli):
    argv = [a.format(plant=plant, mat=mat_frf[0], odd=mat_frf[0].with_name("odd.mat"),
                     w=tmp_path) for a in argv]
    code, out, err = cli(*argv)
    assert code == 2 and out == ""
    assert match in _one_error(err)
    assert not list(tmp_path.iterdir())


def test_unexpected_failure_is_exit_1_and_debug_shows_the_traceback(plant, cli,
                                                                    monkeypatch):
    import frfdecouple.cli._analysis as analyze_command

    def boom(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(analyze_command, "interaction_summary", boom)
    code, _, err = cli("analyze", plant)
    assert code == 1
    assert _one_error(err) == ("error: ZeroDivisionError: a bug; rerun with --debug for the "
                               "traceback")
    code, _, err = cli("analyze", plant, "--debug")
    assert code == 1 and "Traceback (most recent call last)" in err
    assert err.strip().splitlines()[-1] == "error: ZeroDivisionError: a bug"
    # --debug also shows where refused input was refused
    code, _, err = cli("--debug", "analyze", "missing.npz")
    assert code == 2 and "Traceback" in err and "FileNotFoundError" in err


def test_interrupt_is_exit_130(plant, cli, monkeypatch):
    import frfdecouple.cli._analysis as analyze_command

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(analyze_command, "interaction_summary", interrupted)
    code, _, err = cli("analyze", plant)
    assert code == 130 and _one_error(err) == "error: interrupted"


def test_no_command_prints_help_on_stderr_exit_2(cli):
    code, out, err = cli()
    assert code == 2 and out == "" and "usage: frfdecouple" in err


def _commands() -> list[str]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


@pytest.mark.parametrize("command", ["", *_commands()])
def test_every_help_has_examples_and_exit_statuses(command, cli):
    code, out, err = cli(*([command] if command else []), "--help")
    assert code == 0 and err == ""
    assert "examples:\n  frfdecouple " in out
    assert "exit status:\n  0  success\n  1  unexpected failure" in out
    assert "-q, --quiet" in out and "--debug" in out


def test_import_is_light():
    code = ("import sys, frfdecouple.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('scipy.optimize', 'matplotlib', 'scipy.signal', "
            "'scipy.stats', 'h5py') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip() == "[]"
