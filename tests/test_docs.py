"""The docs build offline and the built site is self-contained.

Builds ``docs/`` with ``sphinx-build -b html`` into a temporary folder, with every proxy
variable pointing at a closed local port (so any HTTP request the build tried would fail), and
checks:

- the build succeeds, and it logs no warning from our pages (``docs/*.md``, the notebooks);
  warnings from docstrings of the API reference are printed but tolerated, unless
  ``SCAPEKIT_DOCS_STRICT=1`` (they belong to the modules' owners, and a docstring typo should
  not block every other change);
- every page exists: the hand-written ones, one per ``notebooks/*.py``, and the API reference
  with every module and at least one documented member each;
- no ``<script src>``, ``<link href>``, ``<img src>``, ``<iframe src>`` and no CSS ``url(...)`` /
  ``@import`` points off the site (plain ``<a href>`` hyperlinks may), and every local script a
  page loads exists;
- the widget JavaScript is there, locally: RequireJS and the embed manager (matching
  ``docs/_static/vendor/manifest.json``) and pythreejs' bundle, and the executed
  ``viewer.html`` carries widget state for them.

The course notebooks are *not* executed in this build (``SCAPEKIT_DOCS_EXECUTE`` unset:
``tests/test_notebooks.py`` already runs each of them, and running them again would double
the suite's time); ``viewer.html`` is executed in every build. With Chromium and Playwright
present (always in CI), a second test opens ``viewer.html`` from a loopback server with every
off-site request blocked, and checks that the 3D view draws and the ``jslink`` checkbox hides
the skin.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest

from _browser import LAUNCH_ARGS, _missing, _png, chromium  # noqa: F401 (fixture)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = ("index", "getting-started", "course", "figures", "data", "api", "viewer")
API_MODULES = ("assets", "database", "model", "fit", "rig", "reshape", "export", "viz",
               "scan", "cli")
NOTEBOOK_STEMS = sorted(p.stem for p in (ROOT / "notebooks").glob("*.py"))
DEAD_PROXY = "http://127.0.0.1:9"  # discard port: nothing listens, every request fails fast


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    for mod in ("sphinx", "myst_nb", "jupytext", "pythreejs"):
        try:
            __import__(mod)
        except ImportError:
            _missing(f"{mod} is not installed (pip install -e '.[docs]')")
    tmp = tmp_path_factory.mktemp("docs")
    out, warnings_file = tmp / "html", tmp / "warnings.txt"
    env = {k: v for k, v in os.environ.items() if k != "SCAPEKIT_DOCS_EXECUTE"}
    env.update({k: DEAD_PROXY for k in ("HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy",
                                        "ALL_PROXY", "all_proxy")})
    env.update(NO_PROXY="127.0.0.1,localhost", no_proxy="127.0.0.1,localhost",
               SCAPEKIT_CACHE=str(tmp / "cache"))
    tic = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-q", "--keep-going",
         "-w", str(warnings_file), "-d", str(tmp / "doctrees"), str(DOCS), str(out)],
        env=env, capture_output=True, text=True, timeout=600)
    seconds = time.monotonic() - tic
    assert proc.returncode == 0, f"sphinx-build failed ({proc.returncode}):\n{proc.stderr[-4000:]}"
    warnings = [w for w in warnings_file.read_text().splitlines() if "WARNING" in w or "ERROR" in w]
    print(f"\ndocs built in {seconds:.1f} s into {out}")
    return {"out": out, "warnings": warnings, "seconds": seconds}


def test_build_has_no_warnings_from_our_pages(site):
    ours, docstrings = [], []
    for w in site["warnings"]:
        (docstrings if "docstring of" in w else ours).append(w)
    for w in docstrings:
        print(f"docstring warning (tolerated): {w}")
    assert ours == [], "warnings from our pages:\n" + "\n".join(ours)
    if os.environ.get("SCAPEKIT_DOCS_STRICT"):
        assert docstrings == [], "docstring warnings:\n" + "\n".join(docstrings)


def test_every_page_exists(site):
    out = site["out"]
    missing = [p for p in (*PAGES, *(f"notebooks/{s}" for s in NOTEBOOK_STEMS))
               if not (out / f"{p}.html").is_file()]
    assert missing == []
    assert len(NOTEBOOK_STEMS) >= 4, NOTEBOOK_STEMS
    course = (out / "course.html").read_text()
    for stem in NOTEBOOK_STEMS:
        assert f'href="notebooks/{stem}.html"' in course, f"course page does not list {stem}"


def test_api_reference_documents_every_module(site):
    api = (site["out"] / "api.html").read_text()
    for name in API_MODULES:
        assert f'id="module-scapekit.{name}"' in api, f"scapekit.{name} missing from api.html"
        documented = re.findall(rf'<dt class="sig sig-object py" id="scapekit\.{name}\.(\w+)"', api)
        assert documented, f"scapekit.{name}: no member documented"
    for anchor in ("scapekit.model.ShapeModel", "scapekit.fit.fit_scan", "scapekit.rig.rig_scan",
                   "scapekit.reshape.Reshaper", "scapekit.viz.MeshViewer"):
        assert f'id="{anchor}"' in api, anchor


class _Refs(HTMLParser):
    """Every URL a page makes the browser fetch (not plain hyperlinks)."""

    FETCHED = {"script": ("src",), "link": ("href",), "img": ("src", "srcset"),
               "iframe": ("src",), "source": ("src", "srcset"), "video": ("src", "poster"),
               "audio": ("src",), "embed": ("src",), "object": ("data",)}

    def __init__(self):
        super().__init__()
        self.fetched: list[tuple[str, str]] = []
        self.styles: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for attr in self.FETCHED.get(tag, ()):
            if attrs.get(attr):
                self.fetched.append((tag, attrs[attr]))
        if attrs.get("style"):
            self.styles.append(attrs["style"])
        self._in_style = tag == "style"

    def handle_data(self, data):
        if self._in_style:
            self.styles.append(data)


_CSS_URL = re.compile(r"""(?:url\(\s*['"]?|@import\s+['"])((?:https?:)?//[^'")\s]+)""", re.I)


def _off_site(url: str) -> bool:
    parts = urlsplit(url)
    return bool(parts.netloc) or parts.scheme in ("http", "https")


def test_no_off_site_resources(site):
    out = site["out"]
    bad, broken = [], []
    for page in sorted(out.rglob("*.html")):
        refs = _Refs()
        refs.feed(page.read_text(errors="replace"))
        for tag, url in refs.fetched:
            if _off_site(url):
                bad.append(f"{page.relative_to(out)}: <{tag}> {url}")
            elif tag == "script":
                local = (page.parent / urlsplit(url).path).resolve()
                if not local.is_file():
                    broken.append(f"{page.relative_to(out)}: <script src={url}> not in the site")
        bad += [f"{page.relative_to(out)}: style {u}" for s in refs.styles for u in _CSS_URL.findall(s)]
    for css in sorted(out.rglob("*.css")):
        bad += [f"{css.relative_to(out)}: {u}" for u in _CSS_URL.findall(css.read_text(errors="replace"))]
    assert bad == [], "resources fetched from off the site:\n" + "\n".join(bad)
    assert broken == [], "\n".join(broken)


def test_widget_javascript_is_vendored(site):
    vendor = site["out"] / "_static" / "vendor"
    manifest = json.loads((DOCS / "_static" / "vendor" / "manifest.json").read_text())
    for rel, entry in manifest["files"].items():
        data = (vendor / rel).read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry["sha256"], f"{rel} differs from manifest"
    assert {"require.js", "html-manager/embed-amd.js"} <= set(manifest["files"])
    import pythreejs

    wheel = Path(pythreejs.__file__).parent / "static"
    for name in ("index.js", "three.js"):
        assert (vendor / "jupyter-threejs" / name).read_bytes() == (wheel / name).read_bytes()

    viewer = (site["out"] / "viewer.html").read_text()
    state = re.search(r'<script type="application/vnd.jupyter.widget-state\+json">(.*?)</script>',
                      viewer, re.S)
    assert state, "viewer.html carries no widget state (was it executed?)"
    modules = {m["model_module"] for m in json.loads(state.group(1))["state"].values()}
    assert {"jupyter-threejs", "@jupyter-widgets/controls"} <= modules, modules
    order = [viewer.find(s) for s in ("vendor/require.js", "scapekit-widgets.js",
                                      "vendor/html-manager/embed-amd.js")]
    assert -1 not in order and order == sorted(order), "widget scripts missing or out of order"
    assert "application/vnd.jupyter.widget-view+json" in viewer


def test_viewer_page_renders_offline_in_chromium(chromium, site, capsys):
    from playwright.sync_api import sync_playwright
    import functools
    import http.server
    import threading

    artifacts = Path(os.environ.get("SCAPEKIT_ARTIFACTS") or ROOT / "test-artifacts" / "browser")
    artifacts.mkdir(parents=True, exist_ok=True)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site["out"]))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    off_site, errors, missing = [], [], []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, headless=True, args=LAUNCH_ARGS)
            try:
                context = browser.new_context(viewport={"width": 1280, "height": 1000})

                def route(r):
                    if urlsplit(r.request.url).hostname == "127.0.0.1":
                        r.continue_()
                    else:
                        off_site.append(r.request.url)
                        r.abort()

                context.route("**/*", route)
                page = context.new_page()
                page.on("console", lambda m: m.type == "error" and errors.append(m.text))
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("response", lambda r: r.status >= 400 and missing.append(f"{r.status} {r.url}"))
                page.goto(f"http://127.0.0.1:{server.server_address[1]}/viewer.html")
                canvas = page.locator(".cell_output canvas").first
                canvas.wait_for(state="visible", timeout=30_000)
                canvas.scroll_into_view_if_needed()
                page.wait_for_timeout(1500)
                before = canvas.screenshot(path=str(artifacts / "docs_viewer_before.png"))
                page.get_by_label("skin").first.click()
                after = before
                for _ in range(40):
                    page.wait_for_timeout(250)
                    after = canvas.screenshot()
                    if np.any(np.abs(_png(after) - _png(before)) > 8):
                        break
                (artifacts / "docs_viewer_skin_hidden.png").write_bytes(after)
                page.screenshot(path=str(artifacts / "docs_viewer_page.png"), full_page=True)
            finally:
                browser.close()
    finally:
        server.shutdown()
    with capsys.disabled():
        print("\ndocs screenshots:")
        for name in ("docs_viewer_before.png", "docs_viewer_skin_hidden.png", "docs_viewer_page.png"):
            print(f"  {artifacts / name}")

    img = _png(before)
    assert img.std(axis=(0, 1)).max() > 5, "the 3D view drew nothing (uniform canvas)"
    changed = float(np.mean(np.any(np.abs(_png(after) - img) > 8, axis=-1)))
    assert changed > 0.01, f"hiding the skin changed only {100 * changed:.2f}% of the canvas"
    assert errors == [], f"JavaScript errors: {errors}"
    assert missing == [], f"requests that failed on the site: {missing}"
    assert off_site == [], f"requests that tried to leave 127.0.0.1 (aborted): {off_site}"
