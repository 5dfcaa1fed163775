"""Synthetic raw scans with ground truth, for tests and the fitting benchmark.

A synthetic scan is what a scanner would hand over for a body whose every parameter is known:
a MakeHuman body (:func:`scapekit.database.synthesize_bodies`) posed with linear blend skinning
on its own skeleton, then turned into a mesh that shares nothing with the template but the
surface it lies on — different vertices, different connectivity, a different resolution — and
finally degraded the way real scans are (noise, holes, cut-off soles) and written in a file's
own frame (turned about the vertical, Z up or Y up, metres or millimetres).

Re-topologising (why it is done this way)
-----------------------------------------
1. **Refine** the posed template mesh by *edge splits* to exactly ``target_verts`` vertices:
   each pass splits the longest edges (lengths shuffled by ±20%) at their midpoints and
   re-triangulates every face by how many of its edges were split (1 → 2, 2 → 3, 3 → 4
   triangles, red-green refinement), so the mesh stays closed and manifold with no
   T-junctions, and the resolution evens out over the body as a scanner's would.
2. **Jitter and snap**: every vertex moves a random distance (up to 0.3 of its shortest edge)
   in its tangent plane and is then snapped back to the closest point of the true posed
   surface (libigl ``point_mesh_squared_distance``). The template's own vertices move off their
   places, yet every scan vertex lies on the true surface (to float precision) — no cumulative
   drift, unlike jitter without the snap, and no smoothing, unlike Loop subdivision.
   Moves that would fold a triangle are undone.
3. **Flip** edges towards Delaunay (two passes, a random independent set each, only between
   triangles within 12° of coplanar), so the connectivity is no longer the refinement's.

Only the chords of the scan's triangles leave the true surface, by a fraction of a millimetre
where the body curves most (fingers, ears) at ~100K vertices.

Frames
------
``true_vertices_model_frame`` and ``true_joints`` are in the model frame (metres, Y up, facing
+Z, as :mod:`scapekit.assets`). The scan file's frame is reached by turning by ``yaw`` about
the vertical (model Y) axis, then, for ``up="z"``, mapping model (x, y, z) to file
(x, -z, y) (Blender's convention: Z up, facing -Y), then scaling to ``units``.
:meth:`SyntheticScan.to_model_frame` undoes it.

Seeds: the model's database is ``synthesize_bodies(1000, seed=0)``; use seeds of 1000 and
above for bodies that must be held out of it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._io import atomic_write_bytes, load_npz, save_npz
from .assets import Template, bone_frame, load_template
from .errors import BadInputError
from .geometry import vertex_normals

__all__ = [
    "SyntheticScan", "make_synthetic_scan", "random_mild_pose", "load_truth", "pose_body",
    "model_to_file", "file_to_model", "retopologise", "degrade", "refine_to",
    "jitter_on_surface", "flip_edges", "vertex_normals", "scored_joints", "truth_in_scan_frame",
]

SCHEMA_VERSION = 1
UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001}
# Model frame (Y up, facing +Z) -> Z-up file frame (facing -Y): (x, y, z) -> (x, -z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
POSES = ("rest", "t-pose", "mild")
_STREAMS = ("pose", "yaw", "retopo", "degrade")


# --------------------------------------------------------------------------------------
# The result


@dataclass(frozen=True)
class SyntheticScan:
    """A synthetic raw scan and the ground truth it was made from.

    Attributes
    ----------
    vertices : (n_scan_verts, 3) float array
        Scan vertices in the file's frame and ``units`` (see the module docstring).
    faces : (n_scan_faces, 3) int array
        Scan triangles, outward winding.
    true_vertices_model_frame : (n_verts, 3) float array
        The posed body in the template's topology, metres, model frame, before any yaw,
        re-topologising, noise or cropping.
    true_joints : (n_joints, 3) float array
        Posed bone heads (``game_engine`` rig), metres, model frame.
    pose : (n_joints, 3) float array
        θ: axis-angle rotation of each bone in its rest frame.
    body_rest : (n_verts, 3) float array
        The body in its rest pose, metres, model frame.
    rest_joints : (n_joints, 3) float array
        Rest-pose bone heads.
    parameters : (n_parameters,) float array
        The body's MakeHuman parameters (``parameter_names``).
    parameter_names : tuple of str
    seed : int
        The body is ``synthesize_bodies(1, seed)``; every random choice derives from it.
    units : str
        ``"m"``, ``"dm"``, ``"cm"`` or ``"mm"``.
    up : str
        ``"y"`` or ``"z"``.
    yaw : float
        Turn about the vertical, radians.
    description : str
    skeleton : str
    """

    vertices: np.ndarray
    faces: np.ndarray
    true_vertices_model_frame: np.ndarray
    true_joints: np.ndarray
    pose: np.ndarray
    body_rest: np.ndarray
    rest_joints: np.ndarray
    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    seed: int
    units: str
    up: str
    yaw: float
    description: str = ""
    skeleton: str = "game_engine"

    @property
    def n_scan_verts(self) -> int:
        return len(self.vertices)

    def model_to_file(self, points: np.ndarray) -> np.ndarray:
        """Model-frame points (metres, Y up) -> this scan's file frame, ``(n, 3)`` -> ``(n, 3)``."""
        return model_to_file(points, self.yaw, self.up, self.units)

    def to_model_frame(self, points: np.ndarray | None = None) -> np.ndarray:
        """File-frame points (the scan's vertices by default) -> model frame, metres, Y up."""
        points = self.vertices if points is None else points
        return file_to_model(points, self.yaw, self.up, self.units)

    def write(self, path: str | os.PathLike) -> Path:
        """Write the scan mesh as PLY (binary) or OBJ, chosen by the suffix; atomic."""
        import trimesh

        path = Path(path)
        kind = path.suffix.lower().lstrip(".")
        if kind not in ("ply", "obj"):
            raise BadInputError(f"{path}: write a scan as .ply or .obj, not {path.suffix!r}")
        mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        data = mesh.export(file_type=kind)
        return atomic_write_bytes(path, data.encode() if isinstance(data, str) else data)

    def save_truth(self, path: str | os.PathLike) -> Path:
        """Save the ground truth (not the scan mesh) as a scapekit ``.npz`` stage file."""
        header = {
            "stage": "synthetic_truth", "schema_version": SCHEMA_VERSION, "seed": self.seed,
            "units": self.units, "up": self.up, "yaw": self.yaw,
            "description": self.description, "skeleton": self.skeleton,
            "parameter_names": list(self.parameter_names),
        }
        arrays = {
            "true_vertices_model_frame": self.true_vertices_model_frame,
            "true_joints": self.true_joints, "pose": self.pose, "body_rest": self.body_rest,
            "rest_joints": self.rest_joints, "parameters": self.parameters,
            "yaw": np.float64(self.yaw), "seed": np.int64(self.seed),
        }
        return save_npz(path, header, arrays)


