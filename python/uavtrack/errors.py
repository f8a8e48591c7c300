"""The exceptions uavtrack raises.

Every error is a :class:`UavTrackError`; each also subclasses the built-in exception a caller
would expect (``ValueError`` for bad input, ``RuntimeError`` for a bad state), so existing
``except ValueError`` code keeps working.
"""

from __future__ import annotations


class UavTrackError(Exception):
    """Base class of all uavtrack errors."""


class InvalidParameterError(UavTrackError, ValueError):
    """A parameter outside its documented range or of the wrong kind."""


class UnknownTownError(InvalidParameterError):
    """A town name that is not one of the eight procedural towns."""


class InvalidActionError(UavTrackError, ValueError):
    """An action chunk of the wrong shape or dtype."""


class SpecError(UavTrackError, ValueError):
    """A malformed or inconsistent episode spec."""


class EpisodeNotRunningError(UavTrackError, RuntimeError):
    """``step`` called before ``reset`` or after the episode ended."""


class SamplingError(UavTrackError, RuntimeError):
    """The sampler found no valid start for the requested episode."""


class InternalError(UavTrackError, RuntimeError):
    """A bug inside uavtrack's core, caught before it could crash Python."""


__all__ = [
    "EpisodeNotRunningError",
    "InternalError",
    "InvalidActionError",
    "InvalidParameterError",
    "SamplingError",
    "SpecError",
    "UavTrackError",
    "UnknownTownError",
]
