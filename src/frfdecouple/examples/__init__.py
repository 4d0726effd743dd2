"""Bundled examples: the published simulation, measured data, benchmarks.

- :func:`paper_example`: the published 2x2 simulation.
- :func:`planted_system`, :func:`swamp_system`: synthetic systems with known
  ground truth (:class:`PlantedSystem`; :func:`factor_congruence` scores a fit).
- :func:`avis_like`: a simulated AVIS-like 6x8 vibration isolation benchmark
  (:class:`AvisLike`).
"""

from ._avis import AvisLike, AvisParams, avis_like
from ._paper import PaperExample, paper_example
from ._planted import PlantedSystem, factor_congruence, planted_system, swamp_system

__all__ = ["PaperExample", "paper_example",
           "PlantedSystem", "planted_system", "swamp_system", "factor_congruence",
           "AvisLike", "AvisParams", "avis_like"]
