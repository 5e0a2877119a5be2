"""Input and output: snapshots (SWIFT-style HDF5), statistics, checkpoints."""


def to_yt(path, bbox=None):
    """A 3D snapshot as a yt dataset (:func:`psph.io.yt_dataset.to_yt`; needs yt)."""
    from psph.io.yt_dataset import to_yt as _to_yt

    return _to_yt(path, bbox=bbox)
