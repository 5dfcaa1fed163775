"""Mean-value coordinates of points with respect to a closed triangle mesh.

Mean-value coordinates (MVC) express a point ``x`` as an affine combination
of the vertices of a closed triangle mesh, ``x = sum_i m_i v_i`` with
``sum_i m_i = 1``. They are defined everywhere in space, smooth away from the
surface, and reproduce linear functions exactly. This module implements the robust pseudo-code of

    Tao Ju, Scott Schaefer and Joe Warren. "Mean value coordinates for closed
    triangular meshes." ACM Transactions on Graphics 24(3), 2005.

scapekit uses them to attach skeleton joints to the body surface: once the
coordinates ``m^j`` of a joint ``j`` are known on the template mesh, the joint
of any reshaped body is ``b_j = sum_i m^j(v_i) v_i`` (Feng et al., eq. 4).

Numerics. The code follows the paper's robust pseudo-code (its Figure 4), one
helper per step, with two quantities evaluated in a numerically safer but
mathematically identical way: the angles ``theta_i`` also near ``pi`` (point
close to an edge; :func:`_subtended_angles`) and the signed sines ``s_i`` from
a determinant rather than ``sqrt(1 - c_i**2)`` (point close to a face's plane;
:func:`_signed_sines`). Without these, points within about 1e-8 of the surface
could get coordinates that are off by tens of percent. Points that are within
about 1e-6 (relative) of the plane of a distant triangle, but not on it, can
still lose some digits of linear precision.

Points are processed in blocks, and each block is vectorized over (point,
face) pairs, so memory stays bounded for large inputs. Every per-pair quantity
is an ``(n_block, n_faces)`` array; lists of three are indexed by triangle
corner. Weights are gathered per vertex with ``np.bincount``.
"""

from __future__ import annotations

import numpy as np

from .._checks import as_mesh, as_points, as_positive
from ..errors import BadInputError

__all__ = ["mean_value_coordinates"]

# Target number of (point, face) pairs processed at once. Every step works on
# a few dozen (n_block, n_faces) float64 temporaries; keeping them small lets
# them stay in the CPU cache, which measured about twice as fast as blocks of
# 2**20 pairs. Meshes with more faces than this go one point at a time.
_PAIRS_PER_BLOCK = 2**15


# A triangle whose spherical angles all have a sine below this (x almost in
# the triangle's plane, but off the triangle) is skipped; see
# _signed_sines. sqrt(machine epsilon) balances rounding against the
# size of the weights that are dropped.
_COPLANAR_TOL = np.sqrt(np.finfo(float).eps)

_NEXT, _PREV = (1, 2, 0), (2, 0, 1)  # i + 1 and i - 1 modulo 3


