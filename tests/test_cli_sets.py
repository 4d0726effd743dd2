"""CLI: ``frfdecouple batch`` and ``frfdecouple decouple ... --sets`` (issue 15)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.cli import main
from frfdecouple.examples import planted_sets, planted_system


@pytest.fixture(scope="module")
def set_files(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    d = tmp_path_factory.mktemp("sets")
    out = []
    for k, frf in enumerate(planted_sets(3, seed=0).frfs):
        p = d / f"op{k}.npz"
        fd.save(frf, p)
        out.append(str(p))
    return out


@pytest.fixture()
def plant_dir(tmp_path: Path) -> Path:
    d = tmp_path / "in"
    d.mkdir()
    for k in range(2):
        fd.save(planted_system(2, n_freq=200, noise=0.01, seed=k).frf, d / f"p{k}.npz")
    return d


def test_batch_local_serial(plant_dir: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "res"
    assert main(["batch", str(plant_dir / "*.npz"), "--out", str(out), "--method", "cpd",
                 "--workers", "0"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["p0.json", "p1.json", "summary.csv"]
    printed = capsys.readouterr().out
    assert "med after" in printed and "p0.npz" in printed
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [Path(r["item"]).name for r in rows] == ["p0.npz", "p1.npz"]
    data = json.loads((out / "p1.json").read_text())
    direct = fd.decouple_many([str(plant_dir / "p1.npz")], method="tensor", max_workers=0)[0]
    assert np.array_equal(np.array(data["Ty"]), direct.decoupling.Ty)
    # never overwrite without --force
    assert main(["batch", str(plant_dir / "*.npz"), "--out", str(out), "--method", "cpd",
                 "--workers", "0"]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["batch", str(plant_dir / "*.npz"), "--out", str(out), "--method", "cpd",
                 "--workers", "0", "--force"]) == 0


def test_batch_corrupt_file_gives_an_error_line(plant_dir: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (plant_dir / "bad.npz").write_bytes(b"not an npz")
    out = tmp_path / "res"
    code = main(["batch", str(plant_dir / "*.npz"), "--out", str(out), "--method", "cpd",
                 "--workers", "0"])
    assert code == 2
    assert "1 of 3 files failed" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["p0.json", "p1.json", "summary.csv"]
    rows = {Path(r["item"]).name: r for r in csv.DictReader((out / "summary.csv").open())}
    assert rows["bad.npz"]["error"] and not rows["p0.npz"]["error"]


@pytest.mark.parametrize("argv, message", [
    (["batch", "nowhere/*.npz", "--out", "o"], "no file matches 'nowhere/*.npz'"),
    (["batch", "missing.npz", "--out", "o"], "FRF file 'missing.npz' does not exist"),
])
def test_batch_input_errors(argv: list[str], message: str, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_batch_unreachable_scheduler(plant_dir: Path, tmp_path: Path, capsys,  # type: ignore[no-untyped-def]
                                     monkeypatch) -> None:
    pytest.importorskip("distributed")
    import frfdecouple.cli._batch as cb

    monkeypatch.setattr(cb, "SCHEDULER_TIMEOUT", 1)
    code = main(["batch", str(plant_dir / "p0.npz"), "--out", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:1"])
    assert code == 2
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_batch_same_stem_refused(plant_dir: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    other = tmp_path / "other"
    other.mkdir()
    fd.save(planted_system(2, n_freq=50, seed=3).frf, other / "p0.npz")
    assert main(["batch", str(plant_dir / "p0.npz"), str(other / "p0.npz"), "--out",
                 str(tmp_path / "o")]) == 2
    assert "would both write" in capsys.readouterr().err


def test_decouple_sets_cli(set_files: list[str], tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    js, png = tmp_path / "sets.json", tmp_path / "sets.png"
    assert main(["decouple", *set_files, "--sets", "--method", "cpd", "--json", str(js),
                 "--plot", str(png), "--transforms", str(tmp_path / "axis")]) == 0
    out = capsys.readouterr().out
    assert "SetDecoupling (sets): 3 sets" in out and "op2" in out
    data = json.loads(js.read_text())
    direct = fd.decouple_sets([fd.load(f) for f in set_files])
    assert np.array_equal(np.array(data["Ty"]), direct.Ty)
    assert png.stat().st_size > 0
    Ty, Tu = fd.load_transforms(tmp_path / "axis")
    assert np.array_equal(Ty, direct.Ty) and np.array_equal(Tu, direct.Tu)


def test_decouple_sets_cli_robust(set_files: list[str], capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["decouple", *set_files, "--sets", "--band", "3", "90"]) == 0
    out = capsys.readouterr().out
    assert "nominal/robust" in out and "SetDecoupling (robust_sets)" in out


def test_decouple_several_files_need_sets(set_files: list[str], capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["decouple", *set_files[:2]]) == 2
    assert "pass --sets" in capsys.readouterr().err
    assert main(["decouple", *set_files[:2], "--sets", "--decoupled", "x.npz"]) == 2
    assert "--decoupled writes one plant" in capsys.readouterr().err


def test_sets_json_feeds_export_and_loops(set_files: list[str], tmp_path: Path,  # type: ignore[no-untyped-def]
                                          capsys) -> None:
    """``decouple --sets --json`` wrote a file that ``export`` and ``loops --result`` refused
    (no loader for the sets format): both take it now, with the common transforms."""
    js = tmp_path / "sets.json"
    assert main(["-q", "decouple", *set_files, "--sets", "--method", "tensor", "--json",
                 str(js)]) == 0
    assert main(["-q", "export", str(js), str(tmp_path / "axis")]) == 0
    Ty, Tu = fd.load_transforms(tmp_path / "axis")
    data = json.loads(js.read_text())
    assert np.array_equal(Ty, np.array(data["Ty"])) and np.array_equal(Tu, np.array(data["Tu"]))
    assert main(["-q", "loops", set_files[0], "--result", str(js), "--bandwidth", "2"]) == 0
    capsys.readouterr()


def test_batch_force_removes_a_failed_files_earlier_result(plant_dir: Path, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                           capsys) -> None:
    """A file that decoupled in an earlier run and fails now left that run's JSON beside this
    run's error line (the help says a failed file gets no JSON); --force now removes it."""
    folder = tmp_path / "plants"
    folder.mkdir()
    for p in sorted(plant_dir.glob("p*.npz")):
        (folder / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "res"
    args = ["batch", str(folder / "*.npz"), "--out", str(out), "--method", "tensor",
            "--workers", "0", "--force"]
    assert main(args) == 0
    assert (out / "p0.json").is_file()
    (folder / "p0.npz").write_bytes(b"not an npz any more")
    assert main(args) == 2
    assert sorted(p.name for p in out.iterdir()) == ["p1.json", "summary.csv"]
    capsys.readouterr()
