"""Rig transfer (§5.2): eq. 6 joints, eq. 7 harmonic weights, the barycentric baseline.

The "fitted model" M' is the template itself (the fitter is too slow for unit tests); scans
are the template, its subdivisions (same surface, 4× the vertices), noisy copies and meshes
with the defects real scans have.
"""

import time

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import Delaunay
from scipy.spatial.transform import Rotation

from scapekit.errors import BadInputError
from scapekit.geometry import cotangent_laplacian, mean_value_coordinates, vertex_areas, vertex_normals
from scapekit.rig import (
    HarmonicSolver,
    barycentric_weights,
    closest_triangle_barycentrics,
    compatible_boundary,
    harmonic_weights,
    transfer_joint_coordinates,
)


@pytest.fixture(scope="module")
def rig(template):
    skeleton = template.skeleton("game_engine")
    heads = skeleton.heads(template.points)
    coords = mean_value_coordinates(template.vertices, template.faces, heads)
    return {"V": template.vertices, "F": template.faces, "W": skeleton.weights.toarray(),
            "heads": heads, "coords": coords}


def _subdivide(V, F, W, times=1):
    """Loop-free midpoint subdivision; the true weights are the linear interpolation."""
    for _ in range(times):
        V, F, attrs = trimesh.remesh.subdivide(V, F, vertex_attributes={"w": W})
        W = attrs["w"]
    return V, F, W


@pytest.fixture(scope="module")
def subdivided(rig):
    return _subdivide(rig["V"], rig["F"], rig["W"])


def _half_l1(a, b):
    return 0.5 * np.abs(a - b).sum(axis=1)


def _dirichlet(V, F, W):
    L = cotangent_laplacian(V, F)
    return float(np.einsum("vj,vj->", W, L @ W))


# --- closest triangle ----------------------------------------------------------------------

def test_barycentrics_reconstruct_closest_point(rig, rng):
    V, F = rig["V"], rig["F"]
    points = V[rng.choice(len(V), 500)] + rng.normal(scale=0.01, size=(500, 3))
    face, bary, dist = closest_triangle_barycentrics(points, V, F)
    assert np.all(bary >= 0) and np.allclose(bary.sum(axis=1), 1.0, atol=1e-14)
    closest = np.einsum("nk,nkd->nd", bary, V[F[face]])
    assert np.allclose(np.linalg.norm(points - closest, axis=1), dist, atol=1e-9)
    # at the mesh's own vertices the coordinates are a corner indicator
    face, bary, dist = closest_triangle_barycentrics(V, V, F)
    assert np.all(dist < 1e-12)
    assert np.all(F[face, np.argmax(bary, axis=1)] == np.arange(len(V)))
    assert np.allclose(bary.max(axis=1), 1.0, atol=1e-9)


# --- eq. 6: joints --------------------------------------------------------------------------

def test_joint_coordinates_on_the_template_give_the_mvc_joints(rig):
    V, F = rig["V"], rig["F"]
    coords = transfer_joint_coordinates(V, F, V, F, rig["coords"])
    assert coords.shape == (len(rig["heads"]), len(V))
    assert np.allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    # scan = model: the density reading of eq. 6 is the identity on the coordinates
    assert np.abs(coords @ V - rig["heads"]).max() < 1e-6


def test_paper_area_weighting_is_eq6_as_printed(rig):
    """Eq. 6 literally: on scan = model, m(z_i) ∝ A(v_i) m(v_i); it moves joints (printed)."""
    V, F = rig["V"], rig["F"]
    coords = transfer_joint_coordinates(V, F, V, F, rig["coords"], area_weighting="paper")
    expected = rig["coords"] * vertex_areas(V, F)[None]
    assert np.allclose(coords, expected / expected.sum(axis=1, keepdims=True), atol=1e-12)
    err = np.linalg.norm(coords @ V - rig["heads"], axis=1)
    print(f"\neq. 6 as printed, scan = template: joint error max {1e3 * err.max():.1f} mm "
          f"(joint {err.argmax()}), median {1e3 * np.median(err):.1f} mm")


def test_joint_coordinates_on_a_subdivided_scan(rig, subdivided):
    """Same surface, 4× the vertices: joints within 2 mm of the MVC joints (measured 1.2 mm).

    The residual is the linear interpolation of each joint's coordinate density across
    model triangles, largest at fingers, whose coordinates concentrate on a few vertices.
    """
    Vs, Fs, _ = subdivided
    coords = transfer_joint_coordinates(Vs, Fs, rig["V"], rig["F"], rig["coords"])
    assert np.allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    err = np.linalg.norm(coords @ Vs - rig["heads"], axis=1)
    assert err.max() < 2e-3


