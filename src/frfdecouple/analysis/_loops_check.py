"""The closed MIMO loop on the measured, coupled plant: Nyquist verdict and certificate.

:func:`check_loops` judges ``L = H K`` on the raw plant by the generalized
Nyquist theorem on the data, and certifies (or not) that the independently
designed SISO loops stay stable together (``rho(E T~) < 1``). See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_int
from ..control import (
    CERTIFICATE_ROUNDING,
    LOW_SLOPE_TOL,
    MAX_PHASE_STEP_DEG,
    Winding,
    certificate_high_closure,
    certificate_low_closure,
    dc_rise,
    first_order_low,
    high_slope,
    interaction_rises_below,
    low_slope,
    mu_upper_bound,
    octave_index,
    siso_windings,
    spectral_radius,
    unresolved_loop,
    winding,
)
from ._loops_design import (
    COHERENCE_MIN,
    DC_ZERO_SLOPE,
    FRF,
    BlockDecoupling,
    LoopDesign,
    _coerce_frf,
    block_norms,
    trusted_bins,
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
    blocks : tuple of int or None
        With a :class:`BlockDecoupling` (block-diagonal controller), the block
        sizes; ``siso_stable`` then holds each block loop's own Nyquist
        verdict and ``certified`` is the block certificate.
    rho_block : ndarray (n_freq,) or None
        With blocks, ``rho([||E_ij||_2] diag(sigma_max(T~_j)))`` per
        frequency, the block certificate's measure (``margin = 1 -
        rho_block`` then, and ``worst_margin`` is its smallest value).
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
    blocks: tuple[int, ...] | None = None
    rho_block: np.ndarray | None = field(default=None, repr=False)

    @property
    def margin(self) -> np.ndarray:
        """The certificate margin per frequency: ``1 - rho(E T~)``, or ``1 - rho_block``."""
        if self.rho_block is not None:
            return 1.0 - self.rho_block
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
        if self.blocks is not None and self.rho_block is not None:
            lines.append(f"  blocks {self.blocks}: smallest margin 1 - rho([||E_ij||] "
                         f"diag(sigma_max(T~_j))) {self.worst_margin:.3g} at "
                         f"{self.worst_margin_freq:.4g} Hz; max rho(E T~) "
                         f"{float(np.max(self.rho_ET)):.3g}")
            siso = ", ".join(f"b{i + 1} {_word(v)}" for i, v in enumerate(self.siso_stable))
            lines.append(f"  block loops stable by their own Nyquist verdict: {siso}")
            for i, r in enumerate(self.siso_reasons):
                if r:
                    lines.append(f"    b{i + 1}: {r}")
            lines.extend(f"  note: {n}" for n in self.notes)
            return "\n".join(lines)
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
                open_loop_rhp_poles: int = 0,
                decoupling: BlockDecoupling | None = None) -> LoopCheck:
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
    decoupling : BlockDecoupling, optional
        Loops across blocks: ``controller`` is then a block-diagonal
        controller FRF ``Kd`` of shape ``(r, r)`` in the decoupled
        coordinates (one MIMO controller per block of ``decoupling.blocks``,
        zero outside the blocks), designed on its ``block_frfs``. The
        controller the plant meets is ``K = pinv(Tu) Kd pinv(Ty)``
        (``decoupling.input_transform @ Kd @ decoupling.output_transform``);
        the certificate is the block one (see Notes).

    Returns
    -------
    LoopCheck

    Raises
    ------
    TypeError
        ``frf`` is not an FRF (or a python-control FRD); ``controller`` is neither
        a LoopDesign nor an FRF; ``open_loop_rhp_poles`` is not an integer;
        ``decoupling`` is not a :class:`BlockDecoupling`, or it is given with a
        controller that is not an FRF.
    ValueError
        Shapes or grids do not match, ``open_loop_rhp_poles < 0``; the loop
        overflows (an entry of ``H K`` beyond ``1e308``); with
        ``decoupling``, the controller is not ``(r, r)`` or not block diagonal
        (an entry outside the blocks above ``1e-12`` times its largest).

    Notes
    -----
    **Nyquist.** ``det(I + L)`` on the positive grid, mirrored (conjugate)
    for the negative frequencies, closed at 0 by its low-frequency asymptote
    ``c s^p`` (``p`` from the slope of ``|det(I + L)|`` over the lowest
    octave, which must be close to a whole number, and the phase there close
    to the asymptote's; the contour is indented to the right of 0 round the
    integrators) and at infinity by 1 (the spectral radius of ``L`` at the top
    of the grid must be below 0.5, and not rising over the highest octave: log-log
    slope at most 0.15, else the grid stops on the flank of a resonance). The
    phase must not step by more than 45 deg between neighbouring bins, nor may
    that of any factor of ``det(I + L) = prod(1 + l_i) det(I + E T~)`` (the
    product alone can hide whole turns: a mode shared by two channels between
    two bins), nor that of a loop ``l_i`` itself by more than 90 deg where
    ``|l_i| >= 0.1`` (an unresolved mode can take it round -1 between the bins;
    :func:`~frfdecouple.control.unresolved_loop`). Otherwise ``stable`` is
    ``None``. A designed loop with an integrator is never closed at 0 as a small
    loop (its ``|L|`` grows without bound below the grid), and a count above
    ``open_loop_rhp_poles`` (impossible) is undetermined, not unstable.
    Integrators that cancel plant zeros at DC (an imaginary-axis pole-zero
    cancellation, which the theorem excludes) give ``stable = False``: the
    closed loop keeps a pole at ``s = 0``.

    **Certificate.** With ``Lam`` the loop matrix in the SISO loops'
    coordinates (``G diag(k)``), ``T~ = diag(lam_ii / (1 + lam_ii))`` and
    ``E = (Lam - diag Lam) diag(Lam)^-1`` (equal to ``(G - G~) G~^-1``), the
    loop is stable if the plant is stable, every SISO loop is, and
    ``rho(E T~) < 1`` at every frequency (``(E T~)_ij = lam_ij / (1 +
    lam_jj)``). On the data this is checked at every positive grid
    frequency, and below the grid by a closure at 0
    (:func:`~frfdecouple.control.certificate_low_closure`): ``rho(E T~)`` must not
    rise toward DC over the lowest octave, or rise only toward a limit the data
    give (the plant's interaction ``E`` not rising, each loop in a power-law
    asymptote, ``rho(E T~(0)) < 1``); coupling that still grows at the lowest bin
    (it reaches its DC value below the grid) is not certified, nor is a
    ``rho(E T~)`` still rising over the highest octave
    (:func:`~frfdecouple.control.certificate_high_closure`). The conservative
    forms ``rho(|E| |T~|) < 1`` and ``max_i |t~_i| mu(E) < 1`` (D-scaled upper
    bound of ``mu``) are reported beside it.

    **Blocks.** With a :class:`BlockDecoupling`, ``Lam = G Kd`` with ``G =
    pinv(Ty) H pinv(Tu)`` (the decoupled plant of ``frf``), ``T~_j =
    Lam_jj (I + Lam_jj)^-1`` the complementary sensitivity of block ``j``
    and ``E = (G - blockdiag G) blockdiag(G)^-1``. The loop is certified if
    the plant is stated stable, every block loop is stable by its own
    generalized Nyquist verdict (``det(I + Lam_jj)``) and ``rho(N
    diag(sigma_max(T~_j))) < 1`` at every positive grid frequency, with
    ``N[i, j] = ||E_ij||_2`` (``inf`` where ``G_jj`` is singular): then
    ``rho(E T~) <= rho(N diag(sigma_max(T~_j))) < 1`` and ``det(I + L) =
    prod_j det(I + Lam_jj) det(I + E T~)`` does not encircle the origin more
    than its block factors; as above, the block measure must also not rise
    toward DC over the lowest octave, nor toward the top over the highest (else
    the certificate is withheld: the grid does not reach far enough).
    ``rho_ET`` is ``rho(E T~)`` itself, ``rho_abs`` ``rho(|E T~|)``; the ``mu``
    bound (diagonal structure) is not defined for full blocks and is NaN.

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

    A block-diagonal controller on a block decoupling (blocks ``(2, 1)``): a
    low proportional gain on each block's inverse static gain, ``0.01
    S_j(f_0)^-1``.

    >>> import numpy as np
    >>> p = fd.examples.planted_block_system(3, blocks=(2, 1), n_freq=800, seed=1)
    >>> bd = fd.decouple_blocks(p.frf, p.blocks)
    >>> Kd = np.zeros((3, 3, p.frf.n_freq), complex)
    >>> for sl, S in zip(bd.slices, bd.block_frfs):
    ...     Kd[sl, sl] = 0.01 * np.linalg.inv(S.H[:, :, 0].real)[:, :, None]
    >>> chk = fd.check_loops(p.frf, fd.FRF(p.frf.freq, Kd), decoupling=bd)
    >>> chk.verdict, chk.blocks
    ('certified', (2, 1))
    """
    P = check_int(open_loop_rhp_poles, "open_loop_rhp_poles", minimum=0)
    if decoupling is not None:
        if not isinstance(decoupling, BlockDecoupling):
            raise TypeError(f"decoupling must be a BlockDecoupling (from decouple_blocks or "
                            f"apply_blocks), got {type(decoupling).__name__}")
        return _check_blocks(_coerce_frf(frf), controller, decoupling, P)
    return _check(_coerce_frf(frf), controller, P, with_mu=True)


