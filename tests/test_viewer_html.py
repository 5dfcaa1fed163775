"""``MeshViewer.save_html`` / ``scapekit.viz.save_html``: one self-contained HTML file that
renders a pythreejs view offline.

Without a browser: the export is one file (no ``src`` or ``href`` on any element, so nothing
else to load), every script is inline, the embedded widget state holds every model the view
refers to, and bad inputs fail with a clear message before anything is written.

In a browser (Debian ``/usr/bin/chromium`` driven by the ``playwright`` package; skipped when
either is missing, except under ``CI=true``, where that fails): the file opened from
``file://`` with every non-file request aborted and recorded (none may happen, and no file
but the page itself is read) draws a canvas that is not blank (> 0.5 % of its pixels differ
from the viewer's background), and logs no console error beyond the one known pythreejs
quirk (``_browser.HARMLESS_CONSOLE_ERRORS``, once per DirectionalLight, i.e. per
viewer). Screenshots go to ``$SCAPEKIT_ARTIFACTS/viewer-html/`` (default
``test-artifacts/viewer-html/``, git-ignored) and their paths are printed.
"""

from __future__ import annotations

import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from _browser import HARMLESS_CONSOLE_ERRORS, LAUNCH_ARGS, _png, chromium  # noqa: F401 (fixture)

pytest.importorskip("pythreejs")
trimesh = pytest.importorskip("trimesh")

from scapekit.errors import BadInputError  # noqa: E402
from scapekit.viz import MeshViewer, save_html  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BACKGROUND = "#f4f4f4"  # MeshViewer's default


def _viewer(scale=1.0, width=400, height=320):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    joints = np.array([[0.0, -0.3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.3, 0.0]])
    return MeshViewer(scale * sphere.vertices, sphere.faces, joints=scale * joints,
                      parents=[-1, 0, 1], width=width, height=height, background=BACKGROUND)


def _textured_viewer():
    """A sphere whose UVs point into the top (red) half of a red-over-blue texture."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    uvs = np.column_stack([np.full(len(sphere.vertices), 0.5), np.full(len(sphere.vertices), 0.75)])
    texture = np.zeros((8, 8, 3), np.uint8)
    texture[:4] = (230, 20, 20)   # top rows: red (v > 0.5)
    texture[4:] = (20, 20, 230)   # bottom rows: blue
    return MeshViewer(sphere.vertices, sphere.faces, uvs=uvs, texture=texture, width=400, height=320,
                      background=BACKGROUND)


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.scripts, self.links, self.data = [], [], {}
        self._type = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.links += [(tag, k, v) for k, v in attrs.items() if k in ("src", "href", "srcset")]
        if tag == "script":
            self.scripts.append(attrs)
            self._type = attrs.get("type")

    def handle_endtag(self, tag):
        if tag == "script":
            self._type = None

    def handle_data(self, data):
        if self._type and self._type.startswith("application/vnd.jupyter.widget"):
            self.data.setdefault(self._type, []).append(data)


def _parse(path):
    page = _Page()
    page.feed(Path(path).read_text(encoding="utf-8"))
    return page


def test_export_is_one_offline_file(tmp_path):
    viewer = _viewer()
    out = viewer.save_html(tmp_path / "view.html", title="sphere <&> bones")
    assert out == tmp_path / "view.html"
    assert [p.name for p in tmp_path.iterdir()] == ["view.html"]  # no side files, no temp left
    text = out.read_text(encoding="utf-8")
    assert re.search(r"""src\s*=\s*["']?\s*(https?:)?//""", text, re.I) is None
    assert "<title>sphere &lt;&amp;&gt; bones</title>" in text

    page = _parse(out)
    assert page.links == [], f"elements that load something: {page.links}"
    assert all("src" not in s for s in page.scripts)
    # RequireJS, the named-define helper, three, jupyter-threejs, the embed manager; + data
    assert sum(s.get("type") is None for s in page.scripts) == 5
    (state_text,) = page.data["application/vnd.jupyter.widget-state+json"]
    (view_text,) = page.data["application/vnd.jupyter.widget-view+json"]
    state = json.loads(state_text)["state"]
    view = json.loads(view_text)
    assert view["model_id"] == viewer.widget.model_id
    # every model referenced anywhere in the state is in it: the page needs no kernel
    refs = set(re.findall(r"IPY_MODEL_([0-9a-f]+)", state_text))
    assert refs <= state.keys() and viewer.widget.model_id in state
    assert state[viewer._position.model_id]["buffers"][0]["encoding"] == "base64"
    assert {m["model_module"] for m in state.values()} <= {
        "@jupyter-widgets/base", "@jupyter-widgets/controls", "jupyter-threejs"}


