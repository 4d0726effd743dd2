"""Decoupling layer: tensor decoupling, classical decouplers, the result type."""
