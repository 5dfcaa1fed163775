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
