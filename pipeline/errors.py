"""Exceptions of the pipeline (Pipeline I: files -> calibrated, segmented curves).

Every class derives from :class:`nanodrum.errors.NanodrumError` (hence from
:class:`Exception`, never from ``BaseException`` directly), so a batch can catch
``NanodrumError``, record ``type(err).__name__`` and ``str(err)`` and go on.

Tree::

    NanodrumError
    └── PipelineError
        ├── ReadError                 file cannot be read / parsed
        │   └── UnsupportedFormatError  no reader for this file
        ├── TextFormatError (also ConfigError)  bad generic-text reader config
        ├── MetadataOverrideError (also ConfigError)  unknown / invalid override
        ├── MissingMetadataError      a required metadata key is unknown
        ├── SegmentError              empty / too short / inconsistent segment
        ├── BaselineError             too few non-contact points to fit a baseline
        └── CurveDataError            arrays of a curve are inconsistent
"""

from __future__ import annotations

from nanodrum.errors import ConfigError, NanodrumError

__all__ = [
    "PipelineError",
    "ReadError",
    "UnsupportedFormatError",
    "TextFormatError",
    "MetadataOverrideError",
    "MissingMetadataError",
    "SegmentError",
    "BaselineError",
    "CurveDataError",
]


class PipelineError(NanodrumError):
    """Base class of the errors raised by the processing pipeline."""


class ReadError(PipelineError):
    """A file cannot be read.  ``path`` names the file, the message says why."""

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = str(reason)
        super().__init__(f"cannot read {self.path}: {self.reason}")


class UnsupportedFormatError(ReadError):
    """No reader knows this file (suffix or content not recognised)."""


class TextFormatError(PipelineError, ConfigError):
    """The configuration of the generic delimited-text reader is invalid."""


class MetadataOverrideError(PipelineError, ConfigError):
    """A metadata override given by the caller has an unknown key or an invalid value."""


class MissingMetadataError(PipelineError):
    """A metadata value needed by a stage is unknown.

    ``key`` is the pipeline's name of the value (e.g.
    ``"spring_constant_N_per_m"``), ``keys`` all missing names (first = ``key``),
    ``path`` the file it should have come from.
    """

    def __init__(self, key: str, path, hint: str = "", keys=None):
        self.key = str(key)
        self.keys = tuple(str(k) for k in (keys or (key,)))
        self.path = str(path)
        names = ", ".join(repr(k) for k in self.keys)
        msg = f"missing metadata {names} for {self.path}"
        msg += f": {hint}" if hint else f": supply {self.key} as an override"
        super().__init__(msg)


class SegmentError(PipelineError):
    """A segment (approach, dwell, retraction) is empty, too short or inconsistent."""


class BaselineError(PipelineError):
    """The baseline cannot be fitted (too few non-contact points)."""


class CurveDataError(PipelineError):
    """The arrays of a curve are inconsistent (lengths, NaNs, missing columns)."""
