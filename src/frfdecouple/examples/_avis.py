"""An AVIS-like benchmark: a rigid payload on four isolator modules, simulated.

The Eindhoven active vibration isolation system (AVIS) on which the tensor
decoupling paper was validated is not available here; :func:`avis_like` is
its closest honest substitute, built from first principles (rigid-body
dynamics on springs plus a few flexible payload modes), with a kinematic
(Jacobian) decoupling computed from the nominal geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_int, check_real
from ..data._frf import FRF
from ._compose import check_plant_finite, check_plant_size, noise_factor

__all__ = ["AvisLike", "AvisParams", "avis_like", "rigid_body_jacobian"]

#: Order of the six rigid-body coordinates (translations of the centre of
#: gravity in m, small rotations about axes through it in rad).
DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
#: Actuator names: one vertical (z) and one horizontal force per module;
#: modules 1 and 3 push along x, modules 2 and 4 along y.
INPUT_NAMES = ("F1z", "F1x", "F2z", "F2y", "F3z", "F3x", "F4z", "F4y")
#: Geophone names: vertical and horizontal velocity on modules 1, 2 and 3.
OUTPUT_NAMES = ("v1z", "v1x", "v2z", "v2y", "v3z", "v3x")

_EX, _EY, _EZ = np.eye(3)
#: (module index, unit direction) of each actuator, in INPUT_NAMES order.
_ACTUATORS = ((0, _EZ), (0, _EX), (1, _EZ), (1, _EY), (2, _EZ), (2, _EX), (3, _EZ), (3, _EY))
#: (module index, unit direction) of each geophone, in OUTPUT_NAMES order.
_SENSORS = ((0, _EZ), (0, _EX), (1, _EZ), (1, _EY), (2, _EZ), (2, _EX))


def _skew(p: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``_skew(p) @ w == np.cross(p, w)``."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _point_jacobian(p: np.ndarray) -> np.ndarray:
    """``(3, 6)`` map from rigid-body coordinates to the displacement of point ``p``.

    A point at ``p`` (relative to the centre of gravity) of a rigid body
    translated by ``t`` and rotated by the small angles ``theta`` moves by
    ``t + theta x p = t - p x theta``.
    """
    return np.hstack([np.eye(3), -_skew(p)])


def rigid_body_jacobian(points: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """``(n, 6)`` Jacobian of point motions along given directions w.r.t. the rigid-body DOFs.

    Row ``i`` is ``[d_i, p_i x d_i]``: the velocity along unit direction
    ``d_i`` of a point at ``p_i`` (relative to the centre of gravity) is
    ``row_i @ [v; w]``; by the principle of virtual work its transpose maps a
    force ``f_i`` along ``d_i`` at ``p_i`` to the wrench (force, torque about
    the centre of gravity) ``[d_i; p_i x d_i] f_i``.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Point positions in m relative to the centre of gravity.
    directions : array_like, shape (n, 3)
        Unit directions.

    Returns
    -------
    ndarray, shape (n, 6)

    Examples
    --------
    >>> import numpy as np
    >>> J = rigid_body_jacobian([[1.0, 0.0, -0.5]], [[1.0, 0.0, 0.0]])
    >>> J.round(3).tolist()  # an x force below the CoG also tilts about y
    [[1.0, 0.0, 0.0, 0.0, -0.5, 0.0]]
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    Dn = np.asarray(directions, dtype=float).reshape(-1, 3)
    if P.shape != Dn.shape:
        raise ValueError(f"points and directions must both be (n, 3), got {P.shape} and {Dn.shape}")
    return np.hstack([Dn, np.cross(P, Dn)])