def mean_value_coordinates(vertices, faces, points, *, eps=1e-12):
    """Mean-value coordinates of points with respect to a closed triangle mesh.

    Computes, for each query point ``x``, the weights ``m_i(x)`` of Ju et al.
    (2005), normalized so that ``sum_i m_i(x) = 1``. For a closed,
    consistently oriented mesh the coordinates have linear precision,
    ``sum_i m_i(x) v_i = x``, inside and outside the mesh. This is why scapekit
    uses them for joints: a joint stored as coordinates on the template is
    carried to a reshaped body by ``b_j = sum_i m^j(v_i) v_i`` (Feng et al.,
    eq. 4). How the robust pseudo-code is evaluated: the module docstring.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Mesh vertex positions.
    faces : (n_faces, 3) int array
        Triangle vertex indices into ``vertices``. The mesh should be closed
        and consistently oriented (either orientation works); on an open mesh
        the weights are still defined but linear precision is lost.
    points : (n_points, 3) float array
        Query points, inside or outside the mesh.
    eps : float, optional (default 1e-12)
        Tolerance of the special cases. A point closer than
        ``eps * diag`` to a vertex (``diag`` is the length of the mesh's
        bounding-box diagonal) gets weight 1 on that vertex; a point whose
        half angle sum ``h`` satisfies ``pi - h < eps`` for a triangle lies on
        that triangle and gets its barycentric coordinates; a triangle with
        some ``|s_i| <= eps`` is skipped (the point is in its plane, off it).

    Returns
    -------
    coords : (n_points, n_verts) float array
        Mean-value coordinates; row ``k`` holds the weights of point ``k``
        and sums to one.

    Raises
    ------
    scapekit.errors.BadInputError
        (a ``ValueError``) An input has the wrong shape or type, holds non-finite
        values, ``faces`` index outside ``vertices``, or the weights of a point
        sum to zero (degenerate or open mesh).

    Examples
    --------
    Coordinates of a point inside a tetrahedron reproduce the point:

    >>> import numpy as np
    >>> from scapekit.geometry.mvc import mean_value_coordinates
    >>> vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0],
    ...                      [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    >>> faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> points = np.array([[0.1, 0.2, 0.3]])
    >>> coords = mean_value_coordinates(vertices, faces, points)
    >>> coords.shape
    (1, 4)
    >>> bool(np.allclose(coords.sum(axis=1), 1.0))
    True
    >>> bool(np.allclose(coords @ vertices, points))
    True
    """
    vertices, faces = as_mesh(vertices, faces)
    points = as_points(points, "points", axis="n_points")
    eps = as_positive(eps, "eps")
    n_verts = vertices.shape[0]
    coords = np.zeros((points.shape[0], n_verts))

    # Special case A: a point on a vertex gets weight 1 there; the rest is general.
    nearest, at_vertex = _on_vertex(vertices, points, eps)
    coords[np.flatnonzero(at_vertex), nearest[at_vertex]] = 1.0
    todo = np.flatnonzero(~at_vertex)

    # Corner coordinates laid out as (corner, axis, face): each entry is a
    # contiguous (n_faces,) row, which keeps the block arithmetic fast.
    corners = np.ascontiguousarray(vertices[faces].transpose(1, 2, 0))
    # Unnormalized face normals (p_1 - p_0) x (p_2 - p_0), shape (3, n_faces).
    normals = np.cross(corners[1] - corners[0], corners[2] - corners[0], axis=0)
    block = max(1, _PAIRS_PER_BLOCK // faces.shape[0])
    for start in range(0, todo.size, block):
        rows = todo[start:start + block]
        coords[rows] = _block_coordinates(corners, normals, faces, n_verts, points[rows], eps)
    return coords


def _on_vertex(vertices, points, eps):
    """``(nearest, at_vertex)``: each point's closest vertex, and whether it is closer than
    ``eps`` times the bounding-box diagonal (then the point sits on that vertex)."""
    diag = np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))
    vertex_tol = eps * (diag if diag > 0 else 1.0)
    nearest, nearest_dist = _nearest_vertex(vertices, points)
    return nearest, nearest_dist < vertex_tol


