"""Hand-edited diagonal result files: refused naming the file and the key, as the block
result reader refuses them (the blocks helper's found-not-fixed item, session 15).

Before, each of these loaded: a band ``[5, 1]``, ``["nan", 5]`` or ``[-5, 5]`` (``apply``
then refused it without naming the file), a ``method`` of 3, a ``true`` in ``Ty`` (read as
1.0) and a complex ``Ty`` in an NPZ file (its real part taken, with a ComplexWarning).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import paper_example


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    frf = paper_example(n_freq=100).frf
    d = fd.decouple(frf, band=(1.0, 100.0))
    folder = tmp_path_factory.mktemp("results")
    d.save(folder / "r.json")
    d.save(folder / "r.npz")
    return folder, json.loads((folder / "r.json").read_text())


@pytest.mark.parametrize(("key", "value", "match"), [
    ("band", [5, 1], r"band must be \[low, high\] in Hz with 0 <= low < high"),
    ("band", ["nan", 5], "both finite"),
    ("band", [-5, 5], "0 <= low < high"),
    ("method", 3, "'method' must be a string, got '3'"),
    ("method", None, "'method' must be a string, got 'None'"),
    ("Ty", [[True, 0.5], [0.2, 1.0]], "Ty must hold real numbers, got booleans"),
])
def test_an_edited_json_result_is_refused_naming_the_file(
        saved: tuple[Path, dict[str, Any]], tmp_path: Path, key: str, value: Any,
        match: str) -> None:
    folder, raw = saved
    edited = {**raw, key: value}
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(edited))
    with pytest.raises(ValueError, match=match) as info:
        fd.load_decoupling(path)
    assert "edited.json" in str(info.value)


def test_a_complex_transform_in_an_npz_result_is_refused(
        saved: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    folder, _ = saved
    with np.load(folder / "r.npz") as z:
        arrays = dict(z)
    arrays["Ty"] = arrays["Ty"] + 1j
    np.savez(tmp_path / "c.npz", **arrays)
    with pytest.raises(ValueError, match=r"c\.npz'.*Ty must hold real numbers, got complex128"):
        fd.load_decoupling(tmp_path / "c.npz")


def test_the_saved_files_still_load_with_their_band(
        saved: tuple[Path, dict[str, Any]]) -> None:
    folder, _ = saved
    for name in ("r.json", "r.npz"):
        assert fd.load_decoupling(folder / name).band == (1.0, 100.0)
