"""The measurement definitions on shapes with known answers (issue 15 item 5), then on bodies.

Cylinders and elliptic prisms for girths and volume, a closed mesh's volume against its
analytic value, a box person for stature on a tilted, noisy, holed scan; then the ISO set on
the template: units, scaling, arms kept out of girths, holes closed by a fitted body, the fast
reading against the reading from scratch, and the refusals.
"""

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.reshape import (DEFAULT_DENSITY, ISO_MEASUREMENTS, BodyMeasurer, landmarks_on_scan, measure,
                              resolve_name, template_face_parts, template_landmarks, unit_of)
from scapekit.reshape.girths import (boundary_edges, convex_girth, crown_height, enclosed_volume, floor_plane,
                                     hull_2d, hull_contains, plane_section, section_loops, stature)

UP = np.array([0.0, 1.0, 0.0])


def _prism(a, b, height, n=256):
    """An upright closed prism over the ellipse x²/a² + z²/b² = 1 (a cylinder when a = b),
    its base on y = 0, wound outward."""
    angle = 2 * np.pi * np.arange(n) / n
    ring = np.stack([a * np.cos(angle), np.zeros(n), -b * np.sin(angle)], axis=1)
    V = np.concatenate([ring, ring + [0, height, 0], [[0, 0, 0], [0, height, 0]]])
    k = np.arange(n)
    k1 = (k + 1) % n
    side = np.concatenate([np.stack([k, k1, n + k1], 1), np.stack([k, n + k1, n + k], 1)])
    bottom = np.stack([np.full(n, 2 * n), k1, k], 1)
    top = np.stack([np.full(n, 2 * n + 1), n + k, n + k1], 1)
    return V, np.concatenate([side, bottom, top])


def _polygon_perimeter(a, b, n):
    angle = 2 * np.pi * np.arange(n + 1) / n
    p = np.stack([a * np.cos(angle), b * np.sin(angle)], axis=1)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


# ---------------------------------------------------------------------------- known shapes
def test_cylinder_girth_and_volume_are_the_polygons():
    r, h, n = 0.15, 1.2, 128
    V, F = _prism(r, r, h, n)
    assert len(boundary_edges(F)) == 0
    for level in (0.1, 0.6, 1.1):
        section = plane_section(V, F, [0, level, 0], UP)
        assert convex_girth(section, UP) == pytest.approx(2 * n * r * np.sin(np.pi / n), rel=1e-12)
    assert convex_girth(plane_section(V, F, [0, 0.5, 0], UP), UP) == pytest.approx(2 * np.pi * r, rel=1e-3)
    area = 0.5 * n * r * r * np.sin(2 * np.pi / n)
    assert enclosed_volume(V, F) == pytest.approx(area * h, rel=1e-12)
    assert enclosed_volume(V + 7.0, F) == pytest.approx(area * h, rel=1e-12)   # wherever it is
    assert enclosed_volume(V, F[:, ::-1]) == pytest.approx(-area * h, rel=1e-12)  # wound inward


def test_elliptic_prism_girth_is_the_ellipse_perimeter():
    a, b, h, n = 0.16, 0.11, 0.8, 512
    V, F = _prism(a, b, h, n)
    girth = convex_girth(plane_section(V, F, [0, 0.4, 0], UP), UP)
    assert girth == pytest.approx(_polygon_perimeter(a, b, n), rel=1e-12)
    lam = ((a - b) / (a + b)) ** 2                                    # Ramanujan's second formula
    ramanujan = np.pi * (a + b) * (1 + 3 * lam / (10 + np.sqrt(4 - 3 * lam)))
    assert girth == pytest.approx(ramanujan, rel=1e-4)
    assert enclosed_volume(V, F) == pytest.approx(0.5 * n * a * b * np.sin(2 * np.pi / n) * h, rel=1e-12)
    # a tilted plane (15°) through the prism reads its slanted, longer ellipse
    tilt = np.radians(15)
    normal = np.array([np.sin(tilt), np.cos(tilt), 0.0])
    slanted = convex_girth(plane_section(V, F, [0, 0.4, 0], normal), normal)
    assert slanted == pytest.approx(_polygon_perimeter(a / np.cos(tilt), b, n), rel=2e-3)