def _nearest_vertex(vertices, points):
    """Index of and distance to the closest vertex of every point."""
    nearest = np.empty(points.shape[0], dtype=np.intp)
    dist = np.empty(points.shape[0])
    block = max(1, _PAIRS_PER_BLOCK // vertices.shape[0])
    for start in range(0, points.shape[0], block):
        x = points[start:start + block]
        sq = np.zeros((x.shape[0], vertices.shape[0]))
        for axis in range(3):
            sq += (vertices[None, :, axis] - x[:, axis, None]) ** 2
        nearest[start:start + block] = np.argmin(sq, axis=1)
        dist[start:start + block] = np.sqrt(sq.min(axis=1))
    return nearest, dist


def _block_coordinates(corners, normals, faces, n_verts, x, eps):
    """Normalized MVC of a block of points, none of them on a vertex.

    corners : (3, 3, n_faces) corner positions, normals : (3, n_faces)
    unnormalized face normals, x : (n_block, 3).
    Returns (n_block, n_verts).
    """
    d, u, det = _directions(corners, normals, x)
    theta, half_sin, half_cos = _subtended_angles(u)
    h = 0.5 * (theta[0] + theta[1] + theta[2])
    sin_theta = [2.0 * half_sin[i] * half_cos[i] for i in range(3)]
    # Special case B: pi - h < eps means x lies on the triangle itself.
    on_face = np.pi - h < eps
    c = _spherical_cosines(half_sin, half_cos, sin_theta)
    s, keep = _signed_sines(det, d, sin_theta, eps)
    w = _corner_weights(theta, c, s, d, sin_theta, keep)

    # Sum the corner weights into vertex weights: flat index p * n_verts + v.
    n_block = x.shape[0]
    index = np.arange(n_block)[:, None, None] * n_verts + faces.T[None, :, :]
    weights = np.bincount(index.ravel(), weights=w.ravel(), minlength=n_block * n_verts)
    weights = weights.reshape(n_block, n_verts)

    # Step 5: normalize each row to sum to one.
    total = weights.sum(axis=1)
    general = ~on_face.any(axis=1)
    bad = general & ~(np.isfinite(total) & (total != 0.0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise BadInputError(
            f"mean-value weights of point {tuple(x[k])} summed to zero; "
            "is the mesh closed and free of degenerate triangles?"
        )
    weights[general] /= total[general, None]
    _on_face_coordinates(weights, ~general, on_face, faces, sin_theta, d)
    return weights


def _directions(corners, normals, x):
    """Step 1: distances d_i = |p_i - x|, unit directions u_i = (p_i - x) / d_i (each a list
    of three axis arrays), and det[p_0 - x, p_1 - x, p_2 - x] = (p_0 - x) . normal, the signed
    distance of x to the triangle's plane (times twice its area)."""
    d, u = [], []
    for i in range(3):
        e = [corners[i, axis][None, :] - x[:, axis, None] for axis in range(3)]
        d_i = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        d.append(d_i)
        u.append([e_axis / d_i for e_axis in e])
        if i == 0:
            det = e[0] * normals[0] + e[1] * normals[1] + e[2] * normals[2]
    return d, u, det


def _subtended_angles(u):
    """Step 2: theta_i, the angle at x subtended by the edge opposite corner i, and the sine
    and cosine of its half.

    The paper uses theta_i = 2 arcsin(l_i / 2), l_i = |u_{i+1} - u_{i-1}|, which is accurate
    for small angles but not near pi (x close to an edge), where arcsin is ill-conditioned.
    So we also use the half angle's cosine, |u_{i+1} + u_{i-1}| / 2, and take arcsin of the
    smaller of the two: theta_i = 2 arcsin(sin) or pi - 2 arcsin(cos).
    """
    half_sin, half_cos, theta = [], [], []
    for i in range(3):
        a, b = u[_NEXT[i]], u[_PREV[i]]
        diff_sq = (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2
        sum_sq = (a[0] + b[0]) ** 2 + (a[1] + b[1]) ** 2 + (a[2] + b[2]) ** 2
        hs = np.minimum(0.5 * np.sqrt(diff_sq), 1.0)  # sin(theta_i / 2)
        hc = np.minimum(0.5 * np.sqrt(sum_sq), 1.0)  # cos(theta_i / 2)
        # Keep the smaller one as measured and get the larger one from it,
        # so that sin^2 + cos^2 = 1 holds to rounding.
        small = hs <= hc
        m = np.where(small, hs, hc)
        rest = np.sqrt(1.0 - m * m)
        t = 2.0 * np.arcsin(m)
        half_sin.append(np.where(small, m, rest))
        half_cos.append(np.where(small, rest, m))
        theta.append(np.where(small, t, np.pi - t))
    return theta, half_sin, half_cos


def _spherical_cosines(half_sin, half_cos, sin_theta):
    """Step 3: c_i = 2 sin(h) sin(h - theta_i) / (sin theta_{i+1} sin theta_{i-1}) - 1, the
    cosine of the spherical triangle's angle at u_i.

    Since h is the sum of the half angles, sin(h) and sin(h - theta_i) follow from the
    half-angle sines and cosines by the angle-addition formulas (no more calls to sin).
    """
    c = []
    sin_h = None
    for i in range(3):
        j, k = _NEXT[i], _PREV[i]
        # cos and sin of (theta_j + theta_k) / 2
        cos_jk = half_cos[j] * half_cos[k] - half_sin[j] * half_sin[k]
        sin_jk = half_sin[j] * half_cos[k] + half_cos[j] * half_sin[k]
        if sin_h is None:
            sin_h = sin_jk * half_cos[i] + cos_jk * half_sin[i]
        sin_h_minus = sin_jk * half_cos[i] - cos_jk * half_sin[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            c.append(2.0 * sin_h * sin_h_minus / (sin_theta[j] * sin_theta[k]) - 1.0)
    return c


def _signed_sines(det, d, sin_theta, eps):
    """Step 3, continued: the signed sines s_i of the same angles, and which triangles count.

    s_i = sign(det[u_1, u_2, u_3]) sqrt(1 - c_i^2); the sign says on which side of the
    triangle's plane x lies. Near that plane sqrt(1 - c_i^2) loses half the digits (c_i is
    close to +-1), so we evaluate the identical quantity as
    s_i = det[u_1, u_2, u_3] / (sin theta_{i+1} sin theta_{i-1}), with the determinant taken
    from the plane distance of step 1.

    If some |s_i| <= eps, x is in the triangle's plane but outside the triangle, and the
    triangle contributes nothing (paper's test). We also skip the triangle when all |s_i| are
    below _COPLANAR_TOL: there both w_i's numerator and s_i are tiny, and their quotient has
    an error of about 1e-16 / |s| while the true weight is only about |s|. NaNs and
    infinities (degenerate, zero-angle cases) fail the comparisons and are skipped too.
    """
    det_u = det / (d[0] * d[1] * d[2])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = [det_u / (sin_theta[_NEXT[i]] * sin_theta[_PREV[i]]) for i in range(3)]
        abs_s = [np.abs(si) for si in s]
        s_max = np.maximum(np.maximum(abs_s[0], abs_s[1]), abs_s[2])
        s_min = np.minimum(np.minimum(abs_s[0], abs_s[1]), abs_s[2])
        keep = (s_min > eps) & (s_max > _COPLANAR_TOL) & (s_max < np.inf)
    return s, keep


def _corner_weights(theta, c, s, d, sin_theta, keep):
    """Step 4: w_i = (theta_i - c_{i+1} theta_{i-1} - c_{i-1} theta_{i+1})
    / (d_i sin(theta_{i+1}) s_{i-1}), as one (n_block, 3, n_faces) array, zero where the
    triangle is skipped."""
    n_block, n_faces = theta[0].shape
    w = np.empty((n_block, 3, n_faces))
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            j, k = _NEXT[i], _PREV[i]
            num = theta[i] - c[j] * theta[k] - c[k] * theta[j]
            np.divide(num, d[i] * sin_theta[j] * s[k], out=w[:, i, :])
            w[:, i, :][~keep] = 0.0
    return w


def _on_face_coordinates(weights, rows, on_face, faces, sin_theta, d):
    """Special case B: the points of ``rows`` lie on a triangle and get its barycentric
    coordinates, from the areas w_i = sin(theta_i) d_{i-1} d_{i+1} (in place).

    On an edge both triangles agree; taking the candidate with the largest total area avoids
    zero-area ones.
    """
    for p in np.flatnonzero(rows):
        cand = np.flatnonzero(on_face[p])
        bary = np.stack(
            [sin_theta[i][p, cand] * d[_NEXT[i]][p, cand] * d[_PREV[i]][p, cand] for i in range(3)]
        )
        best = int(np.argmax(bary.sum(axis=0)))
        weights[p] = 0.0
        np.add.at(weights[p], faces[cand[best]], bary[:, best] / bary[:, best].sum())
