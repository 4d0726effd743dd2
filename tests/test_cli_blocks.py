"""``frfdecouple decouple PLANT --blocks 2,1,1`` and ``--blocks auto``, in-process through main."""

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.cli import main
from frfdecouple.examples import planted_block_system


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=200, noise=1e-4, seed=4)
    path = tmp_path_factory.mktemp("in") / "plant.npz"
    fd.save(p.frf, path)
    return p, path


def test_given_blocks_write_every_output(plant, tmp_path, capsys):
    p, path = plant
    out = tmp_path / "r.json"
    code = main(["decouple", str(path), "--blocks", "2,1,1", "--json", str(out),
                 "--transforms", str(tmp_path / "ax"), "--decoupled", str(tmp_path / "dec.npz")])
    cap = capsys.readouterr()
    assert code == 0
    assert cap.out.startswith("Block decoupling (btd): 4 outputs x 4 inputs -> blocks (2, 1, 1)")
    assert f"wrote {out}" in cap.err
    rec = fd.load_block_decoupling(out)
    assert rec.blocks == (2, 1, 1)
    assert p.largest_angle(rec.Ty, rec.Tu, rec.blocks) < 1e-2
    assert np.array_equal(fd.load_transforms(tmp_path / "ax")[1], rec.Tu)
    assert fd.load(tmp_path / "dec.npz").H.shape == (4, 4, 200)


@pytest.mark.slow
def test_plot_outlines_the_blocks(plant, tmp_path, capsys):
    _, path = plant
    assert main(["decouple", str(path), "--blocks", "2,1,1", "--plot", str(tmp_path / "b.png")]
                ) == 0
    assert (tmp_path / "b.png").stat().st_size > 10_000
    assert f"wrote {tmp_path / 'b.png'}" in capsys.readouterr().err


def test_auto_prints_the_suggestion_then_the_fit(plant, capsys):
    _, path = plant
    assert main(["decouple", str(path), "--blocks", "auto"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("suggested blocks (2, 1, 1)")
    assert "Block decoupling (btd)" in out and "<- proposed" in out


@pytest.mark.parametrize("args, match", [
    (["--blocks", "2,x"], "--blocks must be 'auto' or block sizes"),
    (["--blocks", "2,0,1"], "whole numbers >= 1"),
    (["--blocks", "3,2"], r"sum 5 > min\(n_out, n_in\) = 4"),
    (["--blocks", "2,1,1", "--rank", "3"], "--rank does not apply with --blocks"),
])
def test_errors_are_one_line_exit_2(plant, args, match, capsys):
    import re

    _, path = plant
    assert main(["decouple", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and err.count("\n") == 1
