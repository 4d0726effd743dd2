"""The package version, in one place (read by the build: ``[tool.setuptools.dynamic]``)."""

__version__ = "0.1.0"
