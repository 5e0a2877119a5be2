"""Input and output: snapshots (SWIFT-style HDF5), statistics, checkpoints."""
