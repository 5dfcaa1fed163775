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


class QualityError(BadInputError):
    """A stage was asked to go on from a fit that failed its quality check (``throw=True``).

    Raised, with the fit's reasons, by whichever stage first consumes such a fit
    (:func:`scapekit.rig.rig_scan`, :class:`scapekit.reshape.Reshaper`,
    :class:`scapekit.pipeline.Pipeline`, the command line before it writes a fit); its message
    is built by :meth:`scapekit.fit.Fit.raise_if_failed`. ``throw=False`` (``--force``) goes on.
    """
