"""Bundled examples: the published simulation, measured data, benchmarks.

- :func:`paper_example`: the published 2x2 simulation.
"""

from ._paper import PaperExample, paper_example

__all__ = ["PaperExample", "paper_example"]
