"""SISO loop design on arrays: one classical controller per channel ``g_ii(f)``.

The numerical core of :func:`frfdecouple.design_loops` (which calls it on a
decoupling's diagonal) and of the robust search's ``criterion="loops"``: it
knows nothing of decoupling objects, only of a grid (Hz) and the channels'
frequency responses. See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .._errors import check_real
from ..data import FRF
from ._nyquist import low_slope, siso_windings

__all__ = [
    "SISOController",
    "ChannelDesigns",
    "design_channels",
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

    def summary(self) -> str:
        """One readable line: the channel, the structure and its corner frequencies (Hz).

        Examples
        --------
        >>> from frfdecouple.control._siso import _controller
        >>> print(_controller(0, "lead_lag", 2.0, 1.0, None, None, None, None, 10.0).summary())
        c1: lead_lag at 10 Hz, gain 2, integrator 1 Hz
        """
        head = f"c{self.channel + 1}: {self.kind} at {self.bandwidth:g} Hz"
        if not self.feasible:
            near = ("" if self.nearest_bandwidth is None
                    else f"; nearest feasible crossover {self.nearest_bandwidth:g} Hz")
            return f"{head}, refused (loop left open): {self.reason}{near}"
        parts = [f"gain {self.gain:.4g}"]
        for label, value in (("integrator", self.integrator_freq), ("lag", self.lag_freq),
                             ("lead zero", self.lead_zero_freq),
                             ("lead pole", self.lead_pole_freq),
                             ("roll-off", self.rolloff_freq)):
            if value is not None:
                parts.append(f"{label} {value:.4g} Hz")
        if self.lead_phase:
            parts.append(f"lead {self.lead_phase:.3g} deg")
        if self.sample_time is not None:
            parts.append(f"digital, Ts {self.sample_time:g} s")
        return f"{head}, " + ", ".join(parts)

    @property
    def has_integrator(self) -> bool:
        """Whether ``k`` has a pole at ``s = 0``."""
        return self.feasible and self.integrator_freq is not None

    def response(self, freq: Any) -> np.ndarray:
        """``k`` at the frequencies ``freq`` (Hz): ``k(j w)``, or ``k(e^{j w Ts})`` if digital.

        Examples
        --------
        >>> import numpy as np
        >>> from frfdecouple.control._siso import _controller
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
            # c overflows only for fc * sample_time below about 1e-308, where the prewarped
            # Tustin map is s = j w to rounding
            s = (1j * c * np.tan(np.pi * f * self.sample_time) if math.isfinite(c)
                 else 2j * np.pi * f)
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
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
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


#: Largest relative error at the crossover of the discrete coefficients ``num_z / den_z``
#: against the Tustin response they stand for, beyond which a note says so.
TUSTIN_RTOL = 1e-4


def _tustin_accuracy(num_z: np.ndarray, den_z: np.ndarray, gain: float, fi: float | None,
                     fl: float | None, fz: float | None, fp: float | None, fr: float | None,
                     fc: float, ts: float) -> str | None:
    """A note when ``num_z / den_z`` at ``fc`` misses the response they discretise.

    The expanded polynomials in ``z`` have their roots crowded near ``z = 1`` when the
    sampling is many times faster than the crossover; their coefficients then lose the
    response to rounding (or over/underflow for a ``sample_time`` decades below ``1/fc``).
    """
    want = complex(_factors(np.array([2j * np.pi * fc]), gain, fi, fl, fz, fp, fr)[0])
    z = np.exp(2j * np.pi * fc * ts)
    with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
        got = complex(np.polyval(num_z, z) / np.polyval(den_z, z))
        err = abs(got - want) / abs(want) if want != 0 else 0.0
    finite = bool(np.all(np.isfinite(num_z)) and np.all(np.isfinite(den_z)))
    if finite and err <= TUSTIN_RTOL:
        return None
    what = (f"reproduce k at fc = {fc:g} Hz only to a relative error of {err:.2g}"
            if finite and math.isfinite(err) else "over- or underflow")
    return (f"num_z/den_z {what} "
            f"(fc * sample_time = {fc * ts:.3g}; the expanded polynomials in z lose the "
            "response to rounding when the sampling is much faster than the crossover, and "
            "over/underflow at the ends of the float range); implement the controller from its "
            "factors (the corner frequencies, discretised one by one)")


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
        # a sample_time many decades below 1/fc over- or underflows the products, as do
        # corners beyond 1e100 Hz the leading coefficients (noted by _tustin_accuracy)
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            k_zpk = float(np.real(num[0] / den[0]))
            z_d, p_d, k_d = bilinear_zpk(np.array(zeros), np.array(poles), k_zpk, c / 2.0)
            nz, dz = zpk2tf(z_d, p_d, k_d)
        num_z, den_z = np.atleast_1d(np.real(nz)), np.atleast_1d(np.real(dz))
        tustin_note = _tustin_accuracy(num_z, den_z, gain, fi, fl, fz, fp, fr, fc, sample_time)
        if tustin_note is not None:
            notes = [*notes, tustin_note]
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


