"""Property tests for scapekit.geometry.mvc.mean_value_coordinates."""

import doctest

import numpy as np
import pytest
import trimesh
from _meshes import REGULAR_F, REGULAR_V, TETRA_F, TETRA_V

from scapekit.errors import BadInputError
from scapekit.geometry import mvc
from scapekit.geometry.mvc import mean_value_coordinates

# Relative tolerance for reproduction of linear functions (scaled by the mesh
# size), following the paper's claim of exact linear precision.
RTOL = 1e-9


# ---------------------------------------------------------------- meshes ---


def _arrays(mesh):
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces)


def cube():
    """2 x 2 x 2 box centered at the origin, subdivided twice (192 faces)."""
    return _arrays(trimesh.creation.box(extents=[2.0, 2.0, 2.0]).subdivide().subdivide())


def icosphere():
    """Unit icosphere, 642 vertices / 1280 faces."""
    return _arrays(trimesh.creation.icosphere(subdivisions=3))


def _star_radius(directions):
    """Radial function of a lumpy, star-shaped (non-convex) body."""
    x, y, z = directions.T
    return 1.0 + 0.45 * np.sin(3.0 * x) * np.cos(3.0 * y) + 0.3 * np.cos(4.0 * z)


def star():
    """Icosphere with vertices moved in and out radially: non-convex."""
    vertices, faces = icosphere()
    return vertices * _star_radius(vertices)[:, None], faces


def torus():
    """Genus-one torus, major radius 1, minor radius 0.4 (non-convex)."""
    return _arrays(trimesh.creation.torus(major_radius=1.0, minor_radius=0.4))


def _size(vertices):
    return np.linalg.norm(np.ptp(vertices, axis=0))


def _directions(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def inside_points(name, rng, n=40):
    """Random points well inside the named mesh."""
    if name == "cube":
        return rng.uniform(-0.9, 0.9, size=(n, 3))
    if name == "icosphere":
        return _directions(rng, n) * rng.uniform(0.0, 0.9, size=(n, 1))
    if name == "star":
        # Star-shaped about the origin: scale the surface radius down.
        d = _directions(rng, n)
        return d * (_star_radius(d) * rng.uniform(0.05, 0.8, size=n))[:, None]
    if name == "torus":
        # Points in the tube: within 0.3 of the core circle of radius 1.
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        psi = rng.uniform(0.0, 2.0 * np.pi, n)
        r = 0.3 * np.sqrt(rng.uniform(0.0, 1.0, n))
        ring = 1.0 + r * np.cos(psi)
        return np.column_stack([ring * np.cos(phi), ring * np.sin(phi), r * np.sin(psi)])
    raise KeyError(name)


MESHES = {"cube": cube, "icosphere": icosphere, "star": star, "torus": torus}


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(20240605)


# ------------------------------------------------------------ exact cases ---


def test_centre_of_a_regular_tetrahedron_weighs_every_corner_a_quarter():
    coords = mean_value_coordinates(REGULAR_V, REGULAR_F, np.zeros((1, 3)))
    np.testing.assert_allclose(coords, [[0.25, 0.25, 0.25, 0.25]], rtol=1e-14)


def test_tetrahedron_reproduces_linear_functions_inside_and_out():
    # inside, on the slanted face's plane but outside it, and far away
    points = np.array([[0.1, 0.2, 0.3], [0.25, 0.25, 0.25], [2.0, -1.0, 0.5], [-3.0, 4.0, 5.0]])
    coords = mean_value_coordinates(TETRA_V, TETRA_F, points)
    a, b = np.array([0.7, -1.3, 2.1]), 0.4
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(coords @ (TETRA_V @ a + b), points @ a + b, atol=1e-13)
    assert np.all(coords[:2] > 0)  # positive inside a convex mesh


def test_point_on_a_face_gets_its_barycentric_coordinates():
    coords = mean_value_coordinates(TETRA_V, TETRA_F, np.array([[0.5, 0.3, 0.0]]))
    np.testing.assert_allclose(coords, [[0.2, 0.5, 0.3, 0.0]], atol=1e-15)


# ------------------------------------------------------------ properties ---


@pytest.mark.parametrize("name", sorted(MESHES))
def test_rows_sum_to_one(name, rng):
    vertices, faces = MESHES[name]()
    points = inside_points(name, rng)
    coords = mean_value_coordinates(vertices, faces, points)
    assert coords.shape == (len(points), len(vertices))
    assert coords.dtype == np.float64
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(MESHES))
def test_linear_precision_inside(name, rng):
    """sum_i m_i v_i = x, and any affine f(v) = A v + b is reproduced."""
    vertices, faces = MESHES[name]()
    points = inside_points(name, rng)
    coords = mean_value_coordinates(vertices, faces, points)
    scale = _size(vertices)

    np.testing.assert_allclose(coords @ vertices, points, rtol=0, atol=RTOL * scale)

    a = rng.normal(size=(4, 3))
    b = rng.normal(size=4)
    f_vertices = vertices @ a.T + b
    f_points = points @ a.T + b
    np.testing.assert_allclose(
        coords @ f_vertices, f_points, rtol=0, atol=RTOL * scale * np.abs(a).sum()
    )


