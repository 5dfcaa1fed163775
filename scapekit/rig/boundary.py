"""Eq. 7's boundary: which scan vertices take the fitted model's weights, and which are solved.

A scan vertex is on the boundary when it has a *compatible* point on M' — close, and with
normals that agree (:func:`compatible_boundary` pairs by nearest model vertex,
:func:`compatible_projection` by closest point on M's triangles, the default); garment and
hair vertices are pinned only where they lie over the body part under them
(:func:`_cloth_pinning`, the module docstring of :mod:`scapekit.rig.harmonic` says how). The
rest are what :class:`~scapekit.rig.harmonic.HarmonicSolver` solves.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .._checks import as_mesh, as_points
from ..geometry import triangle_normals, vertex_normals
from ..geometry.mesh_edges import _mesh_edges
from .transfer import closest_triangle_barycentrics, normalize_rows

__all__ = ["compatible_boundary", "compatible_projection"]


def compatible_boundary(scan_vertices, scan_normals, model_vertices, model_normals, *,
                        max_angle=60.0, max_distance=0.05, n_candidates=16):
    """Each model vertex's closest compatible scan vertex (the pairs C^{M'} of §5.2).

    Parameters
    ----------
    scan_vertices, scan_normals : (n_scan_verts, 3) float arrays
        Unit normals; a zero normal (a vertex in no triangle) is compatible with nothing.
    model_vertices, model_normals : (n_verts, 3) float arrays
    max_angle : float
        Largest angle between the two normals, degrees.
    max_distance : float
        Largest pair distance, metres.
    n_candidates : int
        Nearest scan vertices examined per model vertex; the closest compatible one among
        them is taken (none: the model vertex gives no boundary condition).

    Returns
    -------
    model_index, scan_index : (n_pairs,) int arrays
    """
    k = int(min(n_candidates, len(scan_vertices)))
    dist, near = cKDTree(scan_vertices).query(model_vertices, k=k, distance_upper_bound=max_distance)
    dist, near = dist.reshape(len(model_vertices), k), near.reshape(len(model_vertices), k)
    found = np.isfinite(dist)
    safe = np.where(found, near, 0)
    cos = np.einsum("mkd,md->mk", scan_normals[safe], model_normals)
    ok = found & (cos >= np.cos(np.radians(max_angle)) - 1e-12) & (np.linalg.norm(scan_normals[safe], axis=2) > 0)
    has = ok.any(axis=1)
    first = np.argmax(ok, axis=1)  # candidates come sorted by distance
    model_index = np.flatnonzero(has)
    return model_index, safe[model_index, first[model_index]]


def _closest_points_on_triangles(points, a, b, c):
    """Barycentrics of the closest point of triangles (a, b, c) to points, and the distance.

    All arrays broadcast together, (..., 3). Ericson, *Real-Time Collision Detection*, §5.1.5:
    the Voronoi region of each corner and edge, else the face; degenerate triangles end on a
    corner or an edge.
    """
    dot = lambda x, y: np.einsum("...i,...i->...", x, y)  # noqa: E731
    ab, ac = b - a, c - a
    ap, bp, cp = points - a, points - b, points - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        bary = np.stack([va / denom, vb / denom, vc / denom], axis=-1)
        t_ab, t_ac = d1 / (d1 - d3), d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    zero = np.zeros_like(d1)
    # later regions win: face, then edges, then corners (Ericson's order, reversed)
    regions = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), (zero, 1 - t_bc, t_bc)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), (1 - t_ac, zero, t_ac)),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), (1 - t_ab, t_ab, zero)),
        ((d6 >= 0) & (d5 <= d6), (zero, zero, zero + 1)),
        ((d3 >= 0) & (d4 <= d3), (zero, zero + 1, zero)),
        ((d1 <= 0) & (d2 <= 0), (zero + 1, zero, zero)),
    ]
    for mask, coords in regions:
        bary = np.where(mask[..., None], np.stack(coords, axis=-1), bary)
    bary = np.clip(np.nan_to_num(bary), 0.0, 1.0)
    total = bary.sum(axis=-1, keepdims=True)
    bary = np.where(total > 0, bary / np.where(total > 0, total, 1.0), [1.0, 0.0, 0.0])
    closest = bary[..., 0:1] * a + bary[..., 1:2] * b + bary[..., 2:3] * c
    return bary, np.linalg.norm(points - closest, axis=-1)


def compatible_projection(points, normals, vertices, faces, *, max_angle=60.0, max_distance=0.05,
                          n_candidates=64, closest=None):
    """Each point's closest point on the triangles of a mesh whose normal is compatible with its own.

    The scan-side pairing of ``harmonic_weights(..., pairing="scan")``: the closest point of M'
    when its triangle faces the same way as the scan vertex (within ``max_angle``), else the
    closest point among the ``n_candidates`` nearest triangles (by centroid) that do.

    Parameters
    ----------
    points, normals : (n, 3) float arrays
        Unit normals; a zero normal is compatible with nothing.
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    max_angle : float
        Degrees.
    max_distance : float
        Metres; a farther compatible point is no pair.
    n_candidates : int
        Nearest triangles examined when the closest one is incompatible.
    closest : tuple, optional
        ``closest_triangle_barycentrics(points, vertices, faces)``, if the caller has it (left
        unchanged).

    Returns
    -------
    face_index : (n,) int array
        -1 where no compatible triangle lies within ``max_distance`` among the candidates.
    bary : (n, 3) float array
        Barycentrics of the compatible point (rows sum to one; zeros where unpaired).
    distance : (n,) float array
        Metres; inf where unpaired.

    Examples
    --------
    Two parallel sheets facing each other: a point just above the lower one, facing up, takes
    the lower sheet, even where the upper one is nearer.

    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.05], [0, 1, 0.05], [1, 0, 0.05]])
    >>> F = np.array([[0, 1, 2], [3, 4, 5]])  # lower sheet faces +z, upper faces -z
    >>> f, b, d = compatible_projection(np.array([[0.2, 0.2, 0.03]]), np.array([[0., 0, 1]]), V, F)
    >>> bool(f[0] == 0 and np.isclose(d[0], 0.03) and np.allclose(b @ V[F[0]], [[0.2, 0.2, 0]]))
    True
    """
    points = as_points(points, "points")
    normals = as_points(normals, "normals", n=len(points), rows="one per point")
    vertices, faces = as_mesh(vertices, faces)
    min_cos = np.cos(np.radians(max_angle)) - 1e-12
    face_normals = triangle_normals(vertices, faces)
    face_index, bary, distance = closest or closest_triangle_barycentrics(points, vertices, faces)
    unit = np.linalg.norm(normals, axis=1) > 0
    cos = np.einsum("ij,ij->i", normals, face_normals[face_index])
    retry = np.flatnonzero(unit & (cos < min_cos) & (distance <= max_distance))
    face_index, bary, distance = face_index.copy(), bary.copy(), distance.copy()  # (``closest`` is the caller's)
    distance[~(unit & (cos >= min_cos))] = np.inf
    if len(retry):
        k = int(min(n_candidates, len(faces)))
        tree = cKDTree(vertices[faces].mean(axis=1))
        for start in range(0, len(retry), 8192):  # bounded memory: 8192 × k triangles at a time
            rows = retry[start:start + 8192]
            _, cand = tree.query(points[rows], k=k)
            cand = cand.reshape(len(rows), k)
            corners = vertices[faces[cand]]  # (m, k, 3 corners, 3)
            b, d = _closest_points_on_triangles(points[rows, None, :], corners[:, :, 0], corners[:, :, 1],
                                                corners[:, :, 2])
            ok = np.einsum("mkd,md->mk", face_normals[cand], normals[rows]) >= min_cos
            d = np.where(ok, d, np.inf)
            best = np.argmin(d, axis=1)
            r = np.arange(len(rows))
            face_index[rows], bary[rows], distance[rows] = cand[r, best], b[r, best], d[r, best]
    unpaired = ~(distance <= max_distance)
    face_index[unpaired], bary[unpaired], distance[unpaired] = -1, 0.0, np.inf
    return face_index, bary, distance


def _boundary_values(pairing, scan_vertices, scan_normals, model_vertices, model_faces, weights_in,
                     *, max_angle, max_distance, n_candidates, cloth=None, closest=None):
    """The fixed scan vertices of eq. 7 and their weights: ``(boundary, values, n_pairs)``.

    ``"model"``: each model vertex's closest compatible scan vertex takes its weights (a scan
    vertex several model vertices chose takes their mean). ``"scan"``: each scan vertex with a
    compatible point on M' takes the weights interpolated there.
    """
    n_joints = weights_in.shape[1]
    if pairing == "model":
        model_index, scan_index = compatible_boundary(
            scan_vertices, scan_normals, model_vertices, vertex_normals(model_vertices, model_faces),
            max_angle=max_angle, max_distance=max_distance,
            n_candidates=16 if n_candidates is None else n_candidates)
        boundary, inverse, counts = np.unique(scan_index, return_inverse=True, return_counts=True)
        values = np.zeros((len(boundary), n_joints))
        np.add.at(values, inverse, weights_in[model_index])
        values /= counts[:, None]
        return boundary, values, len(model_index)
    reach = max_distance if cloth is None else max(max_distance, cloth["reach"])
    face_index, bary, distance = compatible_projection(
        scan_vertices, scan_normals, model_vertices, model_faces, max_angle=max_angle,
        max_distance=reach, n_candidates=64 if n_candidates is None else n_candidates, closest=closest)
    paired = face_index >= 0
    if cloth is None:
        paired &= distance <= max_distance
    else:
        paired = _cloth_pinning(paired, face_index, bary, distance, scan_vertices, scan_normals, model_vertices,
                                model_faces, weights_in, max_distance=max_distance, **cloth)
    boundary = np.flatnonzero(paired)
    corners = model_faces[face_index[boundary]]
    values = normalize_rows(np.einsum("bk,bkj->bj", bary[boundary], weights_in[corners]))
    return boundary, values, len(boundary)


def _cloth_pinning(paired, face_index, bary, distance, scan_vertices, scan_normals, model_vertices, model_faces,
                   weights_in, *, max_distance, labels, faces, head_joints, reach, under_angle, jump_ratio, rings):
    """Which scan vertices are Dirichlet vertices when some are garment or hair (module
    docstring): skin as without labels; garment and hair only under the body, consistently
    with their neighbours, hair only on the head; the failures grown by ``rings`` rings."""
    cloth = labels > 0
    skin_ok = paired & ~cloth & (distance <= max_distance)
    ok = paired & cloth & (distance <= reach)
    rows = np.flatnonzero(ok)
    corners = model_faces[face_index[rows]]
    body_point = np.einsum("bk,bkd->bd", bary[rows], model_vertices[corners])
    out = scan_vertices[rows] - body_point
    length = np.linalg.norm(out, axis=1)
    cos = np.einsum("ij,ij->i", out, scan_normals[rows]) / np.maximum(length, 1e-12)
    under = (length < 0.004) | (cos >= np.cos(np.radians(under_angle)))
    if head_joints is not None and len(head_joints):
        hair = labels[rows] == 2
        on_head = np.einsum("bk,bk->b", bary[rows], weights_in[corners][:, :, list(head_joints)].sum(axis=2)) > 0.5
        under &= ~hair | on_head
    ok[rows[~under]] = False
    # the seams where the nearest body part changes: an edge whose body points jump apart
    point = np.full((len(scan_vertices), 3), np.nan)
    point[rows] = body_point
    edges = _mesh_edges(np.asarray(faces, dtype=np.int64), len(scan_vertices))[0]
    both = ok[edges[:, 0]] & ok[edges[:, 1]]
    e = edges[both]
    span = np.linalg.norm(point[e[:, 0]] - point[e[:, 1]], axis=1)
    edge = np.linalg.norm(scan_vertices[e[:, 0]] - scan_vertices[e[:, 1]], axis=1)
    jump = (span > jump_ratio * np.maximum(edge, 1e-9)) & (span > 0.01)
    free = cloth & ~ok
    free[e[jump].ravel()] = True
    # grow the free set inside the cloth, so eq. 7 has room to blend
    inside = cloth[edges[:, 0]] & cloth[edges[:, 1]]
    g = edges[inside]
    for _ in range(int(rings)):
        grow = free[g[:, 0]] | free[g[:, 1]]
        free[g[grow].ravel()] = True
    return skin_ok | (ok & ~free)
