"""The closed MIMO loop on the measured, coupled plant: Nyquist verdict and certificate.

:func:`check_loops` judges ``L = H K`` on the raw plant by the generalized
Nyquist theorem on the data, and certifies (or not) that the independently
designed SISO loops stay stable together (``rho(E T~) < 1``). See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_int
from ._loops_design import (
    COHERENCE_MIN,
    DC_ZERO_SLOPE,
    FRF,
    LoopDesign,
    _coerce_frf,
    trusted_bins,
)
from ._nyquist import (
    Winding,
    first_order_low,
    low_slope,
    mu_upper_bound,
    octave_index,
    siso_windings,
    spectral_radius,
    winding,
)

__all__ = ["LoopCheck", "check_loops"]


@dataclass(frozen=True)
class LoopCheck:
    """Stability of the closed MIMO loop ``L = H K`` judged on the data (see :func:`check_loops`).

    Attributes
    ----------
    stable : bool or None
        Generalized Nyquist verdict: ``winding == open_loop_rhp_poles``;
        ``None`` when the data cannot decide (``reason`` says why).
    winding : int or None
        Anticlockwise encirclements of the origin by ``det(I + L(jw))`` over
        the whole contour.
    open_loop_rhp_poles : int
        As stated by the user.
    reason : str or None
        Why ``stable`` is ``None`` or ``False``.
    certified : bool
        The independence certificate: plant stated stable, every SISO loop
        stable by its own Nyquist verdict, and ``rho(E T~) < 1`` at every
        grid frequency.
    certificate_reason : str
        Which condition failed, or that all hold.
    freq : ndarray (n_freq,)
        The grid (Hz, positive frequencies).
    rho_ET : ndarray (n_freq,)
        ``rho(E T~)``; ``margin = 1 - rho_ET``.
    rho_abs : ndarray (n_freq,)
        ``rho(|E| |T~|)`` (more conservative).
    mu_E : ndarray (n_freq,)
        D-scaled upper bound of ``mu(E)`` (diagonal structure).
    t_max : ndarray (n_freq,)
        ``max_i |t~_i|``; the structured test is ``t_max * mu_E < 1``.
    worst_margin, worst_margin_freq : float
        Smallest ``1 - rho(E T~)`` and where (Hz).
    certified_abs, certified_mu : bool
        The certificate with ``rho(|E| |T~|) < 1``, or with
        ``max_i |t~_i| < 1 / mu(E)``, in place of ``rho(E T~) < 1``.
    siso_stable : tuple of (bool or None)
        Each SISO loop's own Nyquist verdict on the data.
    siso_reasons : tuple of (str or None)
    min_abs_det, min_abs_det_freq : float
        Smallest ``|det(I + L)|`` on the grid and where (Hz).
    min_inverse_sensitivity, min_inverse_sensitivity_freq : float
        ``min_w 1 / sigma_max(S(jw)) = min_w sigma_min(I + L(jw))`` and where.
    loop : FRF
        The loop in the coordinates the SISO loops were designed in,
        ``G diag(k)`` (with a :class:`LoopDesign`) or ``H K`` (with a
        controller FRF), ``(r, r)``.
    char_loci : ndarray (n, n_freq)
        Eigenvalues of ``L(jw)`` (characteristic loci), sorted per frequency
        by real part.
    notes : tuple of str
    """

    stable: bool | None
    winding: int | None
    open_loop_rhp_poles: int
    reason: str | None
    certified: bool
    certificate_reason: str
    freq: np.ndarray = field(repr=False)
    rho_ET: np.ndarray = field(repr=False)
    rho_abs: np.ndarray = field(repr=False)
    mu_E: np.ndarray = field(repr=False)
    t_max: np.ndarray = field(repr=False)
    worst_margin: float
    worst_margin_freq: float
    certified_abs: bool
    certified_mu: bool
    siso_stable: tuple[bool | None, ...]
    siso_reasons: tuple[str | None, ...] = field(repr=False)
    min_abs_det: float = float("nan")
    min_abs_det_freq: float = float("nan")
    min_inverse_sensitivity: float = float("nan")
    min_inverse_sensitivity_freq: float = float("nan")
    loop: FRF | None = field(default=None, repr=False)
    char_loci: np.ndarray | None = field(default=None, repr=False)
    notes: tuple[str, ...] = ()

    @property
    def margin(self) -> np.ndarray:
        """The certificate margin ``1 - rho(E T~)`` per frequency."""
        return 1.0 - self.rho_ET

    @property
    def verdict(self) -> str:
        """``"certified"``, ``"stable, not certified"``, ``"unstable"`` or ``"undetermined"``."""
        if self.stable is False:
            return "unstable"
        if self.certified:
            return "certified"
        if self.stable:
            return "stable, not certified"
        return "undetermined"

    def summary(self) -> str:
        """A readable report, its first line the verdict."""
        lines = [f"Verdict: {self.verdict}"]
        w = "undetermined" if self.winding is None else str(self.winding)
        lines.append(f"  generalized Nyquist: det(I + L) encircles the origin {w} time(s) "
                     f"anticlockwise; open-loop RHP poles stated: {self.open_loop_rhp_poles}")
        if self.reason:
            lines.append(f"  reason: {self.reason}")
        lines.append(f"  smallest |det(I + L)| {self.min_abs_det:.3g} at "
                     f"{self.min_abs_det_freq:.4g} Hz; min 1/sigma_max(S) "
                     f"{self.min_inverse_sensitivity:.3g} at "
                     f"{self.min_inverse_sensitivity_freq:.4g} Hz")
        lines.append(f"  certificate: {'yes' if self.certified else 'no'} "
                     f"({self.certificate_reason})")
        with np.errstate(invalid="ignore"):
            tm = self.t_max * self.mu_E
        tm_max = float(np.nanmax(tm)) if not np.all(np.isnan(tm)) else float("nan")
        lines.append(f"  smallest margin 1 - rho(E T~) {self.worst_margin:.3g} at "
                     f"{self.worst_margin_freq:.4g} Hz; max rho(|E||T~|) "
                     f"{float(np.max(self.rho_abs)):.3g}, max t~ mu(E) "
                     f"{tm_max:.3g}; conservative forms "
                     f"certify: rho(|E||T~|) {'yes' if self.certified_abs else 'no'}, mu "
                     f"{'yes' if self.certified_mu else 'no'}")
        siso = ", ".join(f"c{i + 1} {_word(v)}" for i, v in enumerate(self.siso_stable))
        lines.append(f"  SISO loops stable by their own Nyquist verdict: {siso}")
        for i, r in enumerate(self.siso_reasons):
            if r:
                lines.append(f"    c{i + 1}: {r}")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _word(v: bool | None) -> str:
    return "undetermined" if v is None else ("yes" if v else "NO")


def _stack(H: np.ndarray) -> np.ndarray:
    return np.moveaxis(H, 2, 0)


def _same_grid(frf: FRF, other: FRF, what: str) -> None:
    if other.n_freq != frf.n_freq or not np.allclose(other.freq, frf.freq, rtol=1e-9, atol=0):
        raise ValueError(
            f"{what} must be on the plant's grid ({frf.n_freq} frequencies "
            f"{frf.freq[0]:g}-{frf.freq[-1]:g} Hz), got {other.n_freq} frequencies "
            f"{other.freq[0]:g}-{other.freq[-1]:g} Hz")


def check_loops(frf: Any, controller: LoopDesign | FRF, *,
                open_loop_rhp_poles: int = 0) -> LoopCheck:
    """Judge the closed MIMO loop ``L = H K`` on the measured plant, and certify the SISO loops.

    Parameters
    ----------
    frf : FRF
        The raw plant ``H`` (``n_out x n_in``) the controller will meet, for
        example the measured FRF the decoupling came from, or another
        measurement of the same plant on the same grid.
    controller : LoopDesign or FRF
        A :func:`design_loops` result (the SISO loops are its channels, in
        the decoupled coordinates ``G = pinv(Ty) H pinv(Tu)``), or a
        controller FRF of shape ``(n_in, n_out)`` on the plant's grid (then
        each output is its own loop: the loop matrix is ``H K``).
    open_loop_rhp_poles : int
        Number of right-half-plane poles of ``L`` (of the plant: the
        controllers add none), as the user knows it. The certificate needs 0.

    Returns
    -------
    LoopCheck

    Raises
    ------
    TypeError
        ``controller`` is neither; ``open_loop_rhp_poles`` is not an integer.
    ValueError
        Shapes or grids do not match, ``open_loop_rhp_poles < 0``.

    Notes
    -----
    **Nyquist.** ``det(I + L)`` on the positive grid, mirrored (conjugate)
    for the negative frequencies, closed at 0 by its low-frequency asymptote
    ``c s^p`` (``p`` from the slope of ``|det(I + L)|`` over the lowest
    octave, which must be close to a whole number, and the phase there close
    to the asymptote's; the contour is indented to the right of 0 round the
    integrators) and at infinity by 1 (the spectral radius of ``L`` at the top
    of the grid must be below 0.5). The phase must not step by more than
    45 deg between neighbouring bins. Otherwise ``stable`` is ``None``.
    Integrators that cancel plant zeros at DC (an imaginary-axis pole-zero
    cancellation, which the theorem excludes) give ``stable = False``: the
    closed loop keeps a pole at ``s = 0``.

    **Certificate.** With ``Lam`` the loop matrix in the SISO loops'
    coordinates (``G diag(k)``), ``T~ = diag(lam_ii / (1 + lam_ii))`` and
    ``E = (Lam - diag Lam) diag(Lam)^-1`` (equal to ``(G - G~) G~^-1``), the
    loop is stable if the plant is stable, every SISO loop is, and
    ``rho(E T~) < 1`` at every frequency (``(E T~)_ij = lam_ij / (1 +
    lam_jj)``). On the data this is checked at every positive grid
    frequency. The conservative forms ``rho(|E| |T~|) < 1`` and
    ``max_i |t~_i| mu(E) < 1`` (D-scaled upper bound of ``mu``) are reported
    beside it.

    References
    ----------
    A. G. J. MacFarlane and I. Postlethwaite, "The generalized Nyquist
    stability criterion and multivariable root loci", Int. J. Control 25
    (1977); P. Grosdidier and M. Morari, "Interaction measures for systems
    under decentralized control", Automatica 22 (1986); S. Skogestad and
    I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley 2005,
    sections 4.9 and 10.6.

    Examples
    --------
    >>> import frfdecouple as fd
    >>> ex = fd.examples.paper_example(n_freq=1000)
    >>> d = fd.apply(ex.frf, ex.Ty, ex.Tu)
    >>> chk = fd.check_loops(ex.frf, fd.design_loops(d, 20.0))
    >>> chk.verdict
    'certified'
    """
    return _check(_coerce_frf(frf), controller,
                  check_int(open_loop_rhp_poles, "open_loop_rhp_poles", minimum=0), with_mu=True)


def _check(frf: FRF, controller: LoopDesign | FRF, P: int, *, with_mu: bool) -> LoopCheck:
    """:func:`check_loops` on validated input; ``with_mu=False`` skips the mu bound (NaN)."""
    notes: list[str] = []
    if isinstance(controller, LoopDesign):
        dec = controller.decoupling
        if (frf.n_out, frf.n_in) != (dec.frf.n_out, dec.frf.n_in):
            raise ValueError(
                f"the plant is {frf.n_out} x {frf.n_in} but the loops were designed for a "
                f"{dec.frf.n_out} x {dec.frf.n_in} plant")
        _same_grid(frf, controller.K, "the LoopDesign")
        delay = (np.ones(frf.n_freq) if controller.loop_delay is None
                 else controller.loop_delay)
        Kd = controller.K.H * delay
        k = controller.diagonal * delay
        G = np.einsum("ij,jkf->ikf", dec.output_transform,
                      np.einsum("ijf,jk->ikf", frf.H, dec.input_transform))
        Lam = G * k[None, :, :]
        integrators = [c.has_integrator for c in controller.controllers]
        g_diag = np.einsum("iif->if", G)
    elif isinstance(controller, FRF):
        if (controller.n_out, controller.n_in) != (frf.n_in, frf.n_out):
            raise ValueError(
                f"controller must have shape (n_in, n_out) = ({frf.n_in}, {frf.n_out}) for "
                f"this plant, got ({controller.n_out}, {controller.n_in})")
        _same_grid(frf, controller, "controller")
        Kd = controller.H
        Lam = None
        integrators = None
        g_diag = None
    else:
        raise TypeError(f"controller must be a LoopDesign or an FRF (n_in, n_out), got "
                        f"{type(controller).__name__}")
    L = np.einsum("ijf,jkf->ikf", frf.H, Kd)
    if Lam is None:
        Lam = L
    trusted = trusted_bins(frf)
    pos = (frf.freq > 0) & trusted
    freq = frf.freq[pos]
    if freq.size < 3:
        raise ValueError(f"the plant has {freq.size} positive frequencies with a coherence of "
                         f"at least {COHERENCE_MIN:g}; the check needs at least 3")
    if not trusted.all():
        notes.append(f"{int((~trusted).sum())} of {frf.n_freq} bins have a coherence below "
                     f"{COHERENCE_MIN:g} on some output and are left out of the check "
                     f"(it runs on {freq[0]:g}-{freq[-1]:g} Hz)")
    Ls = _stack(L[:, :, pos])
    n = Ls.shape[1]
    I = np.eye(n)
    sign, logabs = np.linalg.slogdet(I + Ls)
    mag = np.exp(logabs)
    w = _count(freq, Ls)
    kmin = int(np.argmin(mag))
    sv = np.linalg.svd(I + Ls, compute_uv=False)[:, -1]
    ksv = int(np.argmin(sv))

    # -- the certificate, in the SISO loops' coordinates ------------------------------
    Lp = _stack(Lam[:, :, pos])
    r = Lp.shape[1]
    lam = np.einsum("fii->fi", Lp)
    siso = siso_windings(freq, lam.T)
    siso_stable: list[bool | None] = [None if s.count is None else s.count == 0 for s in siso]
    siso_reasons: list[str | None] = [s.reason for s in siso]
    for i, s in enumerate(siso):
        if s.count not in (None, 0):
            siso_reasons[i] = f"1 + l_{i + 1} encircles the origin {s.count} time(s)"
    if isinstance(controller, LoopDesign):
        for i, c in enumerate(controller.controllers):
            if not c.feasible:
                siso_stable[i] = None
                siso_reasons[i] = f"the crossover was refused ({c.reason}): the loop is open"
    if integrators is not None and g_diag is not None:
        slopes = low_slope(freq, np.abs(g_diag[:, pos]))
        for i, has in enumerate(integrators):
            if has and slopes[i] > DC_ZERO_SLOPE:
                siso_stable[i] = False
                siso_reasons[i] = ("its integrator cancels the channel's zero at DC: a "
                                   "closed-loop pole at s = 0")
    with np.errstate(divide="ignore", invalid="ignore"):
        t = lam / (1.0 + lam)
        ET = Lp / (1.0 + lam)[:, None, :]
        ET[:, np.arange(r), np.arange(r)] = 0.0
        E = Lp / lam[:, None, :]
        E[:, np.arange(r), np.arange(r)] = 0.0
    # det(I + L) = det(I + Lam) = prod(1 + lam_ii) det(I + E T~): where the direct count
    # is undetermined, the factors' counts (each with its own closures and steps) add up
    if w.count is None and all(x.count is not None for x in siso):
        wE = _count(freq, ET)
        if wE.count is not None:
            notes.append(f"det(I + L) counted as the product of the SISO factors 1 + l_i and "
                         f"det(I + E T~) (the direct count was undetermined: {w.reason})")
            w = Winding(sum(int(x.count) for x in siso if x.count is not None) + wE.count,
                        None, w.low_order)
    stable: bool | None = None if w.count is None else w.count == P
    reason = w.reason
    if stable is False and w.count is not None:
        reason = (f"det(I + L) encircles the origin {w.count} time(s) anticlockwise, not "
                  f"{P} (the open-loop RHP poles stated): {P - w.count} closed-loop pole(s) in "
                  "the right half plane")
    cancel = _dc_cancellation(frf, Kd, freq, pos, integrators, g_diag)
    if cancel is not None:
        stable, reason = False, cancel
    rho_ET = spectral_radius(ET)
    rho_abs = spectral_radius(np.abs(ET))
    finite = np.all(np.isfinite(E), axis=(1, 2))
    mu = np.full(freq.size, np.inf if with_mu else np.nan)
    if with_mu and finite.any():
        mu[finite] = mu_upper_bound(E[finite])
    t_max = np.abs(t).max(axis=1)
    with np.errstate(invalid="ignore"):
        t_mu = t_max * mu  # inf * 0 where E is unbounded and t~ vanishes: undefined (NaN)
    kw = int(np.argmax(rho_ET))
    base_ok = P == 0 and all(v is True for v in siso_stable)
    certified = bool(base_ok and np.all(rho_ET < 1.0))
    if P != 0:
        cert_reason = f"the plant is not stated stable (open_loop_rhp_poles = {P})"
    elif not all(v is True for v in siso_stable):
        bad = [f"c{i + 1} ({_word(v)})" for i, v in enumerate(siso_stable) if v is not True]
        cert_reason = "not every SISO loop is stable by its own Nyquist verdict: " + ", ".join(bad)
    elif not certified:
        cert_reason = (f"rho(E T~) reaches {rho_ET[kw]:.3g} >= 1 at {freq[kw]:.4g} Hz "
                       f"({int((rho_ET >= 1).sum())} of {freq.size} grid frequencies)")
    else:
        cert_reason = (f"all conditions hold: plant stated stable, every SISO loop stable, "
                       f"rho(E T~) <= {rho_ET[kw]:.3g} < 1 on the grid")
    if not pos.all():
        notes.append("the 0 Hz bin is left out of the check")
    loci = np.sort_complex(np.linalg.eigvals(Ls)).T
    names = tuple(f"c{i + 1}" for i in range(r))
    return LoopCheck(
        stable=stable, winding=w.count, open_loop_rhp_poles=P, reason=reason,
        certified=certified, certificate_reason=cert_reason, freq=freq, rho_ET=rho_ET,
        rho_abs=rho_abs, mu_E=mu, t_max=t_max, worst_margin=float(1.0 - rho_ET[kw]),
        worst_margin_freq=float(freq[kw]),
        certified_abs=bool(base_ok and np.all(rho_abs < 1.0)),
        certified_mu=bool(base_ok and np.all(np.nan_to_num(t_mu, nan=np.inf) < 1.0)),
        siso_stable=tuple(siso_stable), siso_reasons=tuple(siso_reasons),
        min_abs_det=float(mag[kmin]), min_abs_det_freq=float(freq[kmin]),
        min_inverse_sensitivity=float(sv[ksv]), min_inverse_sensitivity_freq=float(freq[ksv]),
        loop=FRF(freq, np.moveaxis(Lp, 0, 2), inputs=names, outputs=names),
        char_loci=loci, notes=tuple(notes))


def _count(freq: np.ndarray, M: np.ndarray) -> Winding:
    """The Nyquist count of ``det(I + M(jw))`` for a stack ``M`` ``(n_freq, n, n)``."""
    n = M.shape[1]
    sign, logabs = np.linalg.slogdet(np.eye(n) + M)
    eig_top = np.linalg.eigvals(M[-1])
    k_oct = octave_index(freq)
    eig_low = np.linalg.eigvals(M[:k_oct + 1])
    rad_low = np.abs(eig_low).max(axis=1)
    return winding(freq, np.unwrap(np.angle(sign))[None, :], np.exp(logabs)[None, :],
                   np.array([np.angle(1.0 + eig_top).sum()]), np.array([np.abs(eig_top).max()]),
                   np.array([np.angle(1.0 + eig_low[0]).sum()]), rad_low[:1],
                   low_slope(freq[:k_oct + 1], rad_low[None, :]),
                   np.array([first_order_low(freq, eig_low)]),
                   np.array([np.angle(1.0 + eig_low[-1]).sum()]), k_oct)[0]


def _dc_cancellation(frf: FRF, Kd: np.ndarray, freq: np.ndarray, pos: np.ndarray,
                     integrators: list[bool] | None, g_diag: np.ndarray | None) -> str | None:
    """Integrators that cancel plant zeros at DC (the closed loop keeps a pole at 0)."""
    if integrators is not None and g_diag is not None:
        slopes = low_slope(freq, np.abs(g_diag[:, pos]))
        bad = [i for i, has in enumerate(integrators) if has and slopes[i] > DC_ZERO_SLOPE]
        if bad:
            names = ", ".join(f"c{i + 1}" for i in bad)
            return (f"the integrators of {names} cancel the plant's zero at DC: the closed "
                    "loop keeps a pole at s = 0")
        return None
    # a controller FRF: compare the low-frequency slopes of the products of the singular
    # values (|det| for square matrices) of K and H over the lowest octave
    n_oct = octave_index(freq) + 1
    sk_ = np.linalg.svd(_stack(Kd[:, :, pos][:, :, :n_oct]), compute_uv=False).prod(axis=1)
    sh_ = np.linalg.svd(_stack(frf.H[:, :, pos][:, :, :n_oct]), compute_uv=False).prod(axis=1)
    if np.any(sk_ == 0) or np.any(sh_ == 0):
        return None
    sk, sh = low_slope(freq[:n_oct], sk_), low_slope(freq[:n_oct], sh_)
    if sk <= -DC_ZERO_SLOPE and sh >= DC_ZERO_SLOPE:
        return (f"the controller's integrators (product of its singular values with slope "
                f"{float(sk):.2f} at low frequency) cancel the plant's zeros at DC (slope "
                f"{float(sh):.2f}): the closed loop keeps a pole at s = 0")
    return None
