"""What the browser tests share: Chromium's launch, the skip-or-fail rule, PNG decoding and
the console errors known to be harmless.

Debian's Chromium (``apt-get install chromium``; ``.ci/run`` installs it) driven by Playwright
(``pip install -e '.[browser]'``, never ``playwright install``). Outside CI a missing browser
skips the test; with ``CI=true`` it fails, because the browser checks must run there (the rule
is ``tests/_ci.py``'s, shared with the glTF-Validator tests).
"""

from __future__ import annotations

import os
import shutil
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
from _ci import missing as _missing  # test_browser and test_docs import it from here too

LAUNCH_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]

# Console errors known to be harmless: exact message -> (most times allowed, reason).
HARMLESS_CONSOLE_ERRORS: dict[str, tuple[int, str]] = {
    "Error setting state: t.on is not a function": (1, (
        "pythreejs 2.4.2 + ipywidgets 8: the DirectionalLight's DirectionalLightShadowModel "
        "gets its `camera` as the placeholder string 'uninitialized' (three.js creates the "
        "shadow camera itself) and the model's change listener calls Backbone listenTo on "
        "that string. ipywidgets catches and logs it; only the shadow camera is involved and "
        "the viewer casts no shadows. Traced with Chrome's debugger paused on the exception "
        "(a bare MeshViewer shows it, once per DirectionalLight).")),
}


def _chromium() -> str:
    path = os.environ.get("SCAPEKIT_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(path).exists():
        _missing("Debian chromium not found (apt-get install chromium)")
    return path


@pytest.fixture
def chromium() -> str:
    """Chromium's path, once both it and Playwright are known to be there (checked before
    anything is started)."""
    path = _chromium()
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _missing("playwright is not installed (pip install -e '.[browser]')")
    return path


def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(BytesIO(data)).convert("RGB"), dtype=np.int16)