def load_truth(path: str | os.PathLike) -> dict:
    """Read a file written by :meth:`SyntheticScan.save_truth` into a dict of its fields."""
    header, arrays = load_npz(path, "synthetic_truth", SCHEMA_VERSION)
    arrays.pop("yaw"), arrays.pop("seed")
    header.pop("stage"), header.pop("schema_version")
    return {**header, **arrays}


def model_to_file(points, yaw: float, up: str, units: str) -> np.ndarray:
    """Model frame -> a file frame: turn by ``yaw`` about Y, then ``up``, then ``units``.

    Parameters
    ----------
    points : (n, 3) float array
        Metres, Y up.
    yaw : float
        Radians, counter-clockwise seen from above.
    up : {"y", "z"}
    units : {"m", "dm", "cm", "mm"}

    Returns
    -------
    (n, 3) float array
    """
    return np.asarray(points, dtype=float) @ _file_matrix(yaw, up, units).T


def file_to_model(points, yaw: float, up: str, units: str) -> np.ndarray:
    """Inverse of :func:`model_to_file`."""
    return np.asarray(points, dtype=float) @ np.linalg.inv(_file_matrix(yaw, up, units)).T


def _file_matrix(yaw: float, up: str, units: str) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    axes = Y_UP_TO_Z_UP if up == "z" else np.eye(3)
    return axes @ turn / UNITS[units]


# --------------------------------------------------------------------------------------
# Poses

# Ranges of random_mild_pose, degrees: (bones, kind, max angle).
_MILD = (
    (("lowerarm_l", "lowerarm_r"), "flex", 40.0),
    (("calf_l", "calf_r"), "flex", 20.0),
    (("upperarm_l", "upperarm_r"), "any", 20.0),
    (("spine_01", "spine_02", "spine_03"), "any", 10.0 / 3.0),
    (("head",), "any", 15.0),
)


