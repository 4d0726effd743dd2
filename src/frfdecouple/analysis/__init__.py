"""Analysis layer: interaction measures per frequency and the comparison of decouplers."""