def test_joints_follow_the_scan(rig, subdivided):
    Vs, Fs, _ = subdivided
    V, F, model_coords = rig["V"], rig["F"], rig["coords"]
    coords = transfer_joint_coordinates(Vs, Fs, V, F, model_coords)
    joints = coords @ Vs
    shift = np.array([0.3, -1.2, 2.5])
    # one product re-places the skeleton: exact translation
    assert np.allclose(coords @ (Vs + shift), joints + shift, atol=1e-12)
    # a similarity of scan and model together leaves the coordinates unchanged
    R = Rotation.from_rotvec([0.2, -0.4, 0.7]).as_matrix()
    s = 1.7
    moved = transfer_joint_coordinates(s * Vs @ R.T + shift, Fs, s * V @ R.T + shift, F, model_coords)
    assert np.allclose(moved, coords, atol=1e-9)
    assert np.allclose(moved @ (s * Vs @ R.T + shift), s * joints @ R.T + shift, atol=1e-9)
    # a scan scaled about the origin scales its joints
    assert np.allclose(coords @ (s * Vs), s * joints, atol=1e-12)


def test_joint_coordinates_of_a_point_cloud(rig):
    V, F = rig["V"], rig["F"]
    coords = transfer_joint_coordinates(V, None, V, F, rig["coords"])
    assert np.allclose(coords.sum(axis=1), 1.0, atol=1e-12)
    with pytest.raises(BadInputError, match="area_weighting"):
        transfer_joint_coordinates(V, F, V, F, rig["coords"], area_weighting="bogus")
    with pytest.raises(BadInputError, match="model_coords"):
        transfer_joint_coordinates(V, F, V, F, rig["coords"][:, :10])


# --- barycentric baseline -------------------------------------------------------------------

def test_barycentric_weights_reproduce_the_model(rig, subdivided):
    V, F, W = rig["V"], rig["F"], rig["W"]
    assert np.abs(barycentric_weights(V, V, F, sp.csr_matrix(W)) - W).max() < 1e-9
    Vs, _, Ws = subdivided  # midpoints lie on model edges: exact linear interpolation
    bary = barycentric_weights(Vs, V, F, W)
    assert np.allclose(bary.sum(axis=1), 1.0, atol=1e-12) and bary.min() >= 0
    assert np.abs(bary - Ws).max() < 1e-9


# --- eq. 7: harmonic weights ----------------------------------------------------------------

def _check_valid(weights, n_verts, n_joints):
    assert weights.shape == (n_verts, n_joints)
    assert np.all(np.isfinite(weights))
    assert weights.min() >= 0.0 and weights.max() <= 1.0
    assert np.allclose(weights.sum(axis=1), 1.0, atol=1e-12)


def test_harmonic_solver_reproduces_linear_functions_on_a_plane(rng):
    """Cotangent-harmonic functions on a planar mesh include the linear ones (any triangulation)."""
    n = 12
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    interior = (V[:, 0] > 0) & (V[:, 0] < 1) & (V[:, 1] > 0) & (V[:, 1] < 1)
    V[interior, :2] += rng.uniform(-0.02, 0.02, size=(interior.sum(), 2))
    F = Delaunay(V[:, :2]).simplices
    boundary = np.flatnonzero(~interior)
    linear = np.stack([V[:, 0], 2 * V[:, 1] - V[:, 0], np.ones(len(V))], axis=1)
    for which in ("cholespy", "splu"):
        solver = HarmonicSolver(V, F, boundary, factorization=which)
        assert solver.factorization == which
        h = solver.solve(linear[boundary])
        assert np.abs(h - linear).max() < 1e-6


