"""Bad input for fitting (issue 14): a person sitting on a chair, a person holding a large
object — a one-line verdict that says what was found and what to do, never a silent rig."""

import numpy as np
import pytest
import trimesh

from scapekit.errors import QualityError
from scapekit.fit import FitOptions, fit_scan
from scapekit.rig import rig_scan
from scapekit.scan import load_scan

OPTIONS = FitOptions(max_rounds=12, min_rounds=6)


def _theta(template, spec):
    """θ from {bone: (frame, axis, radians)}: "model" axes turned into the bone's rest frame."""
    rig = template.skeleton("game_engine")
    frames = rig.rest_frames(template.points)
    pose = np.zeros((rig.n_joints, 3))
    for bone, (frame, axis, angle) in spec.items():
        j = rig.index(bone)
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        pose[j] = angle * (frames[j].T @ axis if frame == "model" else axis)
    return pose


def _boxes(specs, edge=0.012):
    """Boxes ``(centre, extents)`` as one mesh, as densely sampled as the body (a scanner's
    vertices are spread by area)."""
    meshes = []
    for centre, extents in specs:
        box = trimesh.creation.box(extents=extents)
        V, F = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=edge)
        meshes.append(trimesh.Trimesh(np.asarray(V) + centre, F))
    return trimesh.util.concatenate(meshes)


def _write(folder, name, body_vertices, body_faces, extra):
    mesh = trimesh.util.concatenate([trimesh.Trimesh(body_vertices, body_faces, process=False), extra])
    path = folder / f"{name}.ply"
    mesh.export(path)
    return path


@pytest.fixture(scope="module")
def sitting(template, tmp_path_factory):
    """A held-out body sitting on a chair: thighs forward, shanks down, a seat, four legs, a back."""
    from scapekit.synthetic import make_synthetic_scan

    pose = _theta(template, {"thigh_l": ("model", (-1, 0, 0), 1.5), "thigh_r": ("model", (-1, 0, 0), 1.5),
                             "calf_l": ("local", (1, 0, 0), 1.5), "calf_r": ("local", (1, 0, 0), 1.5)})
    syn = make_synthetic_scan(1007, pose=pose, target_verts=20_000, yaw=0.0)
    V = syn.vertices - [0.0, syn.vertices[:, 1].min(), 0.0]
    rig = template.skeleton("game_engine")
    hips = syn.true_joints[rig.index("thigh_l")][1] - syn.vertices[:, 1].min()
    seat = hips - 0.09
    back = V[:, 2].min()
    chair = _boxes([((0.0, seat - 0.02, back + 0.22), (0.46, 0.04, 0.44))]
                   + [((x, (seat - 0.04) / 2, back + z), (0.04, seat - 0.04, 0.04))
                      for x in (-0.2, 0.2) for z in (0.02, 0.42)]
                   + [((0.0, seat + 0.25, back - 0.02), (0.46, 0.46, 0.03))])
    return _write(tmp_path_factory.mktemp("sitting"), "sitting", V, syn.faces, chair)


@pytest.fixture(scope="module")
def holding(template, tmp_path_factory):
    """A held-out body holding a big box (35 cm high and deep, as wide as its hands are apart)
    in front of it."""
    from scapekit.synthetic import make_synthetic_scan

    pose = _theta(template, {"upperarm_l": ("model", (-1, 0, 0), 0.5), "upperarm_r": ("model", (-1, 0, 0), 0.5),
                             "lowerarm_l": ("local", (1, 0, 0), 0.6), "lowerarm_r": ("local", (1, 0, 0), 0.6)})
    syn = make_synthetic_scan(1008, pose=pose, target_verts=20_000, yaw=0.0)
    V = syn.vertices
    rig = template.skeleton("game_engine")
    left, right = syn.true_joints[rig.index("hand_l")], syn.true_joints[rig.index("hand_r")]
    width = abs(left[0] - right[0]) - 0.03  # the palms on its sides
    box = _boxes([(((left[0] + right[0]) / 2, (left[1] + right[1]) / 2 - 0.05, (left[2] + right[2]) / 2 + 0.02),
                   (width, 0.35, 0.35))])
    return _write(tmp_path_factory.mktemp("holding"), "holding", V, syn.faces, box)


def _refusal(model, path):
    scan = load_scan(path, units="m", up="y")
    fit = fit_scan(scan, model, options=OPTIONS)
    assert not fit.passed
    with pytest.raises(QualityError) as info:
        rig_scan(scan, fit, model)
    message = str(info.value)
    assert "\n" not in message and "--force" in message
    return fit, message


def test_a_person_sitting_on_a_chair_is_refused(model, sitting):
    """Refused in one line that names the seat (its height) and asks for a standing person;
    the chair and the bent legs are not also called "beside the body"."""
    assert load_scan(sitting, units="m", up="y").support is None            # a seat is not a plinth
    fit, message = _refusal(model, sitting)
    assert "a chair or a seat" in message and "scan the person standing" in message
    assert "beside the body" not in message


def test_a_person_holding_a_large_object_is_refused_saying_so(model, holding):
    fit, message = _refusal(model, holding)
    assert "object at the hands" in message and "without it" in message


# ---------------------------------------------------------------------------------------
# A body that passes through itself (a fit swollen into a statue's drapery)


def _two_spheres(radius=0.1, apart=0.1):
    a = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    b = a.copy()
    b.apply_translation([apart, 0, 0])
    V = np.vstack([a.vertices, b.vertices])
    F = np.vstack([a.faces, b.faces + len(a.vertices)])
    return V, F, len(a.vertices)