@dataclass(frozen=True)
class AvisParams:
    """Everything :func:`avis_like` used (SI units, frequencies in Hz).

    Attributes
    ----------
    seed, snr_db : int, float
        The arguments.
    mass : float
        Payload mass (kg).
    inertia : ndarray (3, 3)
        Inertia tensor about the true centre of gravity (kg m^2), in the
        machine frame (principal axes slightly tilted).
    cog_offset : ndarray (3,)
        True centre of gravity minus the nominal one (m); the kinematic
        decoupling uses the nominal one.
    module_points : ndarray (4, 3)
        Module attachment points relative to the true centre of gravity (m);
        actuators, geophones and isolator springs act there.
    module_points_nominal : ndarray (4, 3)
        The same relative to the nominal centre of gravity.
    k_vertical, k_horizontal : ndarray (4,)
        Isolator stiffness per module (N/m); the horizontal one acts in x and y.
    c_vertical, c_horizontal : ndarray (4,)
        Isolator viscous damping per module (N s/m).
    flex_freq, flex_damping : ndarray (n_flex,)
        Free-free natural frequencies (Hz) and modal damping ratios of the
        flexible payload modes.
    flex_shapes : ndarray (n_flex, 4, 3)
        Mass-normalised flexible mode shapes (displacement per unit modal
        coordinate, m / sqrt(kg)) at the four module points.
    M, D, K : ndarray (6 + n_flex, 6 + n_flex)
        Mass, damping and stiffness matrices in the coordinates
        ``[x, y, z, rx, ry, rz, eta_1, ..., eta_n_flex]``.
    B : ndarray (6 + n_flex, 8)
        Actuator forces -> generalised forces.
    C : ndarray (6, 6 + n_flex)
        Generalised coordinates -> geophone displacements (their velocities
        are the outputs).
    rigid_freq : ndarray (6,)
        Undamped suspension frequencies (Hz) of the rigid payload on its
        isolators (``M``, ``K`` restricted to the six rigid-body coordinates).
    natural_freq : ndarray (6 + n_flex,)
        Undamped natural frequencies (Hz) of the whole model.
    noise_std : ndarray (6, 8, n_freq)
        Standard deviation of the complex noise added to each entry.
    """

    seed: int
    snr_db: float
    mass: float
    inertia: np.ndarray = field(repr=False)
    cog_offset: np.ndarray = field(repr=False)
    module_points: np.ndarray = field(repr=False)
    module_points_nominal: np.ndarray = field(repr=False)
    k_vertical: np.ndarray = field(repr=False)
    k_horizontal: np.ndarray = field(repr=False)
    c_vertical: np.ndarray = field(repr=False)
    c_horizontal: np.ndarray = field(repr=False)
    flex_freq: np.ndarray
    flex_damping: np.ndarray
    flex_shapes: np.ndarray = field(repr=False)
    M: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    rigid_freq: np.ndarray = field(default_factory=lambda: np.zeros(6))
    natural_freq: np.ndarray = field(default_factory=lambda: np.zeros(6), repr=False)
    noise_std: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)


