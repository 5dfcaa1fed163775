"""One self-contained HTML page that plays avatar GLBs side by side, offline.

The page is a single file: the vendored three.js modules (``scapekit/data/web/three/``, see its
``PROVENANCE.md``) sit in an import map as ``data:`` URLs, the GLBs are base64 text parsed with
``GLTFLoader.parse``, and nothing is fetched from the network, so it opens from disk
(``file://``) in any current browser with WebGL.
"""

from __future__ import annotations

import base64
import html
import json
import os
import posixpath
import re
import struct
from importlib import resources
from pathlib import Path

from .._io import atomic_write_bytes
from ..errors import BadInputError

__all__ = ["write_player_html"]

# Static import / re-export specifiers (the pattern tools/vendor_three.py checks with).
_IMPORT = re.compile(
    r"""((?:\}\s*|\*\s*as\s+[\w$]+\s+|\*\s*|\bimport\s+[\w$]+\s+)from\s*|\bimport\s*)"""
    r"""(["'])([^"'\n]+)\2""")


def _vendored():
    """(three.js version, LICENSE text, {bare specifier: module source}) of the vendored files.

    Relative imports are rewritten to the bare specifiers the import map defines, since a
    module loaded from a ``data:`` URL has no base URL to resolve them against.
    """
    folder = resources.files("scapekit") / "data" / "web" / "three"
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    by_path = {entry["path"]: entry["specifier"] for entry in manifest["files"].values()}

    def rewrite(source_path, text):
        def one(match):
            spec = match.group(3)
            if not spec.startswith(("./", "../")):
                return match.group(0)
            target = posixpath.normpath(posixpath.join(posixpath.dirname(source_path), spec))
            if target not in by_path:  # tools/vendor_three.py refuses to vendor such a set
                raise RuntimeError(f"vendored three.js: {source_path} imports {spec}, not vendored")
            return f"{match.group(1)}{match.group(2)}{by_path[target]}{match.group(2)}"
        return _IMPORT.sub(one, text)

    modules = {entry["specifier"]: rewrite(entry["path"], (folder / name).read_text(encoding="utf-8"))
               for name, entry in sorted(manifest["files"].items())}
    license_text = (folder / manifest["license_file"]).read_text(encoding="utf-8")
    return manifest["version"], license_text, modules


def _glb_bytes(index, label, glb):
    if isinstance(glb, (bytes, bytearray, memoryview)):
        data = bytes(glb)
    elif isinstance(glb, (str, os.PathLike)):
        path = Path(glb)
        if not path.is_file():
            raise BadInputError(f"avatar {index} ({label!r}): {path}: no such file")
        data = path.read_bytes()
    else:
        raise BadInputError(f"avatar {index} ({label!r}): the GLB should be bytes or a path, "
                            f"got {type(glb).__name__}")
    if len(data) < 12 or data[:4] != b"glTF":
        raise BadInputError(f"avatar {index} ({label!r}): not a binary glTF (.glb) file")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2 or length != len(data):
        raise BadInputError(f"avatar {index} ({label!r}): a glTF {version} header declaring "
                            f"{length} bytes for {len(data)}; expected a complete glTF 2.0 GLB")
    return data


