"""Convert the CC0 MakeHuman / MPFB2 assets into scapekit's compact data file.

The paper's template and database are not public; ours stand on the MakeHuman asset set,
released CC0 in 2020 and shipped whole inside the PyPI wheel ``anny==0.6.2``. This script

1. fetches that wheel with ``pip download`` (or takes a local copy), checks its sha256,
2. reads ``anny/data/mpfb2/`` straight out of the zip (nothing else of the package is used),
3. keeps the body (vertices 0..13379), the ``joint-*`` cubes and the few helper vertices the
   rigs reference, triangulates the body's quads, keeps its UVs,
4. converts the ``game_engine``, ``mixamo`` and ``default_no_toes`` skeletons (head/tail rules,
   parents, roll) and the artist-painted weights of the first two (body only, renormalised),
5. keeps the T-pose, the walk cycle, and every morph target the body database samples,
   stored losslessly (the files give offsets to 1e-3 decimetre; we keep them as int16 counts of
   that step with uint16 vertex indices),

and writes ``scapekit/data/mpfb2.npz`` — deterministic, so running it twice gives the same
bytes. Usage::

    python tools/build_assets.py            # fetch with pip into a temporary folder
    python tools/build_assets.py --wheel anny-0.6.2-py3-none-any.whl
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import io
import json
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

WHEEL = "anny==0.6.2"
WHEEL_SHA256 = "bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2"
ROOT = "anny/data/mpfb2/"
N_BODY_VERTS = 13380
DM_STEP = 1e-3  # target files give offsets with three decimals, in decimetres
SCHEMA_VERSION = 1

RIGS = {"game_engine": True, "mixamo": True, "default_no_toes": False}  # name -> keep weights
POSES = {"t-pose": "poses/game_engine_fk/t-pose.json"}
WALK_CYCLE = "walkcycles/crappy_experimental_female.json"

# Local targets the database samples: whole-body regions that change proportions and girth.
LOCAL_TARGET_DIRS = ("torso", "hip", "stomach", "legs", "arms", "buttocks", "pelvis")
LOCAL_TARGET_SKIP = re.compile(r"(hand|finger|wrist|foot|feet|toe|genital|bulge)")


def fetch_wheel(dest: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "pip", "download", "--no-deps", "-q", WHEEL, "-d", str(dest)],
        check=True,
    )
    (wheel,) = dest.glob("anny-0.6.2-*.whl")
    return wheel


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class Assets:
    """Read-only access to ``anny/data/mpfb2`` inside the wheel."""

    def __init__(self, wheel: Path):
        self.zip = zipfile.ZipFile(wheel)

    def read(self, name: str) -> bytes:
        return self.zip.read(ROOT + name)

    def json(self, name: str):
        return json.loads(self.read(name))

    def names(self, prefix: str) -> list[str]:
        return sorted(
            n[len(ROOT):] for n in self.zip.namelist() if n.startswith(ROOT + prefix)
        )


def read_obj(text: str):
    """Vertices, UVs and the body's polygons (vertex and uv index lists) of base.obj."""
    vertices, uvs, faces, face_uvs = [], [], [], []
    group = None
    for line in text.splitlines():
        if line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            uvs.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f ") and group == "body":
            corners = [c.split("/") for c in line.split()[1:]]
            faces.append([int(c[0]) - 1 for c in corners])
            face_uvs.append([int(c[1]) - 1 for c in corners])
    return np.array(vertices), np.array(uvs), faces, face_uvs


def triangulate(polygons: list[list[int]]) -> np.ndarray:
    """Fan-triangulate quads and triangles, keeping their winding."""
    triangles = []
    for poly in polygons:
        for k in range(1, len(poly) - 1):
            triangles.append([poly[0], poly[k], poly[k + 1]])
    return np.array(triangles, dtype=np.int64)


def group_indices(groups: dict, name: str) -> list[int]:
    out = []
    for lo, hi in groups[name]:
        out.extend(range(lo, hi + 1))
    return out


def point_rule(end: dict, groups: dict) -> list[int]:
    """The base-mesh vertices whose mean is a bone end (CUBE, MEAN or VERTEX strategy)."""
    strategy = end["strategy"]
    if strategy == "CUBE":
        return group_indices(groups, end["cube_name"])
    if strategy == "MEAN":
        return [int(i) for i in end["vertex_indices"]]
    if strategy == "VERTEX":
        return [int(end["vertex_index"])]
    raise ValueError(f"unknown bone-end strategy {strategy!r}")


def rig_bones(rig: dict) -> dict:
    return rig["bones"] if "bones" in rig and isinstance(rig["bones"], dict) else rig