def test_a_tape_spans_concavities_and_skips_what_it_is_not_given():
    """Two cylinders side by side: the tape around both reads their convex hull; cut one
    alone by face subset and the tape reads one."""
    r, n = 0.06, 64
    V1, F1 = _prism(r, r, 1.0, n)
    V2, F2 = V1 + [0.2, 0, 0], F1 + len(V1)
    V, F = np.concatenate([V1, V2]), np.concatenate([F1, F2])
    both = convex_girth(plane_section(V, F, [0, 0.5, 0], UP), UP)
    assert both == pytest.approx(2 * n * r * np.sin(np.pi / n) + 2 * 0.2, rel=1e-3)
    one = convex_girth(plane_section(V, F, [0, 0.5, 0], UP, subset=np.arange(len(F1))), UP)
    assert one == pytest.approx(2 * n * r * np.sin(np.pi / n), rel=1e-12)


def test_the_compiled_hull_is_qhulls(rng):
    """hull_2d (written out for the slider) against scipy's qhull: the same vertices, the same
    perimeter, on random clouds, a grid with collinear points, and a line (the tape doubles back)."""
    from scipy.spatial import ConvexHull

    clouds = [rng.normal(size=(n, 2)) for n in (3, 4, 10, 300)]
    clouds.append(np.stack(np.meshgrid(np.arange(5.0), np.arange(4.0)), -1).reshape(-1, 2))
    for P in clouds:
        qh = ConvexHull(P)
        ours = hull_2d(P)
        assert sorted(ours.tolist()) == sorted(qh.vertices.tolist())
        Q = P[ours]
        signed = np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1]) / 2
        assert signed == pytest.approx(qh.volume, rel=1e-12)                # counter-clockwise
        assert convex_girth(np.c_[P[:, 0], np.zeros(len(P)), P[:, 1]], UP) == pytest.approx(qh.area, rel=1e-12)
        inner = rng.uniform(P.min(0), P.max(0), size=(200, 2))
        inside = (inner @ qh.equations[:, :2].T + qh.equations[:, 2] <= 1e-9).all(axis=1)
        assert np.array_equal(hull_contains(Q, inner), inside)
    line = np.c_[np.linspace(0, 0.3, 7), np.zeros(7), np.zeros(7)]
    assert convex_girth(line, UP) == pytest.approx(0.6)


def test_section_loops_separate_the_pieces_a_plane_cuts():
    """Two cylinders apart: the plane cuts two loops, one each; a ring with a hole
    (one face removed) is one open piece."""
    n = 48
    V1, F1 = _prism(0.05, 0.05, 1.0, n)
    V, F = np.concatenate([V1, V1 + [0.3, 0, 0]]), np.concatenate([F1, F1 + len(V1)])
    from scapekit.reshape.girths import _section

    ends, keys = _section(V, F, np.array([0, 0.5, 0]), UP, keys=True)
    label = section_loops(keys)
    assert sorted(np.bincount(label).tolist()) == [2 * n, 2 * n]                 # two triangles a side
    assert np.ptp(ends[label == label[0]][:, :, 0]) < 0.11                    # one cylinder each
    ends, keys = _section(V1, np.delete(F1, 0, axis=0), np.array([0, 0.5, 0]), UP, keys=True)
    assert np.bincount(section_loops(keys)).tolist() == [2 * n - 1]


def test_closed_mesh_volume_against_the_analytic_value():
    box = trimesh.creation.box([0.3, 1.7, 0.2])
    assert enclosed_volume(box.vertices, box.faces) == pytest.approx(0.3 * 1.7 * 0.2, rel=1e-12)
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.12)
    assert enclosed_volume(sphere.vertices, sphere.faces) == pytest.approx(4 / 3 * np.pi * 0.12**3, rel=2e-3)


def _box_person(rng, *, tilt_deg=(6.0, -4.0), noise_mm=1.0, holes=3, lift_foot=0.0):
    """Feet, legs, torso, arms and head as boxes, meshed finely (~1 cm), each wound outward; a
    known stature of 1.75 m from the soles (y = 0) to the top of the head. Then tilted, noise
    along the normals, holes (none on the head or the soles)."""
    pieces = []

    def box(size, centre):
        b = trimesh.creation.box(size)
        b.apply_translation(centre)
        V, F = b.vertices, b.faces
        for _ in range(5):
            V, F = trimesh.remesh.subdivide(V, F)
        pieces.append((V, F))

    box([0.10, 0.06, 0.26], [-0.10, 0.03 + lift_foot, 0.05])          # feet
    box([0.10, 0.06, 0.26], [0.10, 0.03, 0.05])
    box([0.12, 0.80, 0.12], [-0.10, 0.46, 0.0])                        # legs (overlapping the feet)
    box([0.12, 0.80, 0.12], [0.10, 0.46, 0.0])
    box([0.40, 0.62, 0.22], [0.0, 1.15, 0.0])                          # torso
    box([0.10, 0.60, 0.10], [-0.27, 1.13, 0.0])                        # arms
    box([0.10, 0.60, 0.10], [0.27, 1.13, 0.0])
    box([0.18, 0.25, 0.20], [0.0, 1.625, 0.0])                         # head: top at 1.75
    offset, Vs, Fs = 0, [], []
    for V, F in pieces:
        Vs.append(V)
        Fs.append(F + offset)
        offset += len(V)
    V, F = np.concatenate(Vs), np.concatenate(Fs)
    from scapekit.geometry import vertex_normals

    N = vertex_normals(V, F)
    V = V + N * rng.normal(0.0, noise_mm * 1e-3, (len(V), 1))
    centroids = V[F].mean(axis=1)
    keep = np.ones(len(F), bool)
    for centre in ([0.0, 1.0, 0.11], [0.2, 1.3, 0.0], [0.10, 0.5, 0.06])[:holes]:
        keep &= np.linalg.norm(centroids - centre, axis=1) > 0.04
    F = F[keep]
    ax, az = np.radians(tilt_deg)
    Rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    Rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    R = Rz @ Rx
    return V @ R.T + [0.3, 0.02, -0.1], F, R @ UP