def _cap_share(radius, apart, offset):
    """Share of the sphere of radius ``radius + offset`` inside the other sphere (a spherical cap)."""
    big = radius + offset
    plane = (big**2 - radius**2 + apart**2) / (2 * apart)
    return (big - plane) / (2 * big)


def test_self_intersection_is_the_share_of_the_surface_inside_itself():
    from scapekit.fit.report import self_intersection

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    assert self_intersection(sphere.vertices, sphere.faces) == 0.0
    V, F, n = _two_spheres()
    expected = _cap_share(0.1, 0.1, 0.004)                       # 0.24 of each sphere
    assert self_intersection(V, F) == pytest.approx(expected, abs=0.01)
    # apart, they do not touch; the area left out is not counted, but still tested against
    assert self_intersection(*_two_spheres(apart=0.25)[:2]) == 0.0
    second = np.arange(len(V)) >= n
    assert self_intersection(V, F, exclude=second) == pytest.approx(expected, abs=0.01)
    assert self_intersection(V, F, exclude=np.ones(len(V), bool)) == 0.0


def test_a_body_passing_through_itself_is_not_a_person():
    from scapekit.fit.stage import SELF_INTERSECTION_MAX, assess

    stats = {"mean_mm": 2.0, "rms_mm": 2.0, "p95_mm": 4.0, "max_mm": 9.0, "scan_coverage": 1.0,
             "body_coverage": 1.0}
    ok = assess({**stats, "self_intersection": 0.06}, np.zeros(10), 1.0, 1.7)
    assert ok["verdict"] == "passed"
    bad = assess({**stats, "self_intersection": SELF_INTERSECTION_MAX + 0.1}, np.zeros(10), 1.0, 1.7)
    assert bad["verdict"] == "not a person"
    assert bad["reasons"] == [bad["reasons"][0]] and "passes through itself over 22%" in bad["reasons"][0]
    # a fit saved before the statistic existed is judged as before
    assert assess(stats, np.zeros(10), 1.0, 1.7)["verdict"] == "passed"


# ---------------------------------------------------------------------------------------
# What the unexplained parts of a scan are said to be (unexplained_parts)

_BONES = ["pelvis", "thigh_l", "thigh_r", "calf_l", "calf_r", "hand_l", "hand_r"]
_JOINTS = np.array([[0, 0.95, 0], [0.09, 0.9, 0], [-0.09, 0.9, 0], [0.09, 0.5, 0], [-0.09, 0.5, 0],
                    [0.25, 0.8, 0.1], [-0.25, 0.8, 0.1]])


def _column():
    """A standing column as tall as a person (radius 0.2 m, 1.7 m, Y up), finely meshed."""
    c = trimesh.creation.cylinder(radius=0.2, height=1.7, sections=96)
    c.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    c.apply_translation([0, 0.85, 0])
    V, F = trimesh.remesh.subdivide_to_size(c.vertices, c.faces, max_edge=0.02)
    return np.asarray(V), np.asarray(F)


def test_unexplained_cloth_is_said_to_be_drapery_and_a_piece_of_skin_a_seat():
    """A band around the legs the body does not explain: a chair's when it is skin, loose
    drapery when it is cloth — and many small pieces of cloth (a statue's fold walls) are
    drapery together, said once with their share summed; of skin they are nothing named."""
    from scapekit.fit.report import unexplained_parts

    V, F = _column()
    band = (V[:, 1] > 0.25) & (V[:, 1] < 0.6)
    explained = ~band
    skin, cloth = np.zeros(len(V), bool), band.copy()
    said = unexplained_parts(V, F, explained, _JOINTS, _BONES, cloth=skin)
    assert len(said) == 1 and "a chair, a seat?" in said[0]
    said = unexplained_parts(V, F, explained, _JOINTS, _BONES, cloth=cloth)
    assert len(said) == 1 and said[0].startswith("loose cloth") and "their pose is a guess" in said[0]
    assert f"{100 * band.mean():.0f}% of the scan" in said[0]
    # small patches apart from each other, none 3 % of the scan
    angle = np.arctan2(V[:, 2], V[:, 0])
    patches = band & (np.floor(angle / (np.pi / 8)) % 2 == 0) & (np.floor(V[:, 1] / 0.05) % 2 == 0)
    from scipy.sparse.csgraph import connected_components
    from scapekit.fit.labels import scan_graph

    A = scan_graph(V, F)
    n, comp = connected_components(A[patches][:, patches], directed=False)
    assert n > 10 and np.bincount(comp).max() < 0.03 * len(V)
    said = unexplained_parts(V, F, ~patches, _JOINTS, _BONES, cloth=patches)
    assert said == [f"loose cloth that stands off the body (drapery, a cloak or a wide skirt: its folds and hem), "
                    f"{100 * patches.mean():.0f}% of the scan: the limbs under it cannot be seen, so their pose "
                    "is a guess"]
    assert unexplained_parts(V, F, ~patches, _JOINTS, _BONES, cloth=skin) == []


def test_pieces_said_alike_are_said_once_with_their_shares_summed():
    from scapekit.fit.report import unexplained_parts

    V, F = _column()
    front, back = (V[:, 2] > 0.05), (V[:, 2] < -0.05)
    band = (V[:, 1] > 0.25) & (V[:, 1] < 0.6)
    two = band & (front | back)                         # two pieces, parted at the sides
    from scipy.sparse.csgraph import connected_components
    from scapekit.fit.labels import scan_graph

    A = scan_graph(V, F)
    assert connected_components(A[two][:, two], directed=False)[0] == 2
    said = unexplained_parts(V, F, ~two, _JOINTS, _BONES)
    assert len(said) == 1 and f"{100 * two.mean():.0f}% of the scan" in said[0] and "chair" in said[0]
