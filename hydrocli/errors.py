"""One error hierarchy; each error carries the message a user sees and the exit code.

Library code raises them; only :mod:`hydrocli.cli` turns them into exit codes, every one of
which is named here (``EXIT_*``).  They also sit in Python's own hierarchy (``ValueError``:
a bad value from the user; ``OSError``: the operating system refused, or another process
holds the folder), but :class:`ArtefactError` and :class:`DAQError` deliberately are no
``OSError`` s: a caller retrying I/O must not retry on a corrupt artefact or swallow a
force-limit trip.  A problem that does not stop a stage is a :class:`HydroWarning`.
"""

from __future__ import annotations

#: Success.
EXIT_OK = 0
#: A stage failed (or a design check under ``--strict``), ``status --exit-code`` found a stage
#: not up to date, ``compare`` found a difference, ``docs --check`` found a stale doc, or an
#: internal error.
EXIT_FAILED = 1
#: A bad manifest, input file or option (click's own usage errors are 2 as well).
EXIT_USAGE = 2
#: A damaged, foreign or wrong-schema artefact.
EXIT_ARTEFACT = 3
#: Another run holds the output folder.
EXIT_LOCKED = 4
#: The bench link or device failed, or an interlock tripped.
EXIT_DAQ = 5
#: The operating system refused (read-only or full disk, permissions, a path in the way).
EXIT_ENVIRONMENT = 6
#: Interrupted by Ctrl-C or SIGTERM (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: stdout's reader went away (``hydrocli show x.h5 | head``; 128 + SIGPIPE), as Unix tools do.
EXIT_BROKEN_PIPE = 141

#: Every exit code with its meaning, lowest first (the CLI's help and README list them).
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_FAILED: "a stage or check failed, stale stages (status --exit-code), differences "
    "(compare), stale docs (docs --check), internal error",
    EXIT_USAGE: "bad manifest, input or option",
    EXIT_ARTEFACT: "bad artefact",
    EXIT_LOCKED: "output folder locked by another run",
    EXIT_DAQ: "bench/DAQ fault or interlock",
    EXIT_ENVIRONMENT: "the operating system refused (disk, permissions, a path in the way)",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM)",
    EXIT_BROKEN_PIPE: "stdout closed by its reader",
}

__all__ = [
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_USAGE",
    "EXIT_ARTEFACT",
    "EXIT_LOCKED",
    "EXIT_DAQ",
    "EXIT_ENVIRONMENT",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
    "EXIT_CODES",
    "HydroError",
    "ManifestError",
    "InputError",
    "ArtefactError",
    "StageError",
    "LockError",
    "DAQError",
    "InterlockTrip",
    "Interrupted",
    "EnvironmentFailure",
    "HydroWarning",
]


class HydroError(Exception):
    """Base of every error hydrocli reports to a user (one line, no traceback).

    Parameters
    ----------
    message : str
        The one-line message the user sees.

    Attributes
    ----------
    safe_state : str or None
        Set when the error stopped a bench run that already put the bench in its safe state
        and closed the recording: what reached the device (None otherwise).
    """

    exit_code = EXIT_FAILED
    safe_state: str | None = None

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class ManifestError(HydroError, ValueError):
    """The manifest (or a value in it) is not what a stage expects (a :class:`ValueError`).

    Parameters
    ----------
    file : str or pathlib.Path
        The manifest file.
    key : str
        Dotted key of the value (with its line, when known); empty for the whole file.
    expected : str
        What was expected instead.
    """

    exit_code = EXIT_USAGE

    def __init__(self, file: object, key: str, expected: str):
        where = f"{file}: {key}" if key else f"{file}"
        super().__init__(f"{where}: {expected}")
        self.file, self.key, self.expected = file, key, expected


class InputError(HydroError, ValueError):
    """A user-supplied input other than the manifest (data file, table, option) is bad (a
    :class:`ValueError`)."""

    exit_code = EXIT_USAGE


class ArtefactError(HydroError):
    """An artefact is missing, truncated, corrupt, foreign or of the wrong stage/schema."""

    exit_code = EXIT_ARTEFACT


class StageError(HydroError):
    """A stage could not produce its result (e.g. a failed design check under --strict)."""

    exit_code = EXIT_FAILED


class LockError(HydroError, OSError):
    """Another run holds the output folder (an :class:`OSError`, like a refused ``flock``)."""

    exit_code = EXIT_LOCKED


class DAQError(HydroError):
    """The bench link or device failed, or an interlock tripped."""

    exit_code = EXIT_DAQ


class InterlockTrip(DAQError):
    """A host interlock stopped the run: the force or a pressure beyond its limit.

    The bench working as designed, not a fault of the link or a sensor: on the simulator
    the bench stage records it as a failed check; on a real bench the run stops (a
    :class:`DAQError`, exit 5).
    """


class Interrupted(HydroError):
    """The run was interrupted (Ctrl-C or SIGTERM)."""

    exit_code = EXIT_INTERRUPTED


class EnvironmentFailure(HydroError, OSError):
    """The operating system refused (read-only or full disk, permissions, a path in the way);
    an :class:`OSError`."""

    exit_code = EXIT_ENVIRONMENT


class HydroWarning(UserWarning):
    """A problem that weakens a stage's result without stopping it (one line, for a person).

    Stages emit it with ``warnings.warn(message, HydroWarning)``;
    :meth:`hydrocli.stages.base.Stage.execute` collects the messages, in order, into
    ``results["warnings"]`` (the artefact keeps them; the summary and the report list them).
    """
