"""Independent SISO loops tuned on the measured diagonal of a decoupled plant.

:func:`design_loops` shapes one classical controller per decoupled channel
``g_ii`` of ``G = pinv(Ty) H pinv(Tu)`` from the FRF data alone, and returns
the full controller ``K = pinv(Tu) diag(k_i) pinv(Ty)`` for the raw plant.
See [method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from .._errors import check_real

# the one import of the lower layers' names for the loops modules, which take them from here
from ..data import FRF, _coerce_frf  # noqa: F401
from ..decoupling import BlockDecoupling, Decoupling  # noqa: F401
from ..interaction._blocks import block_norms  # noqa: F401
from ._nyquist import low_slope, siso_windings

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

#: The integrator's corner ``wi`` is this fraction of the crossover ``wc``;
#: ``(1 + wi/s)`` then costs ``atan(0.2) = 11.3`` deg of phase at ``wc``.
INTEGRATOR_FRACTION = 0.2
#: The first-order roll-off low-pass sits at this multiple of ``wc``; it also
#: costs ``atan(1/5) = 11.3`` deg at ``wc``.
ROLLOFF_FACTOR = 5.0
#: A channel whose ``|g_ii|`` rises with a log-log slope above this over the
#: lowest octave of the grid has a zero at DC (velocity sensors on a
#: spring-supported mass): an integrator would cancel it and leave a
#: closed-loop pole at ``s = 0``, so integral action is refused there.
DC_ZERO_SLOPE = 0.5
#: Below this multiple coherence at the crossover (of any sensor that feeds
#: the channel) the measured phase there is not trusted and the crossover is
#: refused.
COHERENCE_MIN = 0.8


@dataclass(frozen=True)
class SISOController:
    """One channel's controller ``k(s)``.

    ``k(s) = gain * (1 + wi/s) * 1/(1 + s/wl) * (1 + s/wz)/(1 + s/wp) * 1/(1 + s/wr)``,
    each factor present when its frequency is not ``None`` (``w = 2 pi f``).
    With ``wl = wi`` the first two factors are the pure integrator ``wi/s``.

    Attributes
    ----------
    channel : int
        Decoupled channel (0-based).
    kind : str
        ``"lead_lag"`` or ``"pid"`` (the same transfer function, also given
        as a parallel PID with filtered derivative, ``kp, ki, kd, tf``).
    feasible : bool
        ``False`` when the crossover was refused; the channel is then left
        open (``gain = 0``) and ``reason`` says why.
    reason : str or None
        Why the crossover was refused.
    nearest_bandwidth : float or None
        The grid frequency (Hz) nearest the target, in log distance, at which
        the crossover would be feasible, when one exists.
    bandwidth : float
        Target crossover (Hz).
    gain : float
        Signed gain (the sign is the channel's, see :func:`design_loops`).
    integrator_freq, lag_freq, lead_zero_freq, lead_pole_freq, rolloff_freq : float or None
        Corner frequencies (Hz).
    lead_phase : float
        Phase (deg) the lead adds at the crossover (0 without lead).
    num, den : ndarray
        Continuous-time coefficients in ``s``, highest power first
        (``scipy.signal`` convention).
    sample_time : float or None
        Sampling period (s) of a digital controller.
    num_z, den_z : ndarray or None
        Discrete coefficients in ``z`` (Tustin, prewarped at the crossover),
        highest power first, when ``sample_time`` is given.
    kp, ki, kd, tf : float or None
        ``kind="pid"``: ``k(s) = (kp + ki/s + kd s/(1 + s tf)) / (1 + s/wr)``.
    notes : tuple of str
        What was decided and why (integral action refused, sign, ...).
    """

    channel: int
    kind: str
    feasible: bool
    reason: str | None
    nearest_bandwidth: float | None
    bandwidth: float
    gain: float
    integrator_freq: float | None
    lag_freq: float | None
    lead_zero_freq: float | None
    lead_pole_freq: float | None
    rolloff_freq: float | None
    lead_phase: float
    num: np.ndarray = field(repr=False)
    den: np.ndarray = field(repr=False)
    sample_time: float | None = None
    num_z: np.ndarray | None = field(default=None, repr=False)
    den_z: np.ndarray | None = field(default=None, repr=False)
    kp: float | None = None
    ki: float | None = None
    kd: float | None = None
    tf: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def has_integrator(self) -> bool:
        """Whether ``k`` has a pole at ``s = 0``."""
        return self.feasible and self.integrator_freq is not None

    def response(self, freq: Any) -> np.ndarray:
        """``k`` at the frequencies ``freq`` (Hz): ``k(j w)``, or ``k(e^{j w Ts})`` if digital.

        Examples
        --------
        >>> import numpy as np
        >>> from frfdecouple.analysis._loops_design import _controller
        >>> c = _controller(0, "lead_lag", 2.0, None, None, None, None, None, 10.0)
        >>> c.response([1.0, 10.0]).round(6).tolist()
        [(2+0j), (2+0j)]
        """
        f = np.asarray(freq, dtype=float)
        if self.sample_time is None:
            s = 2j * np.pi * f
        else:
            fc = self.bandwidth
            c = 2 * np.pi * fc / math.tan(math.pi * fc * self.sample_time)
            s = 1j * c * np.tan(np.pi * f * self.sample_time)
        return _factors(s, self.gain, self.integrator_freq, self.lag_freq, self.lead_zero_freq,
                        self.lead_pole_freq, self.rolloff_freq)

    def to_control(self) -> Any:
        """This controller as a python-control ``TransferFunction`` (needs python-control)."""
        import control

        if self.sample_time is None:
            return control.tf(self.num, self.den)
        return control.tf(self.num_z, self.den_z, self.sample_time)


def _factors(s: np.ndarray, gain: float, fi: float | None, fl: float | None,
             fz: float | None, fp: float | None, fr: float | None) -> np.ndarray:
    """Product form of the controller at complex ``s`` (frequencies in Hz)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.full(np.shape(s), gain, dtype=complex)
        if fi is not None:
            k = k * (1.0 + 2 * np.pi * fi / s)
        if fl is not None:
            k = k / (1.0 + s / (2 * np.pi * fl))
        if fz is not None and fp is not None:
            k = k * (1.0 + s / (2 * np.pi * fz)) / (1.0 + s / (2 * np.pi * fp))
        if fr is not None:
            k = k / (1.0 + s / (2 * np.pi * fr))
    return np.asarray(k)


def _controller(channel: int, kind: str, gain: float, fi: float | None, fl: float | None,
                fz: float | None, fp: float | None, fr: float | None, fc: float, *,
                lead_phase: float = 0.0,
                sample_time: float | None = None, feasible: bool = True,
                reason: str | None = None, nearest: float | None = None,
                notes: Sequence[str] = ()) -> SISOController:
    """Build a :class:`SISOController` with its coefficients from its corners."""
    num = np.array([gain])
    den = np.array([1.0])
    zeros: list[float] = []
    poles: list[float] = []
    if fi is not None:
        wi = 2 * np.pi * fi
        num, den = np.polymul(num, [1.0, wi]), np.polymul(den, [1.0, 0.0])
        zeros.append(-wi)
        poles.append(0.0)
    if fl is not None:
        wl = 2 * np.pi * fl
        den = np.polymul(den, [1.0 / wl, 1.0])
        poles.append(-wl)
    if fz is not None and fp is not None:
        wz, wp = 2 * np.pi * fz, 2 * np.pi * fp
        num, den = np.polymul(num, [1.0 / wz, 1.0]), np.polymul(den, [1.0 / wp, 1.0])
        zeros.append(-wz)
        poles.append(-wp)
    if fr is not None:
        wr = 2 * np.pi * fr
        den = np.polymul(den, [1.0 / wr, 1.0])
        poles.append(-wr)
    num_z = den_z = None
    if sample_time is not None:
        from scipy.signal import bilinear_zpk, zpk2tf

        c = 2 * np.pi * fc / math.tan(math.pi * fc * sample_time)
        # k(s) = K_zpk prod(s - z) / prod(s - p): gain from the product form at s = 1
        k_zpk = float(np.real(num[0] / den[0]))
        z_d, p_d, k_d = bilinear_zpk(np.array(zeros), np.array(poles), k_zpk, c / 2.0)
        nz, dz = zpk2tf(z_d, p_d, k_d)
        num_z, den_z = np.atleast_1d(np.real(nz)), np.atleast_1d(np.real(dz))
    kp = ki = kd = tf = None
    if kind == "pid" and (fl is None or fl == fi):
        wi = 0.0 if fi is None else 2 * np.pi * fi
        ki = gain * wi
        if fz is None or fp is None:
            kp, kd, tf = (0.0 if fl is not None else gain), 0.0, 0.0
        elif fl is not None:  # pure integrator with lead: ki/s (1 + s/wz)/(1 + s/wp)
            wz, wp = 2 * np.pi * fz, 2 * np.pi * fp
            kp = ki * (1.0 / wz - 1.0 / wp)
            kd, tf = -kp / wp, 1.0 / wp
        else:  # PI with lead
            wz, wp = 2 * np.pi * fz, 2 * np.pi * fp
            kp = gain * (1.0 + wi / wz - wi / wp)
            kd = gain / wz - kp / wp
            tf = 1.0 / wp
    return SISOController(
        channel=channel, kind=kind, feasible=feasible, reason=reason, nearest_bandwidth=nearest,
        bandwidth=fc, gain=gain, integrator_freq=fi, lag_freq=fl, lead_zero_freq=fz,
        lead_pole_freq=fp,
        rolloff_freq=fr, lead_phase=lead_phase, num=num, den=den, sample_time=sample_time,
        num_z=num_z, den_z=den_z, kp=kp, ki=ki, kd=kd, tf=tf, notes=tuple(notes))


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
def _interp_log(freq: np.ndarray, y: np.ndarray, f0: float) -> float:
    """Linear interpolation of ``y`` in ``log f`` at ``f0`` (inside the grid)."""
    return float(np.interp(np.log(f0), np.log(freq), y))


def _crossings(freq: np.ndarray, y: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies where ``y`` crosses ``level`` (interpolated in ``log f``), and which fall."""
    d = y - level
    k = np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0]
    t = d[k] / (d[k] - d[k + 1])
    lf = np.log(freq)
    return np.exp(lf[k] + t * (lf[k + 1] - lf[k])), d[k + 1] < d[k]


def _phase_deg(x: np.ndarray) -> np.ndarray:
    """Phase (deg) unwrapped from the lowest bin, which is taken in ``(-180, 180]``."""
    return np.rad2deg(np.unwrap(np.angle(x)))


def _margins(freq: np.ndarray, loop: np.ndarray) -> tuple[float, tuple[float, ...], float, float,
                                                        float]:
    """Crossover, the other crossovers, phase, gain and modulus margins of a SISO loop."""
    logmag = np.log(np.maximum(np.abs(loop), np.finfo(float).tiny))
    fx, down = _crossings(freq, logmag, 0.0)
    mm = float(np.min(np.abs(1.0 + loop)))
    if not down.any():
        return math.nan, tuple(float(f) for f in fx), math.nan, math.nan, mm
    k0 = int(np.argmax(down))
    fc = float(fx[k0])
    ph = _phase_deg(loop)
    pm = float(180.0 - np.mod(180.0 - (180.0 + _interp_log(freq, ph, fc)), 360.0))
    # phase crossovers: phase = -180 mod 360, above the gain crossover, where |L| < 1
    shifted = np.mod(ph + 180.0, 360.0)  # 0 at a phase crossover
    wrapped = np.where(shifted > 180.0, shifted - 360.0, shifted)
    gm = math.inf
    sign_change = np.nonzero((np.sign(wrapped[:-1]) != np.sign(wrapped[1:]))
                             & (np.abs(wrapped[:-1] - wrapped[1:]) < 180.0))[0]
    for k in sign_change:
        t = wrapped[k] / (wrapped[k] - wrapped[k + 1])
        f180 = float(np.exp(np.log(freq[k]) + t * (np.log(freq[k + 1]) - np.log(freq[k]))))
        lm = logmag[k] + t * (logmag[k + 1] - logmag[k])
        if f180 > fc and lm < 0:
            gm = float(-20.0 / np.log(10.0) * lm)
            break
    return fc, tuple(float(f) for k, f in enumerate(fx) if k != k0), pm, gm, mm


def _bandwidths(bandwidth: Any, r: int) -> np.ndarray:
    b = np.asarray(bandwidth, dtype=object)
    if b.ndim == 0:
        return np.full(r, check_real(bandwidth, "bandwidth", positive=True))
    if b.ndim != 1 or b.size != r:
        raise ValueError(
            f"bandwidth must be one frequency (Hz) or one per decoupled channel ({r}), got "
            f"shape {b.shape}")
    return np.array([check_real(v, f"bandwidth[{i}]", positive=True) for i, v in enumerate(b)])


def _check_design_args(kind: Any, phase_margin: Any, max_lead: Any, sample_time: Any,
                       integral_action: Any, rolloff: Any) -> tuple[float, float, float | None]:
    if kind not in ("lead_lag", "pid"):
        raise ValueError(f"kind must be 'lead_lag' or 'pid', got {kind!r}")
    for name, v in (("integral_action", integral_action), ("rolloff", rolloff)):
        if not isinstance(v, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {v!r}")
    pm = check_real(phase_margin, "phase_margin")
    if not 0.0 < pm < 90.0:
        raise ValueError(f"phase_margin must lie in (0, 90) degrees, got {pm:g}")
    ml = check_real(max_lead, "max_lead", nonnegative=True)
    if ml >= 90.0:
        raise ValueError(f"max_lead must lie in [0, 90) degrees (one lead stage), got {ml:g}")
    ts = None if sample_time is None else check_real(sample_time, "sample_time", positive=True)
    return pm, ml, ts


def _channel_coherence(dec: Decoupling) -> np.ndarray | None:
    """Per decoupled channel, the lowest coherence of the sensors it reads, ``(r, n_freq)``."""
    coh = dec.frf.coherence
    if coh is None:
        return None
    Py = dec.output_transform
    uses = np.abs(Py) > 1e-12 * np.abs(Py).max(axis=1, keepdims=True)
    return np.stack([coh[u].min(axis=0) for u in uses])


def trusted_bins(frf: FRF) -> np.ndarray:
    """Bins whose multiple coherence is at least ``COHERENCE_MIN`` on every output (all without)."""
    if frf.coherence is None:
        return np.ones(frf.n_freq, bool)
    return np.asarray(frf.coherence.min(axis=0) >= COHERENCE_MIN)


def _zoh_delay(freq: np.ndarray, ts: float) -> np.ndarray:
    """Zero-order hold and one sample of delay: ``sinc(f Ts) exp(-j 3 pi f Ts)``."""
    return np.sinc(freq * ts) * np.exp(-3j * np.pi * freq * ts)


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
        (``num_z``, ``den_z``). Needs ``fc < 1 / (2 Ts)``.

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
        range; the decoupled plant is not square.

    Notes
    -----
    A crossover is refused for a channel (``feasible=False``, the channel is
    left open, ``reason`` says why, ``nearest_bandwidth`` gives the grid
    frequency nearest ``fc`` in log distance where it would be feasible)
    when ``fc`` lies outside the grid, when ``phase_margin`` there would need
    more than ``max_lead`` of lead, when the lowest multiple coherence of the
    sensors feeding the channel is below ``COHERENCE_MIN`` at ``fc``, or when
    ``fc`` is at or above the Nyquist frequency of ``sample_time``. The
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
    >>> des = fd.design_loops(d, 5.0)
    >>> [round(float(f), 2) for f in des.crossover]
    [5.0, 5.0]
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
    delay = None if ts is None else _zoh_delay(freq, ts)
    g_all = np.einsum("iif->if", G.H)[:, pos]
    coh = _channel_coherence(decoupling)
    coh = None if coh is None else coh[:, pos]
    # bins whose coherence is poor are noise: crossovers, margins and verdicts skip them
    trusted = trusted_bins(decoupling.frf)[pos]
    if trusted.sum() < 3:
        raise ValueError(f"only {int(trusted.sum())} frequencies have a coherence of at least "
                         f"{COHERENCE_MIN:g}; loop design needs at least 3")
    slopes = low_slope(freq[trusted], np.abs(g_all[:, trusted]))

    controllers: list[SISOController] = []
    cross, others, pms, gms, mms, verdicts = [], [], [], [], [], []
    k_grid = np.zeros((r, G.n_freq), dtype=complex)
    for i in range(r):
        g = g_all[i] if delay is None else g_all[i] * delay
        use_int = bool(integral_action)
        notes: list[str] = []
        if use_int and slopes[i] > DC_ZERO_SLOPE:
            use_int = False
            notes.append(
                f"integral action refused: |g_{i + 1}{i + 1}| rises with slope {slopes[i]:.2f} "
                f"over the lowest octave from {freq[0]:g} Hz (a zero at DC); an integrator "
                "would cancel it and leave a closed-loop pole at s = 0")
        c, k_pos, metrics, verdict = _choose_channel(
            i, g, freq, fc_all[i], None if coh is None else coh[i], pm_target, max_lead, ts,
            kind, use_int, bool(rolloff), notes, trusted)
        controllers.append(c)
        k_grid[i, pos] = k_pos
        fc, more, pm, gm, mm = metrics
        cross.append(fc)
        others.append(more)
        pms.append(pm)
        gms.append(gm)
        mms.append(mm)
        verdicts.append(verdict)

    names = tuple(f"c{i + 1}" for i in range(r))
    diag = np.zeros((r, r, G.n_freq), dtype=complex)
    diag[np.arange(r), np.arange(r)] = k_grid
    Pu, Py = decoupling.input_transform, decoupling.output_transform
    K = np.einsum("imf,mj->ijf", Pu[:, :, None] * k_grid[None, :, :], Py)
    frf = decoupling.frf
    K_frf = FRF(G.freq, K, inputs=frf.outputs, outputs=frf.inputs)
    design_notes = []
    if not pos.all():
        design_notes.append("the 0 Hz bin is left out of the design (the controller is set to 0 "
                            "there)")
    return LoopDesign(
        controllers=tuple(controllers), frf=FRF(G.freq, diag, inputs=names, outputs=names),
        K=K_frf, bandwidth=fc_all, crossover=np.array(cross), other_crossovers=tuple(others),
        phase_margin=np.array(pms), gain_margin=np.array(gms), modulus_margin=np.array(mms),
        siso_stable=tuple(verdicts), sample_time=ts,
        loop_delay=None if ts is None else _zoh_delay(G.freq, ts), decoupling=decoupling,
        phase_margin_target=pm_target, notes=tuple(design_notes))


def _siso_verdict(freq: np.ndarray, loop: np.ndarray, c: SISOController) -> bool | None:
    """A channel's own Nyquist verdict (the channel stated stable: 0 encirclements)."""
    if not c.feasible:
        return None
    w = siso_windings(freq, loop[None, :])[0]
    return None if w.count is None else w.count == 0


#: Roll-off positions tried, as multiples of the crossover: 5 (11.3 deg at fc), 3 (18.4 deg)
#: and 2 (26.6 deg): a closer roll-off costs phase at fc but lowers the loop gain at a
#: resonance just above it.
ROLLOFF_CHOICES = (ROLLOFF_FACTOR, 3.0, 2.0)
#: An admissible design crosses over within this relative distance of the target.
CROSSOVER_TOL = 0.05

_Candidate = tuple[SISOController, np.ndarray, tuple[Any, ...], "bool | None"]


def _choose_channel(i: int, g: np.ndarray, freq: np.ndarray, fc: float,
                    coh: np.ndarray | None, pm_target: float, max_lead: float,
                    ts: float | None, kind: str, use_int: bool, use_roll: bool,
                    notes: list[str], trusted: np.ndarray) -> _Candidate:
    """Design one channel: the admissible candidate structure with the largest modulus margin.

    Candidates: the low-frequency part (with integral action: PI ``1 + wi/s``
    or pure integrator ``wi/s``; without: none or a lag ``1/(1 + s/wl)``,
    corners at ``INTEGRATOR_FRACTION * wc``) times each roll-off of
    ``ROLLOFF_CHOICES`` (none without roll-off), each with the lead it needs
    and the sign from the phase at ``fc``, then with the other sign if no
    candidate is admissible. Admissible: feasible, stable by its own Nyquist
    verdict, lowest crossover within ``CROSSOVER_TOL`` of ``fc``. Returns the
    controller, its response on ``freq``, the margins and the verdict.
    """
    rolls: tuple[float | None, ...] = ROLLOFF_CHOICES if use_roll else (None,)
    first: _Candidate | None = None
    sign0: float | None = None
    for flip in (False, True):
        if flip and sign0 is None:
            break
        best: tuple[float, _Candidate] | None = None
        for lag in (False, True):
            for roll in rolls:
                c = _design_channel(i, g, freq, fc, coh, pm_target, max_lead, ts, kind, use_int,
                                    lag, roll, notes,
                                    force_sign=-sign0 if flip and sign0 is not None else None)
                if not c.feasible:
                    if first is None:
                        first = (c, np.zeros(freq.size, complex),
                                 (math.nan, (), math.nan, math.nan, 1.0), None)
                    continue
                if sign0 is None:
                    sign0 = float(np.sign(c.gain))
                k = c.response(freq)
                loop = g * k
                metrics = _margins(freq[trusted], loop[trusted])
                verdict = _siso_verdict(freq[trusted], loop[trusted], c)
                cand: _Candidate = (c, k, metrics, verdict)
                if first is None or not first[0].feasible:
                    first = cand
                ok = (verdict is True and math.isfinite(metrics[0])
                      and abs(metrics[0] / fc - 1.0) <= CROSSOVER_TOL)
                if ok and (best is None or metrics[4] > best[0]):
                    best = (metrics[4], cand)
        if best is not None:
            c = best[1][0]
            if flip:
                c = _with_notes(c, (*c.notes, "the sign from the phase at fc gave no stable "
                                    "loop; the other sign is used"))
            return (c, *best[1][1:])
    if first is None:  # pragma: no cover - every structure yields a candidate or a refusal
        raise RuntimeError("no candidate design")
    c = first[0]
    if c.feasible:
        c = _with_notes(c, (*c.notes, "no candidate structure gave a loop that is stable by its "
                            "own Nyquist verdict and crosses over within "
                            f"{100 * CROSSOVER_TOL:g} % of fc; the first is kept"))
    return (c, *first[1:])


def _with_notes(c: SISOController, notes: Sequence[str]) -> SISOController:
    return replace(c, notes=tuple(notes))


def _design_channel(i: int, g: np.ndarray, freq: np.ndarray, fc: float,
                    coh: np.ndarray | None, pm_target: float, max_lead: float,
                    ts: float | None, kind: str, use_int: bool, lag_on: bool,
                    roll: float | None, notes: list[str],
                    force_sign: float | None = None) -> SISOController:
    """One candidate design of one channel (``g`` includes the digital delay)."""
    ph = _phase_deg(g)
    logmag = np.log(np.maximum(np.abs(g), np.finfo(float).tiny))
    lag = _structure_lag(use_int, lag_on, roll)

    # the lead needed at every grid frequency with the least phase-costly structure, each
    # with its own sign, for the nearest feasible crossover
    wrapped = np.rad2deg(np.angle(g))
    least = _structure_lag(use_int, False, None if roll is None else ROLLOFF_FACTOR)
    pm0_grid = 180.0 + np.where(wrapped <= 0.0, wrapped, wrapped - 180.0) - least
    ok_grid = pm_target - pm0_grid <= max_lead
    if coh is not None:
        ok_grid &= coh >= COHERENCE_MIN
    if ts is not None:
        ok_grid &= freq < 0.5 / ts

    def refuse(reason: str) -> SISOController:
        near = None
        if ok_grid.any():
            cand = freq[ok_grid]
            near = float(cand[np.argmin(np.abs(np.log(cand / fc)))])
        return _controller(i, kind, 0.0, None, None, None, None, None, fc, sample_time=None,
                           feasible=False, reason=reason, nearest=near, notes=notes)

    if not freq[0] <= fc <= freq[-1]:
        return refuse(f"fc = {fc:g} Hz lies outside the grid ({freq[0]:g}-{freq[-1]:g} Hz)")
    if ts is not None and fc >= 0.5 / ts:
        return refuse(f"fc = {fc:g} Hz is at or above the Nyquist frequency {0.5 / ts:g} Hz of "
                      f"sample_time = {ts:g} s")
    if coh is not None:
        c_fc = _interp_log(freq, coh, fc)
        if c_fc < COHERENCE_MIN:
            return refuse(f"the coherence at fc = {fc:g} Hz is {c_fc:.2f} (below "
                          f"{COHERENCE_MIN:g}): the measured phase there is not trusted")
    # phase and magnitude of g at fc, interpolated in log f on the unwrapped phase
    ph_fc = _interp_log(freq, ph, fc)
    mag_fc = math.exp(_interp_log(freq, logmag, fc))
    wrapped_fc = 180.0 - (180.0 - ph_fc) % 360.0
    sign = (1.0 if wrapped_fc <= 0.0 else -1.0) if force_sign is None else float(force_sign)
    # the phase of sign * g at fc in (-360, 0]: (-180, 0] for the sign chosen from it
    x = wrapped_fc + (0.0 if sign > 0 else 180.0)
    phase_fc = x - 360.0 if x > 0.0 else x
    need = pm_target - (180.0 + phase_fc - lag)
    if need > max_lead:
        return refuse(f"phase_margin = {pm_target:g} deg at fc = {fc:g} Hz needs {need:.1f} deg "
                      f"of lead, more than max_lead = {max_lead:g}")
    fz = fp = None
    lead = 0.0
    if need > 0.0:
        lead = need
        sphi = math.sin(math.radians(need))
        a = (1.0 + sphi) / (1.0 - sphi)
        fz, fp = fc / math.sqrt(a), fc * math.sqrt(a)
    fi = INTEGRATOR_FRACTION * fc if use_int else None
    fl = INTEGRATOR_FRACTION * fc if lag_on else None
    fr = None if roll is None else roll * fc
    shape = abs(complex(_factors(np.array([2j * np.pi * fc]), 1.0, fi, fl, fz, fp, fr)[0]))
    gain = sign / (mag_fc * shape)
    if sign < 0:
        notes = [*notes, f"negative gain: the phase of g_{i + 1}{i + 1} at fc is "
                 f"{wrapped_fc:.1f} deg"]
    return _controller(i, kind, gain, fi, fl, fz, fp, fr, fc, lead_phase=lead, sample_time=ts,
                       notes=notes)


def _structure_lag(integrator: bool, lag: bool, roll: float | None) -> float:
    """Phase lag (deg) at ``wc`` of the integrator, lag and roll-off factors."""
    out = 0.0
    if integrator:
        out += math.degrees(math.atan(INTEGRATOR_FRACTION))
    if lag:
        out += math.degrees(math.atan(1.0 / INTEGRATOR_FRACTION))
    if roll is not None:
        out += math.degrees(math.atan(1.0 / roll))
    return out
