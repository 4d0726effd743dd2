"""The FRF container: construction, validation, immutability, sub-bands."""

import numpy as np
import pytest

from frfdecouple import FRF

F = np.linspace(1.0, 10.0, 10)
H = np.ones((2, 3, 10), dtype=complex)


def test_properties():
    frf = FRF(F, H, inputs=["a", "b", "c"], outputs=["x", "y"])
    assert (frf.n_out, frf.n_in, frf.n_freq) == (2, 3, 10)
    np.testing.assert_allclose(frf.omega, 2 * np.pi * F, rtol=0, atol=0)
    assert frf.inputs == ("a", "b", "c") and frf.outputs == ("x", "y")
    assert "2 outputs x 3 inputs" in repr(frf)


def test_default_names_and_zero_hz_accepted():
    f = np.arange(5.0)  # a 0 Hz bin is legitimate data
    frf = FRF(f, np.ones((1, 1, 5)))
    assert frf.inputs == ("u1",) and frf.outputs == ("y1",)
    assert frf.freq[0] == 0.0


def test_band_edges_inclusive():
    frf = FRF(F, H)
    b = frf.band(2.0, 5.0)
    np.testing.assert_array_equal(b.freq, [2.0, 3.0, 4.0, 5.0])
    assert b.H.shape == (2, 3, 4)


def test_immutable():
    frf = FRF(F, H)
    with pytest.raises(ValueError, match="read-only"):
        frf.H[0, 0, 0] = 2.0
    with pytest.raises(AttributeError, match="immutable"):
        frf.freq = F  # type: ignore[misc]


def test_input_is_copied():
    h = H.copy()
    frf = FRF(F, h)
    h[0, 0, 0] = 5.0
    assert frf.H[0, 0, 0] == 1.0


def test_std_and_coherence():
    frf = FRF(F, H, std=0.1 * np.ones(H.shape), coherence=np.ones((2, 10)))
    sub = frf.band(3, 4)
    assert sub.std.shape == (2, 3, 2) and sub.coherence.shape == (2, 2)


def test_replace():
    frf = FRF(F, H)
    g = frf.replace(inputs=["p", "q", "r"])
    assert g.inputs == ("p", "q", "r") and g == frf.replace(inputs=["p", "q", "r"])
    with pytest.raises(TypeError, match="unknown field"):
        frf.replace(colour="red")


@pytest.mark.parametrize(
    "freq, h, kwargs, exc, match",
    [
        (F, H[:, 0, :], {}, ValueError, "2-D array is ambiguous"),
        (F, H[0, 0, :], {}, ValueError, "must be 3-D"),
        (F[:-1], H, {}, ValueError, "has 10 frequencies on its last axis but freq has 9"),
        (np.r_[np.nan, F[1:]], H, {}, ValueError, "non-finite"),
        (F, np.where(np.arange(10) == 3, np.inf, 1.0) * np.ones((2, 3, 1)), {}, ValueError,
         "non-finite"),
        (np.r_[-1.0, F[1:]], H, {}, ValueError, "non-negative"),
        (np.r_[F[:5], F[4], F[6:]], H, {}, ValueError, "duplicate"),
        (F[::-1], H, {}, ValueError, "decreasing"),
        (F.reshape(2, 5), H, {}, ValueError, "freq must be 1-D"),
        (F, H, {"inputs": ["a"]}, ValueError, "inputs must have 3 names"),
        (F, H, {"outputs": ["a", "b", "c"]}, ValueError, "outputs must have 2 names"),
        (F, H, {"inputs": "abc"}, TypeError, "single string"),
        (F, H, {"inputs": ["a", "a", "b"]}, ValueError, "unique"),
        (F, H, {"std": np.ones((2, 3))}, ValueError, "std must have the shape of H"),
        (F, H, {"std": -np.ones(H.shape)}, ValueError, "std must be non-negative"),
        (F, H, {"coherence": np.ones((3, 10))}, ValueError, "coherence must have shape"),
        (F, H, {"coherence": 2 * np.ones((2, 10))}, ValueError, r"coherence must lie in \[0, 1\]"),
        (np.array(["a"] * 10), H, {}, TypeError, "freq must be numeric"),
        (F + 0j, H, {}, TypeError, "freq must be real"),
        (np.array([]), np.ones((1, 1, 0)), {}, ValueError, "freq is empty"),
    ],
)
def test_errors(freq, h, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        FRF(freq, h, **kwargs)


def test_band_errors():
    frf = FRF(F, H)
    with pytest.raises(ValueError, match="contains no frequency"):
        frf.band(20.0, 30.0)
    with pytest.raises(ValueError, match="low <= high"):
        frf.band(5.0, 2.0)


def test_control_round_trip():
    pytest.importorskip("control")
    frf = FRF(F, np.arange(60).reshape(2, 3, 10) * (1 + 0.5j), inputs=["a", "b", "c"])
    back = FRF.from_control(frf.to_control())
    np.testing.assert_allclose(back.H, frf.H, rtol=1e-12)
    np.testing.assert_allclose(back.freq, frf.freq, rtol=1e-12)
    assert back.inputs == frf.inputs
