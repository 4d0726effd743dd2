"""How fast can the loops be made, one by one, with a decoupler: a scan of bandwidths.

See [method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import as_float_array, check_int
from ._loops_check import _check
from ._loops_design import Decoupling, _coerce_frf, design_loops

__all__ = ["BandwidthScan", "max_certified_bandwidth", "DEFAULT_SCAN_POINTS"]

#: Number of log-spaced bandwidths of the default scan.
DEFAULT_SCAN_POINTS = 30


@dataclass(frozen=True)
class BandwidthScan:
    """Result of :func:`max_certified_bandwidth`.

    Attributes
    ----------
    bandwidths : ndarray (n,)
        The scanned bandwidths (Hz), increasing.
    designed : ndarray of bool (n,)
        Every channel's crossover could be designed (none refused).
    certified : ndarray of bool (n,)
        ``check_loops(...).certified`` (``False`` where not designed).
    stable : tuple of (bool or None)
        ``check_loops(...).stable`` (``False`` where not designed).
    highest_certified, highest_stable : float or None
        The highest scanned bandwidth up to which (from the lowest one) every
        scanned bandwidth is designed and certified (resp. stable); ``None``
        when the lowest one already fails.
    isolated_certified, isolated_stable : tuple of float
        Certified (stable) bandwidths above those, since the property need
        not be monotone.
    worst_margin : ndarray (n,)
        The smallest ``1 - rho(E T~)`` of each design (NaN where not designed).
    method : str
        The decoupling's method.
    """

    bandwidths: np.ndarray
    designed: np.ndarray
    certified: np.ndarray
    stable: tuple[bool | None, ...]
    highest_certified: float | None
    highest_stable: float | None
    isolated_certified: tuple[float, ...]
    isolated_stable: tuple[float, ...]
    worst_margin: np.ndarray = field(repr=False)
    method: str = ""

    def summary(self) -> str:
        """A table of the scan and the two figures."""
        def fmt(v: float | None) -> str:
            return "none" if v is None else f"{v:.4g} Hz"

        lines = [f"Bandwidth scan ({self.method}): highest certified {fmt(self.highest_certified)}"
                 f", highest stable {fmt(self.highest_stable)}"]
        if self.isolated_certified:
            lines.append("  also certified at " + ", ".join(f"{b:.4g}" for b in
                                                             self.isolated_certified) + " Hz")
        if self.isolated_stable:
            lines.append("  also stable at " + ", ".join(f"{b:.4g}" for b in
                                                         self.isolated_stable) + " Hz")
        lines.append("  bandwidth Hz  designed  stable        certified  margin")
        for b, d, s, c, m in zip(self.bandwidths, self.designed, self.stable, self.certified,
                                 self.worst_margin, strict=True):
            sv = "undetermined" if s is None else ("yes" if s else "no")
            lines.append(f"  {b:12.4g}  {'yes' if d else 'no':8s}  {sv:12s}  "
                         f"{'yes' if c else 'no':9s}  {m:.3g}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _highest(bw: np.ndarray, ok: np.ndarray) -> tuple[float | None, tuple[float, ...]]:
    bad = np.nonzero(~ok)[0]
    n_run = int(bad[0]) if bad.size else ok.size
    top = None if n_run == 0 else float(bw[n_run - 1])
    above = tuple(float(b) for b in bw[n_run:][ok[n_run:]])
    return top, above


def max_certified_bandwidth(
    frf: Any,
    decoupling: Decoupling,
    bandwidths: Sequence[float] | np.ndarray | None = None,
    *,
    phase_margin: float = 45.0,
    kind: Literal["lead_lag", "pid"] = "lead_lag",
    integral_action: bool = True,
    rolloff: bool = True,
    max_lead: float = 60.0,
    sample_time: float | None = None,
    open_loop_rhp_poles: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
) -> BandwidthScan:
    """Scan bandwidths: the highest up to which independently designed loops are certified / stable.

    At each bandwidth, loops are designed by :func:`design_loops` on
    ``decoupling`` (the same bandwidth on every channel, the other options
    passed on) and checked on ``frf`` by :func:`check_loops`.

    Parameters
    ----------
    frf : FRF
        The raw plant to check the loops on (same grid as the decoupling).
    decoupling : Decoupling
    bandwidths : sequence of float, optional
        The bandwidths to scan (Hz, positive; sorted here). Default:
        ``DEFAULT_SCAN_POINTS`` log-spaced from 10 times the lowest positive
        grid frequency to a fifth of the highest.
    phase_margin, kind, integral_action, rolloff, max_lead, sample_time
        Passed to :func:`design_loops`.
    open_loop_rhp_poles : int
        Passed to :func:`check_loops`.
    progress : callable, optional
        ``progress(done, total, name)`` after each bandwidth of the scan: bandwidths done,
        their number, and the one just done (``"20 Hz"``). Off by default; the library
        itself never prints.

    Returns
    -------
    BandwidthScan

    Raises
    ------
    TypeError, ValueError
        As :func:`design_loops` and :func:`check_loops`; ``progress`` that is not
        callable (``TypeError``); ``bandwidths`` empty,
        not positive or not finite; ``bandwidths=None`` on a grid whose highest
        positive frequency is not above 50 times its lowest (the default scan
        would be empty).

    Examples
    --------
    >>> import frfdecouple as fd
    >>> ex = fd.examples.paper_example(n_freq=600)
    >>> d = fd.apply(ex.frf, ex.Ty, ex.Tu)
    >>> scan = fd.max_certified_bandwidth(ex.frf, d, [10.0, 20.0, 30.0])
    >>> scan.highest_certified
    30.0
    """
    frf = _coerce_frf(frf)
    P = check_int(open_loop_rhp_poles, "open_loop_rhp_poles", minimum=0)
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable progress(done, total, name) or None, got "
                        f"{type(progress).__name__}")
    if not isinstance(decoupling, Decoupling):
        raise TypeError(f"decoupling must be a Decoupling, got {type(decoupling).__name__}")
    if bandwidths is None:
        fpos = frf.freq[frf.freq > 0]
        if fpos.size == 0 or not 10.0 * fpos[0] < fpos[-1] / 5.0:
            span = "no positive frequency" if fpos.size == 0 else f"{fpos[0]:g}-{fpos[-1]:g} Hz"
            raise ValueError(
                f"bandwidths=None scans from 10 times the lowest positive grid frequency to a "
                f"fifth of the highest, an empty range on this grid ({span}: it needs a ratio "
                "above 50); give the bandwidths to scan (Hz)")
        bw = np.geomspace(10.0 * fpos[0], fpos[-1] / 5.0, DEFAULT_SCAN_POINTS)
    else:
        raw = np.asarray(bandwidths) if not isinstance(bandwidths, np.ndarray) else bandwidths
        if raw.dtype == np.bool_:
            raise TypeError("bandwidths must be frequencies (Hz), got booleans")
        bw = np.atleast_1d(as_float_array(bandwidths, "bandwidths"))
        if bw.ndim != 1:
            raise ValueError(f"bandwidths must be one sequence of frequencies (Hz), got shape "
                             f"{bw.shape}")
        bw = np.sort(bw)
        if bw.size == 0:
            raise ValueError("bandwidths is empty: give at least one bandwidth (Hz)")
        if not np.all(np.isfinite(bw)) or np.any(bw <= 0):
            raise ValueError(f"bandwidths must be positive and finite (Hz), got {bw.tolist()}")
    designed = np.zeros(bw.size, bool)
    certified = np.zeros(bw.size, bool)
    stable: list[bool | None] = []
    margin = np.full(bw.size, np.nan)
    for k, b in enumerate(bw):
        des = design_loops(decoupling, float(b), phase_margin=phase_margin, kind=kind,
                           integral_action=integral_action, rolloff=rolloff, max_lead=max_lead,
                           sample_time=sample_time, _quiet=True)
        designed[k] = bool(des.feasible.all())
        if designed[k]:
            chk = _check(frf, des, P, with_mu=False)
            certified[k] = chk.certified
            stable.append(chk.stable)
            margin[k] = chk.worst_margin
        else:
            stable.append(False)
        if progress is not None:
            progress(k + 1, bw.size, f"{b:.4g} Hz")
    hc, ic = _highest(bw, certified)
    hs, is_ = _highest(bw, np.array([s is True for s in stable]))
    return BandwidthScan(bandwidths=bw, designed=designed, certified=certified,
                         stable=tuple(stable), highest_certified=hc, highest_stable=hs,
                         isolated_certified=ic, isolated_stable=is_, worst_margin=margin,
                         method=decoupling.method)
