"""Independent SISO loops tuned on the measured diagonal of a decoupled plant.

:func:`design_loops` shapes one classical controller per decoupled channel
``g_ii`` of ``G = pinv(Ty) H pinv(Tu)`` from the FRF data alone, and returns
the full controller ``K = pinv(Tu) diag(k_i) pinv(Ty)`` for the raw plant.
See [method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import warn
from ..control import (  # noqa: F401
    COHERENCE_MIN,
    CROSSOVER_TOL,
    DC_ZERO_SLOPE,
    INTEGRATOR_FRACTION,
    ROLLOFF_CHOICES,
    ROLLOFF_FACTOR,
    SISOController,
    _bandwidths,
    _check_design_args,
    _zoh_delay,
    design_channels,
    trusted_bins,
)

# the one import of the lower layers' names for the loops modules, which take them from here
from ..data import FRF, _coerce_frf  # noqa: F401
from ..decoupling import BlockDecoupling, Decoupling  # noqa: F401
from ..interaction._blocks import block_norms  # noqa: F401

#: Modulus margin (``min |1 + L|``, the inverse of the peak sensitivity) below which
#: :func:`design_loops` warns: 0.5 is a peak ``|S|`` of 2 (6 dB), the usual upper limit
#: (Skogestad and Postlethwaite 2005, section 2.4.3: ``M_S`` below 2).
MODULUS_MARGIN_WARN = 0.5

__all__ = [
    "SISOController",
    "LoopDesign",
    "design_loops",
    "INTEGRATOR_FRACTION",
    "ROLLOFF_FACTOR",
    "DC_ZERO_SLOPE",
    "COHERENCE_MIN",
    "trusted_bins",
    "ROLLOFF_CHOICES",
    "CROSSOVER_TOL",
]



@dataclass(frozen=True)
class LoopDesign:
    """Independent SISO loops on a decoupled plant (see :func:`design_loops`).

    Attributes
    ----------
    controllers : tuple of SISOController
        One per decoupled channel.
    frf : FRF
        The diagonal controller ``diag(k_i)`` on the decoupling's grid,
        ``(r, r)``, channels ``c1..cr``.
    K : FRF
        The controller for the raw plant, ``pinv(Tu) diag(k_i) pinv(Ty)``,
        shape ``(n_in, n_out)``: its inputs are the plant's outputs.
    bandwidth : ndarray (r,)
        Target crossovers (Hz).
    crossover : ndarray (r,)
        Achieved crossover (Hz): the lowest frequency where ``|g_ii k_i|``
        falls through 1 on the data (NaN for a refused channel or no
        crossing).
    other_crossovers : tuple of tuple of float
        The other crossings of ``|g_ii k_i| = 1`` (Hz), per channel (rising
        ones too, e.g. below the suspension modes of a velocity sensor).
    phase_margin : ndarray (r,)
        ``180 + arg(g_ii k_i)`` at the crossover (deg), the phase unwrapped
        from the lowest bin.
    gain_margin : ndarray (r,)
        ``-20 log10 |g_ii k_i|`` at the lowest phase crossover (phase
        ``-180 mod 360``) above the gain crossover where ``|g_ii k_i| < 1``
        (dB; ``inf`` when there is none on the grid).
    modulus_margin : ndarray (r,)
        ``1 / max |1 / (1 + g_ii k_i)|`` over the grid.
    siso_stable : tuple of (bool or None)
        Each channel's own Nyquist verdict on the data (plant stated stable).
    sample_time : float or None
    loop_delay : ndarray (n_freq,) or None
        Zero-order hold and one sample of computation delay on the grid,
        ``sinc(f Ts) exp(-j 3 pi f Ts)``, which multiplies the loop of a
        digital design (``None``: continuous).
    decoupling : Decoupling
        The decoupling the loops were designed on.
    phase_margin_target : float
    notes : tuple of str
    """

    controllers: tuple[SISOController, ...]
    frf: FRF = field(repr=False)
    K: FRF = field(repr=False)
    bandwidth: np.ndarray
    crossover: np.ndarray
    other_crossovers: tuple[tuple[float, ...], ...]
    phase_margin: np.ndarray
    gain_margin: np.ndarray
    modulus_margin: np.ndarray
    siso_stable: tuple[bool | None, ...]
    sample_time: float | None
    loop_delay: np.ndarray | None = field(repr=False)
    decoupling: Decoupling = field(repr=False)
    phase_margin_target: float = 45.0
    notes: tuple[str, ...] = ()

    @property
    def feasible(self) -> np.ndarray:
        """Per channel, whether the crossover could be designed."""
        return np.array([c.feasible for c in self.controllers])

    @property
    def diagonal(self) -> np.ndarray:
        """``k_i`` on the grid, ``(r, n_freq)``."""
        return np.einsum("iif->if", self.frf.H)

    def loop(self) -> np.ndarray:
        """Per channel ``g_ii k_i`` on the grid (with the digital delay), ``(r, n_freq)``."""
        g = np.einsum("iif->if", self.decoupling.decoupled.H)
        out = g * self.diagonal
        return out if self.loop_delay is None else out * self.loop_delay

    def summary(self) -> str:
        """A per-channel table of the design."""
        kind = f"digital, Ts = {self.sample_time:g} s" if self.sample_time else "continuous"
        lines = [f"LoopDesign: {len(self.controllers)} SISO loops ({kind}), target phase margin "
                 f"{self.phase_margin_target:g} deg",
                 "  ch  target Hz  crossover Hz  PM deg  GM dB  mod.margin  int.  lead deg  "
                 "SISO stable"]
        for i, c in enumerate(self.controllers):
            if not c.feasible:
                near = ("" if c.nearest_bandwidth is None
                        else f" (nearest feasible {c.nearest_bandwidth:.4g} Hz)")
                lines.append(f"  c{i + 1:<2d} {c.bandwidth:9.4g}  refused: {c.reason}{near}")
                continue
            lines.append(
                f"  c{i + 1:<2d} {c.bandwidth:9.4g}  {self.crossover[i]:12.4g}  "
                f"{self.phase_margin[i]:6.1f}  {self.gain_margin[i]:5.1f}  "
                f"{self.modulus_margin[i]:10.3f}  {'yes' if c.has_integrator else 'no ':4s}  "
                f"{c.lead_phase:8.1f}  {_verdict(self.siso_stable[i])}")
        for i, c in enumerate(self.controllers):
            for note in c.notes:
                lines.append(f"  note c{i + 1}: {note}")
            if self.other_crossovers[i]:
                more = ", ".join(f"{f:.4g}" for f in self.other_crossovers[i])
                lines.append(f"  note c{i + 1}: |L| also crosses 1 at {more} Hz")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def to_control(self) -> Any:
        """``K = pinv(Tu) diag(k_i) pinv(Ty)`` as a python-control MIMO ``TransferFunction``.

        Needs python-control (``frfdecouple[control]``). Digital designs give a
        discrete-time transfer function with ``dt = sample_time``.
        """
        import control

        Pu = self.decoupling.input_transform
        Py = self.decoupling.output_transform
        ks = [c.to_control() for c in self.controllers]
        n_in, n_out = Pu.shape[0], Py.shape[1]
        dt = self.sample_time if self.sample_time is not None else 0
        zero = control.tf([0.0], [1.0], dt) if dt else control.tf([0.0], [1.0])
        num: list[list[np.ndarray]] = []
        den: list[list[np.ndarray]] = []
        for i in range(n_in):
            num.append([])
            den.append([])
            for j in range(n_out):
                entry = zero
                for m, k in enumerate(ks):
                    w = float(Pu[i, m] * Py[m, j])
                    if w != 0.0 and self.controllers[m].feasible:
                        entry = entry + w * k
                num[i].append(np.atleast_1d(np.squeeze(entry.num[0][0])))
                den[i].append(np.atleast_1d(np.squeeze(entry.den[0][0])))
        return control.tf(num, den, dt) if dt else control.tf(num, den)


def _verdict(v: bool | None) -> str:
    return "undetermined" if v is None else ("yes" if v else "NO")


# -- the design -----------------------------------------------------------------




def _channel_coherence(dec: Decoupling) -> np.ndarray | None:
    """Per decoupled channel, the lowest coherence of the sensors it reads, ``(r, n_freq)``."""
    coh = dec.frf.coherence
    if coh is None:
        return None
    Py = dec.output_transform
    uses = np.abs(Py) > 1e-12 * np.abs(Py).max(axis=1, keepdims=True)
    # a channel that reads no sensor (a zero row of pinv(Ty)) gets the lowest of all
    return np.stack([coh[u].min(axis=0) if u.any() else coh.min(axis=0) for u in uses])




def design_loops(
    decoupling: Decoupling,
    bandwidth: float | Sequence[float],
    *,
    phase_margin: float = 45.0,
    kind: Literal["lead_lag", "pid"] = "lead_lag",
    integral_action: bool = True,
    rolloff: bool = True,
    max_lead: float = 60.0,
    sample_time: float | None = None,
    _quiet: bool = False,
) -> LoopDesign:
    """Tune one SISO controller per decoupled channel on the measured FRF.

    Each channel ``g_ii`` of ``G = pinv(Ty) H pinv(Tu)`` (the decoupling's
    ``decoupled`` FRF) gets, from the data alone (no model):

    ``k_i(s) = gain * (1 + wi/s) * (1 + s/wz)/(1 + s/wp) * 1/(1 + s/wr)``

    - integral action with ``wi = INTEGRATOR_FRACTION * wc`` (0.2: 11.3 deg
      of phase at the crossover ``wc``);
    - a lead ``(1 + s/wz)/(1 + s/wp)`` centred at ``wc`` (``wz = wc/sqrt(a)``,
      ``wp = wc sqrt(a)``) whose phase ``asin((a-1)/(a+1))`` makes up what
      the measured phase at ``wc`` (unwrapped from the lowest bin,
      interpolated in ``log f``) lacks for ``phase_margin``; none when no
      phase is lacking;
    - a first-order roll-off at ``wr = ROLLOFF_FACTOR * wc`` (5: 11.3 deg).

    The gain makes ``|g_ii(fc) k_i(fc)| = 1`` with ``|g_ii|`` interpolated
    in ``log f`` between grid points. The sign makes the phase of
    ``sign * g_ii(fc)`` lie in ``(-180, 0]`` deg; when the channel's own
    Nyquist verdict then finds the loop unstable and the other sign gives a
    stable feasible loop, the other sign is used (a note says so).

    Parameters
    ----------
    decoupling : Decoupling
        From :func:`frfdecouple.decouple`, :func:`frfdecouple.apply`, ...
    bandwidth : float or sequence of float
        Target crossover ``fc`` in Hz, one for all channels or one per channel.
    phase_margin : float
        Requested phase margin (deg), in (0, 90).
    kind : {"lead_lag", "pid"}
        ``"pid"`` gives the same controller as the equivalent parallel PID
        with filtered derivative ``kp + ki/s + kd s/(1 + s tf)`` (times the
        roll-off), and fills ``kp, ki, kd, tf``.
    integral_action : bool
        Add the integrator. It is refused, with a note, on a channel whose
        ``|g_ii|`` has a log-log slope above ``DC_ZERO_SLOPE`` over the lowest
        octave of the grid (a zero at DC, as velocity sensors on
        spring-supported masses give): the integrator would cancel that zero
        and leave a closed-loop pole at ``s = 0``. That channel gets the same
        design without integrator (proportional-lead, the sensor's zero
        giving the loop its low-frequency roll-off).
    rolloff : bool
        Add the roll-off low-pass.
    max_lead : float
        Most phase (deg) the lead may add, in [0, 90). A crossover that needs
        more is refused for that channel.
    sample_time : float, optional
        Design for a digital controller with this period (s): a zero-order
        hold and one sample of computation delay are included in the loop
        (``sinc(f Ts) exp(-j 3 pi f Ts)``, about ``1.5 w Ts`` of phase), and
        the controllers are discretised by Tustin's rule prewarped at ``fc``
        (``num_z``, ``den_z``). Needs ``fc < 1 / (2 Ts)``. When the
        sampling is so much faster than ``fc`` that the expanded polynomials in
        ``z`` miss the response (relative error above ``1e-4`` at ``fc``, or
        coefficients that over/underflow), the controller's notes say so; the
        design itself uses the Tustin response, not the coefficients.

    Returns
    -------
    LoopDesign

    Raises
    ------
    TypeError
        ``decoupling`` is not a :class:`~frfdecouple.Decoupling`; a flag is
        not a bool.
    ValueError
        A bandwidth is not positive, or their number is not 1 or ``r``;
        ``phase_margin``, ``max_lead``, ``sample_time`` or ``kind`` out of
        range; the decoupled plant is not square; the controller for the raw
        plant overflows (loops of gain beyond ``1e300`` through ill-conditioned
        transforms).

    Warns
    -----
    DecouplingWarning
        A designed channel whose modulus margin ``min |1 + g_ii k_i|`` is below
        ``MODULUS_MARGIN_WARN`` (0.5: a peak sensitivity above 2, 6 dB), naming the
        channel, the margin and the frequency of the peak; the same text is kept in
        ``notes``.

    Notes
    -----
    A crossover is refused for a channel (``feasible=False``, the channel is
    left open, ``reason`` says why, ``nearest_bandwidth`` gives the grid
    frequency nearest ``fc`` in log distance where it would be feasible)
    when ``fc`` lies outside the grid, when ``phase_margin`` there would need
    more than ``max_lead`` of lead, when the lowest multiple coherence of the
    sensors feeding the channel is below ``COHERENCE_MIN`` at ``fc``, or when
    ``fc`` is at or above the Nyquist frequency of ``sample_time``, or when
    the gain that crosses over at ``fc`` would make the controller's response
    overflow (a channel that is zero, or in units below about ``1e-300``). The
    achieved crossover is the lowest crossing of ``|g_ii k_i| = 1`` on the
    grid; the others are reported. Margins and the channel's own Nyquist
    verdict are computed on the data, leaving out the bins where the
    coherence of any sensor is below ``COHERENCE_MIN`` (there the FRF is
    noise).

    References
    ----------
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*, 2nd
    ed., Wiley 2005, chapter 2 (loop shaping, margins) and chapter 10
    (decentralised control); K. J. Astrom and R. M. Murray, *Feedback
    Systems*, 2nd ed., Princeton 2021, chapters 11-12 (PID, lead
    compensation); G. F. Franklin, J. D. Powell and M. Workman, *Digital
    Control of Dynamic Systems*, 3rd ed., 1998 (Tustin with prewarping, the
    hold and the computation delay).

    Examples
    --------
    >>> import frfdecouple as fd
    >>> ex = fd.examples.paper_example(n_freq=400)
    >>> d = fd.apply(ex.frf, ex.Ty, ex.Tu)
    >>> des = fd.design_loops(d, 20.0)
    >>> [round(float(f), 2) for f in des.crossover]
    [20.0, 20.0]
    >>> bool((des.phase_margin > 42).all())
    True
    """
    if not isinstance(decoupling, Decoupling):
        raise TypeError(
            f"decoupling must be a Decoupling (from decouple, apply, ...), got "
            f"{type(decoupling).__name__}")
    pm_target, max_lead, ts = _check_design_args(kind, phase_margin, max_lead, sample_time,
                                                 integral_action, rolloff)
    G = decoupling.decoupled
    r = G.n_out
    if G.n_in != r:
        raise ValueError(f"the decoupled plant must be square, got {G.n_out} x {G.n_in}")
    fc_all = _bandwidths(bandwidth, r)
    pos = G.freq > 0
    freq = G.freq[pos]
    if freq.size < 3:
        raise ValueError(f"the decoupling's grid has {freq.size} positive frequencies; loop "
                         "design needs at least 3")
    g_all = np.einsum("iif->if", G.H)[:, pos]
    coh = _channel_coherence(decoupling)
    coh = None if coh is None else coh[:, pos]
    # bins whose coherence is poor are noise: crossovers, margins and verdicts skip them
    trusted = trusted_bins(decoupling.frf)[pos]
    if trusted.sum() < 3:
        raise ValueError(f"only {int(trusted.sum())} frequencies have a coherence of at least "
                         f"{COHERENCE_MIN:g}; loop design needs at least 3")
    ch = design_channels(freq, g_all, fc_all, coherence=coh, trusted=trusted,
                         phase_margin=pm_target, max_lead=max_lead, sample_time=ts, kind=kind,
                         integral_action=bool(integral_action), rolloff=bool(rolloff))
    k_grid = np.zeros((r, G.n_freq), dtype=complex)
    k_grid[:, pos] = ch.k

    names = tuple(f"c{i + 1}" for i in range(r))
    diag = np.zeros((r, r, G.n_freq), dtype=complex)
    diag[np.arange(r), np.arange(r)] = k_grid
    Pu, Py = decoupling.input_transform, decoupling.output_transform
    with np.errstate(over="ignore", invalid="ignore"):
        K = np.einsum("imf,mj->ijf", Pu[:, :, None] * k_grid[None, :, :], Py)
    if not np.all(np.isfinite(K)):
        raise ValueError(
            f"the controller for the raw plant, pinv(Tu) diag(k_i) pinv(Ty), overflows: "
            f"the largest |k_i| is {float(np.abs(k_grid).max()):.3g} and the transforms' "
            f"largest entries are {float(np.abs(Pu).max()):.3g} and "
            f"{float(np.abs(Py).max()):.3g}; rescale the data (units nearer 1)")
    frf = decoupling.frf
    K_frf = FRF(G.freq, K, inputs=frf.outputs, outputs=frf.inputs)
    design_notes = []
    for i, c in enumerate(ch.controllers):
        mm = float(ch.modulus_margin[i])
        if c.feasible and mm < MODULUS_MARGIN_WARN:
            loop_i = g_all[i] * ch.k[i] * (1.0 if ts is None else _zoh_delay(freq, ts))
            f_peak = float(freq[trusted][np.argmin(np.abs(1.0 + loop_i[trusted]))])
            peak = 1 / mm if mm > 0 else math.inf
            msg = (f"channel c{i + 1}: modulus margin {mm:.3g} < {MODULUS_MARGIN_WARN:g} "
                   f"(peak sensitivity |1/(1 + L)| = {peak:.3g}, "
                   f"{20 * math.log10(peak):.1f} dB, at {f_peak:.4g} Hz): the loop comes "
                   "close to -1 there and amplifies disturbances and model error; lower the "
                   "bandwidth or add damping (a notch) near that frequency")
            design_notes.append(msg)
            if not _quiet:
                warn(msg, stacklevel=3)
    if not pos.all():
        design_notes.append("the 0 Hz bin is left out of the design (the controller is set to 0 "
                            "there)")
    return LoopDesign(
        controllers=ch.controllers, frf=FRF(G.freq, diag, inputs=names, outputs=names),
        K=K_frf, bandwidth=fc_all, crossover=ch.crossover, other_crossovers=ch.other_crossovers,
        phase_margin=ch.phase_margin, gain_margin=ch.gain_margin,
        modulus_margin=ch.modulus_margin, siso_stable=ch.siso_stable, sample_time=ts,
        loop_delay=None if ts is None else _zoh_delay(G.freq, ts), decoupling=decoupling,
        phase_margin_target=pm_target, notes=tuple(design_notes))


