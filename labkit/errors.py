"""Exceptions with messages that name the file, the row and the field."""

from __future__ import annotations

from pathlib import Path


class LabkitError(Exception):
    """Base class: a problem with the user's input that the CLI reports without a traceback."""


class InputError(LabkitError):
    """A raw-data file does not match its format.

    Parameters
    ----------
    path : str or Path or None
        The offending file.
    message : str
        What was found and what was expected.
    row : int, optional
        1-based line number in the file (as a text editor shows it).
    field : str, optional
        Column or key name.
    """

    def __init__(self, path, message: str, row: int | None = None, field: str | None = None,
                 display: str | None = None):
        self.path = None if path is None else Path(path)
        self.row = row
        self.field = field
        self.reason = message
        self.display = display
        where = []
        if self.path is not None:
            where.append(display or str(self.path))
        if row is not None:
            where.append(f"line {row}")
        if field is not None:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)

    def shown_as(self, display: str) -> InputError:
        """The same error with the file named as ``display`` (e.g. relative to a campaign)."""
        return InputError(self.path, self.reason, self.row, self.field, display)


class ReductionError(LabkitError):
    """A waveform could not be reduced (no finite data, no impact found...).

    ``sample``: index of the offending sample where there is one (non-finite samples), so
    that a caller that knows the file can name its line."""

    def __init__(self, message: str, sample: int | None = None):
        self.sample = sample
        super().__init__(message)
