"""The exported inverses are the ones that form the result's decoupled plant, and a block
result given to the diagonal reader says where it is read (session 15).

``export_transforms`` wrote ``np.linalg.pinv`` of each transform. For a block result of a
plant whose channels are in units far apart that is not the inverse that forms its
decoupled plant (``block_inverses``), and it lost the small channel (off-block energy 1.1
through the exported matrices). ``load_decoupling`` of a block result said only that it was
not a result file.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import paper_example, planted_block_system


def test_exported_inverses_of_a_block_result_in_units_far_apart(tmp_path: Path) -> None:
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=150, seed=3)
    frf = fd.FRF(p.frf.freq, p.frf.H * np.array([1.0, 1e15, 1.0, 1.0])[:, None, None])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = fd.decouple_blocks(frf, (2, 1, 1))
    fd.export_transforms(d, tmp_path / "b")
    Py = np.loadtxt(tmp_path / "b_Ty_pinv.csv", delimiter=",", skiprows=2, usecols=range(1, 5))
    Pu = np.loadtxt(tmp_path / "b_Tu_pinv.csv", delimiter=",", skiprows=2, usecols=range(1, 5))
    assert np.array_equal(Py, d.output_transform) and np.array_equal(Pu, d.input_transform)
    G = np.einsum("ab,bcf,cd->adf", Py, frf.H, Pu, optimize=True)
    off = fd.offblock_energy(fd.FRF(frf.freq, G), (2, 1, 1))
    assert off.max() < 1e-12


def test_exported_inverses_of_an_ordinary_result_are_pinv(tmp_path: Path) -> None:
    d = fd.decouple(paper_example(n_freq=100).frf)
    fd.export_transforms(d, tmp_path / "a")
    Py = np.loadtxt(tmp_path / "a_Ty_pinv.csv", delimiter=",", skiprows=2, usecols=(1, 2))
    assert np.array_equal(Py, np.linalg.pinv(d.Ty))


def test_a_block_result_given_to_load_decoupling_says_where_it_is_read(tmp_path: Path) -> None:
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=100, seed=0)
    fd.decouple_blocks(p.frf, (2, 1, 1)).save(tmp_path / "block.json")
    with pytest.raises(ValueError, match=r"block\.json' is a block result .* read it with "
                                         r"load_block_decoupling"):
        fd.load_decoupling(tmp_path / "block.json")
