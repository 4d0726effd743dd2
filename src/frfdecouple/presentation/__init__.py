"""Presentation layer: plots and reports (matplotlib imported lazily)."""
