"""Interaction measures of a MIMO FRF (diagonal and block-diagonal structure)."""
