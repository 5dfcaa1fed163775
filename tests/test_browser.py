"""The course in a real browser, as a student meets it: JupyterLab on loopback, driven by
Playwright in headless Debian Chromium.

The test makes a student's course folder the way ``scapekit lab`` does (the six text
notebooks, jupytext py:percent, solutions left out) and puts a plain script beside them,
starts JupyterLab there (a free port, a random token, its own config, data, runtime,
settings and workspace folders; the environment's extensions, as installed by pip), and in
the file browser:

1. double-clicks ``helper.py`` (a plain script): it opens in the text editor;
2. double-clicks ``01_model_building.py``: it opens as a notebook panel with the notebook's
   cells (the ``scapekit-course`` JupyterLab extension's doing; screenshot saved);
3. double-clicks ``05_reshaping.py``, runs all its cells, moves the ``stature`` slider with
   the keyboard, and asserts:

   (a) the WebGL canvas changed (element screenshots before and after, pixel by pixel);
   (b) the measurement readout (the ``scapekit-readout`` HTML table) changed;
   (c) the page logged no JavaScript error (console ``error`` messages and uncaught page
       errors);
   (d) no request left loopback: every request to another host is aborted and recorded, and
       the test fails listing them.

Screenshots go to ``$SCAPEKIT_ARTIFACTS`` (default ``test-artifacts/browser/`` in the
checkout, git-ignored) and their paths are printed.

Needs ``/usr/bin/chromium`` (Debian's ``chromium``; ``$SCAPEKIT_CHROMIUM`` overrides) and
the ``playwright`` Python package (``pip install -e ".[browser]"``); never
``playwright install``. Without them the test skips, except under ``CI=true``, where it
fails. Run only this with ``pytest tests/test_browser.py``.
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest

from _browser import HARMLESS_CONSOLE_ERRORS, LAUNCH_ARGS, _missing, _png, chromium  # noqa: F401 (fixture)

ROOT = Path(__file__).resolve().parents[1]
DOUBLE_CLICKED = "01_model_building.py"  # opened and checked as a notebook panel
NOTEBOOK = "05_reshaping.py"  # opened, run and driven
SCRIPT = "helper.py"  # a plain script beside the course: must stay a text file

# The notebook's own knobs, set small for the browser run: the point here is rendering and
# interaction, not fit quality (tests/test_notebooks.py runs it at its CI size).
KERNEL_ENV = {
    "SCAPEKIT_BODIES": "60",
    "SCAPEKIT_SCAN_VERTS": "14000",  # the synthetic scan needs >= the template's 13,380
    "SCAPEKIT_MAX_ROUNDS": "3",
}
RUN_ALL_TIMEOUT_S = 600  # ~1-2 min on a quiet machine; the shared 2 cores can be 5x slower
SLIDER = "stature"
SLIDER_STEPS = 8  # ArrowRight presses; the sliders step by 0.5 cm, so +4 cm



def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _is_loopback(url: str) -> bool:
    parts = urlsplit(url)
    if parts.scheme in ("data", "blob", "about"):
        return True
    return parts.hostname in ("127.0.0.1", "localhost", "::1")


@pytest.fixture
def artifacts() -> Path:
    folder = Path(os.environ.get("SCAPEKIT_ARTIFACTS") or ROOT / "test-artifacts" / "browser")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture
def jupyterlab(tmp_path, course_cache):
    """A JupyterLab server on 127.0.0.1 serving a student's course folder, as ``scapekit lab``
    makes it, with a plain script beside the notebooks."""
    pytest.importorskip("jupytext")
    try:
        import jupyterlab  # noqa: F401
    except ImportError:
        _missing("jupyterlab is not installed (pip install -e '.[notebooks]')")
    from scapekit.lab import copy_course, lab_extension_installed

    assert lab_extension_installed(), (
        "the scapekit-course JupyterLab extension is not installed in this environment "
        f"({sys.prefix}/share/jupyter/labextensions/scapekit-course); reinstall scapekit: "
        "pip install -c constraints.txt -e '.[dev]'")
    work = tmp_path / "course"
    copy_course(work)
    (work / SCRIPT).write_text('"""Not a notebook: a student\'s own script."""\n\nprint("hello")\n')

    home = tmp_path / "jupyter"
    config, settings = home / "config", home / "settings"
    config.mkdir(parents=True)
    (config / "jupyter_server_config.json").write_text(json.dumps({
        # no server-side fetches either: no news feed, no update check
        "LabApp": {"news_url": None,
                   "check_for_updates_class": "jupyterlab.handlers.announcements.NeverCheckForUpdate"},
    }))
    # every cell in the DOM (no virtual scrolling), so outputs can be found and screenshotted
    tracker = settings / "@jupyterlab" / "notebook-extension" / "tracker.jupyterlab-settings"
    tracker.parent.mkdir(parents=True)
    tracker.write_text(json.dumps({"windowingMode": "none"}))
    # no "get Jupyter news?" toast over the page, no news or update fetches
    notes = settings / "@jupyterlab" / "apputils-extension" / "notification.jupyterlab-settings"
    notes.parent.mkdir(parents=True)
    notes.write_text(json.dumps({"fetchNews": "false", "checkForUpdates": False}))

    env = dict(os.environ, **KERNEL_ENV,
               SCAPEKIT_CACHE=str(course_cache),
               JUPYTER_CONFIG_DIR=str(config),
               JUPYTER_DATA_DIR=str(home / "data"),
               JUPYTER_RUNTIME_DIR=str(home / "runtime"),
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("MPLBACKEND", None)
    port, token = _free_port(), secrets.token_hex(16)
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1",
           f"--port={port}", "--port-retries=0", f"--IdentityProvider.token={token}",
           "--LabApp.expose_app_in_browser=True", f"--ServerApp.root_dir={work}",
           f"--LabApp.user_settings_dir={settings}", f"--LabApp.workspaces_dir={home / 'ws'}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")
    log = open(tmp_path / "jupyterlab.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=work)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        if proc.poll() is not None:
            log.close()
            pytest.fail(f"jupyter lab exited with {proc.returncode}:\n"
                        f"{(tmp_path / 'jupyterlab.log').read_text()[-3000:]}")
        try:
            with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2):
                break
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            if time.monotonic() > deadline:
                proc.terminate()
                pytest.fail("jupyter lab did not answer within 60 s")
            time.sleep(0.3)
    try:
        yield {"base": base, "token": token, "log": tmp_path / "jupyterlab.log", "folder": work}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