def _script_json(value) -> str:
    """JSON safe inside a ``<script>`` element (no ``</script>``, no ``<!--``)."""
    text = json.dumps(value, ensure_ascii=False, sort_keys=True)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_player_html(path, avatars, *, title="scapekit avatars", captions=None, in_place=True):
    """Write one offline HTML page that shows animated avatars side by side.

    The page holds a three.js scene (orbit controls, a ground grid with 0.5 m cells, a
    hemisphere and a directional light) with the avatars spaced along X in the order given,
    each standing on the grid (its rest-pose bounds' lowest point at y = 0) and playing its
    ``"walk"`` clip (else its first clip) in a loop with an ``AnimationMixer``. Each avatar's
    label, and its caption below it, is an HTML overlay under its feet.

    Root motion: the walk clips move the hips one stride per cycle. With the page's
    **in place** checkbox ticked, the root bone's translation track (the position track of the
    bone nearest the scene root) loses its net travel — the straight line from its first key
    to its last, i.e. one stride — so the avatars walk on the spot and keep the hips' bob and
    sway; unticked, the clip plays as authored and each avatar walks one stride forward and
    starts over. ``in_place`` sets the box's initial state.

    Parameters
    ----------
    path : str or path-like
        Destination ``.html`` file; its folder must exist. Written atomically (temporary file,
        then a rename).
    avatars : sequence of (str, bytes or path-like)
        ``(label, glb)`` pairs: a label shown under the avatar and a complete glTF 2.0 binary
        (the bytes, or the path of a ``.glb``), e.g. the rigged scan and its reshaped variants
        from :func:`scapekit.export.write_avatar`.
    title : str
        The page title and heading.
    captions : sequence of str or None, optional
        One caption per avatar (e.g. its measurements), shown under its label; newlines are
        kept. Text only: labels and captions are never interpreted as HTML.
    in_place : bool
        Whether the **in place** checkbox starts ticked (see above).

    Returns
    -------
    pathlib.Path
        The file written. Same inputs give the same bytes. Its size is about 1.29 MB (the
        three.js modules, base64) plus 4/3 of the GLBs' total size.

    Notes
    -----
    For scripted checks the page sets ``window.__scapekitReady = true`` once every GLB is
    parsed and the first frame rendered (``window.__scapekitError`` holds the message if
    loading failed), ``window.__scapekitAvatars`` (how many avatars loaded) and
    ``window.__scapekitMixerTime`` (the first mixer's time, seconds), and exposes
    ``window.__scapekit.setInPlace(bool)``, ``.setAvatarsVisible(bool)`` and
    ``.rootTravel(i)`` (metres the current root track of avatar ``i`` travels per cycle).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from scapekit.export import write_glb, write_player_html
    >>> folder = tempfile.mkdtemp()
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> glb = write_glb(os.path.join(folder, "tri.glb"), v, [[0, 1, 2]], bone_names=["root"],
    ...                 parents=[-1], joint_positions=[[0, 0, 0]], weights=np.ones((3, 1)))
    >>> page = write_player_html(os.path.join(folder, "tri.html"), [("triangle", glb)])
    >>> b"https://" in page.read_bytes()
    False
    """
    if not isinstance(title, str):
        raise BadInputError(f"title should be a string, got {type(title).__name__}")
    entries = _avatar_entries(avatars)
    captions = _captions(captions, len(entries))
    return atomic_write_bytes(path, _page(title, entries, captions, in_place).encode("utf-8"))


def _avatar_entries(avatars) -> list[tuple[str, bytes]]:
    """``(label, GLB bytes)`` per avatar, each GLB checked complete."""
    try:
        avatars = list(avatars)
    except TypeError:
        raise BadInputError("avatars should be a list of (label, glb) pairs") from None
    if not avatars:
        raise BadInputError("avatars is empty: give at least one (label, glb) pair")
    entries = []
    for i, item in enumerate(avatars):
        if not (isinstance(item, (tuple, list)) and len(item) == 2 and isinstance(item[0], str)):
            raise BadInputError(f"avatar {i} should be a (label, glb) pair with a string label, "
                                f"got {item!r:.80}")
        entries.append((item[0], _glb_bytes(i, item[0], item[1])))
    return entries


def _captions(captions, n_avatars: int) -> list[str]:
    """One caption string per avatar ("" where none)."""
    if captions is None:
        return [""] * n_avatars
    captions = list(captions)
    if len(captions) != n_avatars:
        raise BadInputError(f"captions should have one entry per avatar ({n_avatars}), "
                            f"got {len(captions)}")
    if not all(c is None or isinstance(c, str) for c in captions):
        raise BadInputError("captions should be strings (or None)")
    return [c or "" for c in captions]


def _page(title: str, entries, captions, in_place) -> str:
    """The page's text: the import map of the vendored three.js, the avatars' labels and
    captions as JSON, each GLB as base64 in its own script element."""
    version, license_text, modules = _vendored()
    import_map = {"imports": {
        spec: "data:text/javascript;base64," + base64.b64encode(text.encode("utf-8")).decode("ascii")
        for spec, text in modules.items()}}
    meta = {"title": title, "inPlace": bool(in_place), "three": version,
            "avatars": [{"label": label, "caption": caption}
                        for (label, _), caption in zip(entries, captions)]}
    glbs = "\n".join(
        f'<script type="application/octet-stream" id="scapekit-glb-{i}">'
        f"{base64.b64encode(data).decode('ascii')}</script>"
        for i, (_, data) in enumerate(entries))
    notice = license_text.replace("--", "- -").strip()
    return _PAGE.format(
        title=html.escape(title), three_version=html.escape(version), license=notice,
        import_map=_script_json(import_map), meta=_script_json(meta), glbs=glbs,
        checked=" checked" if in_place else "", style=_STYLE, app=_APP)


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="scapekit">
<title>{title}</title>
<!--
This page embeds three.js {three_version} (npm package three, inlined as data: URLs) under this license:
{license}
-->
<style>{style}</style>
<script type="importmap">{import_map}</script>
</head>
<body>
<div id="viewer"></div>
<div id="labels"></div>
<div id="panel">
  <h1>{title}</h1>
  <label><input type="checkbox" id="in-place"{checked}> in place</label>
  <label><input type="checkbox" id="pause"> pause</label>
  <div id="status">loading&hellip;</div>
