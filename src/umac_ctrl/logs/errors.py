"""The error of the logs package: a log that cannot be written, read or repaired."""

from __future__ import annotations

from umac_ctrl.errors import UsageError


class LogError(UsageError):
    """A run log cannot be created, is not an MCAP run log, or is damaged beyond reading.

    A UsageError, so the command line reports it as one line with exit code 2.
    """