def test_stature_of_a_tilted_noisy_holed_box_person(rng):
    V, F, body_up = _box_person(rng)
    assert len(boundary_edges(F)) > 0                                  # holed
    normal, offset, info = floor_plane(V, up=UP)
    assert info["leaning"] and np.degrees(np.arccos(normal @ body_up)) < 0.5
    assert stature(V, F) == pytest.approx(1.75, abs=0.0025)       # the bench's budget is 3 mm
    # the plain vertical extent is what a tilt and the noise make it: not the stature
    assert abs(np.ptp(V[:, 1]) - 1.75) > 0.003


def test_a_lifted_foot_does_not_tilt_the_floor(rng):
    """Upright, one foot 3 cm off the ground: the floor stays level under the standing foot."""
    V, F, _ = _box_person(rng, tilt_deg=(0.0, 0.0), lift_foot=0.03, holes=0)
    normal, offset, info = floor_plane(V, up=UP)
    assert not info["leaning"] and normal @ UP == pytest.approx(1.0)
    assert stature(V, F) == pytest.approx(1.75, abs=0.0025)            # from the standing foot


def test_crown_and_floor_are_denoised(rng):
    """A noisy sphere standing on its pole: its height is its diameter, not the noise's extremes."""
    s = trimesh.creation.icosphere(subdivisions=6, radius=0.1)
    V = s.vertices + s.vertex_normals * rng.normal(0, 1e-3, (len(s.vertices), 1))
    n, offset, _ = floor_plane(V, up=UP, normals=s.vertex_normals)
    assert offset == pytest.approx(-0.1, abs=5e-4)
    assert crown_height(V, n, offset, normals=s.vertex_normals) == pytest.approx(0.2, abs=1e-3)
    assert np.ptp(V[:, 1]) > 0.2 + 3e-3                                 # what the extremes read


# ---------------------------------------------------------------------------- bodies
@pytest.fixture(scope="module")
def template_iso(template):
    return measure(template.vertices, faces=template.faces)


def test_the_template_measures_plausibly(template, template_iso):
    m = template_iso
    assert tuple(m) == ISO_MEASUREMENTS and not m.notes
    assert m["stature"] == pytest.approx(100 * np.ptp(template.vertices[:, 1]), abs=0.2)
    assert m["mass"] == pytest.approx(m.volume_l * DEFAULT_DENSITY / 1000.0)
    assert m["bmi"] == pytest.approx(m["mass"] / (m["stature"] / 100) ** 2)
    mesh = trimesh.Trimesh(template.vertices, template.faces, process=False)
    assert m.volume_l == pytest.approx(1000 * mesh.volume, rel=1e-9)
    ranges = {"mass": (40, 90), "bmi": (15, 30), "chest_girth": (70, 130), "waist_girth": (55, 110),
              "hip_girth": (80, 130), "thigh_girth": (40, 75), "upper_arm_girth": (20, 40), "neck_girth": (28, 45),
              "inseam": (65, 90), "arm_length": (45, 65), "shoulder_breadth": (25, 45)}
    for name, (low, high) in ranges.items():
        assert low < m[name] < high, (name, m[name])
    assert m["waist_girth"] < m["chest_girth"] < m["hip_girth"] + 10
    assert unit_of("stature") == "cm" and unit_of("mass") == "kg" and unit_of("bmi") == "kg/m²"


