"""I/O layer: reading and writing FRFs and decoupling results."""