def test_several_views_and_bad_input(tmp_path):
    import ipywidgets as widgets

    a, b = _viewer(), _viewer(scale=0.7, width=300)
    out = save_html([a, b.widget], tmp_path / "two.html")
    views_text = _parse(out).data["application/vnd.jupyter.widget-view+json"]
    assert [json.loads(v)["model_id"] for v in views_text] == [a.widget.model_id,
                                                              b.widget.model_id]
    box = widgets.HBox([a.widget, b.widget])
    (view_text,) = _parse(save_html(box, tmp_path / "box.html"))\
        .data["application/vnd.jupyter.widget-view+json"]
    assert json.loads(view_text)["model_id"] == box.model_id

    with pytest.raises(BadInputError, match="item 1 should be an ipywidgets widget"):
        save_html([a, "not a widget"], tmp_path / "bad.html")
    with pytest.raises(BadInputError, match="at least one widget"):
        save_html([], tmp_path / "bad.html")
    with pytest.raises(BadInputError, match="does not exist"):
        a.save_html(tmp_path / "no" / "view.html")

    from traitlets import Unicode

    class Foreign(widgets.DOMWidget):
        _model_module = Unicode("some-other-widgets").tag(sync=True)
        _view_module = Unicode("some-other-widgets").tag(sync=True)

    with pytest.raises(BadInputError, match="'some-other-widgets'"):
        save_html(widgets.VBox([a.widget, Foreign()]), tmp_path / "bad.html")
    closed = _viewer()
    closed.widget.close()
    with pytest.raises(BadInputError, match="closed"):
        closed.save_html(tmp_path / "bad.html")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.html", "two.html"]


def _drawn_fraction(png: bytes) -> float:
    """Fraction of pixels that differ from the background colour by more than 8 levels."""
    background = np.array([int(BACKGROUND[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.int16)
    return float(np.mean(np.abs(_png(png) - background).max(axis=-1) > 8))


def test_export_renders_offline_in_chromium(chromium, tmp_path, capsys):
    from playwright.sync_api import sync_playwright

    artifacts = Path(os.environ.get("SCAPEKIT_ARTIFACTS") or ROOT / "test-artifacts") / "viewer-html"
    artifacts.mkdir(parents=True, exist_ok=True)
    pages = {
        "one": _viewer().save_html(tmp_path / "one.html", title="one viewer"),
        "two": save_html([_viewer(), _viewer(scale=0.7, width=300)], tmp_path / "two.html"),
        "textured": _textured_viewer().save_html(tmp_path / "textured.html"),
    }
    results, shots = {}, []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True, args=LAUNCH_ARGS)
        try:
            for name, path in pages.items():
                off_site, files, console_errors, page_errors = [], [], [], []

                def route(r, off_site=off_site, files=files):
                    if r.request.url.startswith("file:"):
                        files.append(r.request.url)
                        r.continue_()
                    else:
                        off_site.append(r.request.url)
                        r.abort()

                context = browser.new_context(viewport={"width": 900, "height": 500})
                context.route("**/*", route)
                page = context.new_page()
                page.on("console",
                        lambda m, e=console_errors: m.type == "error" and e.append(m.text))
                page.on("pageerror", lambda exc, e=page_errors: e.append(str(exc)))
                page.goto(path.as_uri())
                canvases = page.locator("canvas")
                canvases.first.wait_for(state="visible", timeout=30_000)
                n_views = 2 if name == "two" else 1
                page.wait_for_function(f"document.querySelectorAll('canvas').length >= {n_views}",
                                       timeout=30_000)
                drawn = [0.0] * n_views
                for _ in range(40):  # the first frame follows the canvas by a few ticks
                    pngs = [canvases.nth(i).screenshot() for i in range(n_views)]
                    drawn = [_drawn_fraction(p) for p in pngs]
                    if min(drawn) > 0.005:
                        break
                    page.wait_for_timeout(250)
                for i, png in enumerate(pngs):
                    shot = artifacts / f"{name}_canvas{i}.png"
                    shot.write_bytes(png)
                    shots.append(shot)
                page.screenshot(path=str(artifacts / f"{name}_page.png"))
                shots.append(artifacts / f"{name}_page.png")
                rgb = _png(pngs[0])[..., :3].astype(int)
                red = float(np.mean((rgb[..., 0] > 120) & (rgb[..., 2] < 90)))
                blue = float(np.mean((rgb[..., 2] > 120) & (rgb[..., 0] < 90)))
                results[name] = dict(n_views=n_views, canvases=canvases.count(), drawn=drawn, red=red, blue=blue,
                                     off_site=off_site, files=files, path=path,
                                     console_errors=console_errors, page_errors=page_errors)
                context.close()
        finally:
            browser.close()
    with capsys.disabled():
        print("\nviewer-html screenshots:\n" + "\n".join(f"  {s}" for s in shots))

    tex = results["textured"]
    assert tex["red"] > 0.05 and tex["blue"] < 0.001, f"texture not shown as sampled: {tex['red']}, {tex['blue']}"
    for name, r in results.items():
        assert r["off_site"] == [], f"{name}: the page asked the network for {r['off_site']}"
        assert r["files"] == [r["path"].as_uri()], f"{name}: files read: {r['files']}"
        assert r["page_errors"] == [], f"{name}: uncaught errors: {r['page_errors']}"
        assert r["canvases"] == r["n_views"]
        assert min(r["drawn"]) > 0.005, f"{name}: canvases drawn on only {r['drawn']} of pixels"
        unexpected = [e for e in r["console_errors"] if e not in HARMLESS_CONSOLE_ERRORS]
        assert unexpected == [], f"{name}: console errors: {unexpected}"
        for message, (per_viewer, _reason) in HARMLESS_CONSOLE_ERRORS.items():
            count = r["console_errors"].count(message)
            assert count <= per_viewer * r["n_views"], f"{name}: {message!r} {count} times"
