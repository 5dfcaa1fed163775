"""Skeleton transfer by interpolated mean-value coordinates (eq. 6) and the barycentric baseline.

Feng, Casas & Shapiro §5.2. The fitted model M' carries, per joint j, mean-value coordinates
``m^j(v_k)`` on its vertices (eq. 4: ``b_j = Σ_k m^j(v_k) v_k``). Each scan vertex z_i is
projected onto its closest triangle p of M'; the coordinates of p's corners are interpolated
with the barycentric coordinates λ of the projection and weighted by the scan vertex area:

    m^j(z_i) = A(z_i) / A(Z) · Σ_{k ∈ p} λ^k(z_i) m^j(v_k)                          (eq. 6)

then each joint's coordinates are normalised to sum to one over the scan. The joints of the
scan are ``coords @ scan_vertices``, and after any edit of the scan (reshaping, eq. 1 again)
the same product re-places the skeleton.

The same projection, applied to the skin weights instead of the coordinates, is the
barycentric baseline the paper compares harmonic weights against (Fig. 6, left).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._checks import as_array, as_choice, as_faces, as_mesh, as_points, as_weights
from ..errors import BadInputError
from ..geometry import vertex_areas

__all__ = ["closest_triangle_barycentrics", "transfer_joint_coordinates", "barycentric_weights",
           "interpolation_matrix"]

_AREA_WEIGHTINGS = ("density", "paper", "none")


def closest_triangle_barycentrics(points, vertices, faces):
    """The closest triangle of a mesh to each point, and the point's barycentric coordinates.

    Parameters
    ----------
    points : (n, 3) float array
        Query points, metres.
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    face_index : (n,) int array
        Closest triangle of each point (exact, libigl's AABB tree).
    bary : (n, 3) float array
        Barycentric coordinates of the closest point on that triangle, in [0, 1], rows
        summing to one; ``bary @ corners`` is the closest point.
    distance : (n,) float array
        Distance from each point to the surface, metres.

    Notes
    -----
    The barycentrics come from the 2 × 2 normal equations of the closest point in the
    triangle's edge basis (Ericson, *Real-Time Collision Detection*, §3.4), clipped to
    [0, 1] and renormalised, which absorbs rounding for points projected onto an edge. For a
    degenerate (zero-area) triangle the nearest corner gets all the weight.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]); F = np.array([[0, 1, 2]])
    >>> f, b, d = closest_triangle_barycentrics(np.array([[0.25, 0.25, 2.0]]), V, F)
    >>> bool(np.allclose(b, [[0.5, 0.25, 0.25]]) and np.isclose(d[0], 2.0))
    True
    """
    import igl

    points = as_points(points, "points")
    vertices, faces = as_mesh(vertices, faces)
    if len(points) == 0:
        return np.zeros(0, np.intp), np.zeros((0, 3)), np.zeros(0)
    sqr, face_index, closest = igl.point_mesh_squared_distance(points, vertices, faces)
    face_index = np.asarray(face_index, dtype=np.intp).ravel()
    closest = np.asarray(closest, dtype=float)
    a, b, c = (vertices[faces[face_index, k]] for k in range(3))
    e0, e1, ep = b - a, c - a, closest - a
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    d20 = np.einsum("ij,ij->i", ep, e0)
    d21 = np.einsum("ij,ij->i", ep, e1)
    denom = d00 * d11 - d01 * d01
    good = denom > 1e-14 * np.maximum(d00 * d11, 1e-300)
    safe = np.where(good, denom, 1.0)
    lam1 = (d11 * d20 - d01 * d21) / safe
    lam2 = (d00 * d21 - d01 * d20) / safe
    bary = np.stack([1.0 - lam1 - lam2, lam1, lam2], axis=1)
    if not good.all():  # degenerate triangle: snap to its nearest corner
        bad = np.flatnonzero(~good)
        corners = np.stack([a[bad], b[bad], c[bad]], axis=1)
        nearest = np.argmin(np.linalg.norm(corners - closest[bad, None], axis=2), axis=1)
        bary[bad] = np.eye(3)[nearest]
    bary = np.clip(bary, 0.0, 1.0)
    bary /= bary.sum(axis=1, keepdims=True)
    return face_index, bary, np.sqrt(np.maximum(np.asarray(sqr, float).ravel(), 0.0))


def interpolation_matrix(points, vertices, faces, closest=None):
    """The sparse matrix that samples per-vertex values of a mesh at its closest points.

    Parameters
    ----------
    points : (n, 3) float array
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    closest : tuple, optional
        ``closest_triangle_barycentrics(points, vertices, faces)``, if the caller has it.

    Returns
    -------
    P : (n, n_verts) sparse CSR matrix
        Three barycentric coordinates per row (rows sum to one), so ``P @ values`` is the
        barycentric interpolation of ``values`` (n_verts, ...) at each point's projection.
    distance : (n,) float array
    """
    face_index, bary, distance = closest or closest_triangle_barycentrics(points, vertices, faces)
    faces = np.asarray(faces)
    rows = np.repeat(np.arange(len(face_index)), 3)
    cols = faces[face_index].ravel()
    P = sp.csr_matrix((bary.ravel(), (rows, cols)), shape=(len(face_index), len(vertices)))
    P.sum_duplicates()
    return P, distance


def transfer_joint_coordinates(scan_vertices, scan_faces, model_vertices, model_faces,
                               model_coords, *, area_weighting="density", closest=None):
    """Mean-value coordinates of the joints carried from the fitted model to the scan (eq. 6).

    Parameters
    ----------
    scan_vertices : (n_scan_verts, 3) float array
        The scan Z in the model frame, metres.
    scan_faces : (n_scan_faces, 3) int array or None
        Its triangles; ``None`` for a point cloud (every point then gets the same area).
    model_vertices : (n_verts, 3) float array
        The fitted model M' (``Fit.vertices``), metres.
    model_faces : (n_faces, 3) int array
    model_coords : (n_joints, n_verts) float array or sparse matrix
        m^j(v_k): each joint's coordinates on the model surface
        (``ShapeModel.joint_regressor``; rows sum to one).
    area_weighting : {"density", "paper", "none"}
        How a scan vertex's share is weighted before the final normalisation.

        ``"paper"`` is eq. 6 as printed: the interpolated m^j times A(z_i)/A(Z).

        ``"density"`` (default) reads m^j(v_k) as a quadrature weight, i.e. a density times
        the model vertex area A(v_k): it interpolates the density m^j(v_k) A(V)/A(v_k) and
        multiplies by A(z_i)/A(Z). On a model with uniform vertex areas it *is* eq. 6; on the
        MakeHuman template (dense hands and face) it reproduces the MVC joints exactly when the
        scan is the template, where the printed formula moves the root joint by ~0.4 m and
        other joints by up to ~3 cm (tests/test_rig.py measures both).

        ``"none"``: the interpolated coordinates alone (no area factor), then normalised.
    closest : tuple, optional
        ``closest_triangle_barycentrics(scan_vertices, model_vertices, model_faces)``, if the
        caller has it (:func:`scapekit.rig.rig_scan` projects the scan once for eq. 6 and 7).

    Returns
    -------
    coords : (n_joints, n_scan_verts) float array
        Dense (53 joints × 100K scan vertices is 42 MB). Each row sums to one, so
        ``coords @ scan_vertices`` gives the joints, translates exactly with the scan and is
        linear in it: ``coords @ reshaped_vertices`` re-places the skeleton after reshaping.

    Raises
    ------
    BadInputError
        On malformed arrays, or when a joint gets zero total weight on the scan.
    """
    scan_vertices = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
    model_vertices, model_faces = as_mesh(model_vertices, model_faces,
                                          names=("model_vertices", "model_faces"))
    as_choice(area_weighting, _AREA_WEIGHTINGS, "area_weighting")
    coords_in = as_array(model_coords.toarray() if sp.issparse(model_coords) else model_coords,
                         "model_coords", ("n_joints", len(model_vertices)))

    if scan_faces is None:
        scan_area = np.ones(len(scan_vertices))
    else:
        scan_faces = as_faces(scan_faces, len(scan_vertices), "scan_faces")
        scan_area = vertex_areas(scan_vertices, scan_faces)

    per_vertex = coords_in
    if area_weighting == "density":
        model_area = vertex_areas(model_vertices, model_faces)
        if np.any(model_area <= 0):
            # vertices no triangle uses carry no surface: give them the mean area
            model_area = np.where(model_area > 0, model_area, model_area[model_area > 0].mean())
        per_vertex = coords_in / model_area[None, :]
    P, _ = interpolation_matrix(scan_vertices, model_vertices, model_faces, closest)
    coords = np.ascontiguousarray((P @ per_vertex.T).T)  # (n_joints, n_scan_verts)
    if area_weighting != "none":
        coords *= scan_area[None, :] / scan_area.sum()
    total = coords.sum(axis=1, keepdims=True)
    if np.any(np.abs(total) < 1e-12):
        bad = int(np.flatnonzero(np.abs(total.ravel()) < 1e-12)[0])
        raise BadInputError(f"joint {bad} gets no weight on the scan (its coordinates vanish on "
                            "the triangles the scan projects to); is the scan aligned to M'?")
    return coords / total


def barycentric_weights(scan_vertices, model_vertices, model_faces, model_weights, *, closest=None):
    """Skin weights by closest-triangle barycentric interpolation (Fig. 6, left).

    Parameters
    ----------
    scan_vertices : (n_scan_verts, 3) float array
        The scan in the model frame, metres.
    model_vertices : (n_verts, 3) float array
        The fitted model M'.
    model_faces : (n_faces, 3) int array
    model_weights : (n_verts, n_joints) float array or sparse matrix
        Skin weights of M' (``ShapeModel.weights``), rows summing to one.
    closest : tuple, optional
        ``closest_triangle_barycentrics(scan_vertices, model_vertices, model_faces)``, if the
        caller has it.

    Returns
    -------
    (n_scan_verts, n_joints) float array
        In [0, 1], rows summing to one (the interpolation of rows summing to one, clipped
        and renormalised against rounding).

    Notes
    -----
    Cheap and exact where the scan lies on M', but at 100K scan vertices against a 13K-vertex
    model it copies the model's piecewise-linear weights and every projection discontinuity
    (a scan vertex jumping to another limb's triangle) onto the scan: the artefacts harmonic
    weights (eq. 7, :func:`scapekit.rig.harmonic_weights`) smooth out.
    """
    scan_vertices = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
    model_vertices, model_faces = as_mesh(model_vertices, model_faces,
                                          names=("model_vertices", "model_faces"))
    weights = as_weights(model_weights, len(model_vertices), "model_weights")
    P, _ = interpolation_matrix(scan_vertices, model_vertices, model_faces, closest)
    return normalize_rows(np.asarray(P @ weights))


# --- shared helpers (also used by harmonic.py) ---------------------------------------------

def normalize_rows(weights):
    """Clip to [0, 1] and divide each row by its sum (rows summing to zero are left at zero)."""
    weights = np.clip(weights, 0.0, 1.0)
    total = weights.sum(axis=1, keepdims=True)
    return np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