def random_mild_pose(rng: np.random.Generator, skeleton) -> np.ndarray:
    """A small random pose: bent elbows and knees, shoulders, spine and head a little turned.

    Elbows bend by up to 40° and knees by up to 20°, always forwards (positive rotation about
    the bone's local X axis, its flexion axis in MakeHuman's rigs); each upper arm turns by up
    to 20° and the head by up to 15° about a random axis; the three spine bones by up to 10/3°
    each (10° together). Fingers and everything else stay at rest.

    Parameters
    ----------
    rng : numpy.random.Generator
    skeleton : scapekit.assets.Skeleton
        The ``game_engine`` rig (bones are looked up by name).

    Returns
    -------
    (n_joints, 3) float array
        θ, axis-angle in each bone's rest frame, radians.
    """
    pose = np.zeros((skeleton.n_joints, 3))
    for bones, kind, degrees in _MILD:
        for bone in bones:
            angle = np.radians(degrees) * rng.uniform(0.0, 1.0)
            if kind == "flex":
                axis = np.array([1.0, 0.0, 0.0])
            else:
                axis = rng.normal(size=3)
                axis /= np.linalg.norm(axis)
            pose[skeleton.index(bone)] = angle * axis
    return pose


def pose_body(body_vertices: np.ndarray, heads: np.ndarray, tails: np.ndarray,
              pose: np.ndarray, template: Template,
              skeleton: str = "game_engine") -> tuple[np.ndarray, np.ndarray]:
    """Pose a body with LBS (eq. 2) on its own skeleton.

    The rest frames come from the body's own bone heads and tails
    (:func:`scapekit.assets.bone_frame`), the skin weights are the template's, and the
    bone transforms are :func:`scapekit.model.forward_kinematics`'s.

    Parameters
    ----------
    body_vertices : (n_verts, 3) float array
        The body at rest, metres, model frame.
    heads, tails : (n_joints, 3) float arrays
        Its bone ends (the joints are the heads).
    pose : (n_joints, 3) float array
        θ, axis-angle per bone in its rest frame.

    Returns
    -------
    posed_vertices : (n_verts, 3) float array
    posed_joints : (n_joints, 3) float array
    """
    import jax.numpy as jnp

    from .geometry import linear_blend_skinning
    from .model import axis_angle_to_matrix, forward_kinematics

    rig = template.skeleton(skeleton)
    frames = bone_frame(heads, tails, rig.roll)
    rotations, translations, posed = forward_kinematics(
        axis_angle_to_matrix(jnp.asarray(pose)), jnp.asarray(frames), jnp.asarray(heads),
        rig.parents,
    )
    rotations, translations = np.asarray(rotations, float), np.asarray(translations, float)
    vertices = linear_blend_skinning(body_vertices, rig.weights, rotations, translations)
    return vertices, np.asarray(posed, float)


# --------------------------------------------------------------------------------------
# Mesh kernels (private): edges, refinement, jitter, flips


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and, per face corner j, the edge (F[:, j], F[:, j+1])."""
    a, b = faces, np.roll(faces, -1, axis=1)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    keys, inverse = np.unique(lo * (faces.max() + 1) + hi, return_inverse=True)
    n = faces.max() + 1
    return np.stack([keys // n, keys % n], axis=1), inverse.reshape(faces.shape)


def _roll_rows(a: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Each row of an (m, 3) array rotated left by its own ``shift``."""
    return a[np.arange(len(a))[:, None], (shift[:, None] + np.arange(3)) % 3]


