"""Preprocessing layer: integrator removal, frequency weighting, band selection, stacking."""
