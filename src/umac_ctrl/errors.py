"""Errors that the command line turns into one line on stderr and exit code 2."""

from __future__ import annotations


class UsageError(Exception):
    """Bad usage or bad input: reported as one line, exit code 2, no traceback."""


class ConfigError(UsageError):
    """One or more problems in a config file, each naming the file, the key and what was expected.

    ``problems`` holds one ready-to-print line per problem (``FILE: key: expected …, got …``).
    """

    def __init__(self, problems: list[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))
