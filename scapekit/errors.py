"""The exceptions scapekit raises on purpose.

Every error a user can cause is a :class:`ScapekitError` whose message is one line that says
what is wrong and what to do. The command line prints that line and exits with code 2;
anything else is an internal failure (exit code 1).
"""

from __future__ import annotations


class ScapekitError(Exception):
    """Base class of the errors scapekit raises on purpose."""


class BadInputError(ScapekitError, ValueError):
    """An input file, array or option is not what the stage needs."""
