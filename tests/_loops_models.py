"""State-space models with known closed loops, for the loop tests (see tests/test_loops.py).

Each model gives its FRF on any grid and its state-space matrices, so a test
can compare a verdict on the data with the eigenvalues of the model's closed
loop ``A_cl`` (negative feedback ``u = -K y``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import block_diag
from scipy.signal import tf2ss

import frfdecouple as fd


@dataclass(frozen=True)
class Model:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ty: np.ndarray | None = None
    Tu: np.ndarray | None = None

    def frf(self, freq: np.ndarray) -> fd.FRF:
        s = 2j * np.pi * freq
        n = self.A.shape[0]
        X = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A,
                            np.broadcast_to(self.B.astype(complex), (freq.size, *self.B.shape)))
        return fd.FRF(freq, np.moveaxis(self.C @ X, 0, -1))


def channel_ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    A, B, C, D = tf2ss(num, den)
    return A, B, C, D


def planted_3x3(coupling: float, *, seed: int = 0, pole_factor: float = 2.0) -> Model:
    """``H = Ty diag(s_i) Tu``: second-order channels (5, 12, 30 Hz, damping 0.4-0.5), each
    with one extra real pole.

    ``Ty = I + coupling * R1``, ``Tu = I + coupling * R2`` with seeded random
    ``R1``, ``R2`` (entries in [-1, 1], zero diagonal); the extra pole sits
    at ``pole_factor`` times each channel's natural frequency, so that high
    gains destabilise.
    """
    rng = np.random.default_rng(seed)
    R1 = rng.uniform(-1, 1, (3, 3))
    R2 = rng.uniform(-1, 1, (3, 3))
    np.fill_diagonal(R1, 0)
    np.fill_diagonal(R2, 0)
    Ty = np.eye(3) + coupling * R1
    Tu = np.eye(3) + coupling * R2
    blocks = []
    for fn, zeta in ((5.0, 0.5), (12.0, 0.4), (30.0, 0.45)):
        w = 2 * np.pi * fn
        p = pole_factor * w
        num = [w**2 * p]
        den = np.polymul([1.0, 2 * zeta * w, w**2], [1.0, p])
        blocks.append(channel_ss(num, den))
    A = block_diag(*[b[0] for b in blocks])
    Bs = block_diag(*[b[1] for b in blocks])  # (n, 3)
    Cs = block_diag(*[b[2] for b in blocks])  # (3, n)
    return Model(A=A, B=Bs @ Tu, C=Ty @ Cs, Ty=Ty, Tu=Tu)


def paper_model() -> Model:
    """The published 2x2 example as a state-space model."""
    ex = fd.examples.paper_example(n_freq=10)
    blocks = [channel_ss([3948.0], [1.0, 25.13, 3948.0]),
              channel_ss([3.948e5], [1.0, 251.3, 3.948e5])]
    A = block_diag(*[b[0] for b in blocks])
    Bs = block_diag(*[b[1] for b in blocks])
    Cs = block_diag(*[b[2] for b in blocks])
    return Model(A=A, B=Bs @ ex.Tu, C=ex.Ty @ Cs, Ty=ex.Ty, Tu=ex.Tu)


def avis_model(seed: int = 0) -> Model:
    a = fd.examples.avis_like(seed=seed, n_freq=10, snr_db=np.inf)
    A, B, C, _ = a.state_space()
    return Model(A=A, B=B, C=C, Ty=a.Ty_kinematic, Tu=a.Tu_kinematic)


def controller_ss(design: fd.LoopDesign) -> tuple[np.ndarray, ...]:
    """``K = pinv(Tu) diag(k_i) pinv(Ty)`` as one state-space model (continuous designs)."""
    parts = []
    for c in design.controllers:
        if not c.feasible:
            parts.append((np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                          np.zeros((1, 1))))
        else:
            parts.append(channel_ss(c.num, c.den))
    Ak = block_diag(*[p[0] for p in parts]) if any(p[0].size for p in parts) else np.zeros((0, 0))
    nk = Ak.shape[0]
    Bk = np.zeros((nk, len(parts)))
    Ck = np.zeros((len(parts), nk))
    Dk = np.zeros((len(parts), len(parts)))
    k = 0
    for i, p in enumerate(parts):
        m = p[0].shape[0]
        Bk[k:k + m, i] = p[1][:, 0]
        Ck[i, k:k + m] = p[2][0]
        Dk[i, i] = p[3][0, 0]
        k += m
    Pu = design.decoupling.input_transform
    Py = design.decoupling.output_transform
    return Ak, Bk @ Py, Pu @ Ck, Pu @ Dk @ Py


def closed_loop_eigs(model: Model, Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray,
                     Dk: np.ndarray) -> np.ndarray:
    """Eigenvalues of the closed loop ``u = -K y`` (plant with ``D = 0``)."""
    A, B, C = model.A, model.B, model.C
    top = np.hstack([A - B @ Dk @ C, B @ Ck])
    bottom = np.hstack([-Bk @ C, Ak])
    return np.linalg.eigvals(np.vstack([top, bottom]))


def eig_stable(eigs: np.ndarray, tol: float = 1e-9) -> bool:
    scale = max(1.0, float(np.abs(eigs).max()))
    return bool(np.all(eigs.real < -tol * scale))
