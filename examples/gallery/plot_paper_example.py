"""
The published 2x2 simulation
============================

Two second-order SISO systems (about 10 Hz and 100 Hz) mixed by the published
``Ty`` and ``Tu`` (`method, section 4 <../method.html#the-published-simulation>`_).
The tensor decoupling recovers the transforms up to permutation and scaling,
and the decoupled plant ``pinv(Ty) H pinv(Tu)`` is diagonal to rounding error.
"""

# %%
# The plant and its decoupling
# ----------------------------
import matplotlib.pyplot as plt
import numpy as np

import frfdecouple as fd

ex = fd.examples.paper_example()
d = fd.decouple(ex.frf)
print(d.summary())

# %%
# The recovered transforms against the published ones
# ---------------------------------------------------
# The library scales columns of ``Ty`` and rows of ``Tu`` to unit norm and
# orders the channels by its own convention, so compare directions: the
# absolute cosine of every recovered column with every published one. Each
# recovered column matches one published column to rounding error.


def cosines(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=0)
    b = b / np.linalg.norm(b, axis=0)
    return np.abs(a.T @ b)


np.set_printoptions(precision=12)
print("Ty, recovered vs published columns:\n", cosines(d.Ty, ex.Ty))
print("Tu, recovered vs published rows:\n", cosines(d.Tu.T, ex.Tu.T))

# %%
# Bode magnitude, raw and decoupled
# ---------------------------------
fd.plot_bode_matrix([ex.frf, d.decoupled], labels=["raw", "decoupled"],
                    fig=plt.figure(figsize=(7.0, 5.0)))
plt.show()

# %%
# Interaction before and after
# ----------------------------
# ``rho(|E|)``, the scale-invariant interaction bound
# (`method, section 6 <../method.html#interaction-measures>`_), per frequency.
fd.plot_interaction([ex.frf, d.decoupled], labels=["raw", "decoupled"],
                    fig=plt.figure(figsize=(7.0, 3.5)))
plt.show()
