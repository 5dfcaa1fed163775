"""Closing a scan for its volume: the fitted body's triangles over the scan's holes.

A scan is open where the scanner did not see (the soles, the crown, under the arms); its
enclosed volume — the mass, the BMI — needs a closed surface. :func:`closing_faces` picks the
fitted body's triangles that lie over the holes, :func:`closing_stitch` zips them to the
scan's rims, so the divergence theorem (:func:`scapekit.reshape.girths.enclosed_volume`) sees
one closed surface, mostly the scan's own.
"""

from __future__ import annotations

import numpy as np

from .._checks import as_faces, as_points
from .girths import boundary_edges

__all__ = ["closing_faces", "closing_stitch"]


def closing_faces(scan_vertices, scan_faces, body_vertices, body_faces, *, gap=0.0005, deep=0.02) -> np.ndarray:
    """The fitted body's triangles that close a scan's holes.

    A body triangle lies over a hole when the scan point closest to its centroid is on the rim
    of a hole (a boundary edge of the scan, or a vertex of one) and more than ``gap`` away,
    or when it is connected to such triangles through body triangles whose nearest scan point
    is more than ``deep`` behind them (the middle of a large hole, such as a cropped sole,
    whose nearest scan point is the top of the foot): everywhere else the scan covers the body. Cropped soles, a missing crown or patches the
    scanner did not see are then the body's surface, so the volume and the floor see a
    closed body.

    Returns
    -------
    (k,) int array
        Indices into ``body_faces``; empty when the scan is closed.
    """
    from ..rig import closest_triangle_barycentrics

    X = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
    F = as_faces(scan_faces, len(X), "scan_faces")
    B = as_points(body_vertices, "body_vertices")
    FB = as_faces(body_faces, len(B), "body_faces")
    rim = boundary_edges(F)
    if len(rim) == 0:
        return np.zeros(0, np.int64)
    on_rim_vertex = np.zeros(len(X), bool)
    on_rim_vertex[rim.ravel()] = True
    rim_keys = set((rim[:, 0] * len(X) + rim[:, 1]).tolist())
    centroids = B[FB].mean(axis=1)
    face, bary, dist = closest_triangle_barycentrics(centroids, X, F)
    corners = F[face]
    tiny = bary < 1e-6
    on_rim = np.zeros(len(centroids), bool)
    for k in range(3):                                # on the edge opposite corner k
        a, b = corners[:, (k + 1) % 3], corners[:, (k + 2) % 3]
        key = np.minimum(a, b) * len(X) + np.maximum(a, b)
        hit = tiny[:, k] & np.fromiter((int(q) in rim_keys for q in key), bool, len(key))
        on_rim |= hit
    vertex_hit = (tiny.sum(axis=1) >= 2) & on_rim_vertex[corners[np.arange(len(corners)), np.argmax(bary, axis=1)]]
    seed = (on_rim | vertex_hit) & (dist > gap)
    # Deep in a hole (a cropped sole) the nearest scan point may be across the body (the top of
    # the foot, behind the triangle): grow from the rim through body triangles whose nearest
    # scan point lies more than ``deep`` behind them.
    from ..geometry import triangle_normals

    nearest = np.einsum("fk,fkd->fd", bary, X[corners])
    behind = np.einsum("fd,fd->f", nearest - centroids, triangle_normals(B, FB)) < -deep
    candidate = seed | behind
    idx = np.flatnonzero(candidate)
    if len(idx) == 0:
        return idx
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    sub = FB[idx]
    edges = np.concatenate([sub[:, [0, 1]], sub[:, [1, 2]], sub[:, [2, 0]]])
    keys = np.minimum(edges[:, 0], edges[:, 1]) * len(B) + np.maximum(edges[:, 0], edges[:, 1])
    owner = np.tile(np.arange(len(idx)), 3)
    order = np.argsort(keys, kind="stable")
    same = keys[order][1:] == keys[order][:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx)))
    _, label = connected_components(graph, directed=False)
    keep = np.isin(label, np.unique(label[seed[idx]]))
    return idx[keep]


def _oriented_boundary(F) -> np.ndarray:
    """The boundary edges of a triangle mesh, each as its one face orders it: (k, 2)."""
    if len(F) == 0:
        return np.zeros((0, 2), np.int64)
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = int(F.max()) + 1
    keys = np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1])
    unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return edges[counts[inverse] == 1]


def closing_stitch(scan_vertices, scan_faces, body_vertices, body_faces, patch, *, reach=0.03) -> np.ndarray:
    """Triangles that zip a scan's hole rims to the closing body's patch over them.

    Each rim edge (a, b) of the scan gets the triangle (b, a, p) with p the patch-boundary vertex
    nearest to it, and each boundary edge (c, d) of the patch the triangle (d, c, q) with q the
    nearest rim vertex — a zipper across the gap, wound as the surfaces are, so scan + patch +
    stitch is closed and the divergence theorem gives its volume (a gap left open would count
    the cone from the origin over it). A rim with no patch within ``reach`` (a hole the body
    does not reach) is closed by a fan from one of its own vertices.

    Returns
    -------
    (k, 3) int array
        Vertex indices into the scan's vertices followed by the body's (``n_scan_verts + i`` is
        body vertex i).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    X, F = np.asarray(scan_vertices), np.asarray(scan_faces)
    B, FB = np.asarray(body_vertices), np.asarray(body_faces)[np.asarray(patch, dtype=np.int64)]
    n = len(X)
    rim = _oriented_boundary(F)
    if len(rim) == 0:
        return np.zeros((0, 3), np.int64)
    rim_vertices = np.unique(rim)
    pb = _oriented_boundary(FB)
    tris = []
    far = np.ones(len(rim), bool)
    if len(pb):
        pb_vertices = np.unique(pb)
        dist, k = cKDTree(B[pb_vertices]).query(0.5 * (X[rim[:, 0]] + X[rim[:, 1]]))
        far = dist > reach
        p = n + pb_vertices[k]
        tris.append(np.stack([rim[:, 1], rim[:, 0], p], axis=1)[~far])
        _, k = cKDTree(X[rim_vertices]).query(0.5 * (B[pb[:, 0]] + B[pb[:, 1]]))
        tris.append(np.stack([n + pb[:, 1], n + pb[:, 0], rim_vertices[k]], axis=1))
    if far.any():
        graph = coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        apex = {}
        for v in rim_vertices:
            apex.setdefault(label[v], v)
        e = rim[far]
        a = np.array([apex[label[v]] for v in e[:, 0]])
        fan = np.stack([e[:, 1], e[:, 0], a], axis=1)
        tris.append(fan[(fan[:, 0] != fan[:, 2]) & (fan[:, 1] != fan[:, 2])])
    return np.concatenate(tris).astype(np.int64)
