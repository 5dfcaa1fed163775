"""The rule for tests that need a tool outside Python: skip outside CI, fail under ``CI=true``.

``.ci/run`` sets ``CI=true`` and installs everything such a test needs (Debian's Chromium,
Node.js and npm, the glTF-Validator from ``tools/package-lock.json``), so there a missing
tool is a broken CI, not a reason to skip. On a developer's machine it only skips.
``tests/conftest.py`` holds the backstop: under ``CI=true`` any skip, from whatever test,
is reported as a failure.
"""

from __future__ import annotations

import os
from typing import NoReturn

import pytest

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def missing(what: str) -> NoReturn:
    """Skip the calling test because ``what`` is missing, or fail it under ``CI=true``.

    Parameters
    ----------
    what : str
        What is missing and how to install it, e.g. ``"Node.js not found (apt-get install
        nodejs npm)"``.
    """
    if IN_CI:
        pytest.fail(f"{what} (CI=true: this test must run; .ci/run installs what it needs)",
                    pytrace=False)
    pytest.skip(what)
