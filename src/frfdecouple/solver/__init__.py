"""Solver layer: a generic real rank-r CPD (knows nothing of control engineering)."""
