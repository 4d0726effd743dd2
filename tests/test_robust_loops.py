"""robust_decouple(criterion="loops", bandwidth=...): a control-relevant choice (issue 14).

Each candidate's score is checked against check_loops on design_loops of the
candidate's own decoupling, and the choice against every other candidate.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _loops_models import planted_3x3

import frfdecouple as fd
from frfdecouple.control import loops_score
from frfdecouple.decoupling import Candidate


def _apply(frf: fd.FRF, c: Candidate) -> fd.Decoupling:
    with warnings.catch_warnings():  # a candidate may be less dominant than the raw plant
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        return fd.apply(frf, c.Ty, c.Tu)


def _margins(frf: fd.FRF, res: fd.RobustResult, bw: float) -> dict[str, tuple[bool, float]]:
    out = {}
    for c in res.candidates:
        if c.admissible:
            chk = fd.check_loops(frf, fd.design_loops(_apply(frf, c), bw))
            out[c.name] = (chk.certified, chk.worst_margin)
    return out


@pytest.fixture(scope="module")
def planted() -> fd.FRF:
    return planted_3x3(0.3).frf(np.geomspace(0.1, 300.0, 1500))


def test_the_chosen_candidate_certifies_with_the_largest_margin(planted) -> None:
    res = fd.robust_decouple(planted, criterion="loops", bandwidth=3.0, restarts=0)
    m = _margins(planted, res, 3.0)
    certified, margin = m[res.chosen]
    assert certified
    assert all(margin >= other - 1e-9 for _, other in m.values())
    # the raw plant certifies too, with a smaller margin: the choice is not the identity
    assert m["identity"][0] and m["identity"][1] < margin - 0.1
    # a candidate that does not certify exists (the choice is not trivial)
    assert any(not ok for ok, _ in m.values())
    notes = res.best.diagnostics.notes
    assert "by its loops at 3 Hz: certified" in notes[0]
    assert any(f"{res.chosen} was kept by the loops of design_loops at 3 Hz" in n for n in notes)
    assert any("direct refinement" in n and "scored by its loops" in n for n in notes)
    assert res.best.options["criterion"] == "loops" and res.best.options["bandwidth"] == 3.0
    assert res.table().splitlines()[0].startswith("candidates (loops at 3 Hz: rho(E T~) over")


def test_scores_match_check_loops_on_each_candidate(planted) -> None:
    res = fd.robust_decouple(planted, criterion="loops", bandwidth=3.0, restarts=0,
                             classical=True)
    for c in res.candidates:
        if not c.admissible:
            continue
        d = _apply(planted, c)
        sc = loops_score(planted.freq, d.decoupled.H, 3.0)
        chk = fd.check_loops(planted, fd.design_loops(d, 3.0))
        assert sc.certified == chk.certified, c.name
        assert sc.worst_margin == pytest.approx(chk.worst_margin, abs=1e-9), c.name


def test_without_a_certifying_candidate_the_largest_smallest_margin_is_kept() -> None:
    frf = fd.examples.realistic_plant("coupled", seed=0)
    frf = frf if isinstance(frf, fd.FRF) else frf.frf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fd.robust_decouple(frf, criterion="loops", bandwidth=5.0, restarts=0)
    m = _margins(frf, res, 5.0)
    assert not any(ok for ok, _ in m.values())
    assert m[res.chosen][1] == pytest.approx(max(v for _, v in m.values()), abs=1e-9)
    assert any(n.startswith("no candidate certifies") for n in res.best.diagnostics.notes)


def test_loops_criterion_errors(planted) -> None:
    with pytest.raises(ValueError, match=r"criterion='loops' needs bandwidth="):
        fd.robust_decouple(planted, criterion="loops")
    with pytest.raises(ValueError, match=r"bandwidth is used only with criterion='loops'"):
        fd.robust_decouple(planted, bandwidth=3.0)
    with pytest.raises(ValueError, match=r"bandwidth = 1000 Hz lies outside the grid"):
        fd.robust_decouple(planted, criterion="loops", bandwidth=1000.0)
    with pytest.raises(ValueError, match="bandwidth"):
        fd.robust_decouple(planted, criterion="loops", bandwidth=-1.0)
    with pytest.raises(TypeError, match="bandwidth"):
        fd.robust_decouple(planted, criterion="loops", bandwidth="3 Hz")
    with pytest.raises(ValueError, match=r"criterion must be one of \[.*'loops'\]"):
        fd.robust_decouple(planted, criterion="margin")
