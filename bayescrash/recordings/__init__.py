"""Crash recordings: readers (a registry keyed by format) into SI value objects.

Every module of this package that defines a reader registers it on import (this
file imports them all); see docs/extending.md#a-recording-format.

>>> from bayescrash.resources import default_recording_path
>>> rec = load_recording(default_recording_path())
>>> acc = rec.channel(rec.default_channel_id())
>>> acc.n_samples, acc.dt_s, acc.t0_s
(3500, 0.0001, -0.05)
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterable
from pathlib import Path

from bayescrash.recordings.csvio import read_recording_csv, write_recording_csv
from bayescrash.recordings.ev5 import read_ev5
from bayescrash.recordings.isomme import looks_like_isomme, read_isomme
from bayescrash.recordings.isomme_writer import write_isomme
from bayescrash.recordings.readers import (
    RecordingReader,
    reader_for,
    readers,
    register_reader,
    unregister_reader,
)
from bayescrash.recordings.recording import (
    BARRIER,
    FILTERS,
    FRONT_LOCATION_WORDS,
    M1_SENLOCS,
    SENSOR_MASSES,
    Channel,
    ChannelKey,
    ChannelListing,
    ImpactSetup,
    Recording,
    RecordingMetadata,
)

__all__ = [
    "BARRIER",
    "FILTERS",
    "FRONT_LOCATION_WORDS",
    "M1_SENLOCS",
    "SENSOR_MASSES",
    "Channel",
    "ChannelKey",
    "ChannelListing",
    "ImpactSetup",
    "Recording",
    "RecordingMetadata",
    "RecordingReader",
    "load_recording",
    "looks_like_isomme",
    "read_ev5",
    "read_isomme",
    "read_recording_csv",
    "reader_for",
    "readers",
    "register_reader",
    "unregister_reader",
    "write_isomme",
    "write_recording_csv",
]


def load_recording(path: str | Path, channels: Iterable[ChannelKey] | None = None) -> Recording:
    """Load a crash recording with the registered reader that claims ``path``.

    Parameters
    ----------
    path : str or Path
        A recording in any registered format (:func:`readers`): an EV5 export (a
        folder or ``.zip`` holding ``vNNNNN.EV5``, or the ``.EV5`` file itself), a
        ``NAME.csv`` with its sidecar ``NAME.json``, ...
    channels : iterable of str or int, optional
        Channel ids to load (EV5 curve numbers such as ``93`` or ``"093"``, CSV
        channel names). Default: every channel with data. ``"barrier"``
        (:data:`BARRIER`, the total barrier force) loads every channel, so that
        :meth:`Recording.barrier_force` finds all the load cells.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        ``path`` does not exist or no reader claims it; subclasses for bad content
        (see :mod:`bayescrash.recordings.validation`).
    """
    path = Path(path)
    if channels is not None:
        channels = list(channels)
        if any(str(c).strip().lower() == BARRIER for c in channels):
            channels = None
    return reader_for(path).read(path, channels)


# Import every module of the package last (reader modules register themselves; a new
# one, such as an ISO-MME reader, needs no edit here and may import anything above).
for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")
