"""Data layer: the FRF container, FRF estimation from time records."""