@pytest.mark.parametrize("name", ["star", "torus"])
def test_nonconvex_meshes_really_are(name):
    vertices, faces = MESHES[name]()
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert not mesh.is_convex


@pytest.mark.parametrize("name", ["cube", "icosphere"])
def test_linear_precision_outside_convex(name, rng):
    """MVC are defined everywhere for a closed mesh, including outside."""
    vertices, faces = MESHES[name]()
    points = _directions(rng, 30) * rng.uniform(1.5, 6.0, size=(30, 1))
    coords = mean_value_coordinates(vertices, faces, points)
    np.testing.assert_allclose(coords.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(coords @ vertices, points, rtol=0, atol=RTOL * 6.0)
    # Outside the mesh some coordinates must turn negative.
    assert (coords.min(axis=1) < 0).all()


@pytest.mark.parametrize("name", ["cube", "icosphere"])
def test_positive_inside_convex(name, rng):
    """Inside a convex triangle mesh the coordinates are positive."""
    vertices, faces = MESHES[name]()
    coords = mean_value_coordinates(vertices, faces, inside_points(name, rng))
    assert coords.min() > 0


@pytest.mark.parametrize("name", ["cube", "star"])
def test_point_at_vertex(name):
    vertices, faces = MESHES[name]()
    picks = np.array([0, 5, len(vertices) - 1])
    points = vertices[picks].copy()
    points[1] += 1e-15  # within the tolerance: still "at" the vertex
    coords = mean_value_coordinates(vertices, faces, points)
    expected = np.zeros_like(coords)
    expected[np.arange(len(picks)), picks] = 1.0
    np.testing.assert_array_equal(coords, expected)


@pytest.mark.parametrize("name", ["icosphere", "star", "torus"])
def test_point_on_face_gives_barycentric(name, rng):
    vertices, faces = MESHES[name]()
    chosen = rng.choice(len(faces), size=10, replace=False)
    bary = rng.dirichlet([1.0, 1.0, 1.0], size=10)
    bary[-2:, 0] = 0.0  # last two points on an edge of their triangle
    bary /= bary.sum(axis=1, keepdims=True)
    points = np.einsum("pk,pkd->pd", bary, vertices[faces[chosen]])

    coords = mean_value_coordinates(vertices, faces, points)
    expected = np.zeros_like(coords)
    for row, (f, b) in enumerate(zip(chosen, bary)):
        expected[row, faces[f]] = b
    np.testing.assert_allclose(coords, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("depth", [1e-5, 1e-8, 1e-11])
def test_points_just_inside_the_surface(depth, rng):
    """Close to a face or an edge the error stays below the distance to it.

    (Evaluated as in the paper's pseudo-code, theta near pi and
    sqrt(1 - c^2) near zero lose so many digits that such points can come
    out tens of percent off.)
    """
    vertices, faces = cube()
    rotation = _random_rotation(rng)
    vertices = vertices @ rotation.T
    # Points under the top face, a third of them under grid edges (x = 0.25).
    points = np.column_stack([rng.uniform(-0.9, 0.9, (30, 2)), np.full(30, 1.0 - depth)])
    points[:10, 0] = 0.25
    points = points @ rotation.T

    star_vertices, star_faces = star()
    mesh = trimesh.Trimesh(star_vertices, star_faces, process=False)
    chosen = rng.choice(len(star_faces), size=20, replace=False)
    bary = rng.dirichlet([1.0, 1.0, 1.0], size=20)
    bary[:10, 0] = 0.0  # on an edge
    bary /= bary.sum(axis=1, keepdims=True)
    star_points = np.einsum("pk,pkd->pd", bary, star_vertices[star_faces[chosen]])
    star_points -= depth * mesh.face_normals[chosen]

    for v, f, p in [(vertices, faces, points), (star_vertices, star_faces, star_points)]:
        coords = mean_value_coordinates(v, f, p)
        np.testing.assert_allclose(coords.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(coords @ v, p, rtol=0, atol=2 * depth + RTOL)


def test_mixed_special_and_general_points_match_single_calls(rng, monkeypatch):
    """Blocking does not change results, also when special cases mix in."""
    vertices, faces = star()
    on_face = vertices[faces[7]].mean(axis=0)
    points = np.vstack(
        [inside_points("star", rng, 6), vertices[3], on_face, inside_points("star", rng, 5)]
    )
    whole = mean_value_coordinates(vertices, faces, points)
    monkeypatch.setattr(mvc, "_PAIRS_PER_BLOCK", 3 * len(faces))  # 3 points a block
    blocked = mean_value_coordinates(vertices, faces, points)
    singles = np.vstack([mean_value_coordinates(vertices, faces, p[None]) for p in points])
    np.testing.assert_allclose(blocked, whole, rtol=0, atol=1e-14)
    np.testing.assert_allclose(singles, whole, rtol=0, atol=1e-14)


def _random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


@pytest.mark.parametrize("scale", [1e-3, 0.7, 250.0])
def test_similarity_invariance(scale, rng):
    """Rotating, translating and uniformly scaling mesh and points together."""
    vertices, faces = star()
    points = inside_points("star", rng, 20)
    coords = mean_value_coordinates(vertices, faces, points)

    rotation = _random_rotation(rng)
    shift = rng.normal(size=3) * 10.0

    def move(p):
        return scale * p @ rotation.T + shift

    moved = mean_value_coordinates(move(vertices), faces, move(points))
    np.testing.assert_allclose(moved, coords, rtol=0, atol=1e-9)


def test_orientation_does_not_matter(rng):
    vertices, faces = torus()
    points = inside_points("torus", rng, 20)
    outward = mean_value_coordinates(vertices, faces, points)
    inward = mean_value_coordinates(vertices, faces[:, ::-1], points)
    np.testing.assert_allclose(inward, outward, rtol=0, atol=1e-12)


def test_accepts_lists_and_int32_faces():
    vertices, faces = cube()
    points = [[0.1, -0.2, 0.3]]
    coords = mean_value_coordinates(vertices.tolist(), faces.astype(np.int32), points)
    np.testing.assert_allclose(coords @ vertices, points, atol=1e-12)


def test_no_points_gives_empty_rows():
    vertices, faces = cube()
    coords = mean_value_coordinates(vertices, faces, np.zeros((0, 3)))
    assert coords.shape == (0, len(vertices))


def test_docstring_example_runs():
    result = doctest.testmod(mvc, verbose=False)
    assert result.attempted > 0 and result.failed == 0


# ------------------------------------------------------------ bad input ---


def _bad_inputs():
    vertices, faces = cube()
    points = np.zeros((2, 3))
    nan_vertices = vertices.copy()
    nan_vertices[4, 1] = np.nan
    inf_points = points.copy()
    inf_points[1, 2] = np.inf
    past_end = faces.copy()
    past_end[0, 0] = len(vertices) + 22
    negative = faces.copy()
    negative[3, 2] = -1
    n = len(vertices)
    return [
        (
            (vertices[:, :2], faces, points),
            rf"vertices should be an \(n_verts, 3\) float array, got shape \({n}, 2\)",
        ),
        (
            (vertices, faces[:, :2], points),
            r"faces should be an \(n_faces, 3\) integer array, got shape",
        ),
        (
            (vertices, faces + 0.5, points),
            r"faces should be an \(n_faces, 3\) integer array, got dtype float64",
        ),
        (
            (vertices, faces, points[:, :2]),
            r"points should be an \(n_points, 3\) float array, got shape \(2, 2\)",
        ),
        ((vertices, faces, points[0]), r"points.reshape\(1, 3\)"),
        (
            (vertices.astype(str), faces, points),
            r"vertices should be an \(n_verts, 3\) float array, got shape \(\d+, 3\) and dtype <U",
        ),
        (
            (vertices, past_end, points),
            rf"faces index vertices outside 0\.\.{n - 1} \(min 0, max {n + 22}\)",
        ),
        ((vertices, negative, points), rf"faces index vertices outside 0\.\.{n - 1} \(min -1, "),
        ((nan_vertices, faces, points),
         r"vertices contain non-finite coordinates \(NaN or infinity in row 4\)"),
        ((vertices, faces, inf_points),
         r"points contain non-finite coordinates \(NaN or infinity in row 1\)"),
        ((vertices, faces[:0], points), r"faces is empty"),
        (([[0.0, 0.0, 0.0], [1.0, 0.0]], faces, points), r"could not make an array of it"),
    ]


@pytest.mark.parametrize("args, message", _bad_inputs())
def test_bad_input_raises_readable_error(args, message):
    with pytest.raises(ValueError, match=message) as info:
        mean_value_coordinates(*args)
    assert isinstance(info.value, BadInputError)  # the project's user-error class


@pytest.mark.parametrize("eps", [0.0, -1e-9, np.nan, "small"])
def test_bad_eps(eps):
    vertices, faces = cube()
    with pytest.raises(ValueError, match="eps should be a positive number"):
        mean_value_coordinates(vertices, faces, np.zeros((1, 3)), eps=eps)
