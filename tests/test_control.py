"""The control layer's array core: the certificate radius and the loop score."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple.control import certificate_radius, design_channels, loops_score


def test_certificate_radius_known_2x2() -> None:
    # (E T~)_12 = l12 / (1 + l22), (E T~)_21 = l21 / (1 + l11): rho = sqrt(|product|)
    G = np.array([[2.0, 0.4], [0.9, 1.0]], complex)[:, :, None]
    k = np.array([[1.5], [3.0]])
    lam = G[:, :, 0] * k[:, 0][None, :]
    want = np.sqrt(abs(lam[0, 1] / (1 + lam[1, 1]) * lam[1, 0] / (1 + lam[0, 0])))
    np.testing.assert_allclose(certificate_radius(G, k), [want], rtol=1e-12)


def test_certificate_radius_is_inf_where_a_loop_is_singular() -> None:
    G = np.array([[1.0, 0.1], [0.1, 1.0]], complex)[:, :, None]
    assert certificate_radius(G, np.array([[-1.0], [1.0]]))[0] == np.inf


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.lists(st.floats(0.01, 100.0), min_size=6, max_size=6))
def test_the_score_is_invariant_to_channel_scaling(seed: int, d: list[float]) -> None:
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.1, 100.0, 300)
    g = 1.0 / (1 + 2j * np.pi * f / 5.0) ** 2
    G = (np.eye(3) + 0.2 * rng.uniform(-1, 1, (3, 3)))[:, :, None] * g
    D1, D2 = np.diag(d[:3]), np.diag(d[3:])
    a = loops_score(f, G, 2.0, with_radius=True)
    b = loops_score(f, np.einsum("ij,jkf,kl->ilf", D1, G, D2, optimize=True), 2.0,
                    with_radius=True)
    assert a[0].certified == b[0].certified
    np.testing.assert_allclose(b[1], a[1], rtol=1e-7, atol=1e-12)


def test_a_refused_loop_does_not_certify() -> None:
    f = np.geomspace(0.1, 100.0, 300)
    g = 1.0 / (1 + 2j * np.pi * f / 5.0) ** 2
    G = np.eye(2)[:, :, None] * g
    s = loops_score(f, G, 500.0)  # outside the grid: refused
    assert not s.certified and "refused" in s.reason
    d = design_channels(f, np.einsum("iif->if", G), np.array([500.0, 500.0]))
    assert not any(c.feasible for c in d.controllers)
    assert np.all(d.k == 0)


def test_known_certificate_margin() -> None:
    f = np.geomspace(0.1, 100.0, 400)
    g = 1.0 / (1 + 2j * np.pi * f / 5.0) ** 2
    G = np.array([[g, 0.1 * g], [0.1 * g, g]])
    s, rho = loops_score(f, G, 2.0, with_radius=True)
    d = design_channels(f, np.einsum("iif->if", G), np.array([2.0, 2.0]))
    t = g * d.k[0] / (1 + g * d.k[0])  # both channels equal: rho(E T~) = 0.1 |t~|
    np.testing.assert_allclose(rho, 0.1 * np.abs(t), rtol=1e-10)
    assert s.certified and s.worst_margin == pytest.approx(1 - 0.1 * np.abs(t).max())
