"""The CLI's demo and decouple commands: the entry point once through a subprocess, the rest
in-process through ``main`` (the ``cli`` fixture of ``conftest.py``: the same code, faster)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from frfdecouple.examples import paper_example


@pytest.fixture(scope="module")
def npz(tmp_path_factory):
    p = tmp_path_factory.mktemp("in") / "paper.npz"
    ex = paper_example(n_freq=300)
    np.savez(p, freq=ex.frf.freq, H=ex.frf.H)
    return p


def test_entry_point_help_and_error_line(tmp_path):
    # the one subprocess test: `python -m frfdecouple` runs main, exit status and streams
    def run(*args):
        return subprocess.run([sys.executable, "-m", "frfdecouple", *args], capture_output=True,
                              text=True, timeout=300)

    r = run("--help")
    assert r.returncode == 0 and r.stderr == ""
    for cmd in ("demo", "decouple", "export", "analyze", "compare", "report", "estimate",
                "experiment"):
        assert f"\n    {cmd} " in r.stdout
    r = run("decouple", str(tmp_path / "missing.npz"))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == f"error: FRF file {str(tmp_path / 'missing.npz')!r} does not exist\n"


@pytest.mark.slow
def test_decouple_writes_json_and_plot(npz, tmp_path, cli):
    out, png = tmp_path / "r.json", tmp_path / "b.png"
    r = cli("decouple", str(npz), "--method", "tensor", "--json", str(out), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert "Ty =" in r.stdout and "wrote" not in r.stdout
    assert r.stderr == f"wrote {out}\nwrote {png}\n"
    data = json.loads(out.read_text())
    assert data["rank"] == 2 and np.array(data["Ty"]).shape == (2, 2)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_decouple_options_recorded(npz, tmp_path, cli):
    out = tmp_path / "r.json"
    r = cli("decouple", str(npz), "--method", "tensor", "--band", "1", "300", "--integrator", "1",
            "--butter", "5", "0.5", "60", "--json", str(out))
    assert r.returncode == 0, r.stderr
    opts = json.loads(out.read_text())["options"]
    assert opts["band"] == [1.0, 300.0] and opts["integrator"] == 1
    assert "Butterworth" in opts["weighting"]


def test_refuses_to_overwrite_without_force(npz, tmp_path, cli):
    out = tmp_path / "r.json"
    out.write_text("keep me")
    r = cli("decouple", str(npz), "--method", "tensor", "--json", str(out))
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "--force" in r.stderr
    assert out.read_text() == "keep me"
    r = cli("decouple", str(npz), "--method", "tensor", "--json", str(out), "--force")
    assert r.returncode == 0 and json.loads(out.read_text())["rank"] == 2


@pytest.mark.parametrize(
    "args, match",
    [
        (["decouple", "missing.npz"], "does not exist"),
        (["decouple", "{npz}", "--rank", "3"], "rank must be <= 2"),
        (["decouple", "{npz}", "--rank", "two"], "invalid int value"),
        (["decouple", "{npz}", "--band", "5000", "6000"], "outside the data"),
        (["decouple", "{npz}", "--butter", "5", "60", "0.5"], "0 < low < high"),
        (["decouple", "{npz}", "--butter", "2.5", "1", "10"], "whole number"),
        (["decouple", "{npz}", "--json", "{tmp}/nofolder/r.json"], "does not exist"),
        (["decouple", "{npz}", "--json", "{npz}", "--force"], "same file as the input"),
        (["decouple", "{npz}", "--json", "{tmp}/r.txt"], "must end in .json"),
        (["decouple", "{nan}"], "non-finite"),
        (["decouple", "{bad}"], "no array 'H'"),
        (["nonsense"], "invalid choice"),
        (["decouple"], "required"),
    ],
)
def test_cli_errors(args, match, npz, tmp_path, cli):
    nan = tmp_path / "nan.npz"
    ex = paper_example(n_freq=20)
    H = ex.frf.H.copy()
    H[0, 0, 3] = np.nan
    np.savez(nan, freq=ex.frf.freq, H=H)
    bad = tmp_path / "bad.npz"
    np.savez(bad, freq=ex.frf.freq, G=ex.frf.H)
    argv = [a.format(npz=npz, tmp=tmp_path, nan=nan, bad=bad) for a in args]
    r = cli(*argv)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert match in lines[0] and r.stdout == ""
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "nofolder").exists()


@pytest.mark.slow
def test_demo_quick(tmp_path, cli):
    out = tmp_path / "demo"
    r = cli("demo", "--quick", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "paper_bode.png").exists() and (out / "paper_result.json").exists()
    assert (out / "paper_loops.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Independent loops" in (out / "paper_report.html").read_text(encoding="utf-8")
    assert "congruence with the published Ty" in r.stdout
    # the demo owns its folder: a second run replaces its files
    r = cli("demo", "--quick", "-o", str(out))
    assert r.returncode == 0, r.stderr


def test_demo_refuses_foreign_folder(tmp_path, cli):
    (tmp_path / "mine.txt").write_text("x")
    r = cli("demo", "--quick", "-o", str(tmp_path))
    assert r.returncode == 2 and "was not made by the demo" in r.stderr
    assert (tmp_path / "mine.txt").exists()


def test_decouple_method_cpd_is_the_tensor_method_with_a_deprecation_note(npz, tmp_path, cli):
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    assert cli("-q", "decouple", str(npz), "--method", "tensor", "--json", str(new)).returncode == 0
    r = cli("decouple", str(npz), "--method", "cpd", "--json", str(old))
    assert r.returncode == 0, r.stderr
    note = "warning: --method cpd is deprecated: it is now --method tensor"
    assert r.stderr.splitlines()[0] == note
    a, b = json.loads(old.read_text()), json.loads(new.read_text())
    assert a["method"] == b["method"] == "tensor" and a["Ty"] == b["Ty"] and a["Tu"] == b["Tu"]
