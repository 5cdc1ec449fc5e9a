"""Volume data: models, readers, transfer functions, pre-integration, ordering, reference renderer."""
from .model import TetVolume, RegularVolume, TimeSeries, VolumeError  # noqa: F401
