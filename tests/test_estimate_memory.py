"""estimate_frf's documented memory bound on long records with many frequencies (issue 13)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.data._estimate import CHUNK_BYTES


def _bound(n_in: int, n_out: int, nperseg: int, output_bytes: int) -> float:
    """The bound stated under "Memory" in ``estimate_frf``'s docstring (50 % overlap, Hann)."""
    n_bins = nperseg // 2 + 1
    spectral = n_bins * (16 * (2 * n_in**2 + n_out * n_in) + 8 * n_out)
    chunk = max(2, CHUNK_BYTES // (16 * max(n_in, n_out) * n_bins))  # segments per chunk
    chunk_spectra = chunk * 16 * (n_in + n_out) * n_bins
    return spectral + output_bytes + 4 * chunk_spectra + 16 * 2**20


@pytest.mark.slow
def test_peak_memory_within_the_documented_bound() -> None:
    """8 inputs, 6 outputs, 16385 frequencies: the spectral sums dominate (the old code: 165 MB)."""
    rng = np.random.default_rng(0)
    n, nperseg = 262_144, 32_768
    u = rng.standard_normal((n, 8))
    y = u @ rng.standard_normal((8, 6)) + 0.1 * rng.standard_normal((n, 6))
    tracemalloc.start()
    try:
        frf = fd.estimate_frf((u, y), 2000.0, nperseg=nperseg)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    out = frf.H.nbytes + frf.std.nbytes + frf.coherence.nbytes + frf.freq.nbytes
    bound = _bound(8, 6, nperseg, out)
    assert peak <= bound, (peak / 1e6, bound / 1e6)
    assert bound < 150e6  # the bound itself is tight: about 7x the output here