def trusted_bins(frf: FRF) -> np.ndarray:
    """Bins whose multiple coherence is at least ``COHERENCE_MIN`` on every output (all without)."""
    if frf.coherence is None:
        return np.ones(frf.n_freq, bool)
    return np.asarray(frf.coherence.min(axis=0) >= COHERENCE_MIN)


def check_loops_bandwidth(frf: FRF, bandwidth: Any, *, what: str = "the loops") -> float:
    """``bandwidth`` (Hz) checked for loops designed on ``frf``: a positive real number
    inside the span of the trusted positive frequencies (:func:`trusted_bins`), of which
    there must be at least 3; returned as a float.

    ``what`` names the caller in the message (``"criterion='loops'"``, ``"the report's
    loops section"``). Raises ``TypeError`` / ``ValueError`` naming ``bandwidth``.
    """
    fc = check_real(bandwidth, "bandwidth", positive=True)
    pos = (frf.freq > 0) & trusted_bins(frf)
    if pos.sum() < 3:
        raise ValueError(f"{what} needs at least 3 positive frequencies with a coherence of "
                         f"at least {COHERENCE_MIN:g}, got {int(pos.sum())}")
    lo, hi = float(frf.freq[pos][0]), float(frf.freq[pos][-1])
    if not lo <= fc <= hi:
        raise ValueError(f"bandwidth = {fc:g} Hz lies outside the grid's trusted positive "
                         f"frequencies ({lo:g}-{hi:g} Hz)")
    return fc


def _zoh_delay(freq: np.ndarray, ts: float) -> np.ndarray:
    """Zero-order hold and one sample of delay: ``sinc(f Ts) exp(-j 3 pi f Ts)``."""
    return np.sinc(freq * ts) * np.exp(-3j * np.pi * freq * ts)


def _siso_verdict(freq: np.ndarray, loop: np.ndarray, c: SISOController) -> bool | None:
    """A channel's own Nyquist verdict (the channel stated stable: 0 encirclements)."""
    if not c.feasible:
        return None
    w = siso_windings(freq, loop[None, :], integrators=np.array([c.has_integrator]))[0]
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
                k = c.response(freq) if c.feasible else None
                if k is not None and not np.all(np.isfinite(k)):
                    c, k = _refuse_overflow(c, g, freq, notes), None
                if k is None:  # refused
                    if first is None:
                        first = (c, np.zeros(freq.size, complex),
                                 (math.nan, (), math.nan, math.nan, 1.0), None)
                    continue
                if sign0 is None:
                    sign0 = float(np.sign(c.gain))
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


def _refuse_overflow(c: SISOController, g: np.ndarray, freq: np.ndarray,
                     notes: Sequence[str]) -> SISOController:
    """The refusal of a design whose response overflows on the grid (``|g(fc)|`` zero or
    below about ``1e-300``: the gain that crosses over there is not representable)."""
    fc = c.bandwidth
    mag = _interp_log(freq, np.abs(g), fc)
    return _controller(c.channel, c.kind, 0.0, None, None, None, None, None, fc,
                       feasible=False, notes=notes, reason=(
                           f"|g_{c.channel + 1}{c.channel + 1}| at fc = {fc:g} Hz is {mag:.3g}: "
                           f"the gain that crosses over there ({abs(c.gain):.3g}) makes the "
                           "controller's response overflow on the grid (the channel is zero, "
                           "or in units too small: rescale the data)"))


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