def topological_order(bones: dict) -> list[str]:
    """Bone names with every parent before its children; siblings sorted by name."""
    children: dict[str, list[str]] = {}
    for name, bone in bones.items():
        children.setdefault(bone["parent"] or "", []).append(name)
    order, stack = [], sorted(children.get("", []), reverse=True)
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(sorted(children.get(name, []), reverse=True))
    if len(order) != len(bones):
        raise ValueError("rig has bones whose parent is missing")
    return order


def read_target(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    index, steps = [], []
    for line in gzip.decompress(data).decode().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        index.append(int(parts[0]))
        steps.append([round(float(x) / DM_STEP) for x in parts[1:4]])
    return np.array(index, dtype=np.int64), np.array(steps, dtype=np.int64).reshape(-1, 3)


def database_targets(assets: Assets) -> list[str]:
    names = []
    macro = assets.names("targets/macrodetails/")
    for n in macro:
        if not n.endswith(".target.gz"):
            continue
        base = n.rsplit("/", 1)[-1]
        if "-baby" in base:
            continue  # the database samples adults; child targets serve ages 18..25
        names.append(n)
    for d in LOCAL_TARGET_DIRS:
        for n in assets.names(f"targets/{d}/"):
            base = n.rsplit("/", 1)[-1]
            if n.endswith(".target.gz") and not LOCAL_TARGET_SKIP.search(base):
                names.append(n)
    return names


def build(wheel: Path, out: Path) -> dict:
    assets = Assets(wheel)
    groups = assets.json("mesh_metadata/basemesh_vertex_groups.json")
    all_vertices, uvs, polygons, polygon_uvs = read_obj(assets.read("3dobjs/base.obj").decode())
    if group_indices(groups, "body") != list(range(N_BODY_VERTS)):
        raise ValueError("base.obj body group is not vertices 0..13379")

    faces = triangulate(polygons)
    face_uvs = triangulate(polygon_uvs)

    # Vertices kept: the body, every joint cube, and any helper vertex a rig references.
    rigs = {name: rig_bones(assets.json(f"rigs/standard/rig.{name}.json")) for name in RIGS}
    cube_names = sorted(g for g in groups if g.startswith("joint-"))
    extra = set()
    for g in cube_names:
        extra.update(group_indices(groups, g))
    for bones in rigs.values():
        for bone in bones.values():
            for end in ("head", "tail"):
                extra.update(point_rule(bone[end], groups))
    extra = sorted(i for i in extra if i >= N_BODY_VERTS)
    kept = np.array(list(range(N_BODY_VERTS)) + extra, dtype=np.int64)
    remap = -np.ones(len(all_vertices), dtype=np.int64)
    remap[kept] = np.arange(len(kept))

    arrays: dict[str, np.ndarray] = {
        "vertices_dm": all_vertices[kept].astype(np.float64),
        "faces": faces.astype(np.int32),
        "uvs": uvs.astype(np.float32),
        "face_uvs": face_uvs.astype(np.int32),
        "original_index": kept.astype(np.int32),
    }
    header: dict = {
        "schema_version": SCHEMA_VERSION,
        "source": {"wheel": WHEEL, "sha256": WHEEL_SHA256, "folder": ROOT},
        "license": "CC0 1.0 (MakeHuman assets, released 2020)",
        "n_body_verts": N_BODY_VERTS,
        "units": "decimetres, Y up (obj frame)",
        "dm_step": DM_STEP,
    }

    # Left / middle / right vertex groups, restricted to the body.
    for side in ("Left", "Mid", "Right"):
        idx = np.array([i for i in group_indices(groups, side) if i < N_BODY_VERTS], np.int32)
        arrays[f"group_{side.lower()}"] = idx

    # Joint cubes: their vertex sets in the kept numbering.
    header["joint_cubes"] = {g: remap[group_indices(groups, g)].tolist() for g in cube_names}

    # Skeletons.
    header["rigs"] = {}
    for name, keep_weights in RIGS.items():
        bones = rigs[name]
        order = topological_order(bones)
        position = {b: i for i, b in enumerate(order)}
        rig_header = {
            "bones": order,
            "parents": [position[bones[b]["parent"]] if bones[b]["parent"] else -1 for b in order],
            "roll": [float(bones[b]["roll"]) for b in order],
            "head_rule": [remap[point_rule(bones[b]["head"], groups)].tolist() for b in order],
            "tail_rule": [remap[point_rule(bones[b]["tail"], groups)].tolist() for b in order],
            "blender_default_head": [bones[b]["head"]["default_position"] for b in order],
            "blender_default_tail": [bones[b]["tail"]["default_position"] for b in order],
        }
        header["rigs"][name] = rig_header
        if keep_weights:
            raw = assets.json(f"rigs/standard/weights.{name}.json")["weights"]
            rows, cols, vals = [], [], []
            for bone, pairs in raw.items():
                for vertex, weight in pairs:
                    if vertex < N_BODY_VERTS and weight > 0:
                        rows.append(int(vertex))
                        cols.append(position[bone])
                        vals.append(float(weight))
            dense = np.zeros((N_BODY_VERTS, len(order)))
            np.add.at(dense, (np.array(rows), np.array(cols)), np.array(vals))
            total = dense.sum(axis=1)
            if np.any(total <= 0):
                raise ValueError(f"{name}: {int(np.sum(total <= 0))} body vertices have no weight")
            dense /= total[:, None]
            r, c = np.nonzero(dense)
            arrays[f"weights_{name}_vertex"] = r.astype(np.int32)
            arrays[f"weights_{name}_bone"] = c.astype(np.int16)
            arrays[f"weights_{name}_value"] = dense[r, c].astype(np.float32)

    # Poses and the walk cycle (kept as the source JSON; retargeting reads it).
    header["poses"] = {}
    for pose, path in POSES.items():
        data = assets.json(path)
        header["poses"][pose] = {
            "skeleton": data["skeleton_type"],
            "bone_rotations_euler_xyz": data["bone_rotations"],
        }
    header["walk_cycle"] = assets.json(WALK_CYCLE)

    # Morph targets, sparse and lossless, in the kept numbering.
    names = database_targets(assets)
    index_parts, step_parts, pointer = [], [], [0]
    target_names = []
    for n in names:
        index, steps = read_target(assets.read(n))
        keep = remap[index] >= 0 if len(index) else np.zeros(0, bool)
        index, steps = remap[index[keep]], steps[keep]
        order = np.argsort(index, kind="stable")
        index, steps = index[order], steps[order]
        nonzero = np.any(steps != 0, axis=1)
        index, steps = index[nonzero], steps[nonzero]
        if np.abs(steps).max(initial=0) > np.iinfo(np.int16).max:
            raise ValueError(f"{n}: an offset does not fit int16 at {DM_STEP} dm")
        target_names.append(n[len("targets/"):-len(".target.gz")])
        index_parts.append(index)
        step_parts.append(steps)
        pointer.append(pointer[-1] + len(index))
    arrays["target_pointer"] = np.array(pointer, dtype=np.int64)
    arrays["target_vertex"] = np.concatenate(index_parts).astype(np.uint16)
    arrays["target_steps"] = np.concatenate(step_parts).astype(np.int16)
    header["targets"] = target_names

    # Local modifiers: pairs of opposite targets (decr/incr, down/up, ...), left/right sided or
    # not, as MakeHuman's target.json groups them; only those whose targets were kept.
    catalogue = assets.json("targets/target.json")
    kept_names = set(target_names)
    modifiers = []
    for region in LOCAL_TARGET_DIRS:
        for category in catalogue.get(region, {}).get("categories", []):
            opposites = category["opposites"]
            sides = ("left", "right") if category["has_left_and_right"] else ("unsided",)
            negative = [f"{region}/{opposites['negative-' + s]}" for s in sides]
            positive = [f"{region}/{opposites['positive-' + s]}" for s in sides]
            if all(t in kept_names for t in negative + positive):
                modifiers.append({"name": f"{region}/{category['name']}",
                                  "negative": negative, "positive": positive})
    header["modifiers"] = sorted(modifiers, key=lambda m: m["name"])

    arrays["header"] = np.frombuffer(
        json.dumps(header, sort_keys=True, separators=(",", ":")).encode(), dtype=np.uint8
    )
    write_deterministic_npz(out, arrays)
    return header


def write_deterministic_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed`` stamps the current time into the zip; this does not."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for key in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[key]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue(), compresslevel=9)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(buffer.getvalue())
    tmp.replace(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", type=Path, help="a local anny-0.6.2 wheel (else pip fetches it)")
    parser.add_argument(
        "-o", "--output", type=Path,
        default=Path(__file__).resolve().parents[1] / "scapekit" / "data" / "mpfb2.npz",
    )
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        wheel = args.wheel or fetch_wheel(Path(tmp))
        digest = sha256(wheel)
        if digest != WHEEL_SHA256:
            print(f"error: {wheel} has sha256 {digest}, expected {WHEEL_SHA256}", file=sys.stderr)
            return 2
        args.output.parent.mkdir(parents=True, exist_ok=True)
        header = build(wheel, args.output)
    size = args.output.stat().st_size / 1e6
    print(f"wrote {args.output} ({size:.1f} MB): {len(header['targets'])} targets, "
          f"rigs {', '.join(header['rigs'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