# JavaScript run in the page; `window.jupyterapp` exists thanks to expose_app_in_browser.
# What the main area shows once the document `name` is open and loaded: a notebook panel
# (and its cell count) or a text editor.
_OPENED = """(name) => {
  const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  if (!w || !w.context || w.context.path !== name || !w.context.isReady) return null;
  const notebook = w.node.classList.contains('jp-NotebookPanel');
  return {notebook: notebook, editor: !!w.node.querySelector('.jp-FileEditor'),
          cells: notebook ? w.content.widgets.length : null};
}"""
_NOTEBOOK_READY = """() => {
  const app = window.jupyterapp;
  const panel = app && app.shell.currentWidget;
  if (!panel || !panel.sessionContext || !panel.context || !panel.context.isReady) return false;
  if (!panel.sessionContext.isReady) return false;
  const kernel = panel.sessionContext.session && panel.sessionContext.session.kernel;
  if (!kernel || kernel.status !== 'idle') return false;
  window.__scapekitPanel = panel;
  return true;
}"""
_RUN_ALL = """() => {
  window.__scapekitRunAll = null;
  window.jupyterapp.shell.activateById(window.__scapekitPanel.id);
  window.jupyterapp.commands.execute('notebook:run-all-cells').then(
    (ok) => { window.__scapekitRunAll = {ok: ok}; },
    (err) => { window.__scapekitRunAll = {error: String(err)}; });
}"""
_CELL_ERRORS = """() => {
  const panel = window.__scapekitPanel;
  const errors = [];
  panel.content.widgets.forEach((cell, i) => {
    if (cell.model.type !== 'code') return;
    const outputs = cell.model.outputs.toJSON();
    for (const out of outputs) {
      if (out.output_type === 'error') errors.push({cell: i, ename: out.ename, evalue: out.evalue});
    }
    if (cell.model.executionCount === null) errors.push({cell: i, ename: 'not run', evalue: ''});
  });
  return errors;
}"""


