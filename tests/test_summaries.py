"""Every public result type has a readable ``summary()`` (the brief's convention).

Each test builds the result from a case whose answer is known and checks that the text
states it (not just that some text exists).
"""

from __future__ import annotations

import re

import numpy as np

import frfdecouple as fd
from frfdecouple.examples import paper_example, planted_sets, planted_system


def test_cpd_result_summary_states_the_fit() -> None:
    p = planted_system(3, 3, 60, noise=0.0, seed=0)
    H = np.asarray(p.frf.H)
    res = fd.cpd(np.concatenate([H.real, H.imag], axis=2), 3)
    text = res.summary()
    assert text == str(res)
    assert text.startswith("CPD rank 3 of a 3x3x120 tensor")
    err = float(re.search(r"relative error ([0-9.e+-]+)", text).group(1))
    assert err < 1e-10  # exact planted data


def test_btd_result_summary_states_the_blocks() -> None:
    rng = np.random.default_rng(0)
    A = np.linalg.qr(rng.standard_normal((4, 4)))[0]
    B = np.linalg.qr(rng.standard_normal((4, 4)))[0]
    D1 = rng.standard_normal((2, 2, 30))
    D2 = rng.standard_normal((2, 2, 30))
    X = (np.einsum("ia,jb,abk->ijk", A[:, :2], B[:, :2], D1, optimize=True)
         + np.einsum("ia,jb,abk->ijk", A[:, 2:], B[:, 2:], D2, optimize=True))
    res = fd.btd(X, (2, 2))
    text = res.summary()
    assert text == str(res) and "(2, 2)" in text and "4x4" in text


def test_comparison_summary_names_the_best_method() -> None:
    frf = paper_example(n_freq=200).frf
    c = fd.compare(frf, methods=("tensor", "none"))
    text = c.summary()
    assert text == str(c)
    assert "best: tensor" in text  # the published plant is exactly CPD-decouplable


def test_set_results_summaries() -> None:
    p = planted_sets(2, seed=0)
    c = fd.compare_sets(p.frfs, methods=("sets", "none"))
    assert c.summary() == str(c) and "sets" in c.summary() and "none" in c.summary()
    r = fd.robust_decouple_sets(p.frfs, band=(3, 90), strategies=("none",), classical=False,
                                refine=False, nominal_search=False)
    assert r.summary() == str(r) and r.chosen in r.summary()


def test_siso_controller_summary_gives_corners_and_refusals() -> None:
    frf = paper_example(n_freq=400).frf
    d = fd.decouple(frf)
    des = fd.design_loops(d, 20.0)
    c1 = des.controllers[0]
    line = c1.summary()
    assert line.startswith("c1: lead_lag at 20 Hz, gain ")
    assert f"{c1.gain:.4g}" in line
    if c1.integrator_freq is not None:
        assert f"integrator {c1.integrator_freq:.4g} Hz" in line
    refused = fd.design_loops(d, 5000.0).controllers[0]
    assert not refused.feasible
    assert "refused (loop left open)" in refused.summary()
    assert refused.reason in refused.summary()


def test_interaction_summary_summary_states_the_dominance() -> None:
    # a diagonal plant: rho(|E|) = 0 at every frequency, dominant everywhere
    freq = np.linspace(1.0, 50.0, 30)
    H = np.zeros((3, 3, 30), dtype=complex)
    for i in range(3):
        H[i, i] = 1.0 / (1.0 + 1j * freq / (5.0 * (i + 1)))
    s = fd.interaction_summary(fd.FRF(freq, H))
    text = s.summary()
    assert text == str(s)
    assert "30 frequencies, 1-50 Hz" in text
    assert "at 100.0% of the frequencies" in text
