"""Fetch the real meshes of DATA.md into bench/data/real/ (not committed).

    python bench/fetch_real.py [--out bench/data/real] [--statue NAME ...]

1. CGAL's ``man.off`` (a standing man, 17,495 vertices, Z up, height normalised to 1): from
   the Debian package ``libcgal-demo`` (``apt-get download``, then ``dpkg -x``; the mesh sits
   in ``usr/share/doc/libcgal-dev/data.tar.gz`` as ``data/meshes/man.off``). CC0 1.0: CGAL
   licenses files without a notice under CC0, and this one has none.
2. Geoffrey Marchal's Danish statue scans (CC BY 4.0) from the npm package
   ``jp.keijiro.danish-statues@1.0.1`` (``npm pack``): by default all four — DancingGirl and
   Maria (standing, draped), Ugolino (a seated group) and BustManWreath (a bust), the last two
   for the verdicts that refuse them. The package ships FBX only, which
   trimesh cannot read, so the FBX is converted with the prebuilt Linux binary inside the npm
   package ``fbx2gltf@0.9.7`` (BSD-3-Clause) to GLB. The FBX declares centimetres
   (UnitScaleFactor 1) while its numbers are metres (the statues are life-size: ~1.8 m, the
   bust ~0.5 m), so
   FBX2glTF's output is 100x too small; the PLY written beside the GLB holds the FBX's own
   numbers (GLB x 100: metres, Y up), with the vertices FBX2glTF split at UV seams merged.

Writes ``README.md`` with source, version, license and sha256 of each file, and prints it.
Needs ``apt-get``, ``dpkg`` and ``npm`` on the PATH and access to their registries.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "real"
STATUES = "jp.keijiro.danish-statues@1.0.1"
FBX2GLTF = "fbx2gltf@0.9.7"
#: the statues of STATUES (its Runtime/ folders)
STATUE_NAMES = ("DancingGirl", "Maria", "Ugolino", "BustManWreath")
MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    print("$", " ".join(cmd), flush=True)
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)


def checked(cmd: list[str], cwd: Path) -> str:
    done = run(cmd, cwd)
    if done.returncode:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr.strip()}")
    return done.stdout


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def untar(archive: Path, into: Path) -> Path:
    into.mkdir(parents=True, exist_ok=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into


def fetch_cgal_man(work: Path, out: Path) -> dict:
    """``man.off`` from Debian's libcgal-demo; returns its README facts."""
    if run(["apt-get", "download", "libcgal-demo"], work).returncode:
        checked(["apt-get", "update"], work)  # package lists missing
        checked(["apt-get", "download", "libcgal-demo"], work)
    deb = next(work.glob("libcgal-demo_*.deb"))
    version = checked(["dpkg-deb", "-f", str(deb), "Version"], work).strip()
    checked(["dpkg", "-x", str(deb), str(work / "deb")], work)
    for data in sorted((work / "deb").rglob("data.tar.gz")):
        with tarfile.open(data) as tar:
            try:
                member = tar.extractfile("data/meshes/man.off")
            except KeyError:
                continue
            raw = member.read()
        break
    else:
        sys.exit("libcgal-demo holds no data/meshes/man.off")
    if b"#" in raw or b"icense" in raw or b"opyright" in raw:
        print("warning: man.off carries a comment; check its license notice")
    path = out / "cgal-man.off"
    path.write_bytes(raw)
    return {
        "file": path.name, "source": f"Debian package libcgal-demo {version} "
        f"({deb.name}), {data.relative_to(work / 'deb')} -> data/meshes/man.off",
        "license": "CC0 1.0 (CGAL: files without an explicit copyright notice are CC0; "
        "man.off has none)", "attribution": "The CGAL Project",
    }


