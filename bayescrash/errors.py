"""Every exception and warning of the package, in one module.

Errors on bad user input derive from :class:`BayescrashInputError` (exit status 2). See
docs/api.md#command-line.
"""

from __future__ import annotations


class BayescrashError(Exception):
    """Base class of every bayescrash exception."""


class BayescrashInputError(BayescrashError, ValueError):
    """Bad input from a user: a file, a parameter, an option. CLI exit status 2."""


class InvalidParameterError(BayescrashInputError):
    """A physical parameter is missing, non-finite, non-positive or out of range."""


class RecordingError(BayescrashInputError):
    """A recording on disk cannot be read as a valid crash recording."""


class MissingColumnError(RecordingError):
    """A required column (``time_s`` or an acceleration column) is absent."""


class TimeAxisError(RecordingError):
    """The time axis is non-monotonic, unevenly spaced or too short."""


class NonFiniteSampleError(RecordingError):
    """A channel holds NaN or infinite samples."""


class UnknownUnitsError(RecordingError):
    """A channel's units are not ones bayescrash can convert to SI."""


class MissingChannelFileError(RecordingError):
    """A channel requested from a header has no data file."""


class UnknownChannelError(RecordingError):
    """A channel id is neither in the recording nor listed in its header."""


class InvalidMetadataError(RecordingError):
    """Metadata is missing or physically impossible (mass, speed, crush)."""


class OutputFolderError(BayescrashInputError):
    """``--out`` is a file, not writable, or locked by another run."""


class OptionRangeError(BayescrashInputError):
    """A command-line option is outside its allowed range."""


class EncodingError(RecordingError):
    """A text file cannot be decoded (not UTF-8, latin-1/cp1252 or UTF-16 with a BOM)."""


class TruncatedFileError(RecordingError):
    """A file ends in the middle of a line or record."""


class PlausibilityError(RecordingError):
    """A recording fails a plausibility check under ``--strict``."""


class CheckpointError(BayescrashInputError):
    """A sampler checkpoint cannot be read (``--resume``; delete it or run without)."""


class CheckpointMismatchError(CheckpointError):
    """``--resume`` found a checkpoint of a different problem (recording, options, seed)."""


class SamplerStartError(BayescrashError):
    """The sampler found no finite starting point (a fault of the fit, exit status 1)."""


class StudySpecError(BayescrashInputError):
    """A study file is missing a key, has an unknown key or a bad value."""


class DataQualityWarning(UserWarning):
    """Recording data is usable but limited; the message names channel and time range."""


class PlausibilityWarning(DataQualityWarning):
    """A recording looks implausible (units, sign, velocity change, clipping, metadata).

    ``--strict`` turns it into an error (exit status 2).
    """


class ConvergenceWarning(UserWarning):
    """An MCMC run did not meet the convergence criteria."""
