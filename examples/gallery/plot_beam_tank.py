"""
Measured data: the beam-tank experiment
=======================================

A 2x2 FRF estimated from four measured laboratory runs (a flexible plate
carrying a water tank, two piezo patches, two sensors), shipped with the
package (BSD-2-Clause data). Real data is not exactly decouplable, so the
robust search of ``robust_decouple`` tries several weightings and the
classical decouplers and keeps the best, never worse than the raw plant
(`method, section 7 <../method.html#the-candidate-search>`_).
"""

# %%
# The measured FRF
# ----------------
import matplotlib.pyplot as plt

import frfdecouple as fd

frf = fd.examples.beam_tank()
print(frf)

# %%
# Decoupling over 1-60 Hz
# -----------------------
search = fd.robust_decouple(frf, band=(1.0, 60.0))
print(search.table())
d = search.best

# %%
# Bode magnitude, raw and decoupled
# ---------------------------------
fd.plot_bode_matrix([frf, d.decoupled], labels=["raw", "decoupled"], band=(1.0, 60.0),
                    fig=plt.figure(figsize=(7.0, 5.0)))
plt.show()

# %%
# Interaction before and after
# ----------------------------
fd.plot_interaction([frf, d.decoupled], labels=["raw", "decoupled"], band=(1.0, 60.0),
                    fig=plt.figure(figsize=(7.0, 3.5)))
plt.show()