BLOCK_DIAGONAL_TOL = 1e-12
"""Largest entry of a block controller outside its blocks, relative to its largest entry."""


def _check_blocks(frf: FRF, controller: Any, dec: BlockDecoupling, P: int) -> LoopCheck:
    """:func:`check_loops` with a block-diagonal controller on a :class:`BlockDecoupling`."""
    if not isinstance(controller, FRF):
        raise TypeError(f"with decoupling=, controller must be a block-diagonal controller FRF "
                        f"(r, r) in the decoupled coordinates, got {type(controller).__name__}")
    r = dec.rank
    if (frf.n_out, frf.n_in) != (dec.frf.n_out, dec.frf.n_in):
        raise ValueError(
            f"the plant is {frf.n_out} x {frf.n_in} but the block decoupling is of a "
            f"{dec.frf.n_out} x {dec.frf.n_in} plant")
    if (controller.n_out, controller.n_in) != (r, r):
        raise ValueError(
            f"controller must be the block-diagonal controller in the decoupled coordinates, "
            f"shape (r, r) = ({r}, {r}) for blocks {dec.blocks}, got "
            f"({controller.n_out}, {controller.n_in})")
    _same_grid(frf, controller, "controller")
    Kd = np.asarray(controller.H)
    inside = np.zeros((r, r), dtype=bool)
    for s in dec.slices:
        inside[s, s] = True
    big = float(np.max(np.abs(Kd))) if Kd.size else 0.0
    off = float(np.max(np.abs(Kd[~inside]))) if (~inside).any() else 0.0
    if not np.isfinite(big) or off > BLOCK_DIAGONAL_TOL * big:
        bi, bj = (int(x) for x in np.unravel_index(
            int(np.argmax(np.where(inside[:, :, None], 0.0, np.abs(Kd)))) // Kd.shape[2], (r, r)))
        raise ValueError(
            f"controller is not block diagonal for blocks {dec.blocks}: its largest entry "
            f"outside the blocks, |K[{bi}, {bj}]| = {off:.3g}, exceeds {BLOCK_DIAGONAL_TOL:g} "
            f"times its largest entry {big:.3g}")
    notes: list[str] = []
    Kraw = np.einsum("ia,abf->ibf", dec.input_transform,
                     np.einsum("abf,bj->ajf", Kd, dec.output_transform))
    L = np.einsum("ijf,jkf->ikf", frf.H, Kraw)
    G = np.einsum("ij,jkf->ikf", dec.output_transform,
                  np.einsum("ijf,jk->ikf", frf.H, dec.input_transform))
    Lam = np.einsum("ijf,jkf->ikf", G, Kd)
    _check_loop_finite(L, Lam)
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
    sign, logabs = np.linalg.slogdet(np.eye(n) + Ls)
    with np.errstate(over="ignore"):  # |det(I + L)| beyond 1e308: inf, not a minimum
        mag = np.exp(logabs)
    kmin = int(np.argmin(mag))
    sv = np.linalg.svd(np.eye(n) + Ls, compute_uv=False)[:, -1]
    ksv = int(np.argmin(sv))
    w = _count(freq, Ls)

    Lp = _stack(Lam[:, :, pos])
    sl = dec.slices
    nb = len(sl)
    counts = [_count(freq, Lp[:, s, s]) for s in sl]
    blk_stable: list[bool | None] = [None if c.count is None else c.count == 0 for c in counts]
    blk_reasons: list[str | None] = [c.reason for c in counts]
    for i, c in enumerate(counts):
        if c.count not in (None, 0):
            blk_reasons[i] = f"det(I + Lam_{i + 1}{i + 1}) encircles the origin {c.count} time(s)"
    ET = np.zeros_like(Lp)
    smax_T = np.zeros((freq.size, nb))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for j, sj in enumerate(sl):
            Sj = _inv_or_inf(np.eye(sj.stop - sj.start) + Lp[:, sj, sj])  # (I + Lam_jj)^-1
            smax_T[:, j] = np.linalg.norm(Lp[:, sj, sj] @ Sj, ord=2, axis=(1, 2))
            for i, si in enumerate(sl):
                if i != j:
                    ET[:, si, sj] = Lp[:, si, sj] @ Sj  # E_ij T~_j = Lam_ij (I + Lam_jj)^-1
    N = np.moveaxis(block_norms(FRF(freq, G[:, :, pos]), dec.blocks), 2, 0)  # (n_freq, nb, nb)
    with np.errstate(invalid="ignore"):
        M = N * smax_T[:, None, :]
    M = np.where(np.isnan(M), np.inf, M)  # inf * 0: an unbounded E_ij is not certified
    finite = np.all(np.isfinite(M), axis=(1, 2))
    rho_block = np.full(freq.size, np.inf)
    if finite.any():
        rho_block[finite] = spectral_radius(M[finite])
    rho_ET = _radius(ET)
    rho_abs = _radius(np.abs(ET))
    # det(I + L) = det(I + Lam) = prod_j det(I + Lam_jj) det(I + E T~)
    if w.count is None and all(c.count is not None for c in counts):
        wE = _count(freq, ET)
        if wE.count is not None:
            notes.append(f"det(I + L) counted as the product of the block factors "
                         f"det(I + Lam_jj) and det(I + E T~) (the direct count was "
                         f"undetermined: {w.reason})")
            w = Winding(sum(int(c.count) for c in counts if c.count is not None) + wE.count,
                        None, w.low_order)
    if w.count is not None:
        blk_dets = [np.exp(1j * np.angle(np.linalg.slogdet(np.eye(s_.stop - s_.start)
                                                            + Lp[:, s_, s_])[0]))
                    for s_ in sl]
        w = _alias_check(freq, w, blk_dets, ET, "det(I + Lam_{0}{0})")
    if w.count is not None:
        rises = _block_interaction_rises(freq, rho_block, N)
        if rises is not None:
            w = Winding(None, rises, w.low_order)
    stable, reason = _nyquist_verdict(w, P)
    cancel = _dc_cancellation(frf, Kraw, freq, pos, None, None)
    if cancel is not None:
        stable, reason = False, cancel
    kw = int(np.argmax(rho_block))
    base_ok = P == 0 and all(v is True for v in blk_stable)
    # below and above the grid, the block measure must be known to stay below 1: not rising
    # toward DC over the lowest octave (nor toward the top over the highest)
    low = high = None
    if base_ok:
        low = _block_low_closure(freq, rho_block)
        high = None if low is not None else certificate_high_closure(freq, rho_block)
    rho_ok = bool(np.all(rho_block < 1.0))
    base_ok = base_ok and low is None and high is None
    certified = bool(base_ok and rho_ok)
    if P != 0:
        cert_reason = f"the plant is not stated stable (open_loop_rhp_poles = {P})"
    elif not all(v is True for v in blk_stable):
        bad = [f"b{i + 1} ({_word(v)})" for i, v in enumerate(blk_stable) if v is not True]
        cert_reason = ("not every block loop is stable by its own Nyquist verdict: "
                       + ", ".join(bad))
    elif not rho_ok:
        cert_reason = (f"rho([||E_ij||] diag(sigma_max(T~_j))) reaches {rho_block[kw]:.3g} >= 1 "
                       f"at {freq[kw]:.4g} Hz ({int((rho_block >= 1).sum())} of {freq.size} "
                       "grid frequencies)")
    elif low is not None:
        cert_reason = f"the grid does not reach low enough for the certificate: {low}"
    elif high is not None:
        cert_reason = f"the grid does not reach high enough for the certificate: {high}"
    else:
        cert_reason = (f"all conditions hold: plant stated stable, every block loop stable, "
                       f"rho([||E_ij||] diag(sigma_max(T~_j))) <= {rho_block[kw]:.3g} < 1 on "
                       "the grid")
    if not pos.all():
        notes.append("the 0 Hz bin is left out of the check")
    if r < min(frf.n_out, frf.n_in):
        notes.append(f"the controller acts through {r} decoupled channels of the "
                     f"{frf.n_out} x {frf.n_in} plant (K = pinv(Tu) Kd pinv(Ty))")
    loci = np.sort_complex(np.linalg.eigvals(Ls)).T
    names = tuple(f"c{i + 1}" for i in range(r))
    return LoopCheck(
        stable=stable, winding=w.count, open_loop_rhp_poles=P, reason=reason,
        certified=certified, certificate_reason=cert_reason, freq=freq, rho_ET=rho_ET,
        rho_abs=rho_abs, mu_E=np.full(freq.size, np.nan), t_max=smax_T.max(axis=1),
        worst_margin=float(1.0 - rho_block[kw]), worst_margin_freq=float(freq[kw]),
        certified_abs=bool(base_ok and np.all(rho_abs < 1.0)), certified_mu=False,
        siso_stable=tuple(blk_stable), siso_reasons=tuple(blk_reasons),
        min_abs_det=float(mag[kmin]), min_abs_det_freq=float(freq[kmin]),
        min_inverse_sensitivity=float(sv[ksv]), min_inverse_sensitivity_freq=float(freq[ksv]),
        loop=FRF(freq, np.moveaxis(Lp, 0, 2), inputs=names, outputs=names),
        char_loci=loci, notes=tuple(notes), blocks=dec.blocks, rho_block=rho_block)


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
    with np.errstate(over="ignore", invalid="ignore"):
        L = np.einsum("ijf,jkf->ikf", frf.H, Kd)
    if Lam is None:
        Lam = L
    _check_loop_finite(L, Lam)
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
    with np.errstate(over="ignore"):  # |det(I + L)| beyond 1e308: inf, not a minimum
        mag = np.exp(logabs)
    w = _count(freq, Ls, unbounded_low=integrators is not None and any(integrators))
    kmin = int(np.argmin(mag))
    sv = np.linalg.svd(I + Ls, compute_uv=False)[:, -1]
    ksv = int(np.argmin(sv))

    # -- the certificate, in the SISO loops' coordinates ------------------------------
    Lp = _stack(Lam[:, :, pos])
    r = Lp.shape[1]
    lam = np.einsum("fii->fi", Lp)
    siso = siso_windings(freq, lam.T, integrators=None if integrators is None
                         else np.array(integrators, dtype=bool))
    if P == 0:  # a stable loop's 1 + l_i cannot encircle the origin anticlockwise
        siso = [Winding(None, f"1 + l_{i + 1} encircles the origin {s.count} time(s) "
                        "anticlockwise, impossible with the plant stated stable (it would "
                        "leave a negative number of closed-loop RHP poles): the data miss part "
                        "of the curve", s.low_order)
                if s.count is not None and s.count > 0 else s for i, s in enumerate(siso)]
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
    if w.count is not None:
        w = _alias_check(freq, w, [1.0 + lam.T[i] for i in range(r)], ET, "1 + l_{}")
    if w.count is not None:
        unres = [u for u in unresolved_loop(freq, lam.T) if u is not None]
        if unres:
            w = Winding(None, "a loop of det(I + L): " + unres[0], w.low_order)
    rho_ET = _radius(ET)
    if w.count is not None:
        # the closure at 0 also needs det(I + E T~) in its asymptote below the grid, which is
        # not known where the plant's interaction E itself still grows there
        rises = interaction_rises_below(freq, rho_ET, Lp[:octave_index(freq) + 1])
        if rises is not None:
            w = Winding(None, rises, w.low_order)
    stable, reason = _nyquist_verdict(w, P)
    cancel = _dc_cancellation(frf, Kd, freq, pos, integrators, g_diag)
    if cancel is not None:
        stable, reason = False, cancel
    if stable is True and isinstance(controller, LoopDesign) and g_diag is not None:
        # an open (refused) channel whose plant integrates: K does not act on that pole at
        # s = 0, a cancellation in H K that the count cannot see; the closed loop keeps it
        # (or moves it through the coupling, either way)
        slopes = low_slope(freq, np.abs(g_diag[:, pos]))
        held = [i for i, c in enumerate(controller.controllers)
                if not c.feasible and slopes[i] < -DC_ZERO_SLOPE]
        if held:
            open_ = ", ".join(f"c{i + 1} (slope {slopes[i]:.2f})" for i in held)
            stable, reason = None, (
                f"the loops of {open_} are open (their crossovers were refused) and their "
                "plants integrate at low frequency: the controller does not act on that pole "
                "at s = 0, which the count cannot see; the closed loop keeps it, or moves it "
                "through the coupling")
    rho_abs = _radius(np.abs(ET))
    finite = np.all(np.isfinite(E), axis=(1, 2))
    mu = np.full(freq.size, np.inf if with_mu else np.nan)
    if with_mu and finite.any():
        mu[finite] = mu_upper_bound(E[finite])
    t_max = np.abs(t).max(axis=1)
    with np.errstate(invalid="ignore"):
        t_mu = t_max * mu  # inf * 0 where E is unbounded and t~ vanishes: undefined (NaN)
    kw = int(np.argmax(rho_ET))
    base_ok = P == 0 and all(v is True for v in siso_stable)
    # below the grid: rho(E T~) must be known to stay below 1 down to DC (any of the forms
    # bounds rho(E T~) on the grid, this closure carries it below)
    low = (certificate_low_closure(freq, rho_ET, Lp[:octave_index(freq) + 1])
           if base_ok else None)
    high = certificate_high_closure(freq, rho_ET) if base_ok and low is None else None
    rho_ok = bool(np.all(rho_ET < 1.0))
    base_ok = base_ok and low is None and high is None
    certified = bool(base_ok and rho_ok)
    if P != 0:
        cert_reason = f"the plant is not stated stable (open_loop_rhp_poles = {P})"
    elif not all(v is True for v in siso_stable):
        bad = [f"c{i + 1} ({_word(v)})" for i, v in enumerate(siso_stable) if v is not True]
        cert_reason = "not every SISO loop is stable by its own Nyquist verdict: " + ", ".join(bad)
    elif not rho_ok:
        cert_reason = (f"rho(E T~) reaches {rho_ET[kw]:.3g} >= 1 at {freq[kw]:.4g} Hz "
                       f"({int((rho_ET >= 1).sum())} of {freq.size} grid frequencies)")
    elif low is not None:
        cert_reason = f"the grid does not reach low enough for the certificate: {low}"
    elif high is not None:
        cert_reason = f"the grid does not reach high enough for the certificate: {high}"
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


def _alias_check(freq: np.ndarray, w: Winding, factors: list[np.ndarray], ET: np.ndarray,
                 label: str) -> Winding:
    """The direct count ``w`` of ``det(I + L)``, or undetermined when a factor turns unseen.

    ``det(I + L) = prod_i F_i det(I + E T~)`` (``factors`` the ``F_i`` per frequency: the
    SISO factors ``1 + l_i`` or the block factors ``det(I + Lam_jj)``). The step test on
    the product alone cannot see whole turns: two channels with the same lightly damped
    mode between two bins each turn by -180 deg there and the product by -360 deg, a
    wrapped step of about 0. Where some factor steps by more than ``MAX_PHASE_STEP_DEG``
    between neighbouring bins the product's small step proves nothing, and the count is
    undetermined. (Factors that are not finite, where some ``1 + lam_jj`` vanishes, leave
    the count as it is.)
    """
    with np.errstate(invalid="ignore"):
        sign_E = np.linalg.slogdet(np.eye(ET.shape[1]) + ET)[0] if np.all(
            np.isfinite(ET)) else None
    if sign_E is None:
        return w
    curves = [*factors, sign_E]
    names = [label.format(i + 1) for i in range(len(factors))] + ["det(I + E T~)"]
    worst, where, who = 0.0, 0, ""
    for name, F in zip(names, curves, strict=True):
        if not np.all(np.isfinite(F)) or np.any(F == 0):
            return w
        st = np.abs(np.rad2deg(np.angle(F[1:] / F[:-1])))
        k = int(np.argmax(st))
        if st[k] > worst:
            worst, where, who = float(st[k]), k, name
    if worst <= MAX_PHASE_STEP_DEG:
        return w
    return Winding(None, (
        f"the phase of the factor {who} of det(I + L) steps by {worst:.0f} deg between "
        f"{freq[where]:g} and {freq[where + 1]:g} Hz (more than {MAX_PHASE_STEP_DEG:g} deg): "
        "the grid is too coarse to follow it, and the product's smaller step may hide whole "
        "turns (a mode shared by several channels between two bins)"), w.low_order)


def _block_interaction_rises(freq: np.ndarray, rho: np.ndarray, N: np.ndarray) -> str | None:
    """The block form of :func:`~frfdecouple.control.interaction_rises_below`: the block
    measure ``rho`` and the block interaction ``rho(N)`` (``N_ij = ||E_ij||``) both rise
    toward DC over the lowest octave, so the count's closure at 0 is not known."""
    slope = dc_rise(freq, rho)
    k = octave_index(freq)
    if slope is None or math.isnan(slope) or not np.all(np.isfinite(N[:k + 1])):
        return None
    rho_N = spectral_radius(N[:k + 1])
    s_N = float(low_slope(freq[:k + 1], np.maximum(rho_N, CERTIFICATE_ROUNDING)[None, :])[0])
    if not s_N < -LOW_SLOPE_TOL:
        return None
    return (f"the grid does not reach low enough for the closure at 0: the block measure "
            f"rises toward DC (log-log slope {slope:.2f} over the lowest octave from "
            f"{freq[0]:g} Hz, where it is {rho[0]:.3g}), and so does the block interaction "
            f"rho([||E_ij||]) (slope {s_N:.2f}), so det(I + L) leaves its apparent asymptote "
            "below the grid")


def _block_low_closure(freq: np.ndarray, rho: np.ndarray) -> str | None:
    """The block certificate's closure at 0: its measure not rising toward DC over the lowest
    octave (log-log slope at least ``-LOW_SLOPE_TOL``), or at most ``CERTIFICATE_ROUNDING``."""
    slope = dc_rise(freq, rho)
    if slope is None:
        return None
    if math.isnan(slope):
        return "the block measure is not finite over the lowest octave"
    return (f"rho([||E_ij||] diag(sigma_max(T~_j))) rises toward DC below the grid (log-log "
            f"slope {slope:.2f} over the lowest octave from {freq[0]:g} Hz, where it is "
            f"{rho[0]:.3g}): the grid does not reach low enough to bound it")


def _nyquist_verdict(w: Winding, P: int) -> tuple[bool | None, str | None]:
    """``stable`` and ``reason`` from the count: stable iff it equals ``P``.

    A count above ``P`` is impossible (``Z = P - N`` closed-loop RHP poles would be
    negative): ``P`` is understated or the data miss part of the curve; undetermined.
    """
    if w.count is None:
        return None, w.reason
    if w.count == P:
        return True, w.reason
    if w.count > P:
        return None, (f"det(I + L) encircles the origin {w.count} time(s) anticlockwise, more "
                      f"than the {P} open-loop RHP pole(s) stated, which is impossible (the "
                      "closed loop would have a negative number of RHP poles): either more "
                      "poles are unstable than stated, or the data miss part of the curve (the "
                      "closure at 0 or at infinity, or a turn between bins)")
    return False, (f"det(I + L) encircles the origin {w.count} time(s) anticlockwise, not "
                   f"{P} (the open-loop RHP poles stated): {P - w.count} closed-loop pole(s) in "
                   "the right half plane")


def _check_loop_finite(L: np.ndarray, Lam: np.ndarray) -> None:
    """Refuse a loop that overflows (plant and controller both in units far from 1)."""
    for name, M in (("H K", L), ("the loop in the decoupled coordinates", Lam)):
        if not np.all(np.isfinite(M)):
            raise ValueError(
                f"the loop {name} overflows (an entry beyond 1e308): the plant and the "
                "controller are in units too far apart; rescale them (their product is what "
                "the check needs)")


def _radius(M: np.ndarray) -> np.ndarray:
    """:func:`spectral_radius` per frequency, ``inf`` where ``M`` is not finite (some
    ``1 + lam_jj`` vanishes on the grid)."""
    ok = np.all(np.isfinite(M), axis=(1, 2))
    if ok.all():
        return spectral_radius(M)
    out = np.full(M.shape[0], np.inf)
    if ok.any():
        out[ok] = spectral_radius(M[ok])
    return out


def _inv_or_inf(A: np.ndarray) -> np.ndarray:
    """``inv`` of each matrix of a stack, ``inf`` entries where one is singular."""
    try:
        return np.asarray(np.linalg.inv(A))
    except np.linalg.LinAlgError:
        # the singular matrices by numpy's rank rule (smallest singular value at most
        # n eps of the largest), inverted batched without them
        s = np.linalg.svd(A, compute_uv=False)
        ok = s[:, -1] > s[:, 0] * A.shape[-1] * np.finfo(float).eps
        out = np.full(A.shape, np.inf, dtype=complex)
        if ok.any():
            out[ok] = np.linalg.inv(A[ok])
        return out


def _count(freq: np.ndarray, M: np.ndarray, *, unbounded_low: bool = False) -> Winding:
    """The Nyquist count of ``det(I + M(jw))`` for a stack ``M`` ``(n_freq, n, n)``.

    ``unbounded_low``: ``M`` is known to grow without bound toward DC (a designed loop with
    an integrator), so the small-loop closure at 0 is not used.
    """
    n = M.shape[1]
    sign, logabs = np.linalg.slogdet(np.eye(n) + M)
    with np.errstate(over="ignore"):  # beyond 1e308: not finite, the count is undetermined
        mag = np.exp(logabs)
    k_top = freq.size - max(3, int(freq.size - np.searchsorted(freq, 0.5 * freq[-1])))
    eig_hi = np.linalg.eigvals(M[max(k_top, 0):])
    eig_top = eig_hi[-1]
    k_oct = octave_index(freq)
    eig_low = np.linalg.eigvals(M[:k_oct + 1])
    rad_low = np.abs(eig_low).max(axis=1)
    return winding(freq, np.unwrap(np.angle(sign))[None, :], mag[None, :],
                   np.array([np.angle(1.0 + eig_top).sum()]), np.array([np.abs(eig_top).max()]),
                   np.array([np.angle(1.0 + eig_low[0]).sum()]), rad_low[:1],
                   low_slope(freq[:k_oct + 1], rad_low[None, :]),
                   np.array([first_order_low(freq, eig_low)]),
                   np.array([np.angle(1.0 + eig_low[-1]).sum()]), k_oct,
                   unbounded_low=np.array([unbounded_low]),
                   top_radius_slope=high_slope(freq[max(k_top, 0):],
                                               np.abs(eig_hi).max(axis=1)[None, :]))[0]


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