def test_scaling_scales_lengths_and_cubes_mass(template, template_iso):
    s = 1.08
    m = measure(s * template.vertices + [0.2, 0.0, -1.0], faces=template.faces)
    for name in ISO_MEASUREMENTS:
        if name == "thigh_girth":
            continue                                      # taken a fixed 2.5 cm below the crotch
        power = {"mass": 3, "bmi": 1}.get(name, 1)
        assert m[name] == pytest.approx(s**power * template_iso[name], rel=3e-3), name


def test_arms_are_kept_out_of_the_girths(template, template_iso):
    parts = template_face_parts()
    arm_vertices = np.unique(template.faces[np.isin(parts, [2, 3])])
    V = template.vertices.copy()
    V[arm_vertices, 0] += np.sign(V[arm_vertices, 0]) * 0.25
    m = measure(V, faces=template.faces)
    for name in ("chest_girth", "waist_girth", "hip_girth", "thigh_girth", "neck_girth"):
        assert m[name] == pytest.approx(template_iso[name], abs=1e-9), name


def test_the_fast_reading_matches_the_reading_from_scratch(template, database):
    measurer = BodyMeasurer(template.vertices, template.faces)
    for V in database.vertices[:4]:
        fast, exact = measurer.measure(V), measurer.measure(V, exact=True)
        for name in ISO_MEASUREMENTS:
            assert fast[name] == pytest.approx(exact[name], abs=0.1), name     # cm, kg, kg/m²


def test_a_holed_scan_is_closed_by_the_fitted_body_and_says_so(template, template_iso):
    """The template with its soles cut off 1 cm up and two holes: the template itself as the
    fitted body closes them — stature and mass as the whole body's; without it, no mass."""
    V, F = template.vertices, template.faces
    centroids = V[F].mean(axis=1)
    cut = (V[F, 1] < 0.01).any(axis=1)
    cut |= np.linalg.norm(centroids - [0.0, 1.0, 0.13], axis=1) < 0.04
    cut |= np.linalg.norm(centroids - [0.1, 0.5, 0.0], axis=1) < 0.03
    used = np.unique(F[~cut])
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    Vs, Fs = V[used], remap[F[~cut]]
    landmarks = landmarks_on_scan(template_landmarks(), V, Vs, Fs)
    parts = template_face_parts()[~cut]
    closed = measure(Vs, landmarks, Fs, parts=parts, closing=(V, F))
    assert any("closed by" in note for note in closed.notes)
    # the closed soles are the body's own, noise-free: their lowest point is the floor (0 here),
    # where the whole template's reading denoises its floor ~1 mm up; the crown is the same
    assert closed.floor["offset"] == pytest.approx(V[:, 1].min(), abs=1e-9)
    assert closed["stature"] == pytest.approx(template_iso["stature"], abs=0.15)
    assert closed["mass"] == pytest.approx(template_iso["mass"], rel=5e-3)
    open_ = measure(Vs, landmarks, Fs, parts=parts)
    assert "mass" not in open_ and "bmi" not in open_ and any("not closed" in n for n in open_.notes)
    assert open_["stature"] < template_iso["stature"] - 0.5                 # soles gone, no body to close


def test_names_resolve_and_unknown_ones_list_the_valid_with_units():
    assert resolve_name("height") == "stature" and resolve_name("Bust_Girth") == "chest_girth"
    with pytest.raises(BadInputError, match=r"valid: stature \(cm\), mass \(kg\), bmi \(kg/m²\)") as info:
        resolve_name("wingspan")
    assert "\n" not in str(info.value)
    with pytest.raises(BadInputError, match="give mass \\(kg\\) or bmi.*--attributes paper"):
        resolve_name("weight")
    assert resolve_name("weight", "paper") == "weight"


@pytest.mark.parametrize("call, match", [
    (lambda V, F: measure(V[:, :2], faces=F), r"\(n, 3\)"),
    (lambda V, F: measure(V[:-1], faces=F), "outside 0..13378"),
    (lambda V, F: measure(V[:100], faces=[[0, 1, 2]]), "landmarks are on 13380 vertices"),
    (lambda V, F: measure(V, faces=F[:, :2]), r"\(n_faces, 3\) int"),
    (lambda V, F: measure(V, faces=F + 1), "outside"),
    (lambda V, F: measure(np.full_like(V, np.nan), faces=F), "non-finite"),
    (lambda V, F: measure(V, faces=F, density=-1.0), "density"),
    (lambda V, F: measure(V, faces=F, parts=np.zeros(3)), "one body part per face"),
    (lambda V, F: measure(V, faces=F, attributes="metric"), "'iso' or 'paper'"),
])
def test_bad_input(template, call, match):
    with pytest.raises(BadInputError, match=match) as info:
        call(template.vertices, template.faces)
    assert "\n" not in str(info.value)
