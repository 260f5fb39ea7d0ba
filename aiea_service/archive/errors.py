"""Archive errors: one class per way a caller can go wrong, so callers (CLI, REST) can map them.

Every error subclasses ``ArchiveError``; the ones caused by bad input also subclass
``ValueError`` so generic input handling catches them.
"""

from __future__ import annotations


class ArchiveError(Exception):
    """Base class of every archive error."""


class InvalidNameError(ArchiveError, ValueError):
    """A run id or eval id that is not a safe single path component."""


class SchemaError(ArchiveError, ValueError):
    """Rows that do not fit the evaluation schema; raised before anything is written."""


class DuplicateEvaluationError(ArchiveError, ValueError):
    """An eval id already stored with different content (or repeated within one batch)."""


class RunExistsError(ArchiveError):
    """``create`` on a run id whose folder already holds a manifest."""


class RunNotFoundError(ArchiveError):
    """No run folder (with a manifest) for this run id."""


class ArchiveCorruptError(ArchiveError):
    """A committed file cannot be read; the archive refuses to guess and leaves it alone."""


class StatusTransitionError(ArchiveError, ValueError):
    """A run status change the life cycle does not allow (e.g. out of ``completed``)."""


class LeaseHeldError(ArchiveError):
    """Another live writer holds the run's lease."""


class LeaseLostError(ArchiveError):
    """This writer's lease was released, expired and taken over, or removed."""
