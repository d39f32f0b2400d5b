"""One error hierarchy; each error carries the message a user sees and the exit code.

Only :mod:`hydrocli.cli` turns these into exit codes; library code raises them.
"""

from __future__ import annotations

__all__ = [
    "HydroError",
    "ManifestError",
    "InputError",
    "ArtefactError",
    "StageError",
    "LockError",
    "DAQError",
    "Interrupted",
    "EnvironmentFailure",
]


class HydroError(Exception):
    """Base of every error hydrocli reports to a user (one line, no traceback).

    Parameters
    ----------
    message : str
        The one-line message the user sees.
    """

    exit_code = 1

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class ManifestError(HydroError):
    """The manifest (or a value in it) is not what a stage expects.

    Parameters
    ----------
    file : str or pathlib.Path
        The manifest file.
    key : str
        Dotted key of the value (with its line, when known); empty for the whole file.
    expected : str
        What was expected instead.
    """

    exit_code = 2

    def __init__(self, file: object, key: str, expected: str):
        where = f"{file}: {key}" if key else f"{file}"
        super().__init__(f"{where}: {expected}")
        self.file, self.key, self.expected = file, key, expected


class InputError(HydroError):
    """A user-supplied input other than the manifest (data file, table, option) is bad."""

    exit_code = 2


class ArtefactError(HydroError):
    """An artefact is missing, truncated, corrupt, foreign or of the wrong stage/schema."""

    exit_code = 3


class StageError(HydroError):
    """A stage could not produce its result (e.g. a failed design check under --strict)."""

    exit_code = 1


class LockError(HydroError):
    """Another run holds the output folder."""

    exit_code = 4


class DAQError(HydroError):
    """The bench link or device failed, or an interlock tripped."""

    exit_code = 5


class Interrupted(HydroError):
    """The run was interrupted (Ctrl-C or SIGTERM)."""

    exit_code = 130


class EnvironmentFailure(HydroError):
    """The operating system refused (read-only or full disk, permissions, a path in the way)."""

    exit_code = 6
