"""``frfdecouple loops``: the table, the verdict, the outputs, the exit statuses (in-process)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.cli import main


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("loops_cli")
    ex = fd.examples.paper_example(n_freq=800)
    fd.save(ex.frf, tmp / "plant.npz")
    fd.apply(ex.frf, ex.Ty, ex.Tu).save(tmp / "result.json")
    return tmp


def test_loops_writes_everything(files, capsys) -> None:
    t = files
    argv = ["loops", str(t / "plant.npz"), "--result", str(t / "result.json"), "--bandwidth",
            "20", "--plot", str(t / "l.png"), "--json", str(t / "l.json"), "--controllers",
            str(t / "ctrl.json"), "--force"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "Verdict: certified" in out and "crossover Hz" in out
    rep = json.loads((t / "l.json").read_text())
    assert rep["verdict"] == "certified" and rep["stable"] is True
    assert [round(c["crossover_hz"], 1) for c in rep["channels"]] == [20.0, 20.0]
    ctrl = json.loads((t / "ctrl.json").read_text())
    assert np.shape(ctrl["input_transform"]) == (2, 2)
    assert np.shape(ctrl["output_transform"]) == (2, 2)
    # the JSON coefficients give back the library's controller
    des = fd.design_loops(fd.load_decoupling(t / "result.json").apply(fd.load(t / "plant.npz")),
                          20.0)
    for c, d in zip(ctrl["channels"], des.controllers, strict=True):
        np.testing.assert_allclose(c["num"], d.num)
        np.testing.assert_allclose(c["den"], d.den)
    rows = list(csv.reader((t / "ctrl.csv").open()))
    assert rows[0][0] == "channel" and rows[1][0] == "c1" and rows[2][0] == "c2"
    np.testing.assert_allclose([float(v) for v in rows[1][8].split()], des.controllers[0].num)
    assert (t / "l.png").stat().st_size > 10_000


def test_unstable_is_a_result_not_an_error(files, capsys) -> None:
    t = files
    argv = ["loops", str(t / "plant.npz"), "--result", str(t / "result.json"), "--bandwidth",
            "20", "--rhp-poles", "1"]
    assert main(argv) == 0
    assert "Verdict: unstable" in capsys.readouterr().out


def test_digital_per_channel(files, capsys) -> None:
    t = files
    argv = ["loops", str(t / "plant.npz"), "--result", str(t / "result.json"), "--bandwidth",
            "15", "20", "--sample-time", "0.0002", "--kind", "pid"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "digital, Ts = 0.0002 s" in out


@pytest.mark.parametrize("extra, match", [
    (["--bandwidth", "1", "2", "3"], "one per decoupled channel"),
    (["--bandwidth", "20", "--phase-margin", "100"], "phase_margin must lie"),
    (["--bandwidth", "20", "--result", "missing.json"], "no such file"),
    (["--bandwidth", "20", "--rhp-poles", "-1"], "open_loop_rhp_poles must be >= 0"),
])
def test_loops_errors(files, capsys, extra, match) -> None:
    t = files
    argv = ["loops", str(t / "plant.npz"), "--result", str(t / "result.json"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err


@pytest.mark.slow
def test_report_gains_a_loops_section(tmp_path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    ex = fd.examples.paper_example(n_freq=400)
    out = tmp_path / "r.html"
    fd.report(ex.frf, out, methods=("static", "none"), bandwidth=20.0)
    page = out.read_text()
    assert 'id="loops"' in page and "Independent loops" in page
    assert page.count("data:image/png;base64,") == 6  # the five plots and the loops figure
    plain = tmp_path / "p.html"
    fd.report(ex.frf, plain, methods=("static", "none"))
    assert 'id="loops"' not in plain.read_text()


def test_decouple_searches_by_the_loops_criterion(files, cli) -> None:
    """``decouple --criterion loops --bandwidth 20`` is robust_decouple(criterion="loops",
    bandwidth=20): the same chosen candidate and transforms as the library call."""
    t = files
    res = cli("decouple", t / "plant.npz", "--band", 1, 60, "--criterion", "loops",
              "--bandwidth", 20, "--json", t / "robust_loops.json", "--force")
    assert res.returncode == 0, res.stderr
    frf = fd.load(t / "plant.npz")
    lib = fd.robust_decouple(frf, band=(1.0, 60.0), criterion="loops", bandwidth=20.0)
    saved = fd.load_decoupling(t / "robust_loops.json")
    assert saved.options["chosen"] == lib.chosen
    np.testing.assert_array_equal(saved.Ty, lib.best.Ty)
    np.testing.assert_array_equal(saved.Tu, lib.best.Tu)
    assert "loops" in res.stdout  # the candidate table names its criterion


@pytest.mark.parametrize("extra, match", [
    (["--criterion", "loops"], "--criterion loops needs --bandwidth HZ"),
    (["--criterion", "bogus"], "criterion must be one of"),
    (["--bandwidth", "20"], "--bandwidth is used only with --criterion loops"),
    (["--method", "tensor", "--criterion", "loops", "--bandwidth", "20"], "need --method robust"),
    (["--blocks", "1,1", "--criterion", "loops", "--bandwidth", "20"],
     "do not combine with --sets or --blocks"),
])
def test_decouple_criterion_errors(files, cli, extra, match) -> None:
    res = cli("decouple", files / "plant.npz", *extra)
    assert res.returncode == 2
    assert match in res.stderr and res.stderr.count("error:") == 1
