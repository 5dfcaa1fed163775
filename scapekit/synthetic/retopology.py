"""Re-topologising: a new mesh of the same surface, as a scanner would hand it over.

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
"""

from __future__ import annotations

import numpy as np

from ..errors import BadInputError
from ..geometry import vertex_normals
from ..geometry.mesh_edges import _mesh_edges
from ..geometry.triangle_normals import _triangle_normals as _face_normals

__all__ = ["retopologise", "refine_to", "jitter_on_surface", "flip_edges"]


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



def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and, per face corner j, the edge (F[:, j], F[:, j+1])."""
    return _mesh_edges(np.asarray(faces, dtype=np.int64), int(faces.max()) + 1)[:2]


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
