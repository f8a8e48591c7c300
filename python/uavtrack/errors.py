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
    """A town name that is not one of the eight towns."""


class InvalidActionError(UavTrackError, ValueError):
    """An action chunk of the wrong shape or dtype."""


class SpecError(UavTrackError, ValueError):
    """A malformed or inconsistent episode spec."""


class EpisodeNotRunningError(UavTrackError, RuntimeError):
    """``step`` called before ``reset`` or after the episode ended."""


class SamplingError(UavTrackError, RuntimeError):
    """The sampler found no valid start for the requested episode."""


class PolicyError(UavTrackError):
    """Base class of the errors of loading or running a policy."""


class PolicyLoadError(PolicyError, ValueError):
    """A policy that cannot be loaded: a missing file, a file that is not ONNX."""


class PolicyContractError(PolicyError, ValueError):
    """An ONNX policy that departs from contract v1; ``problems`` lists every mismatch."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.path = path
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(
            f"{path} does not follow the uavtrack policy contract v1 "
            f"({len(self.problems)} problem{'s' if len(self.problems) != 1 else ''}):\n{lines}"
        )

    def __reduce__(self) -> tuple[type, tuple[str, list[str]]]:
        # Pickled with its own arguments (Ray ships errors from the workers to the driver).
        return type(self), (self.path, self.problems)


class PolicyRuntimeError(PolicyError, RuntimeError):
    """A policy that raised, or returned outputs of the wrong shape, while running."""


class RunExistsError(UavTrackError, ValueError):
    """A results directory that already holds episodes of another or an unresumed run."""


class RunFolderError(UavTrackError, ValueError):
    """A run folder that cannot be used, found before anything is written.

    ``out`` is a file or not writable, or the run name leaves ``out``.
    """


class RunLockedError(RunFolderError):
    """A run folder that another ``evaluate`` is writing to (it holds the folder's lock)."""


class DamagedRunError(UavTrackError, ValueError):
    """A run file that cannot be read back and cannot be rebuilt from ``episodes.jsonl``.

    Attributes:
        path: The damaged file.
        line: The damaged line (1-based), or None for a whole-file problem.
    """

    def __init__(self, path: str, line: int | None, problem: str, way_out: str) -> None:
        self.path = path
        self.line = line
        self.problem = problem
        self.way_out = way_out
        where = f"{path}, line {line}" if line is not None else str(path)
        super().__init__(f"{where}: {problem}; {way_out}")

    def __reduce__(self) -> tuple[type, tuple[str, int | None, str, str]]:
        return type(self), (self.path, self.line, self.problem, self.way_out)


class DamagedRunWarning(UserWarning):
    """A damaged run file that uavtrack rebuilt (a summary or table from the episode lines)."""


class ProtocolMismatchError(UavTrackError, ValueError):
    """Runs of different protocols mixed: a resume under another protocol, or a report."""


class DatasetExistsError(RunExistsError):
    """A dataset folder that is not empty, given without ``--resume`` or ``--overwrite``."""


class DatasetMismatchError(UavTrackError, ValueError):
    """A ``--resume`` whose arguments (seed, towns, mix, formats, ...) differ from the dataset's."""


class DatasetWriteError(UavTrackError, RuntimeError):
    """A dataset file that could not be written (a full disk, a vanished folder).

    The episode being written was removed; the committed ones are kept.
    """


class DatasetReadError(UavTrackError, ValueError):
    """A folder that cannot be read as a dataset.

    Not a dataset, another format version, a missing or inconsistent file; the message names
    the path and what was expected.
    """


class RayUnavailableError(InvalidParameterError):
    """``ray=`` / ``--ray`` without Ray installed (``pip install 'uavtrack[ray]'``)."""


class WorkerLostError(UavTrackError, RuntimeError):
    """Episodes whose Ray workers died more often than the retry bound, or no worker left.

    The episodes finished before are kept; ``--resume`` runs the rest.
    """


class InternalError(UavTrackError, RuntimeError):
    """A bug inside uavtrack's core, caught before it could crash Python."""


__all__ = [
    "DamagedRunError",
    "DatasetExistsError",
    "DatasetMismatchError",
    "DatasetReadError",
    "DatasetWriteError",
    "DamagedRunWarning",
    "EpisodeNotRunningError",
    "InternalError",
    "InvalidActionError",
    "InvalidParameterError",
    "PolicyContractError",
    "PolicyError",
    "PolicyLoadError",
    "PolicyRuntimeError",
    "ProtocolMismatchError",
    "RayUnavailableError",
    "RunExistsError",
    "RunFolderError",
    "RunLockedError",
    "SamplingError",
    "SpecError",
    "UavTrackError",
    "UnknownTownError",
    "WorkerLostError",
]
