"""Scan-side pairing of harmonic weights (``pairing="scan"``) and its compatible projection."""

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.geometry import triangle_normals, vertex_normals
from scapekit.rig import barycentric_weights, closest_triangle_barycentrics, harmonic_weights
from scapekit.rig.harmonic import SOURCE_BARYCENTRIC, SOURCE_BOUNDARY, SOURCE_HARMONIC, compatible_projection


def _check_valid(weights, n_verts, n_joints):
    assert weights.shape == (n_verts, n_joints)
    assert np.all(np.isfinite(weights))
    assert weights.min() >= 0.0 and weights.max() <= 1.0
    assert np.allclose(weights.sum(axis=1), 1.0, atol=1e-12)


def _sheet(n, size):
    """A flat square of n × n vertices in the plane z = 0, facing +z."""
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, n), np.linspace(-size / 2, size / 2, n))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    F = np.concatenate([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)])
    return trimesh.Trimesh(V, F, process=False)


@pytest.fixture(scope="module")
def body(template):
    skeleton = template.skeleton("game_engine")
    return template.vertices, template.faces, skeleton.weights.toarray()


@pytest.fixture(scope="module")
def noisy_scan(body):
    V, F, W = body
    Vs, Fs = trimesh.remesh.subdivide(V, F)
    noise = np.random.default_rng(1).normal(scale=0.0005, size=len(Vs))
    return Vs + noise[:, None] * vertex_normals(Vs, Fs), Fs


def test_projection_is_the_closest_compatible_point(body, rng):
    """Against brute force over every triangle of a small mesh."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    points = rng.normal(size=(300, 3)) * 0.8
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    face, bary, dist = compatible_projection(points, normals, V, F, max_distance=10.0,
                                             n_candidates=len(F))
    ok = triangle_normals(V, F) @ normals.T >= np.cos(np.radians(60.0))  # (n_faces, n)
    for i in range(len(points)):
        sub = np.flatnonzero(ok[:, i])
        if len(sub) == 0:
            assert face[i] == -1
            continue
        _, _, d = closest_triangle_barycentrics(points[i:i + 1], V, F[sub])
        assert face[i] in sub and np.isclose(dist[i], d[0], atol=1e-12)
        assert np.isclose(np.linalg.norm(bary[i] @ V[F[face[i]]] - points[i]), dist[i], atol=1e-12)
        assert np.isclose(bary[i].sum(), 1.0) and bary[i].min() >= 0


def test_projection_is_the_closest_point_where_that_is_compatible(body, noisy_scan):
    V, F, _ = body
    Vs, Fs = noisy_scan
    Ns = vertex_normals(Vs, Fs)
    face, bary, dist = compatible_projection(Vs, Ns, V, F)
    f0, b0, d0 = closest_triangle_barycentrics(Vs, V, F)
    compatible = np.einsum("ij,ij->i", Ns, triangle_normals(V, F)[f0]) >= np.cos(np.radians(60.0))
    assert compatible.mean() > 0.9
    assert np.array_equal(face[compatible], f0[compatible])
    assert np.allclose(bary[compatible], b0[compatible]) and np.allclose(dist[compatible], d0[compatible])
    # elsewhere the compatible point is farther than the closest, and still compatible
    other = ~compatible & (face >= 0)
    assert other.any() and np.all(dist[other] >= d0[other] - 1e-12)
    cos = np.einsum("ij,ij->i", Ns[other], triangle_normals(V, F)[face[other]])
    assert np.all(cos >= np.cos(np.radians(60.0)) - 1e-9)
    assert np.all(dist[face >= 0] <= 0.05) and np.all(np.isinf(dist[face < 0]))


def test_scan_pairing_on_a_subdivided_template(body):
    """A scan on M' itself: every vertex is paired and its weights are the barycentric ones."""
    V, F, W = body
    Vs, Fs, attrs = trimesh.remesh.subdivide(V, F, vertex_attributes={"w": W})
    result = harmonic_weights(Vs, Fs, V, F, W, pairing="scan")
    _check_valid(result.weights, len(Vs), W.shape[1])
    assert np.all(result.source == SOURCE_BOUNDARY) and result.report["pairing"] == "scan"
    assert result.report["n_pairs"] == len(Vs) == result.report["n_boundary"]
    assert np.abs(result.weights - attrs["w"]).max() < 1e-8
    assert np.abs(result.weights - barycentric_weights(Vs, V, F, W)).max() < 1e-8


def test_scan_pairing_takes_the_facing_surface():
    """Two sheets 4 cm apart facing each other (the insides of two thighs), one bone each.
    A finer scan of the lower sheet, lifted 22.5 mm (nearer the upper sheet), keeps the lower
    bone, where the closest point (barycentric) takes the upper sheet's."""
    lower = _sheet(9, 0.3)
    upper = lower.copy()
    upper.vertices[:, 2] = 0.04
    upper.invert()  # faces down, towards the lower sheet
    V = np.concatenate([lower.vertices, upper.vertices])
    F = np.concatenate([lower.faces, upper.faces + len(lower.vertices)])
    W = np.zeros((len(V), 2))
    W[: len(lower.vertices), 0] = 1
    W[len(lower.vertices):, 1] = 1
    scan = _sheet(33, 0.3)
    Vs, Fs = np.asarray(scan.vertices) + [0, 0, 0.0225], np.asarray(scan.faces)
    assert np.all(barycentric_weights(Vs, V, F, W)[:, 1] == 1)  # the closest point is the wrong sheet
    result = harmonic_weights(Vs, Fs, V, F, W, pairing="scan")
    assert np.allclose(result.weights[:, 0], 1.0)
    assert np.all(result.source == SOURCE_BOUNDARY)


def test_scan_pairing_fills_what_M_does_not_explain(body):
    """A patch of the scan turned inside out (its normals face into the body) has no
    compatible point, so the Laplace solve fills it from the surface around it; a far island
    stays barycentric."""
    V, F, W = body
    Vs, Fs = trimesh.remesh.subdivide(V, F)
    # turn a patch of the back inside out (normals reversed), so it pairs with nothing nearby
    centre = np.argmax(Vs[:, 2] * (np.abs(Vs[:, 1] - 1.2) < 0.05) * -1)
    patch = np.linalg.norm(Vs - Vs[centre], axis=1) < 0.03
    inner = np.all(patch[Fs], axis=1)
    Fp = Fs.copy()
    Fp[inner] = Fp[inner][:, ::-1]
    far = np.array([[3.0, 0, 0], [3.1, 0, 0], [3.0, 0.1, 0]])
    Vm = np.concatenate([Vs, far])
    Fm = np.concatenate([Fp, [[len(Vs), len(Vs) + 1, len(Vs) + 2]]])
    result = harmonic_weights(Vm, Fm, V, F, W, pairing="scan")
    _check_valid(result.weights, len(Vm), W.shape[1])
    filled = result.source == SOURCE_HARMONIC
    assert filled.sum() > 10 and np.all(patch[filled[: len(Vs)]])
    assert np.all(result.source[len(Vs):] == SOURCE_BARYCENTRIC)
    # the filled patch takes the weights around it: the body's own there, near enough
    truth = barycentric_weights(Vm[: len(Vs)], V, F, W)
    assert (0.5 * np.abs(result.weights[: len(Vs)] - truth).sum(axis=1))[filled[: len(Vs)]].max() < 0.1


def test_bad_pairing_is_refused(body):
    V, F, W = body
    with pytest.raises(BadInputError, match="pairing"):
        harmonic_weights(V, F, V, F, W, pairing="closest")