@dataclass(frozen=True)
class AvisLike:
    """The AVIS-like benchmark plant (see :func:`avis_like`).

    Attributes
    ----------
    frf : FRF
        Noisy 6x8 velocity FRF (geophones x actuators, m/s per N) with ``std``.
    Ty_kinematic : ndarray (6, 6)
        Rigid-body velocities at the nominal centre of gravity -> geophone
        readings (the sensor Jacobian).
    Tu_kinematic : ndarray (6, 8)
        Actuator forces -> wrench at the nominal centre of gravity (the
        actuator Jacobian). ``pinv(Ty) H pinv(Tu)`` is the kinematically
        decoupled plant (``Decoupling`` convention).
    params : AvisParams
        Everything used to build it.
    H_true : ndarray (6, 8, n_freq)
        The noise-free FRF.
    """

    frf: FRF
    Ty_kinematic: np.ndarray
    Tu_kinematic: np.ndarray
    params: AvisParams
    H_true: np.ndarray = field(repr=False)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The noise-free plant as a state-space model ``(A, B, C, D)``.

        State ``x = [q; dq/dt]`` (the generalised coordinates of
        ``params.M`` and their velocities), input the 8 actuator forces,
        output the 6 geophone velocities: ``A = [[0, I], [-M^-1 K, -M^-1 D]]``,
        ``B = [0; M^-1 B]``, ``C = [0, C]``, ``D = 0``, so that
        ``C (j w I - A)^-1 B`` is :attr:`H_true` at ``w = 2 pi f``.

        Examples
        --------
        >>> import numpy as np
        >>> from frfdecouple.examples import avis_like
        >>> a = avis_like(n_freq=50, snr_db=np.inf)
        >>> A, B, C, D = a.state_space()
        >>> s = 2j * np.pi * a.frf.freq[10]
        >>> H = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B)
        >>> bool(np.allclose(H, a.H_true[:, :, 10]))
        True
        """
        p = self.params
        n = p.M.shape[0]
        Minv = np.linalg.inv(p.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ p.K, -Minv @ p.D]])
        B = np.vstack([np.zeros((n, p.B.shape[1])), Minv @ p.B])
        C = np.hstack([np.zeros((p.C.shape[0], n)), p.C])
        return A, B, C, np.zeros((p.C.shape[0], p.B.shape[1]))

    def __str__(self) -> str:
        p = self.params
        fr = ", ".join(f"{v:.2f}" for v in p.rigid_freq)
        ff = ", ".join(f"{v:.1f}" for v in p.flex_freq)
        return (
            f"AVIS-like plant (seed {p.seed}, SNR {p.snr_db:g} dB): 6 geophones x 8 actuators, "
            f"{self.frf.n_freq} frequencies {self.frf.freq[0]:g}-{self.frf.freq[-1]:g} Hz\n"
            f"  payload {p.mass:g} kg; suspension modes [{fr}] Hz; flexible modes [{ff}] Hz"
        )


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def avis_like(
    seed: int = 0,
    snr_db: float = 40.0,
    *,
    n_freq: int = 2000,
    f_min: float = 0.25,
    f_max: float = 500.0,
    n_flex: int = 4,
    mass: float = 600.0,
    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
    cog_shift: tuple[float, float, float] = (0.0, 0.0, 0.0),
    stiffness_scale: Any = 1.0,
    noise_seed: int | None = None,
) -> AvisLike:
    """Simulated AVIS-like active vibration isolation plant: 8 actuators, 6 geophones.

    The defaults reproduce the plant of earlier versions bit for bit.

    Parameters
    ----------
    seed : int
        Seeds everything random: stiffness spread, inertia tilt, centre of
        gravity offset, flexible modes, noise. Same seed, same plant.
    snr_db : float
        Signal-to-noise ratio in dB as defined in the Notes, ``>= -5000`` (``inf``: no
        noise).
    n_freq : int
        Number of frequencies (>= 2).
    f_min, f_max : float
        Grid edges in Hz, ``0 < f_min < f_max``.
    n_flex : int
        Number of flexible payload modes, 0 to 6 (default 4).
    mass : float
        Payload mass in kg (default 600). The isolator damping follows it so
        that the damping ratios stay as stated below.
    inertia_scale : (float, float, float)
        Factors on the principal moments of inertia (the payload's mass
        distribution: ``(1, 1, 2)`` spreads the mass out in the horizontal
        plane); default ``(1, 1, 1)``.
    cog_shift : (float, float, float)
        Displacement (m) of the payload's true centre of gravity, added to
        the seeded offset: a payload placed off centre. The kinematic
        decoupling keeps the nominal geometry, as on a machine whose model
        does not know the payload.
    stiffness_scale : float or array_like (4,) or (2, 4)
        Factors on the isolator stiffness per module (row 0 vertical, row 1
        horizontal; one row scales both), on top of the seeded spread: for
        example airmounts set to other pressures, unevenly. The damping
        follows the stiffness (same damping ratios).
    noise_seed : int, optional
        Seed of the measurement noise alone (default: drawn from ``seed``'s
        generator, after everything else). Sets of one machine with other
        payloads take the machine's ``seed`` and their own ``noise_seed``.

    Returns
    -------
    AvisLike

    Notes
    -----
    **Physics.**

    *Payload.* A rigid body of 600 kg (inertia about its centre of gravity
    about 48, 80, 113 kg m^2 about x, y, z; principal axes tilted by a
    seeded angle of a few degrees, so the inertia tensor has small products
    of inertia). Coordinates ``q = [x, y, z, rx, ry, rz]``: translations of
    the centre of gravity and small rotations about it.

    *Isolators.* Four modules at the corners of a 1.0 m x 0.7 m rectangle,
    0.2 m **below** the centre of gravity (the mount plane). Each acts as a
    spring-damper in z (airmount, nominal 37 kN/m, damping ratio about 0.1
    for the vertical mode) and in x and y (nominal 13.3 kN/m, about 0.08),
    with a seeded +-8 % (1 sigma) module-to-module spread. The stiffness is
    ``K = sum_k J_k^T diag(kh, kh, kv) J_k`` with the point Jacobian
    ``J_k = [I, -skew(p_k)]`` of module point ``p_k``; the damping likewise.
    Because the mount plane lies below the centre of gravity, ``K`` couples x
    with ry and y with rx (rocking modes), and because the damping-to-
    stiffness ratio differs between directions the damping is not
    proportional. The six suspension (rigid-body) modes lie between about
    1 and 5 Hz (``params.rigid_freq``).

    *Actuators and sensors.* Eight force actuators, one vertical and one
    horizontal per module (modules 1 and 3 push along x, 2 and 4 along y),
    and six geophones (velocity sensors), vertical plus horizontal on modules
    1, 2 and 3 (horizontal along the same axis as that module's actuator), at
    the module points. The true centre of gravity is offset from the nominal
    one by a seeded 1-2 cm.

    *Flexible modes.* ``n_flex`` lightly damped free-free payload modes
    (modal damping 1-2 %), one drawn log-uniformly in each of ``n_flex``
    equal log-spaced slices of 85-380 Hz, with mass-normalised shapes at the
    four module points drawn as independent Gaussians (standard deviation
    ``0.5 / sqrt(mass)`` per component). They do not align with the
    rigid-body decoupling. They enter the equations of motion as modal
    coordinates ``eta_j`` (``eta_j'' + 2 zeta_j w_j eta_j' + w_j^2 eta_j``)
    coupled to the rigid body through the isolator springs and dampers
    acting on the total displacement of each module point.

    *FRF.* With ``M = blockdiag(M_rigid, I)`` and ``D``, ``K`` assembled as
    above, the velocity FRF is ``H(s) = s C (M s^2 + D s + K)^-1 B`` at
    ``s = j 2 pi f``, solved per frequency (vectorised ``numpy.linalg.solve``).

    *Noise.* Complex circular Gaussian noise is added to every entry and bin:
    ``H = H_true + sigma_i(f) (n1 + j n2) / sqrt(2)`` with standard normal
    ``n1``, ``n2`` and

        ``sigma_i(f) = 10^(-snr_db / 20) * sqrt(mean_j |H_true[i, j, f]|^2)``,

    so ``E|H - H_true|^2 = sigma^2`` and ``snr_db`` is, per bin and per
    geophone ``i``, the ratio of the mean squared magnitude of that output's
    row to the noise variance of each of its entries (the situation of an H1
    estimate with equal-power uncorrelated inputs and white sensor noise:
    every entry of an output's row carries the same error variance).
    ``frf.std`` holds ``sigma`` exactly. ``snr_db = inf`` gives the noise-free
    FRF (``std`` all zero).

    *Grid.* ``n_freq`` linearly spaced frequencies from ``f_min`` to
    ``f_max`` (the default, 2000 bins from 0.25 to 500 Hz, is the 0.25 Hz
    resolution of an FFT analyser; no 0 Hz bin).

    *Kinematic decoupling.* From the **nominal** geometry (nominal centre of
    gravity): ``Tu_kinematic`` (6x8) has column ``j = [d_j; p_j x d_j]`` (the
    wrench at the centre of gravity of a unit force of actuator ``j``) and
    ``Ty_kinematic`` (6x6) has row ``i = [d_i, p_i x d_i]`` (the reading of
    geophone ``i`` for unit rigid-body velocities), see
    :func:`rigid_body_jacobian`. Then ``pinv(Ty) H pinv(Tu)`` is the velocity
    mobility in centre-of-gravity coordinates, ``s (M s^2 + D s + K)^-1``
    for the rigid part: good but imperfect, as on a real machine (coupling
    by the off-diagonal stiffness from the low mount plane, by the products
    of inertia, by the offset of the true centre of gravity, and by the
    flexible modes).

    References
    ----------
    The benchmark the tensor decoupling paper (IFAC SYSID 2016, section 5.2)
    used is the AVIS of Eindhoven University of Technology. The rigid-body
    modelling (point Jacobians, virtual work) follows any text on multibody
    kinematics, e.g. R. Featherstone, *Rigid Body Dynamics Algorithms*,
    Springer 2008, ch. 2; the modal superposition of flexible modes follows
    D. J. Ewins, *Modal Testing*, 2nd ed., Research Studies Press 2000.

    Examples
    --------
    >>> from frfdecouple.examples import avis_like
    >>> a = avis_like(seed=0, n_freq=200)
    >>> a.frf.H.shape, a.Ty_kinematic.shape, a.Tu_kinematic.shape
    ((6, 8, 200), (6, 6), (6, 8))
    >>> bool(((a.params.rigid_freq > 1) & (a.params.rigid_freq < 5)).all())
    True
    """
    seed = check_int(seed, "seed", minimum=0)
    if isinstance(snr_db, bool) or not isinstance(snr_db, (int, float, np.integer, np.floating)):
        raise TypeError(f"snr_db must be a real number (dB), got {snr_db!r}")
    snr_db = float(snr_db)
    if np.isnan(snr_db) or snr_db == -np.inf:
        raise ValueError(f"snr_db must be a real number or inf (no noise), got {snr_db}")
    if not np.isinf(snr_db):
        noise_factor(snr_db)  # an SNR whose noise level overflows: raised OverflowError
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(6, 8, n_freq, f"n_freq={n_freq}")
    f_min = check_real(f_min, "f_min", positive=True)
    f_max = check_real(f_max, "f_max", positive=True)
    if f_max <= f_min:
        raise ValueError(f"need 0 < f_min < f_max (Hz), got f_min={f_min:g}, f_max={f_max:g}")
    n_flex = check_int(n_flex, "n_flex", minimum=0, maximum=6)
    mass = check_real(mass, "mass", positive=True)
    inertia_factor = _positive_vector(inertia_scale, "inertia_scale", (3,))
    shift = _float_array(cog_shift, "cog_shift")
    if shift.shape != (3,) or not np.all(np.isfinite(shift)):
        raise ValueError(f"cog_shift must be three finite numbers (m), got {cog_shift!r}")
    k_factor = _float_array(stiffness_scale, "stiffness_scale")
    if k_factor.shape in ((), (4,)):
        k_factor = np.broadcast_to(k_factor, (2, 4))
    k_factor = _positive_vector(k_factor, "stiffness_scale", (2, 4))
    if noise_seed is not None:
        noise_seed = check_int(noise_seed, "noise_seed", minimum=0)

    rng = np.random.default_rng(seed)

    # -- payload ---------------------------------------------------------------
    Lx, Ly, Lz = 1.2, 0.9, 0.4  # equivalent block dimensions for the inertia
    J_principal = mass / 12.0 * np.array([Ly**2 + Lz**2, Lx**2 + Lz**2, Lx**2 + Ly**2])
    J_principal = J_principal * inertia_factor
    angles = np.deg2rad(2.0) * rng.standard_normal(3)
    Rot = _rotation(angles)
    inertia = Rot @ np.diag(J_principal) @ Rot.T
    cog_offset = np.array([0.015, 0.015, 0.01]) * rng.standard_normal(3) + shift

    # -- isolator modules ------------------------------------------------------
    a, b, h = 0.5, 0.35, 0.2
    nominal = np.array([[a, b, -h], [-a, b, -h], [-a, -b, -h], [a, -b, -h]])
    points = nominal - cog_offset  # relative to the true centre of gravity
    kv0 = 37.0e3
    kh0 = 13.3e3
    spread = np.clip(1.0 + 0.08 * rng.standard_normal((2, 4)), 0.7, 1.3)
    kv = kv0 * spread[0] * k_factor[0]
    kh = kh0 * spread[1] * k_factor[1]
    zeta_v, zeta_h = 0.10, 0.08
    cv = 2.0 * zeta_v * np.sqrt(kv * mass / 4.0)
    ch = 2.0 * zeta_h * np.sqrt(kh * mass / 4.0)

    # -- flexible modes --------------------------------------------------------
    edges = np.linspace(np.log(85.0), np.log(380.0), n_flex + 1)
    flex_freq = np.exp(edges[:-1] + (edges[1:] - edges[:-1]) * rng.uniform(size=n_flex))
    flex_damping = rng.uniform(0.01, 0.02, size=n_flex)
    flex_shapes = 0.5 / np.sqrt(mass) * rng.standard_normal((n_flex, 4, 3))

    # -- assembly --------------------------------------------------------------
    n = 6 + n_flex
    M = np.zeros((n, n))
    M[:3, :3] = mass * np.eye(3)
    M[3:6, 3:6] = inertia
    M[6:, 6:] = np.eye(n_flex)
    wf = 2.0 * np.pi * flex_freq
    K = np.zeros((n, n))
    D = np.zeros((n, n))
    K[6:, 6:] = np.diag(wf**2)
    D[6:, 6:] = np.diag(2.0 * flex_damping * wf)
    G = []  # (3, n) displacement of each module point in the generalised coordinates
    # extreme (legal) parameters overflow here and below (cog_shift=(1e200, 0, 0),
    # f_max=1e160): RuntimeWarnings, then SciPy's or the FRF's error naming neither; checked
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(4):
            Gk = np.hstack([_point_jacobian(points[k]), flex_shapes[:, k, :].T])
            G.append(Gk)
            K += Gk.T @ np.diag([kh[k], kh[k], kv[k]]) @ Gk
            D += Gk.T @ np.diag([ch[k], ch[k], cv[k]]) @ Gk
    B = np.stack([G[k].T @ d for k, d in _ACTUATORS], axis=1)  # (n, 8)
    C = np.stack([d @ G[k] for k, d in _SENSORS], axis=0)  # (6, n)
    what = (f"mass={mass:g}, inertia_scale={inertia_scale}, cog_shift={cog_shift}, "
            f"stiffness_scale={stiffness_scale}")
    check_plant_finite(np.stack([K, D]), what)

    rigid_freq = _natural_frequencies(K[:6, :6], M[:6, :6])
    natural_freq = _natural_frequencies(K, M)

    # -- FRF -------------------------------------------------------------------
    freq = np.linspace(f_min, f_max, n_freq)
    s = 2j * np.pi * freq
    with np.errstate(over="ignore", invalid="ignore"):
        A = s[:, None, None] ** 2 * M + s[:, None, None] * D + K  # (n_freq, n, n)
    check_plant_finite(A, f"f_min={f_min:g}, f_max={f_max:g}, {what}")
    X = np.linalg.solve(A, np.broadcast_to(B.astype(complex), (n_freq, n, 8)))
    H_true = np.moveaxis(s[:, None, None] * (C @ X), 0, -1)  # (6, 8, n_freq)

    # -- noise -----------------------------------------------------------------
    if np.isinf(snr_db):
        sigma = np.zeros(H_true.shape)
    else:
        row_rms = np.sqrt(np.mean(np.abs(H_true) ** 2, axis=1, keepdims=True))  # (6, 1, n_freq)
        sigma = np.broadcast_to(10.0 ** (-snr_db / 20.0) * row_rms, H_true.shape).copy()
    noise_rng = rng if noise_seed is None else np.random.default_rng(noise_seed)
    noise = (noise_rng.standard_normal(H_true.shape)
             + 1j * noise_rng.standard_normal(H_true.shape))
    H = H_true + sigma * noise / np.sqrt(2.0)

    # -- kinematic decoupling from the nominal geometry ------------------------
    act_p = np.array([nominal[k] for k, _ in _ACTUATORS])
    act_d = np.array([d for _, d in _ACTUATORS])
    sen_p = np.array([nominal[k] for k, _ in _SENSORS])
    sen_d = np.array([d for _, d in _SENSORS])
    Tu_kin = rigid_body_jacobian(act_p, act_d).T  # (6, 8)
    Ty_kin = rigid_body_jacobian(sen_p, sen_d)  # (6, 6)

    params = AvisParams(
        seed=seed, snr_db=snr_db, mass=mass, inertia=_readonly(inertia),
        cog_offset=_readonly(cog_offset), module_points=_readonly(points),
        module_points_nominal=_readonly(nominal), k_vertical=_readonly(kv),
        k_horizontal=_readonly(kh), c_vertical=_readonly(cv), c_horizontal=_readonly(ch),
        flex_freq=_readonly(flex_freq), flex_damping=_readonly(flex_damping),
        flex_shapes=_readonly(flex_shapes), M=_readonly(M), D=_readonly(D), K=_readonly(K),
        B=_readonly(B), C=_readonly(C), rigid_freq=_readonly(rigid_freq),
        natural_freq=_readonly(natural_freq), noise_std=_readonly(sigma),
    )
    frf = FRF(freq, H, inputs=INPUT_NAMES, outputs=OUTPUT_NAMES, std=sigma)
    H_true.setflags(write=False)
    return AvisLike(frf=frf, Ty_kinematic=_readonly(Ty_kin), Tu_kinematic=_readonly(Tu_kin),
                    params=params, H_true=H_true)


def _float_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a real float array; ``TypeError`` naming ``name`` for strings, complex
    numbers or objects (NumPy's "could not convert string to float" named nothing)."""
    try:
        return as_float_array(value, name)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be real numbers, got {value!r}") from None


def _positive_vector(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = _float_array(value, name)
    if arr.shape != shape or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be {shape} finite positive factors, got {value!r}")
    return arr


def _rotation(angles: np.ndarray) -> np.ndarray:
    """Rotation matrix ``Rz Ry Rx`` for the angles (rad) about x, y, z."""
    cx, cy, cz = np.cos(angles)
    sx, sy, sz = np.sin(angles)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _natural_frequencies(K: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Undamped natural frequencies (Hz, ascending) of ``K x = w^2 M x``."""
    from scipy.linalg import eigh

    w2 = eigh(K, M, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi)