</div>
<script type="application/json" id="scapekit-meta">{meta}</script>
{glbs}
<script type="module">{app}</script>
</body>
</html>
"""

_STYLE = """
html, body { margin: 0; height: 100%; overflow: hidden; background: #eef0f3;
  font: 14px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d232b; }
#viewer { position: fixed; inset: 0; }
#viewer canvas { display: block; }
#panel { position: fixed; top: 10px; left: 10px; padding: 8px 12px; border-radius: 6px;
  background: rgba(255, 255, 255, 0.85); box-shadow: 0 1px 4px rgba(0, 0, 0, 0.15); }
#panel h1 { font-size: 15px; margin: 0 0 4px; }
#panel label { margin-right: 12px; user-select: none; }
#status { color: #5b6470; font-size: 12px; margin-top: 2px; }
#status.error { color: #b00020; }
#labels { position: fixed; inset: 0; pointer-events: none; }
.avatar-label { position: absolute; left: 0; top: 0; text-align: center; white-space: pre-line;
  padding: 3px 8px; border-radius: 4px; background: rgba(255, 255, 255, 0.8); }
.avatar-label b { display: block; font-size: 14px; }
.avatar-label span { display: block; font-size: 12px; color: #3d4652; }
"""

_APP = r"""
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const meta = JSON.parse(document.getElementById('scapekit-meta').textContent);
const statusLine = document.getElementById('status');
window.__scapekitReady = false;
window.__scapekitAvatars = 0;
window.__scapekitMixerTime = 0;

function bytesOf(id) {
  const text = document.getElementById(id).textContent.trim();
  if (typeof Uint8Array.fromBase64 === 'function') return Uint8Array.fromBase64(text);
  const binary = atob(text);
  const out = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; i++) out[i] = binary.charCodeAt(i);
  return out;
}

// The root-motion track: the position track of the animated node nearest the scene root.
function rootTrack(clip, model) {
  let best = null, bestDepth = Infinity;
  for (const track of clip.tracks) {
    const parsed = THREE.PropertyBinding.parseTrackName(track.name);
    if (parsed.propertyName !== 'position') continue;
    const node = model.getObjectByName(parsed.nodeName);
    if (!node) continue;
    let depth = 0;
    for (let p = node.parent; p; p = p.parent) depth++;
    if (depth < bestDepth) { best = track; bestDepth = depth; }
  }
  return best;
}

// Keys with the net travel (first key to last, one stride) removed: bob and sway remain.
function withoutTravel(track) {
  const t = track.times, v = track.values, n = t.length, out = v.slice();
  const span = t[n - 1] - t[0];
  if (n < 2 || !(span > 0)) return out;
  for (let k = 0; k < 3; k++) {
    const travel = v[3 * (n - 1) + k] - v[k];
    for (let i = 0; i < n; i++) out[3 * i + k] -= travel * (t[i] - t[0]) / span;
  }
  return out;
}

function restBox(model) {
  model.updateMatrixWorld(true);
  const box = new THREE.Box3(), part = new THREE.Box3();
  model.traverse((o) => {
    if (!o.isMesh) return;
    if (!o.geometry.boundingBox) o.geometry.computeBoundingBox();
    box.union(part.copy(o.geometry.boundingBox).applyMatrix4(o.matrixWorld));
  });
  if (box.isEmpty()) box.setFromCenterAndSize(new THREE.Vector3(), new THREE.Vector3(0.5, 1.7, 0.3));
  return box;
}

const viewer = document.getElementById('viewer');
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
renderer.setSize(window.innerWidth, window.innerHeight);
viewer.appendChild(renderer.domElement);

const scene = new THREE.Scene();
scene.background = new THREE.Color(0xeef0f3);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f96, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 2.4);
sun.position.set(2.5, 5, 4);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(35, window.innerWidth / window.innerHeight, 0.05, 200);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;

const avatars = [];  // {holder, mixer, track, asAuthored, inPlace, label}
const labels = document.getElementById('labels');
const inPlaceBox = document.getElementById('in-place');
const pauseBox = document.getElementById('pause');

function setInPlace(on) {
  inPlaceBox.checked = !!on;
  for (const a of avatars) if (a.track) a.track.values.set(on ? a.inPlace : a.asAuthored);
}
inPlaceBox.addEventListener('change', () => setInPlace(inPlaceBox.checked));

function rootTravel(i) {
  const track = avatars[i] && avatars[i].track;
  if (!track) return 0;
  const v = track.values, n = track.times.length;
  return Math.hypot(v[3 * n - 3] - v[0], v[3 * n - 2] - v[1], v[3 * n - 1] - v[2]);
}