def _split_edges(vertices: np.ndarray, faces: np.ndarray, split: np.ndarray,
                 edges: np.ndarray, face_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the marked edges at their midpoints and re-triangulate (red-green refinement).

    A face with one split edge becomes 2 triangles, with two becomes 3 (the quad left over is
    cut along its shorter diagonal), with three becomes 4. Winding is kept.
    """
    index = np.full(len(edges), -1)
    index[split] = len(vertices) + np.arange(split.sum())
    vertices = np.vstack([vertices, vertices[edges[split]].mean(axis=1)])
    mask = split[face_edges]
    count = mask.sum(axis=1)
    out = [faces[count == 0]]

    sel = count == 1
    shift = np.argmax(mask[sel], axis=1)
    (a, b, c), ab = _roll_rows(faces[sel], shift).T, _roll_rows(index[face_edges[sel]], shift)[:, 0]
    out += [np.stack([a, ab, c], 1), np.stack([ab, b, c], 1)]

    sel = count == 2
    shift = (np.argmin(mask[sel], axis=1) + 1) % 3  # the unsplit edge goes last (c -> a)
    (a, b, c) = _roll_rows(faces[sel], shift).T
    mids = _roll_rows(index[face_edges[sel]], shift)
    ab, bc = mids[:, 0], mids[:, 1]
    short = (np.linalg.norm(vertices[a] - vertices[bc], axis=1)
             <= np.linalg.norm(vertices[ab] - vertices[c], axis=1))
    out += [np.stack([ab, b, bc], 1),
            np.where(short[:, None], np.stack([a, ab, bc], 1), np.stack([a, ab, c], 1)),
            np.where(short[:, None], np.stack([a, bc, c], 1), np.stack([ab, bc, c], 1))]

    sel = count == 3
    (a, b, c), (ab, bc, ca) = faces[sel].T, index[face_edges[sel]].T
    out += [np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
    return vertices, np.vstack(out)


def refine_to(vertices: np.ndarray, faces: np.ndarray, n_target: int,
              rng: np.random.Generator, *, fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Refine a closed triangle mesh by edge splits to exactly ``n_target`` vertices.

    Each pass splits the longest edges (lengths shuffled by a random ±20%), at most
    ``fraction`` of all edges, so the resolution evens out; new vertices lie on the input
    surface (edge midpoints).

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
    n_target : int
        Wanted vertex count (at least n).

    Returns
    -------
    vertices : (n_target, 3) float array
        The input vertices first, in order.
    faces : (m', 3) int array
    """
    while len(vertices) < n_target:
        edges, face_edges = _edges(faces)
        length = np.linalg.norm(np.subtract(*vertices[edges.T]), axis=1)
        length *= rng.uniform(0.8, 1.2, len(length))
        k = min(n_target - len(vertices), int(np.ceil(fraction * len(edges))))
        split = np.zeros(len(edges), dtype=bool)
        split[np.argsort(-length, kind="stable")[:k]] = True
        vertices, faces = _split_edges(vertices, faces, split, edges, face_edges)
    return vertices, faces


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals (area-weighted cross products, normalised), (m, 3)."""
    n = _cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
               vertices[faces[:, 2]] - vertices[faces[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def jitter_on_surface(vertices: np.ndarray, faces: np.ndarray, surface_vertices: np.ndarray,
                      surface_faces: np.ndarray, rng: np.random.Generator, *,
                      amount: float = 0.3) -> np.ndarray:
    """Move vertices at random in their tangent planes, then snap them onto a surface.

    Each vertex moves uniformly within a tangent disc of radius ``amount`` × its shortest
    edge, then goes to its closest point on (``surface_vertices``, ``surface_faces``)
    (libigl). Vertices of triangles that would turn by more than 60° keep their place.

    Parameters
    ----------
    vertices : (n, 3) float array
        Lying on the surface.
    faces : (m, 3) int array
    surface_vertices, surface_faces : the surface to stay on, (k, 3) and (l, 3)

    Returns
    -------
    (n, 3) float array
    """
    import igl

    edges, _ = _edges(faces)
    length = np.linalg.norm(np.subtract(*vertices[edges.T]), axis=1)
    shortest = np.full(len(vertices), np.inf)
    np.minimum.at(shortest, edges[:, 0], length)
    np.minimum.at(shortest, edges[:, 1], length)
    normals = vertex_normals(vertices, faces)
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = _cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = _cross(normals, t1)
    phi = rng.uniform(0.0, 2.0 * np.pi, len(vertices))
    radius = amount * shortest * np.sqrt(rng.uniform(0.0, 1.0, len(vertices)))
    moved = vertices + radius[:, None] * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    _, _, moved = igl.point_mesh_squared_distance(
        np.ascontiguousarray(moved), np.ascontiguousarray(surface_vertices, dtype=float),
        np.ascontiguousarray(surface_faces, dtype=np.int64))
    before = _face_normals(vertices, faces)
    for _ in range(4):  # undo moves that fold triangles
        folded = np.einsum("ij,ij->i", before, _face_normals(moved, faces)) < 0.5
        if not folded.any():
            break
        keep = np.unique(faces[folded])
        moved[keep] = vertices[keep]
    return moved


def flip_edges(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator, *,
               passes: int = 2, max_dihedral_deg: float = 12.0) -> np.ndarray:
    """Flip non-Delaunay edges between near-coplanar triangles, a random independent set a pass.

    Edge (a, b) between triangles (a, b, c) and (b, a, d) becomes (c, d) when the angles at
    c and d sum to more than 180° (cot c + cot d < 0), the two triangles are within
    ``max_dihedral_deg`` of coplanar, both new triangles keep the orientation and (c, d) is
    not already an edge. Each pass flips an independent set (no triangle twice), chosen by
    random priorities.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
        A closed, consistently wound manifold mesh.

    Returns
    -------
    (m, 3) int array
        The new faces (same vertices).
    """
    faces = faces.copy()
    n, P = len(vertices), vertices
    for _ in range(passes):
        a, b, c = faces.ravel(), np.roll(faces, -1, axis=1).ravel(), np.roll(faces, -2, axis=1).ravel()
        key = np.minimum(a, b) * n + np.maximum(a, b)
        order = np.argsort(key, kind="stable")
        sorted_keys = key[order]
        h1, h2 = order[0::2], order[1::2]  # closed manifold: every edge has two half-edges
        if not np.array_equal(key[h1], key[h2]):
            raise BadInputError("flip_edges needs a closed manifold mesh")
        normals = _face_normals(P, faces)
        f1, f2 = h1 // 3, h2 // 3
        flat = np.einsum("ij,ij->i", normals[f1], normals[f2]) > np.cos(np.radians(max_dihedral_deg))
        h1, h2, f1, f2 = h1[flat], h2[flat], f1[flat], f2[flat]
        pa, pb, pc, pd = a[h1], b[h1], c[h1], c[h2]
        delaunay = (_cot(P[pa] - P[pc], P[pb] - P[pc]) + _cot(P[pa] - P[pd], P[pb] - P[pd]) < 0)
        mean = normals[f1] + normals[f2]
        m1 = _face_normals(P, np.stack([pc, pa, pd], 1))
        m2 = _face_normals(P, np.stack([pc, pd, pb], 1))
        new_key = np.minimum(pc, pd) * n + np.maximum(pc, pd)
        at = np.minimum(np.searchsorted(sorted_keys, new_key), len(sorted_keys) - 1)
        ok = (delaunay & (pc != pd) & (sorted_keys[at] != new_key)
              & (np.einsum("ij,ij->i", m1, mean) > 0.5) & (np.einsum("ij,ij->i", m2, mean) > 0.5))
        priority = np.where(ok, rng.random(len(ok)), -1.0)
        best = np.full(len(faces), -1.0)
        np.maximum.at(best, f1, priority)
        np.maximum.at(best, f2, priority)
        chosen = np.flatnonzero(ok & (priority == best[f1]) & (priority == best[f2]))
        _, first, counts = np.unique(new_key[chosen], return_index=True, return_counts=True)
        idx = chosen[first[counts == 1]]  # two flips making one new edge: make neither
        faces[f1[idx]] = np.stack([pc[idx], pa[idx], pd[idx]], 1)
        faces[f2[idx]] = np.stack([pc[idx], pd[idx], pb[idx]], 1)
    return faces


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (faster than ``np.cross`` for many rows)."""
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
                     u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


def _cot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cotangent of the angle between rows of u and v."""
    return np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(_cross(u, v), axis=1), 1e-300)


# --------------------------------------------------------------------------------------
# Degradations


def _remove_faces(vertices: np.ndarray, faces: np.ndarray, drop: np.ndarray):
    """Drop faces, then the vertices no face uses; returns (vertices, faces)."""
    faces = faces[~drop]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces]


def _hole_faces(vertices: np.ndarray, faces: np.ndarray, head: np.ndarray, n_holes: int,
                rng: np.random.Generator) -> np.ndarray:
    """Faces to drop: ``n_holes`` patches within balls of radius 2–5 cm, away from the head.

    A patch holds the faces whose centroid is inside the ball and whose normal faces the same
    side as the centre's normal, so a hole never cuts a limb through.
    """
    centroids = vertices[faces].mean(axis=1)
    face_normals = _face_normals(vertices, faces)
    normals = vertex_normals(vertices, faces)
    head_centre = head + np.array([0.0, 0.07, 0.0])  # the head bone's head is at the neck
    allowed = np.flatnonzero(np.linalg.norm(vertices - head_centre, axis=1) > 0.2)
    drop = np.zeros(len(faces), dtype=bool)
    for centre in rng.choice(allowed, size=n_holes, replace=False):
        radius = rng.uniform(0.02, 0.05)
        near = np.linalg.norm(centroids - vertices[centre], axis=1) < radius
        drop |= near & (face_normals @ normals[centre] > 0.0)
    return drop


def retopologise(vertices: np.ndarray, faces: np.ndarray, target_verts: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A new mesh of the same surface: refine, jitter and snap, flip (module docstring).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
        A closed, consistently wound triangle mesh (the posed body).
    target_verts : int
        Vertex count of the result (at least n_verts).
    rng : numpy.random.Generator

    Returns
    -------
    vertices : (target_verts, 3) float array
        On the input surface (to float precision), none of them an input vertex.
    faces : (2 * target_verts - 4, 3) int array for a genus-0 input
    """
    refined, new_faces = refine_to(vertices, faces, target_verts, rng)
    refined = jitter_on_surface(refined, new_faces, vertices, faces, rng)
    return refined, flip_edges(refined, new_faces, rng)


def degrade(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator, *,
            noise_mm: float = 0.0, holes: int = 0, crop_soles_mm: float = 0.0,
            floor: float = 0.0, head: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Make a clean model-frame mesh look scanned: noise, holes, cut-off soles.

    Parameters
    ----------
    vertices : (n_scan_verts, 3) float array
        Metres, model frame (Y up).
    faces : (n_scan_faces, 3) int array
    rng : numpy.random.Generator
    noise_mm : float
        Std of Gaussian noise along the vertex normals, millimetres.
    holes : int
        Patches 2–5 cm in radius to remove, none within 20 cm of ``head``.
    crop_soles_mm : float
        Faces with a vertex below ``floor`` + this go.
    floor : float
        Height of the floor (the body's lowest point), metres.
    head : (3,) float array
        The head joint; required when ``holes`` > 0.

    Returns
    -------
    vertices, faces : the degraded mesh (unused vertices removed)
    """
    if noise_mm > 0:
        normals = vertex_normals(vertices, faces)
        vertices = vertices + normals * rng.normal(0.0, noise_mm * 1e-3, (len(vertices), 1))
    drop = np.zeros(len(faces), dtype=bool)
    if holes:
        if head is None:
            raise BadInputError("degrade needs the head joint (head=) to keep holes off the head")
        drop |= _hole_faces(vertices, faces, np.asarray(head, dtype=float), holes, rng)
    if crop_soles_mm > 0:
        drop |= (vertices[faces, 1] < floor + crop_soles_mm * 1e-3).any(axis=1)
    return _remove_faces(vertices, faces, drop) if drop.any() else (vertices, faces)


# --------------------------------------------------------------------------------------
# The one-shot function


def _streams(seed: int) -> dict[str, np.random.Generator]:
    """One independent generator per random step, so options do not shift each other's draws."""
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(_STREAMS, children)}


def _resolve_pose(pose, template: Template, rng: np.random.Generator) -> tuple[np.ndarray, str]:
    rig = template.skeleton("game_engine")
    if isinstance(pose, str):
        if pose == "rest":
            return np.zeros((rig.n_joints, 3)), "rest"
        if pose == "t-pose":
            return template.pose_axis_angles("t-pose"), "t-pose"
        if pose == "mild":
            return random_mild_pose(rng, rig), "mild"
        raise BadInputError(f"pose should be one of {', '.join(POSES)} or an array, got {pose!r}")
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (rig.n_joints, 3):
        raise BadInputError(f"pose should be a ({rig.n_joints}, 3) axis-angle array, got {pose.shape}")
    return pose, "custom"


def make_synthetic_scan(seed: int, *, pose="rest", target_verts: int = 100_000,
                        noise_mm: float = 0.0, holes: int = 0, crop_soles_mm: float = 0.0,
                        yaw: float | None = None, units: str = "m", up: str = "y",
                        template: Template | None = None) -> SyntheticScan:
    """A raw-looking scan of a known body, in a pose, with its ground truth.

    Steps: body ``synthesize_bodies(1, seed)`` -> pose by LBS on its own skeleton ->
    refine to ``target_verts`` -> jitter and snap to the true surface -> Delaunay flips
    (see the module docstring) -> Gaussian noise along the normals -> holes -> cropped
    soles -> turn by ``yaw`` -> ``up`` axis -> ``units``. Deterministic by ``seed``.

    Parameters
    ----------
    seed : int
        Body and every random choice. Use seeds ≥ 1000 for bodies held out of the model's
        database (seed 0).
    pose : {"rest", "t-pose", "mild"} or (n_joints, 3) float array
        ``"mild"`` draws :func:`random_mild_pose`; an array is θ (axis-angle per bone).
    target_verts : int
        Vertex count before holes and cropping remove some (at least the template's 13,380).
    noise_mm : float
        Standard deviation of the Gaussian noise along the vertex normals, millimetres.
    holes : int
        Number of holes, patches 2–5 cm in radius, none on the head.
    crop_soles_mm : float
        Faces with a vertex lower than this above the floor (the lowest true vertex) go.
    yaw : float or None
        Turn about the vertical, radians; random in [-π, π) when None.
    units : {"m", "dm", "cm", "mm"}
    up : {"y", "z"}
    template : Template, optional

    Returns
    -------
    SyntheticScan

    Examples
    --------
    >>> from scapekit.synthetic import make_synthetic_scan
    >>> scan = make_synthetic_scan(1000, target_verts=20_000, units="mm", up="z")
    >>> scan.vertices.shape
    (20000, 3)
    >>> bool(1200 < np.ptp(scan.vertices[:, 2]) < 2200)  # Z up, millimetres
    True
    """
    from .database import synthesize_bodies

    template = template or load_template()
    if units not in UNITS:
        raise BadInputError(f"units should be one of {', '.join(UNITS)}, got {units!r}")
    if up not in ("y", "z"):
        raise BadInputError(f"up should be 'y' or 'z', got {up!r}")
    if target_verts < template.n_verts:
        raise BadInputError(f"target_verts should be at least {template.n_verts}, got {target_verts}")
    if noise_mm < 0 or crop_soles_mm < 0 or holes < 0:
        raise BadInputError("noise_mm, crop_soles_mm and holes should not be negative")
    rng = _streams(seed)

    db = synthesize_bodies(1, seed=seed, template=template)
    rig = template.skeleton(db.skeleton)
    theta, pose_name = _resolve_pose(pose, template, rng["pose"])
    body, rest_joints = db.vertices[0], db.joints[0]
    true_vertices, true_joints = pose_body(body, rest_joints, db.tails[0], theta, template,
                                           db.skeleton)
    yaw = float(rng["yaw"].uniform(-np.pi, np.pi)) if yaw is None else float(yaw)

    vertices, faces = retopologise(true_vertices, template.faces, target_verts, rng["retopo"])
    vertices, faces = degrade(vertices, faces, rng["degrade"], noise_mm=noise_mm, holes=holes,
                              crop_soles_mm=crop_soles_mm, floor=true_vertices[:, 1].min(),
                              head=true_joints[rig.index("head")])

    description = (f"seed {seed}, {pose_name}, {len(vertices)} verts, noise {noise_mm:g} mm, "
                   f"{holes} holes, soles cropped {crop_soles_mm:g} mm, "
                   f"yaw {np.degrees(yaw):.1f}°, {units}, {up.upper()} up")
    return SyntheticScan(
        vertices=model_to_file(vertices, yaw, up, units), faces=faces.astype(np.int64),
        true_vertices_model_frame=true_vertices, true_joints=true_joints, pose=theta,
        body_rest=body, rest_joints=rest_joints,
        parameters=db.parameters[0], parameter_names=db.parameter_names, seed=int(seed),
        units=units, up=up, yaw=yaw, description=description, skeleton=db.skeleton,
    )



def scored_joints(bone_names) -> list[int]:
    """Joints a benchmark grades: every bone but the fingers and the skinless floor-level Root."""
    fingers = ("thumb", "index", "middle", "ring", "pinky")
    return [i for i, n in enumerate(bone_names) if n != "Root" and not n.startswith(fingers)]


def truth_in_scan_frame(points, case: dict, scan) -> np.ndarray:
    """Ground-truth points (truth model frame) in a loaded scan's model frame.

    ``case`` is a ``bench/data/scans/manifest.json`` entry (its ``yaw``, ``up``, ``units``);
    the points go to the file's frame, then through the loader's recorded similarity.
    """
    return scan.frame.to_model(model_to_file(points, case["yaw"], case["up"], case["units"]))
