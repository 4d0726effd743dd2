"""Bundled examples: the published simulation, measured data, benchmarks.

- :func:`paper_example`: the published 2x2 simulation.
- :func:`planted_system`, :func:`swamp_system`, :func:`modal_system`: synthetic
  systems with known ground truth (:class:`PlantedSystem`; :func:`factor_congruence` scores a fit).
- :func:`planted_block_system`, :func:`gyroscopic_plant`: block-decouplable
  plants with known ground truth (:class:`PlantedBlockSystem`;
  :func:`largest_block_angle` scores a block fit).
- :func:`planted_sets`: a family of sets with common ``Ty``, ``Tu``.
- :func:`avis_like`: a simulated AVIS-like 6x8 vibration isolation benchmark
  (:class:`AvisLike`).
- :func:`beam_tank`: the 2x2 FRF estimated from measured beam-tank time records
  (:func:`beam_tank_records` gives the raw records; BSD-2-Clause data, see
  ``_data/BEAM_TANK_LICENSE``).
- :func:`realistic_plant`, :func:`realistic_family`: simulated plants that are
  not exactly decouplable (flexible modes, coloured noise, a vanishing
  diagonal, an already diagonal plant; :class:`RealisticPlant`).

Every generator checks its parameters (a ``TypeError`` or ``ValueError`` naming the
parameter) and refuses, before allocating it, a plant whose complex ``H`` would exceed
2 GiB (``_compose.MAX_PLANT_BYTES``, the file readers' default bound).
"""

from ._avis import AvisLike, AvisParams, avis_like
from ._beam_tank import BeamTankRecords, BeamTankRun, beam_tank, beam_tank_records
from ._blocks import (
    PlantedBlockSystem,
    gyroscopic_plant,
    largest_block_angle,
    planted_block_system,
)
from ._paper import PaperExample, paper_example
from ._planted import PlantedSystem, factor_congruence, modal_system, planted_system, swamp_system
from ._planted_sets import PlantedSets, planted_sets
from ._realistic import REALISTIC_KINDS, RealisticPlant, realistic_family, realistic_plant

__all__ = ["PaperExample", "paper_example",
           "PlantedSystem", "planted_system", "swamp_system", "modal_system", "factor_congruence",
           "PlantedBlockSystem", "planted_block_system", "gyroscopic_plant",
           "largest_block_angle",
           "PlantedSets", "planted_sets",
           "AvisLike", "AvisParams", "avis_like",
           "beam_tank", "beam_tank_records", "BeamTankRecords", "BeamTankRun",
           "realistic_plant", "realistic_family", "RealisticPlant", "REALISTIC_KINDS"]