window.__scapekit = {
  setInPlace,
  setAvatarsVisible(on) { for (const a of avatars) a.holder.visible = !!on; },
  rootTravel,
  get count() { return avatars.length; },
};

async function load() {
  const loader = new GLTFLoader();
  const parsed = [];
  for (let i = 0; i < meta.avatars.length; i++) {
    statusLine.textContent = `parsing ${i + 1} of ${meta.avatars.length}\u2026`;
    const bytes = bytesOf(`scapekit-glb-${i}`);
    const gltf = await loader.parseAsync(bytes.buffer, '');
    parsed.push({ gltf, box: restBox(gltf.scene) });
  }
  const size = new THREE.Vector3();
  let width = 0, height = 0;
  for (const p of parsed) { p.box.getSize(size); width = Math.max(width, size.x, size.z); height = Math.max(height, size.y); }
  const step = Math.max(width * 1.15, 0.35 * height) + 0.15;

  parsed.forEach(({ gltf, box }, i) => {
    const model = gltf.scene;
    const center = box.getCenter(new THREE.Vector3());
    model.position.set(-center.x, -box.min.y, -center.z);
    const holder = new THREE.Group();
    holder.position.x = (i - (parsed.length - 1) / 2) * step;
    holder.add(model);
    scene.add(holder);

    const mixer = new THREE.AnimationMixer(model);
    const clip = gltf.animations.find((c) => c.name === 'walk') || gltf.animations[0];
    let track = null, asAuthored = null, inPlace = null;
    if (clip) {
      track = rootTrack(clip, model);
      if (track) { asAuthored = track.values.slice(); inPlace = withoutTravel(track); }
      mixer.clipAction(clip).setLoop(THREE.LoopRepeat, Infinity).play();
    }
    const info = meta.avatars[i];
    const label = document.createElement('div');
    label.className = 'avatar-label';
    const name = document.createElement('b');
    name.textContent = info.label;
    label.appendChild(name);
    if (info.caption) {
      const caption = document.createElement('span');
      caption.textContent = info.caption;
      label.appendChild(caption);
    }
    labels.appendChild(label);
    avatars.push({ holder, mixer, track, asAuthored, inPlace, label, front: box.max.z - center.z });
  });
  setInPlace(meta.inPlace);

  const span = parsed.length * step;
  const grid = new THREE.GridHelper(Math.ceil(Math.max(span + 2, 6)), 2 * Math.ceil(Math.max(span + 2, 6)), 0x8a929c, 0xc9ced4);
  scene.add(grid);
  const fov = THREE.MathUtils.degToRad(camera.fov);
  // everyone in view with a margin, looking slightly down so the grid shows and the labels fit
  const distance = Math.max(0.8 * height / Math.tan(fov / 2),
                            0.6 * span / (Math.tan(fov / 2) * camera.aspect), 1.0);
  controls.target.set(0, 0.4 * height, 0);
  camera.position.set(0, 0.4 * height + 0.25 * distance, distance);
  camera.near = distance / 100;
  camera.far = distance * 30;
  camera.updateProjectionMatrix();
  controls.update();
  window.__scapekitAvatars = avatars.length;
  statusLine.textContent = `${avatars.length} avatar${avatars.length === 1 ? '' : 's'} \u00b7 three.js r${THREE.REVISION} \u00b7 drag to orbit, scroll to zoom`;
}

const anchor = new THREE.Vector3();
function placeLabels() {
  const w = window.innerWidth, h = window.innerHeight;
  for (const a of avatars) {
    anchor.set(0, 0, a.front);
    a.holder.localToWorld(anchor).project(camera);
    const visible = a.holder.visible && anchor.z < 1;
    a.label.style.display = visible ? '' : 'none';
    if (visible) {
      const x = (anchor.x + 1) / 2 * w, y = (1 - anchor.y) / 2 * h;
      a.label.style.transform = `translate(${x.toFixed(1)}px, ${y.toFixed(1)}px) translate(-50%, 10px)`;
    }
  }
}

window.addEventListener('resize', () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
});

function fail(error) {
  window.__scapekitError = String((error && error.message) || error);
  statusLine.textContent = `could not show the avatars: ${window.__scapekitError}`;
  statusLine.className = 'error';
  console.error(error);
}

load().then(() => {
  let last = performance.now();
  renderer.setAnimationLoop((now) => {
    const dt = Math.min(Math.max((now - last) / 1000, 0), 0.5);  // no leap after a hidden tab
    last = now;
    if (!pauseBox.checked) for (const a of avatars) a.mixer.update(dt);
    controls.update();
    renderer.render(scene, camera);
    placeLabels();
    window.__scapekitMixerTime = avatars.length ? avatars[0].mixer.time : 0;
    window.__scapekitReady = true;
  });
}).catch(fail);
"""