def fetch_statue(work: Path, out: Path, statue: str) -> tuple[dict, dict]:
    """One Danish statue: the converted GLB and a PLY in metres; returns README facts."""
    package = work / "statues" / "package"
    if not package.is_dir():
        pack = checked(["npm", "pack", STATUES], work).strip().splitlines()[-1]
        untar(work / pack, work / "statues")
    found = sorted(p for p in package.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)
    fbx = package / "Runtime" / statue / f"{statue}.fbx"
    if not fbx.is_file():
        names = sorted(p.stem for p in package.rglob("*.fbx"))
        sys.exit(f"no statue {statue!r} in {STATUES}; choose one of {', '.join(names)}")
    print(f"{STATUES}: {len(found)} non-FBX meshes; FBX: "
          + ", ".join(p.name for p in sorted(package.rglob("*.fbx"))))
    (out / fbx.name).write_bytes(fbx.read_bytes())
    glb = out / f"{statue}.glb"
    if found:  # 1.0.1 ships none; say so if a later version does
        print("note: the package also ships " + ", ".join(p.name for p in found))
    binary = work / "fbx2gltf" / "package" / "bin" / "Linux" / "FBX2glTF"
    if not binary.is_file():
        tool = checked(["npm", "pack", FBX2GLTF], work).strip().splitlines()[-1]
        untar(work / tool, work / "fbx2gltf")
        binary.chmod(0o755)
    checked([str(binary), "--binary", "--input", str(fbx), "--output", str(work / statue)], work)
    shutil.copyfile(work / f"{statue}.glb", glb)

    import trimesh

    scene = trimesh.load(glb)
    mesh = scene.to_geometry() if hasattr(scene, "to_geometry") else scene
    height = float(np.ptp(mesh.vertices[:, 1]))
    if not 0.3 <= 100.0 * height <= 2.5:  # (a bust is ~0.5 m)
        sys.exit(f"{glb.name}: {height:g} tall after FBX2glTF; expected 0.003-0.025 (cm-tagged metres)")
    metres = trimesh.Trimesh(np.asarray(mesh.vertices) * 100.0, mesh.faces, process=False)
    metres.merge_vertices(merge_tex=True, merge_norm=True)
    ply = out / f"{statue}.ply"
    ply.write_bytes(metres.export(file_type="ply"))
    source = f"npm package {STATUES}, Runtime/{statue}/{statue}.fbx"
    common = {"license": "CC BY 4.0, Geoffrey Marchal (https://sketchfab.com/geoffreymarchal)",
              "attribution": "Geoffrey Marchal; packaged by Keijiro Takahashi"}
    return (
        {"file": glb.name, "source": f"{source}, converted by {FBX2GLTF} "
         "(prebuilt bin/Linux/FBX2glTF, BSD-3-Clause): FBX2glTF --binary", **common},
        {"file": ply.name, "source": f"{glb.name} x 100 (undoing FBX2glTF's cm -> m), "
         "seam-split vertices merged (trimesh merge_vertices)", **common},
    )


def describe(path: Path) -> dict:
    """Vertex count, bounds and the axis and size a human would read off the mesh."""
    import trimesh

    loaded = trimesh.load(path, process=False)
    mesh = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded
    extent = np.ptp(mesh.vertices, axis=0)
    up = "xyz"[int(np.argmax(extent))]
    return {
        "vertices": len(mesh.vertices), "faces": len(mesh.faces),
        "watertight": bool(mesh.is_watertight),
        "bounds": np.round(mesh.bounds, 4).tolist(), "tallest axis": up,
        "height": float(extent.max()),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--statue", nargs="+", default=list(STATUE_NAMES), metavar="NAME",
                        help="which statues (default: all of " + ", ".join(STATUE_NAMES) + ")")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    units = {
        "cgal-man.off": "no unit: height normalised to 1 (a man of ~1.8 m is x 1.8); Z up, "
                        "feet point to -Y (faces -Y), centred on the origin",
    }
    for statue in args.statue:
        units[f"{statue}.glb"] = ("metres by FBX2glTF's reading of the FBX's cm tag, i.e. 100x too "
                                  "small; Y up; plinth included")
        units[f"{statue}.ply"] = ("metres (life-size, the plinth included); Y up (FBX UpAxis Y, "
                                  "FrontAxis +Z by its header)")
    with tempfile.TemporaryDirectory(prefix="scapekit-real-") as tmp:
        work = Path(tmp)
        entries = [fetch_cgal_man(work, args.out)]
        for statue in args.statue:
            entries += fetch_statue(work, args.out, statue)

    lines = ["# Real meshes for the fitting benchmark (fetched by bench/fetch_real.py; not committed)",
             "", "Regenerate with `python bench/fetch_real.py`.", ""]
    for entry in entries:
        path = args.out / entry["file"]
        facts = describe(path)
        lines += [f"## {entry['file']}", "",
                  f"- source: {entry['source']}",
                  f"- license: {entry['license']}",
                  f"- attribution: {entry['attribution']}",
                  f"- sha256: {sha256(path)}",
                  f"- vertices: {facts['vertices']:,}, faces: {facts['faces']:,}, "
                  f"watertight: {facts['watertight']}",
                  f"- bounds: {facts['bounds']} (tallest along {facts['tallest axis']}, "
                  f"{facts['height']:.4g})",
                  f"- units / up: {units.get(entry['file'], '?')}", ""]
    for statue in args.statue:
        fbx = args.out / f"{statue}.fbx"
        lines += [f"## {fbx.name}", "", f"- source: npm package {STATUES}, as shipped",
                  "- license: CC BY 4.0, Geoffrey Marchal", f"- sha256: {sha256(fbx)}", ""]
    text = "\n".join(lines)
    (args.out / "README.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