@dataclass(frozen=True)
class ChannelDesigns:
    """One controller per channel, designed on arrays (see :func:`design_channels`).

    Attributes
    ----------
    controllers : tuple of SISOController
    k : ndarray (r, n_freq)
        Each controller's response on the grid it was designed on.
    crossover, phase_margin, gain_margin, modulus_margin : ndarray (r,)
    other_crossovers : tuple of tuple of float
    siso_stable : tuple of (bool or None)
        Each loop's own Nyquist verdict on the trusted bins.
    """

    controllers: tuple[SISOController, ...]
    k: np.ndarray = field(repr=False)
    crossover: np.ndarray
    other_crossovers: tuple[tuple[float, ...], ...]
    phase_margin: np.ndarray
    gain_margin: np.ndarray
    modulus_margin: np.ndarray
    siso_stable: tuple[bool | None, ...]


def design_channels(freq: np.ndarray, g: np.ndarray, bandwidth: np.ndarray, *,
                    coherence: np.ndarray | None = None, trusted: np.ndarray | None = None,
                    phase_margin: float = 45.0, max_lead: float = 60.0,
                    sample_time: float | None = None, kind: str = "lead_lag",
                    integral_action: bool = True, rolloff: bool = True) -> ChannelDesigns:
    """Design one SISO controller per channel ``g[i]`` on a positive grid (validated input).

    The design of :func:`frfdecouple.design_loops` (see there for the
    structure, the choices and the refusals), on arrays: ``freq`` ``(n,)``
    positive and increasing (Hz), ``g`` ``(r, n)`` the channels,
    ``bandwidth`` ``(r,)`` the target crossovers (Hz), ``coherence`` ``(r,
    n)`` the lowest coherence of the sensors feeding each channel, ``trusted``
    ``(n,)`` the bins the margins and verdicts use (at least 3).

    References
    ----------
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*, 2nd
    ed., Wiley 2005, chapters 2 and 10.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple.control import design_channels
    >>> f = np.geomspace(0.1, 100.0, 300)
    >>> g = (1.0 / (2j * np.pi * f * (1 + 2j * np.pi * f / 50.0)))[None, :]
    >>> d = design_channels(f, g, np.array([2.0]))
    >>> round(float(d.crossover[0]), 1), d.siso_stable
    (2.0, (True,))
    """
    r = g.shape[0]
    ts = sample_time
    trusted = np.ones(freq.size, bool) if trusted is None else np.asarray(trusted, bool)
    delay = None if ts is None else _zoh_delay(freq, ts)
    slopes = low_slope(freq[trusted], np.abs(g[:, trusted]))
    controllers: list[SISOController] = []
    cross, others, pms, gms, mms, verdicts = [], [], [], [], [], []
    k_all = np.zeros((r, freq.size), dtype=complex)
    for i in range(r):
        gi = g[i] if delay is None else g[i] * delay
        use_int = bool(integral_action)
        notes: list[str] = []
        if use_int and slopes[i] > DC_ZERO_SLOPE:
            use_int = False
            notes.append(
                f"integral action refused: |g_{i + 1}{i + 1}| rises with slope {slopes[i]:.2f} "
                f"over the lowest octave from {freq[0]:g} Hz (a zero at DC); an integrator "
                "would cancel it and leave a closed-loop pole at s = 0")
        c, k_pos, metrics, verdict = _choose_channel(
            i, gi, freq, float(bandwidth[i]), None if coherence is None else coherence[i],
            phase_margin, max_lead, ts, kind, use_int, bool(rolloff), notes, trusted)
        controllers.append(c)
        k_all[i] = k_pos
        fc, more, pm, gm, mm = metrics
        cross.append(fc)
        others.append(more)
        pms.append(pm)
        gms.append(gm)
        mms.append(mm)
        verdicts.append(verdict)
    return ChannelDesigns(
        controllers=tuple(controllers), k=k_all, crossover=np.array(cross),
        other_crossovers=tuple(others), phase_margin=np.array(pms), gain_margin=np.array(gms),
        modulus_margin=np.array(mms), siso_stable=tuple(verdicts))
