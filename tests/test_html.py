"""The offline avatar player page (``scapekit.export.write_player_html``).

Without a browser: the page is one file that names no network address, its import map holds
every vendored module as a ``data:`` URL with no unresolved relative import, its GLBs decode to
the input bytes, labels are text, and the same inputs give the same bytes.

In a browser (Debian ``/usr/bin/chromium`` driven by the ``playwright`` package; skipped when
either is missing, except under ``CI=true``, where that fails): the page opened from
``file://`` with every non-file request aborted loads all avatars, logs no error, animates
(the mixer time advances), draws the avatars (screenshots with and without them differ), and
its "in place" switch removes exactly the clips' root travel. The screenshot goes to
``$SCAPEKIT_ARTIFACTS`` (default ``test-artifacts/html/``, git-ignored).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from _browser import LAUNCH_ARGS, _png, chromium  # noqa: F401 (fixture)

from scapekit.errors import BadInputError
from scapekit.export import write_glb, write_player_html

ROOT = Path(__file__).resolve().parents[1]
VENDORED = ROOT / "scapekit" / "data" / "web" / "three"
STRIDE = 0.6  # metres the test clip's hips travel per cycle, before an avatar's scale


def _box_glb(path, *, scale=1.0, colours=False, texture=False):
    """A 2-bone box (hips, spine), walking: the hips go STRIDE * scale forward per 1 s cycle."""
    x, y, z = 0.15, 1.0, 0.1
    v = scale * np.array([[sx * x, sy * y, sz * z] for sy in (0, 1) for sz in (-1, 1)
                          for sx in (-1, 1)], float)  # 0-3 bottom, 4-7 top
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    joints = scale * np.array([[0, 0.5, 0], [0, 0.75, 0]])
    weights = np.zeros((8, 2))
    weights[:4, 0] = weights[4:, 1] = 1.0
    times = np.linspace(0.0, 1.0, 11)
    phase = 2 * np.pi * times
    hips = joints[0] + scale * np.stack([0.02 * np.sin(phase), 0.02 * np.sin(2 * phase),
                                         STRIDE * times], axis=1)
    bend = 0.3 * np.sin(phase)
    spine_rot = np.stack([np.zeros_like(bend), np.zeros_like(bend), np.sin(bend / 2),
                          np.cos(bend / 2)], axis=1)
    walk = {"name": "walk", "times": times,
            "rotations": {"spine": spine_rot},
            "translations": {"hips": hips}}
    extra = {}
    if colours:
        extra["vertex_colors"] = np.tile(np.array([[200, 60, 40]], np.uint8), (8, 1))
    if texture:
        extra["uvs"] = np.c_[(v[:, 0] > 0), (v[:, 1] > 0)].astype(float)
        checker = (np.indices((8, 8)).sum(0) % 2).astype(np.uint8)
        extra["texture"] = np.stack([40 + 180 * checker, 120 + 0 * checker, 200 - 150 * checker],
                                    axis=-1).astype(np.uint8)
    return write_glb(path, v, f, bone_names=["hips", "spine"], parents=[-1, 0],
                     joint_positions=joints, weights=weights, animations=[walk], name="box", **extra)


@pytest.fixture
def avatars(tmp_path):
    folder = tmp_path / "glb"
    folder.mkdir()
    specs = [("scan", dict(scale=1.0)), ("taller", dict(scale=1.2, colours=True)),
             ("shorter", dict(scale=0.85, texture=True)), ("heavier", dict(scale=1.05))]
    return [(label, _box_glb(folder / f"{label}.glb", **options)) for label, options in specs]


def _import_map(text):
    match = re.search(r'<script type="importmap">(.*?)</script>', text, re.S)
    return json.loads(match.group(1))["imports"]


def test_page_is_one_offline_file(tmp_path, avatars):
    out = tmp_path / "page"
    out.mkdir()
    captions = ["height 1.00 m", "height 1.20 m\nchest +4 cm", None, ""]
    labels = [(label, path) for label, path in avatars]
    labels[3] = ("</script><b>heavier</b>", avatars[3][1].read_bytes())  # bytes work too
    page = write_player_html(out / "avatars.html", labels, captions=captions)
    assert page == out / "avatars.html" and sorted(out.iterdir()) == [page]  # no temp left
    text = page.read_text(encoding="utf-8")

    # nothing names the network: not in the page, not in the modules it inlines
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<(?:script|img|link|iframe)[^>]*\s(?:src|href)=", text, re.I)
    imports = _import_map(text)
    assert set(imports) == {entry["specifier"] for entry in
                            json.loads((VENDORED / "manifest.json").read_text())["files"].values()}
    pattern = re.compile(r"""(?:\}\s*|\*\s*as\s+[\w$]+\s+|\*\s*|\bimport\s+[\w$]+\s+)from\s*"""
                         r"""(["'])([^"'\n]+)\1|\bimport\s*(["'])([^"'\n]+)\3""")
    for spec, url in imports.items():
        prefix = "data:text/javascript;base64,"
        assert url.startswith(prefix), spec
        source = base64.b64decode(url[len(prefix):]).decode("utf-8")
        for m in pattern.finditer(source):
            target = m.group(2) or m.group(4)
            assert target in imports, f"{spec} imports {target!r}, which the import map lacks"
    app = text.rsplit('<script type="module">', 1)[1]
    assert "fetch(" not in app and "XMLHttpRequest" not in app

    # the GLBs are the input bytes; labels and captions are data, never markup
    for i, (_, glb) in enumerate(labels):
        blob = re.search(rf'<script type="application/octet-stream" id="scapekit-glb-{i}">'
                         r"([A-Za-z0-9+/=]*)</script>", text).group(1)
        expected = glb.read_bytes() if isinstance(glb, Path) else glb
        assert base64.b64decode(blob) == expected
    assert text.count("</script>") == text.count("<script")  # the label closed nothing
    meta = json.loads(re.search(r'id="scapekit-meta">(.*?)</script>', text, re.S).group(1))
    assert [a["label"] for a in meta["avatars"]] == [label for label, _ in labels]
    assert [a["caption"] for a in meta["avatars"]] == ["height 1.00 m", "height 1.20 m\nchest +4 cm",
                                                       "", ""]
    assert "Permission is hereby granted" in text  # three.js's MIT notice travels with it

    # deterministic, and as big as the GLBs' base64 plus the fixed part
    again = write_player_html(out / "again.html", labels, captions=captions)
    assert again.read_bytes() == page.read_bytes()
    glb_bytes = sum(len(base64.b64encode(glb.read_bytes() if isinstance(glb, Path) else glb))
                    for _, glb in labels)
    assert 1.0e6 < page.stat().st_size - glb_bytes < 1.6e6


def test_vendored_three_matches_its_manifest():
    manifest = json.loads((VENDORED / "manifest.json").read_text())
    assert manifest["package"] == "three" and manifest["license"] == "MIT"
    for name, entry in manifest["files"].items():
        data = (VENDORED / name).read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry["sha256"], name
    provenance = (VENDORED / "PROVENANCE.md").read_text()
    assert manifest["version"] in provenance and manifest["tarball_sha256"] in provenance
    assert (VENDORED / "LICENSE").read_text().startswith("The MIT License")


def test_bad_input(tmp_path, avatars):
    page = tmp_path / "p.html"
    cases = [
        ([], "empty"),
        ([("a", b"not a glb at all")], "not a binary glTF"),
        ([("a", avatars[0][1].read_bytes()[:-4])], "declaring"),
        ([("a", tmp_path / "missing.glb")], "no such file"),
        ([("a", 3)], "bytes or a path"),
        ([avatars[0][1]], "pair"),
    ]
    for value, message in cases:
        with pytest.raises(BadInputError, match=message):
            write_player_html(page, value)
    with pytest.raises(BadInputError, match="one entry per avatar"):
        write_player_html(page, avatars, captions=["one"])
    with pytest.raises(BadInputError, match="does not exist"):
        write_player_html(tmp_path / "no" / "p.html", avatars)
    assert not page.exists()


def _changed_fraction(a, b):
    return float((np.abs(_png(a) - _png(b)).max(axis=-1) > 24).mean())


def test_page_in_browser(chromium, tmp_path, avatars):
    from playwright.sync_api import sync_playwright

    artifacts = Path(os.environ.get("SCAPEKIT_ARTIFACTS") or ROOT / "test-artifacts") / "html"
    artifacts.mkdir(parents=True, exist_ok=True)
    captions = [f"label {i}\nline two" for i in range(len(avatars))]
    page_path = write_player_html(tmp_path / "avatars.html", avatars, captions=captions)

    console_errors, page_errors, off_site = [], [], []

    def route(r):
        if r.request.url.split(":", 1)[0] in ("file", "data", "blob"):
            r.continue_()
        else:
            off_site.append(r.request.url)
            r.abort()

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True, args=LAUNCH_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1280, "height": 720})
            context.route("**/*", route)
            page = context.new_page()
            page.on("console", lambda m: m.type == "error" and console_errors.append(m.text))
            page.on("pageerror", lambda exc: page_errors.append(str(exc)))
            page.goto(page_path.as_uri())
            page.wait_for_function(
                "() => window.__scapekitReady === true || window.__scapekitError !== undefined",
                timeout=60_000, polling=100)
            error = page.evaluate("() => window.__scapekitError")
            assert error is None, f"the page failed: {error}; console: {console_errors}"
            assert page.evaluate("() => window.__scapekitAvatars") == len(avatars)
            assert page.locator(".avatar-label").count() == len(avatars)
            assert page.locator(".avatar-label").nth(1).inner_text().split("\n") == [
                "taller", "label 1", "line two"]

            t0 = page.evaluate("() => window.__scapekitMixerTime")
            page.wait_for_timeout(600)
            t1 = page.evaluate("() => window.__scapekitMixerTime")
            assert t1 - t0 > 0.2, f"the animation does not advance: {t0} -> {t1}"

            # in place (the default) removes exactly the root travel; unticked it is back
            scales = [1.0, 1.2, 0.85, 1.05]
            travel = page.evaluate("n => [...Array(n).keys()].map(window.__scapekit.rootTravel)",
                                   len(avatars))
            assert np.allclose(travel, 0.0, atol=1e-5), travel
            page.locator("#in-place").uncheck()
            travel = page.evaluate("n => [...Array(n).keys()].map(window.__scapekit.rootTravel)",
                                   len(avatars))
            assert np.allclose(travel, STRIDE * np.array(scales), atol=1e-4), travel
            page.locator("#in-place").check()

            page.locator("#pause").check()  # still frames for the comparison
            page.wait_for_timeout(200)
            shot_path = artifacts / "player.png"
            shown = page.screenshot(path=str(shot_path))
            page.evaluate("() => window.__scapekit.setAvatarsVisible(false)")
            page.wait_for_timeout(200)
            hidden = page.screenshot(path=str(artifacts / "player_without_avatars.png"))
            print(f"screenshots: {shot_path} and {artifacts / 'player_without_avatars.png'}")
        finally:
            browser.close()

    assert not off_site, f"the page asked the network for {off_site}"
    assert not page_errors and not console_errors, (page_errors, console_errors)
    changed = _changed_fraction(shown, hidden)
    assert changed > 0.005, f"the avatars cover only {changed:.2%} of the canvas"