def test_double_click_opens_notebooks_and_slider_redraws(chromium, jupyterlab, artifacts, capsys):
    import jupytext
    from playwright.sync_api import sync_playwright

    n_cells = len(jupytext.read(jupyterlab["folder"] / DOUBLE_CLICKED).cells)

    console_errors: list[str] = []
    page_errors: list[str] = []
    off_site: list[str] = []
    timings: dict[str, float] = {}
    saved: list[Path] = []

    def route(r):
        if _is_loopback(r.request.url):
            r.continue_()
        else:
            off_site.append(f"{r.request.method} {r.request.url}")
            r.abort()

    harmless_seen: dict[str, int] = {}

    def on_console(msg):
        if msg.type != "error":
            return
        if msg.text in HARMLESS_CONSOLE_ERRORS:
            harmless_seen[msg.text] = harmless_seen.get(msg.text, 0) + 1
            if harmless_seen[msg.text] <= HARMLESS_CONSOLE_ERRORS[msg.text][0]:
                return
        console_errors.append(f"{msg.text} ({msg.location.get('url', '')})")

    def on_websocket(ws):
        if not _is_loopback(ws.url):
            off_site.append(f"WEBSOCKET {ws.url}")

    def shot(locator_or_page, name: str) -> bytes:
        path = artifacts / name
        data = locator_or_page.screenshot(path=str(path))
        saved.append(path)
        return data

    t0 = time.monotonic()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True, args=LAUNCH_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1400, "height": 1000})
            context.route("**/*", route)
            page = context.new_page()
            page.on("console", on_console)
            page.on("pageerror", lambda exc: page_errors.append(str(exc)))
            page.on("websocket", on_websocket)

            base, token = jupyterlab["base"], jupyterlab["token"]
            page.goto(f"{base}/lab?reset&token={token}")

            def double_click(name: str) -> dict:
                """Double-click ``name`` in the file browser; what opened (see _OPENED)."""
                item = page.locator(".jp-DirListing-item", has_text=name).first
                item.wait_for(state="visible", timeout=90_000)
                item.dblclick()
                return page.wait_for_function(_OPENED, arg=name, timeout=60_000,
                                              polling=250).json_value()

            script = double_click(SCRIPT)
            opened = double_click(DOUBLE_CLICKED)
            page.locator(".jp-NotebookPanel .jp-Cell").nth(n_cells - 1).wait_for(timeout=30_000)
            shot(page, "01_double_clicked_notebook.png")
            timings["lab_ready_s"] = time.monotonic() - t0
            assert script == {"notebook": False, "editor": True, "cells": None}, (
                f"{SCRIPT}, a plain script, did not open in the text editor: {script}")
            assert opened["notebook"] and opened["cells"] == n_cells, (
                f"double-clicking {DOUBLE_CLICKED} did not open a notebook panel with its "
                f"{n_cells} cells: {opened}")

            double_click(NOTEBOOK)
            page.wait_for_function(_NOTEBOOK_READY, timeout=90_000, polling=250)
            timings["notebook_ready_s"] = time.monotonic() - t0 - timings["lab_ready_s"]

            page.evaluate(_RUN_ALL)
            page.wait_for_function("() => window.__scapekitRunAll !== null",
                                   timeout=RUN_ALL_TIMEOUT_S * 1000, polling=500)
            timings["run_all_s"] = (time.monotonic() - t0 - timings["lab_ready_s"]
                                    - timings["notebook_ready_s"])
            result = page.evaluate("() => window.__scapekitRunAll")
            cell_errors = page.evaluate(_CELL_ERRORS)
            shot(page, "05_page_after_run_all.png")
            assert result.get("ok") is True and not cell_errors, (
                f"run-all failed: {result}; cells: {cell_errors}")

            canvas = page.locator(".jp-OutputArea-output canvas").first
            canvas.wait_for(state="visible", timeout=30_000)
            canvas.scroll_into_view_if_needed()
            readout = page.locator(".scapekit-readout").first
            readout.wait_for(state="visible", timeout=10_000)
            page.wait_for_timeout(1500)  # let the renderer draw its first frames
            before_text = readout.inner_text()
            before_png = shot(canvas, "05_canvas_before.png")

            slider = page.locator(".widget-slider").filter(
                has=page.get_by_text(SLIDER, exact=True)).first
            handle = slider.locator(".noUi-handle").first
            value_box = slider.locator(".widget-readout").first
            before_value = value_box.inner_text()
            handle.focus()
            for _ in range(SLIDER_STEPS):
                page.keyboard.press("ArrowRight")
            t_move = time.monotonic()
            page.wait_for_function(
                "([el, old]) => el.innerText !== old",
                arg=[readout.element_handle(), before_text], timeout=30_000, polling=100)
            # the readout follows the last step: wait until it is stable
            text = readout.inner_text()
            for _ in range(50):
                page.wait_for_timeout(200)
                if readout.inner_text() == text:
                    break
                text = readout.inner_text()
            after_text = text
            after_value = value_box.inner_text()

            # the canvas redraws on the next animation frames: poll until it differs
            diff_fraction = 0.0
            for _ in range(40):
                page.wait_for_timeout(250)
                after_png = canvas.screenshot()
                a, b = _png(before_png), _png(after_png)
                if a.shape == b.shape:
                    diff_fraction = float(np.mean(np.any(np.abs(a - b) > 8, axis=-1)))
                    if diff_fraction > 0.001:
                        break
            timings["slider_to_redraw_s"] = time.monotonic() - t_move
            (artifacts / "05_canvas_after.png").write_bytes(after_png)
            saved.append(artifacts / "05_canvas_after.png")
            shot(page, "05_page_after_slider.png")
        finally:
            browser.close()
    timings["browser_total_s"] = time.monotonic() - t0

    with capsys.disabled():
        print("\nbrowser test screenshots:")
        for path in saved:
            print(f"  {path}")
        print("  timings: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
        print(f"  {SLIDER} slider {before_value} -> {after_value}; "
              f"canvas pixels changed: {100 * diff_fraction:.2f}%")
        for text, count in harmless_seen.items():
            print(f"  known harmless console error x{count}: {text!r}")

    # (a) the WebGL canvas changed
    assert _png(before_png).shape == _png(after_png).shape, "canvas changed size"
    assert diff_fraction > 0.001, (
        f"canvas did not redraw after moving the {SLIDER} slider "
        f"({100 * diff_fraction:.3f}% pixels changed); see {artifacts}")
    # (b) the measurement readout changed, and the slider's own value moved
    assert after_value != before_value, f"slider value stayed {before_value}"
    assert after_text != before_text, "the scapekit-readout table did not change"
    # (c) no JavaScript errors
    assert page_errors == [], f"uncaught page errors: {page_errors}"
    assert console_errors == [], f"console errors: {console_errors}"
    # (d) nothing left loopback
    assert off_site == [], f"requests that tried to leave 127.0.0.1 (aborted): {off_site}"
