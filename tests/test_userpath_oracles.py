"""Bit-identity of the user path's rewritten kernels against the formulas they replace.

Each oracle below is the previous implementation, kept verbatim: the rewritten kernels must
give the same bits (the reported numbers of ``decouple`` and of the search do not move).
"""

from __future__ import annotations

import numpy as np
import pytest

from frfdecouple import decouple
from frfdecouple.decoupling._result import _as_real_pairs, _from_real_pairs, transform_stack
from frfdecouple.examples import planted_system
from frfdecouple.interaction._measures import _largest_ratio, _magnitude_rows, _summaries_ratio
from frfdecouple.preprocessing import stack_real_imag


def _transform_stack_oracle(L: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The previous ``transform_stack``: ``T = L H`` whole, then each row overwritten in
    place through a temporary row."""
    n_out, n_in, _ = H.shape
    Hr = _as_real_pairs(H)
    T = (L @ Hr.reshape(n_out, -1)).reshape(L.shape[0], n_in, -1)
    Rt = np.ascontiguousarray(R.T)
    if R.shape[1] == n_in:
        row = np.empty(T.shape[1:])
        for m in range(L.shape[0]):
            np.matmul(Rt, T[m], out=row)
            T[m] = row
        return _from_real_pairs(T)
    out = np.empty((L.shape[0], R.shape[1], T.shape[2]))
    for m in range(L.shape[0]):
        np.matmul(Rt, T[m], out=out[m])
    return _from_real_pairs(out)


@pytest.mark.parametrize(("n", "r", "n_freq"), [(4, 4, 150), (4, 3, 150), (8, 8, 2000),
                                                (12, 12, 700), (1, 1, 30)])
def test_transform_stack_bits_equal_the_previous_formula(n, r, n_freq):
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=5.0, seed=3).frf
    rng = np.random.default_rng(n)
    for a, b in ((r, n), (r, r), (n, n)):
        L, R = rng.standard_normal((a, n)), rng.standard_normal((n, b))
        got = transform_stack(L, frf.H, R)
        want = _transform_stack_oracle(L, frf.H, R)
        assert got.shape == want.shape and got.flags.c_contiguous
        assert np.array_equal(got.view(np.float64), want.view(np.float64))
        # a band taken by a mask (a copy of the rows) gives the same bits too
        mask = frf.freq > frf.freq[n_freq // 3]
        assert np.array_equal(transform_stack(L, frf.H[:, :, mask], R),
                              _transform_stack_oracle(L, frf.H[:, :, mask], R))


@pytest.mark.parametrize(("n", "b", "n_freq"), [(4, 4, 150), (4, 3, 150), (8, 8, 2000)])
def test_transform_stack_magnitudes_are_abs_of_the_result(n, b, n_freq):
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=5.0, seed=3).frf
    rng = np.random.default_rng(1)
    L, R = rng.standard_normal((3, n)), rng.standard_normal((n, b))
    mag = np.empty((3, b, n_freq))
    got = transform_stack(L, frf.H, R, magnitudes=mag)
    assert np.array_equal(got, _transform_stack_oracle(L, frf.H, R))
    assert np.array_equal(mag, np.abs(got))


@pytest.mark.parametrize(("n", "n_freq"), [(3, 200), (8, 2000), (6, 40000)])  # 6x6x40000:
def test_summaries_from_given_magnitudes_are_the_same(n, n_freq):  # the row-by-row pass
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=5.0, seed=2).frf
    d = decouple(frf)
    want = _summaries_ratio([d.decoupled, frf], None, ratio=[True, False])
    got = _summaries_ratio([d.decoupled, frf], None, ratio=[True, False],
                           mags=[np.abs(d.decoupled.H), None])
    for (s0, t0), (s1, t1) in zip(want, got, strict=True):
        assert dict(s0.stats) == dict(s1.stats) and t0 == t1
        assert s0.dominant_fraction == s1.dominant_fraction


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_row_ratio_is_the_largest_of_all_divisions(seed):
    """The row-by-row off-diagonal ratio equals the whole-stack bound-and-divide one (the
    previous formula, ``_largest_ratio``) and the brute-force maximum, to the bit."""
    frf = planted_system(6, 6, 40000, noise=1e-2, cond=20.0, seed=seed).frf
    mag = np.empty(frf.H.shape)
    _, d, ok, top, _ = _magnitude_rows(frf, mag, ratio=True)
    assert ok.all() and top is not None
    full = np.abs(frf.H)
    idx = np.arange(6)
    dd = full[idx, idx].copy()
    full[idx, idx] = 0.0
    assert top == _largest_ratio(full, dd, full.max(axis=1) / dd)
    brute = full / np.maximum(dd[:, None, :], dd[None, :, :])
    assert top == float(brute.max())


def test_stack_real_imag_is_the_concatenation_of_the_parts():
    frf = planted_system(5, 4, 300, noise=1e-3, cond=5.0, seed=1).frf
    H = np.array(frf.H)
    H[0, 0, 0] = complex(-0.0, np.nan)  # every bit copied, the sign of zero and NaN too
    for h in (H, H[:, :, 10:200], H[:, :, ::2], H[1], H[1, 2], H.real, H.astype(np.complex64)):
        want = np.concatenate([np.asarray(h).real, np.asarray(h).imag], axis=-1)
        got = stack_real_imag(h)
        assert got.dtype == np.float64 and got.shape == want.shape
        assert got.tobytes() == want.astype(np.float64).tobytes()
