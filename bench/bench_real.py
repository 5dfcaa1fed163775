"""The real-mesh table: meshes nobody here made, and files as other tools write them.

    python bench/bench_real.py [--only NAME ...] [--no-browser]

Cases: the Danish statues (photogrammetry, drapery, a plinth; bench/fetch_real.py: the two
standing draped ones, and a seated group and a bust the verdict must refuse), CGAL's
``man.off`` (height normalised to 1, so given ``--height 180``), and the files of
bench/real_cases.py (built on first use into bench/data/built/): a Mixamo-like skinned GLB
(armature scaled 0.01 and turned, inverse bind matrices; rigged with the mixamo skeleton), a
posed skinned GLB with bind-shape matrices, MakeHuman-style COLLADA, and a synthetic scan on a
floor, a turntable, a plinth and fused into a plinth.

Each case goes through :class:`scapekit.pipeline.Pipeline` (``throw=False``: a failed fit is
still rigged, so the overlay can be measured; its verdict is in the table) and the avatar is
written as the CLI writes it. Columns:

- ``support``: what the loader removed (kind, vertices) and, on the synthetic support cases
  (the body's vertices known), ``lost``: body vertices removed with it, ``left``: support
  vertices left in the scan;
- ``height``: the scan's height in metres after the support is removed;
- ``fit``: mean scan-to-model distance and the quality verdict, with its kind when it failed
  (``not a person``, ``partial scan``; a draped statue may fail it because of its drapery:
  fitting under clothing is issue 14);
- ``overlay``: max and mean distance between each avatar vertex and its input vertex, both
  read *the way glTF viewers draw them* by :func:`viewer_positions` (pygltflib, node
  transforms and ``Σ w · (joint world × inverse bind) · v``; independent of the loader), for
  PLY input its coordinates as they are; ``three.js``: the same distance with both files drawn
  by three.js's GLTFLoader in Chromium (``SkinnedMesh.getVertexPosition``: morphs and bones), when Chromium
  and Playwright are there; with ``--blender PYTHON`` (a Python with bpy), also as Blender's glTF
  importer draws both (the largest distance from an avatar vertex to the nearest input vertex).
  ``—`` where the input's frame is not metres, Y up (the avatar is).

Exit 1 when a case raises (an ERROR row) or an input is missing.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _inputs import REAL, Inputs, error_row  # noqa: E402

BUILT = Path(__file__).resolve().parent / "data" / "built"

#: name, folder, Pipeline options; ``overlay``: whether the input is drawn in metres, Y up.
CASES = (
    ("skinned-mixamo.glb", BUILT, {"skeleton": "mixamo"}, True),
    ("skinned-posed.glb", BUILT, {}, True),
    ("makehuman.dae", BUILT, {}, False),
    ("floor.ply", BUILT, {}, True),
    ("turntable.ply", BUILT, {}, True),
    ("plinth.ply", BUILT, {}, True),
    ("plinth-fused.ply", BUILT, {}, True),
    ("plinth.ply --keep-support", BUILT, {"keep_support": True}, True),
    ("Maria.ply", REAL, {}, True),
    ("DancingGirl.ply", REAL, {}, True),
    ("Maria.glb", REAL, {}, True),
    ("Maria.glb --height 165", REAL, {"height_cm": 165.0}, False),
    ("cgal-man.off --height 180", REAL, {"height_cm": 180.0}, False),
    # the package's other two statues, for the verdicts that refuse them: a seated group, and
    # a bust (0.51 m: no human height in any unit until told the file's unit)
    ("Ugolino.ply", REAL, {}, True),
    ("BustManWreath.ply", REAL, {}, True),
    ("BustManWreath.ply --units m", REAL, {"units": "m"}, True),
)


# --- glTF as viewers draw it (pygltflib; independent of scapekit.scan) ---------------------

def _local(node):
    from scipy.spatial.transform import Rotation

    if node.matrix:
        return np.array(node.matrix, dtype=float).reshape(4, 4).T
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix() * np.asarray(node.scale or [1, 1, 1])
    m[:3, 3] = node.translation or [0, 0, 0]
    return m


def viewer_positions(path, *, skinned_only=False):
    """Every vertex of a GLB's default scene as a glTF viewer draws it, (n, 3), in scene order.

    Plain meshes at their node's world matrix; skinned meshes at ``Σ_k w_k (world(joint_k) ·
    IBM_k) v`` with the mesh node's own transform ignored (glTF 2.0 §3.7.3). ``skinned_only``
    keeps only the skinned meshes (an avatar's body, not a kept support).
    """
    import pygltflib

    from scapekit.export.gltf.buffer import read_accessor

    gltf = pygltflib.GLTF2.load_binary(str(path))
    blob = gltf.binary_blob()
    world, order = {}, []

    def walk(i, parent):
        world[i] = parent @ _local(gltf.nodes[i])
        order.append(i)
        for c in gltf.nodes[i].children or []:
            walk(c, world[i])

    for root in gltf.scenes[gltf.scene or 0].nodes:
        walk(root, np.eye(4))
    out = []
    for i in order:
        node = gltf.nodes[i]
        if node.mesh is None or (skinned_only and node.skin is None):
            continue
        for prim in gltf.meshes[node.mesh].primitives:
            v = read_accessor(gltf, blob, prim.attributes.POSITION).astype(float)
            h = np.c_[v, np.ones(len(v))]
            if node.skin is not None and prim.attributes.JOINTS_0 is not None:
                skin = gltf.skins[node.skin]
                ibm = read_accessor(gltf, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
                mats = np.array([world[j] for j in skin.joints]) @ ibm
                joints = read_accessor(gltf, blob, prim.attributes.JOINTS_0).astype(int)
                weights = read_accessor(gltf, blob, prim.attributes.WEIGHTS_0).astype(float)
                blend = np.einsum("nk,nkij->nij", weights, mats[joints])
                out.append(np.einsum("nij,nj->ni", blend, h)[:, :3])
            else:
                out.append(h @ world[i].T[:, :3])
    return np.vstack(out)


_THREE_PAGE = """<!doctype html><html><head><meta charset="utf-8">
<script type="importmap">{import_map}</script></head><body>
<script type="module">
import * as THREE from 'three';
import {{ GLTFLoader }} from 'three/addons/loaders/GLTFLoader.js';
window.drawn = async function (b64, skinnedOnly) {{
  const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
  const gltf = await new GLTFLoader().parseAsync(bytes.buffer, '');
  gltf.scene.updateMatrixWorld(true);
  const out = [], v = new THREE.Vector3();
  gltf.scene.traverse(o => {{
    if (!o.isMesh || (skinnedOnly && !o.isSkinnedMesh)) return;
    if (o.isSkinnedMesh) o.skeleton.update();
    const n = o.geometry.attributes.position.count;
    for (let i = 0; i < n; i++) {{
      o.getVertexPosition(i, v);  // morphs, and for a SkinnedMesh its bone transform (r185)
      v.applyMatrix4(o.matrixWorld);
      out.push(v.x, v.y, v.z);
    }}
  }});
  return out;
}};
window.ready = true;
</script></body></html>"""


def threejs_positions(paths_and_flags):
    """Each GLB's vertices as three.js r185 draws them (GLTFLoader in headless Chromium), or
    None when Chromium or Playwright is missing."""
    import base64
    import shutil

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    if not Path(chromium).exists():
        return None
    from scapekit.export._html import _script_json, _vendored

    _, _, modules = _vendored()
    import_map = {"imports": {spec: "data:text/javascript;base64," + base64.b64encode(text.encode()).decode()
                              for spec, text in modules.items()}}
    page_html = _THREE_PAGE.format(import_map=_script_json(import_map))
    results = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        page_file = Path(tmp) / "draw.html"
        page_file.write_text(page_html, encoding="utf-8")
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
        page = browser.new_page()
        page.goto(page_file.as_uri())
        page.wait_for_function("window.ready === true", timeout=60_000)
        for path, skinned_only in paths_and_flags:
            b64 = base64.b64encode(Path(path).read_bytes()).decode()
            flat = page.evaluate("([b, s]) => window.drawn(b, s)", [b64, skinned_only])
            results.append(np.asarray(flat, dtype=float).reshape(-1, 3))
        browser.close()
    return results


# --- the table ------------------------------------------------------------------------------

def _input_positions(path: Path):
    """The input's vertices as a viewer shows them: glTF by the viewer rule, others as stored."""
    if path.suffix.lower() in (".glb", ".gltf"):
        return viewer_positions(path)
    import trimesh

    return np.asarray(trimesh.load(path, process=False, force="mesh").vertices, dtype=float)


def blender_positions(python: str, path: Path) -> np.ndarray:
    """A GLB's largest mesh as Blender draws it (bench/blender_positions.py under ``python``,
    a Python with bpy), in glTF's frame."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "points.npy"
        subprocess.run([python, str(Path(__file__).with_name("blender_positions.py")), str(path), str(target)],
                       check=True, capture_output=True, timeout=600)
        return np.load(target)


def _nearest_gap(points, reference) -> float:
    """Largest distance from a point of ``points`` to the nearest of ``reference``."""
    from scipy.spatial import cKDTree

    return float(cKDTree(reference).query(points)[0].max())


def run_case(name, folder, options, overlay, out: Path, truth, browser: bool, blender=None) -> dict:
    from scapekit.errors import BadInputError
    from scapekit.export import write_avatar
    from scapekit.pipeline import Pipeline

    path = folder / name.split(" ")[0]
    row = {"case": name}
    tic = time.perf_counter()
    pipeline = Pipeline(path, throw=False, **options)
    try:
        scan = pipeline.scan
    except BadInputError as exc:
        note = str(exc).split(": ", 1)[-1]
        row.update(verdict="refused", note=note if len(note) <= 150 else f"{note[:60]} … {note[-85:]}")
        return row
    row.update(units=f"{scan.units}/{scan.up}", height=scan.height)
    if scan.support is not None:
        removed = scan.n_scan_verts if scan.source_index is None else len(scan.mesh.vertices) - len(scan.source_index)
        row["support"] = f"{scan.support.kind} {removed:,}"
    else:
        row["support"] = "none"
    t = truth.get(path.name, {})
    if "n_support" in t:
        kept = np.arange(scan.n_scan_verts) if scan.source_index is None else scan.source_index
        row["lost"] = int(t["n_body"] - np.count_nonzero(kept < t["n_body"]))
        row["left"] = int(np.count_nonzero(kept >= t["n_body"]))
    fit = pipeline.fit
    row.update(fit_mm=fit.stats["mean_mm"], verdict=fit.verdict if fit.passed else f"failed ({fit.verdict})")
    rig = pipeline.rig
    avatar = out / (path.stem + ("-support" if options.get("keep_support") else "") + ".glb")
    write_avatar(avatar, pipeline.parts, scan.vertices, rig.joints)
    row["seconds"] = time.perf_counter() - tic
    row["bones"] = rig.bone_names[0]
    drawn_avatar = viewer_positions(avatar, skinned_only=True)
    source = _input_positions(path)
    index = np.arange(scan.n_scan_verts) if scan.source_index is None else np.asarray(scan.source_index)
    if overlay:
        gap = np.linalg.norm(drawn_avatar - source[index], axis=1)
        row.update(overlay_max_mm=1000 * gap.max(), overlay_mean_mm=1000 * gap.mean())
        if browser and path.suffix.lower() == ".glb":
            drawn = threejs_positions([(path, False), (avatar, True)])
            if drawn is not None:
                gap3 = np.linalg.norm(drawn[1] - drawn[0][index], axis=1)
                row["three_max_mm"] = 1000 * gap3.max()
        if blender and path.suffix.lower() == ".glb":
            # Blender may order vertices its own way: the nearest input vertex of each avatar one
            row["blender_max_mm"] = 1000 * _nearest_gap(blender_positions(blender, avatar),
                                                        blender_positions(blender, path))
    return row


def _fmt(row):
    if "error" in row:
        return f"| {row['case']} | ERROR: {row['error'][:90]} |" + " |" * 8
    if row.get("verdict") == "refused":
        return f"| {row['case']} | refused: {row['note']} |" + " |" * 8
    lost = f"{row['lost']} / {row['left']}" if "lost" in row else "—"
    over = (f"{row['overlay_max_mm']:.4f} / {row['overlay_mean_mm']:.4f}" if "overlay_max_mm" in row else "—")
    three = f"{row['three_max_mm']:.4f}" if "three_max_mm" in row else "—"
    if "blender_max_mm" in row:
        three += f" (Blender {row['blender_max_mm']:.4f})"
    return (f"| {row['case']} | {row['units']} | {row['support']} | {lost} | {row['height']:.3f} | "
            f"{row['fit_mm']:.2f} {row['verdict']} | {row['bones']} | {over} | {three} | {row['seconds']:.0f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", help="case names (as in the table's first column)")
    parser.add_argument("--no-browser", action="store_true", help="skip the three.js overlay column")
    parser.add_argument("--out", type=Path, help="folder for the avatars (default: a temporary one)")
    parser.add_argument("--blender", metavar="PYTHON",
                        help="a Python with bpy (pip install bpy==5.0.1): also measure the glTF "
                             "overlays as Blender draws them")
    args = parser.parse_args(argv)
    inputs = Inputs(args.only)
    if not (BUILT / "truth.json").is_file():
        import real_cases

        real_cases.main(["--out", str(BUILT)])
    truth = json.loads((BUILT / "truth.json").read_text())
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-real-"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print("| case | units/up | support removed | body lost / support left | height m | fit mm, verdict "
          "| first bone | overlay max / mean mm | three.js max mm | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, folder, options, overlay in CASES:
        if args.only and name not in args.only:
            continue
        inputs._known.add(name)
        if not (folder / name.split(" ")[0]).is_file():
            inputs.error(f"{folder / name.split(' ')[0]} is missing: run python bench/fetch_real.py "
                         "or bench/real_cases.py")
            continue
        try:
            row = run_case(name, folder, options, overlay, out, truth, browser=not args.no_browser,
                           blender=args.blender)
        except Exception as exc:  # an ERROR row, counted in the exit code
            row = error_row(name, exc)
        rows.append(row)
        print(_fmt(row), flush=True)
    inputs.check_only()
    print(f"\navatars in {out}")
    return inputs.exit_code(rows)


if __name__ == "__main__":
    sys.exit(main())