def test_factorizations_agree(rig, rng):
    V, F = rig["V"], rig["F"]
    boundary = rng.choice(len(V), len(V) // 3, replace=False)
    values = rng.uniform(size=(len(boundary), 4))
    a = HarmonicSolver(V, F, boundary, factorization="cholespy").solve(values)
    b = HarmonicSolver(V, F, boundary, factorization="splu").solve(values)
    assert np.abs(a - b).max() < 1e-8
    assert np.allclose(a[boundary], values, atol=0)


def test_harmonic_weights_on_a_subdivided_template(rig, subdivided):
    V, F, W = rig["V"], rig["F"], rig["W"]
    Vs, Fs, Ws = subdivided
    t0 = time.perf_counter()
    result = harmonic_weights(Vs, Fs, V, F, W)
    seconds = time.perf_counter() - t0
    _check_valid(result.weights, len(Vs), W.shape[1])
    # every model vertex pairs with itself (subdivision keeps the old vertices first)
    assert np.array_equal(result.boundary, np.arange(len(V)))
    assert np.abs(result.weights[: len(V)] - W).max() < 1e-8
    assert np.all(result.source[: len(V)] == 0) and np.all(result.source[len(V):] == 1)
    error = _half_l1(result.weights, Ws).mean()
    assert error < 0.05
    r = result.report
    assert r["n_boundary"] == len(V) and r["n_islands_without_boundary"] == 0
    print(f"\nharmonic weights, {len(Vs)} scan vertices: {seconds:.2f} s "
          f"({r['factorization']}: factor {r['factor_seconds']:.2f} s, factor + solve "
          f"{r['solve_seconds']:.2f} s); mean ½L1 vs linear interpolation {error:.4f}")


def test_harmonic_weights_are_smoother_than_barycentric_on_a_noisy_scan(rig, subdivided):
    V, F, W = rig["V"], rig["F"], rig["W"]
    Vs, Fs, Ws = subdivided
    noise = np.random.default_rng(1).normal(scale=0.002, size=len(Vs))
    noisy = Vs + noise[:, None] * vertex_normals(Vs, Fs)
    result = harmonic_weights(noisy, Fs, V, F, W)
    bary = barycentric_weights(noisy, V, F, W)
    _check_valid(result.weights, len(Vs), W.shape[1])
    _check_valid(bary, len(Vs), W.shape[1])
    assert _half_l1(result.weights, Ws).mean() < 0.05
    e_harm, e_bary = _dirichlet(noisy, Fs, result.weights), _dirichlet(noisy, Fs, bary)
    print(f"\nDirichlet energy on a 2 mm-noise scan: harmonic {e_harm:.1f}, barycentric {e_bary:.1f}")
    assert e_harm < e_bary
    # boundary values are the mean weights of the model vertices paired with each scan vertex
    model_index, scan_index = compatible_boundary(noisy, vertex_normals(noisy, Fs), V,
                                                  vertex_normals(V, F))
    assert np.array_equal(np.unique(scan_index), result.boundary)
    sums = np.zeros((len(Vs), W.shape[1]))
    np.add.at(sums, scan_index, W[model_index])
    counts = np.bincount(scan_index, minlength=len(Vs))
    expected = sums[result.boundary] / counts[result.boundary, None]
    assert np.abs(result.boundary_values - expected).max() < 1e-12
    assert np.abs(result.weights[result.boundary] - expected).max() < 1e-8


def test_harmonic_weights_average_model_vertices_sharing_a_scan_vertex(rig):
    """A scan coarser than the model: many model vertices per scan vertex."""
    V, F, W = rig["V"], rig["F"], rig["W"]
    coarse = trimesh.Trimesh(V, F, process=False)
    # merge vertices on a 3 cm grid: a low-resolution scan of the same body
    key = np.round(V / 0.03).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    Vc = np.zeros((len(first), 3))
    np.add.at(Vc, inverse, V)
    Vc /= np.bincount(inverse)[:, None]
    Fc = inverse[coarse.faces]
    Fc = Fc[(Fc[:, 0] != Fc[:, 1]) & (Fc[:, 1] != Fc[:, 2]) & (Fc[:, 2] != Fc[:, 0])]
    result = harmonic_weights(Vc, Fc, V, F, W)
    _check_valid(result.weights, len(Vc), W.shape[1])
    model_index, scan_index = compatible_boundary(Vc, vertex_normals(Vc, Fc), V, vertex_normals(V, F))
    counts = np.bincount(scan_index, minlength=len(Vc))
    assert counts.max() > 1  # the averaging is exercised
    shared = np.flatnonzero(counts > 1)[0]
    assert np.allclose(result.weights[shared], W[model_index[scan_index == shared]].mean(axis=0),
                       atol=1e-8)


def test_harmonic_weights_survive_a_messy_scan(rig):
    """Loose islands, duplicate vertices, non-manifold edges, zero-area faces, a lone vertex."""
    V, F, W = rig["V"], rig["F"], rig["W"]
    n = len(V)
    parts_v, parts_f = [V], [F]

    def add(verts, faces):
        offset = sum(len(p) for p in parts_v)
        parts_v.append(np.asarray(verts, float))
        parts_f.append(np.asarray(faces) + offset)

    # three loose triangles 3 m away (a plinth, floating noise): no model vertex near
    for k in range(3):
        add(np.array([[3.0 + k, 0, 0], [3.1 + k, 0, 0], [3.0 + k, 0.1, 0]]), [[0, 1, 2]])
    # a duplicate-vertex island: 200 template faces copied with their own (unwelded) vertices
    island = F[:200]
    used, local = np.unique(island, return_inverse=True)
    add(V[used], local.reshape(-1, 3))
    # a non-manifold edge: a third triangle on a template edge, with a new vertex
    a, b = F[5000, 0], F[5000, 1]
    tip = len(np.concatenate(parts_v))
    parts_v.append((V[[a]] + V[[b]]) / 2 + [0.0, 0.0, 0.01])
    parts_f.append(np.array([[a, b, tip]]))
    # zero-area faces: a repeated index and three collinear points
    parts_f.append(np.array([[F[10, 0], F[10, 0], F[10, 1]]]))
    add(np.array([[0.0, 1.0, 0.5], [0.01, 1.0, 0.5], [0.02, 1.0, 0.5]]), [[0, 1, 2]])
    # a vertex no face uses
    parts_v.append(np.array([[0.0, 1.0, -2.0]]))
    Vm, Fm = np.concatenate(parts_v), np.concatenate(parts_f)

    result = harmonic_weights(Vm, Fm, V, F, W)
    _check_valid(result.weights, len(Vm), W.shape[1])
    r = result.report
    assert r["n_degenerate_faces"] >= 2
    assert r["n_islands_without_boundary"] >= 5  # 3 loose triangles, the collinear ones, the lone vertex
    far = np.arange(n, n + 9)
    assert np.all(result.source[far] == 2)
    assert np.allclose(result.weights[far], barycentric_weights(Vm[far], V, F, W), atol=1e-12)
    assert result.source[-1] == 2
    # the body itself is unharmed: it is the template, every vertex is its own boundary
    assert np.abs(result.weights[:n] - W).max() < 1e-8


def test_harmonic_weights_reject_bad_input(rig):
    V, F, W = rig["V"], rig["F"], rig["W"]
    with pytest.raises(BadInputError, match="model_weights"):
        harmonic_weights(V, F, V, F, W[:-1])
    with pytest.raises(BadInputError, match="scan_vertices"):
        harmonic_weights(V[:, :2], F, V, F, W)
    with pytest.raises(BadInputError, match="scan_faces"):
        harmonic_weights(V, F + len(V), V, F, W)



def test_a_joint_outside_the_body_stands_on_the_floor_under_its_child(model):
    """The game_engine Root (on the floor between the heels: its coordinates on M' sum to 8.5
    in absolute value) is placed at the pelvis, moved by the rest offset turned to the fit's
    heading — not by the body's lean — and down to the scan's floor; the other joints keep eq. 6."""
    from types import SimpleNamespace

    from scapekit.rig.stage import OUTSIDE_L1, outside_joint_coordinates
    from scapekit.rig.transfer import transfer_joint_coordinates

    names = list(model.bone_names)
    root, pelvis = names.index("Root"), names.index("pelvis")
    R = np.asarray(model.joint_regressor)
    assert np.abs(R[root]).sum() > OUTSIDE_L1 and (np.abs(np.delete(R, root, axis=0)).sum(axis=1) < OUTSIDE_L1).all()
    yaw, lean = np.radians(60.0), np.radians(8.0)
    heading = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    tilt = np.array([[1, 0, 0], [0, np.cos(lean), -np.sin(lean)], [0, np.sin(lean), np.cos(lean)]])
    V = np.asarray(model.body()) @ heading.T + [0.3, 0.05, -0.2]
    coords = transfer_joint_coordinates(V, model.faces, V, model.faces, model.joint_regressor)
    offset = np.zeros((len(names), 3))
    fit = SimpleNamespace(joints=coords @ V, rotation=heading @ tilt, scale=1.1)
    before = coords.copy()
    new_coords, new_offset = outside_joint_coordinates(coords, offset, fit, model, V)
    assert np.array_equal(coords, before) and not offset.any()                  # its inputs are left as they were
    joints = new_coords @ V + new_offset
    rest = model.joints(np.zeros(model.n_components))
    expected = joints[pelvis] + 1.1 * heading @ (rest[root] - rest[pelvis])
    assert np.isclose(joints[root, 1], V[:, 1].min())
    assert np.allclose(joints[root, [0, 2]], expected[[0, 2]], atol=1e-9)
    assert np.array_equal(new_coords[root], coords[pelvis])
    others = np.arange(len(names)) != root
    assert np.allclose(joints[others], (coords @ V)[others])
