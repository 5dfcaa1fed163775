"""The rig stage value: the scan with a skeleton and skin weights, ready to export."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import ScapekitError

#: 2: every field stored by :class:`scapekit._stage.Stage` (``bone_names`` kept a tuple)
SCHEMA_VERSION = 2

__all__ = ["Rig", "rig_scan", "bone_tails", "clothed_joint_coordinates", "outside_joint_coordinates", "OUTSIDE_L1"]

#: a joint whose coordinates on M' (``ShapeModel.joint_regressor``) sum to more than this in
#: absolute value lies outside the body (mean-value coordinates of an inside point are a convex
#: combination, sum 1; the game_engine rig's Root at the floor: 8.5, the next, a finger: 1.19)
#: and is placed by its child (:func:`outside_joint_coordinates`)
OUTSIDE_L1 = 2.0


@dataclass(frozen=True)
class Rig(Stage, stage="rig", schema=SCHEMA_VERSION):
    """A scan rigged by transfer from its fit (§5.2), in the model frame (metres, Y up).

    Attributes
    ----------
    bone_names : tuple of str
    parents : (n_joints,) int array
    joints : (n_joints, 3) float array
        Rest (bind-pose) joint positions on the scan: eq. 6 coordinates times the scan's
        vertices, plus the model's learned joint correction.
    bone_rotations : (n_joints, 3, 3) float array
        Bind-pose bone frames (the fitted pose applied to the model's rest frames).
    coordinates : (n_joints, n_scan_verts) float32 array
        Eq. 6 coordinates: ``coordinates @ scan_vertices + joint_offset`` re-places the joints
        after any change of the scan (reshaping) with one product.
    joint_offset : (n_joints, 3) float array
    weights : (n_scan_verts, n_joints) float32 array
        Skin weights, rows summing to one (harmonic, eq. 7, barycentric, or bone heat).
    method : str
        ``"harmonic"``, ``"barycentric"`` or ``"boneheat"``.
    report : dict

    ``save(path)`` / ``Rig.load(path)`` store every field (:class:`scapekit._stage.Stage`).
    """

    bone_names: tuple
    parents: np.ndarray
    joints: np.ndarray
    bone_rotations: np.ndarray
    coordinates: np.ndarray = field(repr=False)
    joint_offset: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    method: str = "harmonic"
    report: dict = field(default_factory=dict)

    def joints_for(self, scan_vertices):
        """Joints re-placed on a changed scan (same vertices, new positions)."""
        return self.coordinates @ np.asarray(scan_vertices) + self.joint_offset


def bone_tails(fit, model, joints, rotations=None, translations=None):
    """Bone tails for joints placed on the scan: the posed bone vectors of M' from each joint.

    Parameters
    ----------
    fit : scapekit.fit.Fit
    model : scapekit.model.ShapeModel
    joints : (n_joints, 3) float array
        Bone heads on the scan (``Rig.joints``).
    rotations, translations : (n_joints, 3, 3) and (n_joints, 3) float arrays, optional
        The fitted pose's rest-relative bone transforms (computed when not given).

    Returns
    -------
    (n_joints, 3) float array
        ``joints + (posed model tail − posed model head)``, metres, model frame.
    """
    if rotations is None:
        rotations, translations, _ = fit.posed_bones(model)
    posed_tails = np.einsum("jab,jb->ja", rotations, model.tails(fit.betas)) + translations
    return np.asarray(joints) + fit.scale * posed_tails @ fit.rotation.T + fit.translation - fit.joints


def clothed_joint_coordinates(coords, offset, labels, model_joints, scan_vertices, body_points, *,
                              low=0.3, high=0.7):
    """Eq. 6 on the body under the clothes, and M''s joints where the skin is little.

    Garment and hair vertices enter eq. 6 at the body point under them (their closest point on
    M', ``body_points``) rather than where the cloth is: eq. 6's coordinates stay the whole
    scan's (an interpolation over a part of the surface, renormalised, is pulled towards that
    part's centre), the difference going into the constant offset. A joint whose coordinates
    still weigh little on the skin — wholly under a garment — takes M''s joint, blended by its
    share.

    Parameters
    ----------
    coords : (n_joints, n_scan_verts) float array
        Eq. 6 coordinates over the whole scan (rows summing to one).
    offset : (n_joints, 3) float array
    labels : (n_scan_verts,) int array
        0 skin, 1 garment, 2 hair.
    model_joints : (n_joints, 3) float array
        M''s joints (``Fit.joints``).
    scan_vertices : (n_scan_verts, 3) float array
    body_points : (n_cloth, 3) float array
        The closest point on M' of each garment or hair vertex (``labels > 0``), in order.
    low, high : float
        A joint whose coordinates weigh less than ``low`` on the skin takes M''s joint, more
        than ``high`` the body-under-clothes eq. 6 joint, linearly in between.

    Returns
    -------
    coords, offset
        Still linear in the scan's vertices (``coords @ V + offset``), so reshaping re-places
        the skeleton as before; the cloth's depth and the M' share are constants in ``offset``.
    """
    labels = np.asarray(labels)
    cloth = labels > 0
    V = np.asarray(scan_vertices, dtype=np.float64)
    offset = offset - coords[:, cloth] @ (V[cloth] - np.asarray(body_points, dtype=np.float64))
    share = coords @ (labels == 0).astype(coords.dtype)                  # (n_joints,)
    alpha = np.clip((share - low) / (high - low), 0.0, 1.0)
    coords = alpha[:, None] * coords
    offset = alpha[:, None] * offset + (1.0 - alpha[:, None]) * np.asarray(model_joints)
    return coords, offset


def outside_joint_coordinates(coords, offset, fit, model, scan_vertices):
    """Eq. 6 coordinates for the joints outside the body: each at its first child's joint, moved
    by the rest offset between the two (the mean body's, turned to the fit's heading and
    scaled as the fit), and down to the scan's floor (its lowest point).

    Eq. 6 carries mean-value coordinates of points inside the surface. A joint outside it — the
    game_engine rig's Root, on the floor between the heels — has coordinates far from a convex
    combination (:data:`OUTSIDE_L1`), which amplify every difference between M' and the scan,
    and M''s own such joint every odd β: on bench/bench_lowpoly.py's low-poly meshes the Root
    landed up to 584 mm from the template's own by eq. 6 and 85 mm as M''s. A joint without an
    inside child keeps M''s. Still linear in the scan (``coords @ V + offset``): reshaping
    moves it with its child.
    """
    outside = np.flatnonzero(np.asarray(abs(model.joint_regressor).sum(axis=1)).ravel() > OUTSIDE_L1)
    if not len(outside):
        return coords, offset
    coords, offset = coords.copy(), offset.copy()
    parents = np.asarray(model.parents)
    rest = model.joints()                            # the mean body's
    floor = float(np.asarray(scan_vertices)[:, 1].min())
    # the fit's heading alone (its turn about the vertical): a lean of the whole body, which the
    # pose undoes, would swing a joint on the floor by as much as the lean times the leg's length
    from scipy.spatial.transform import Rotation

    x = np.asarray(fit.rotation) @ [1.0, 0.0, 0.0]
    heading = Rotation.from_euler("y", np.arctan2(-x[2], x[0])).as_matrix()
    for j in outside:
        children = [c for c in np.flatnonzero(parents == j) if c not in outside]
        if not children:
            coords[j], offset[j] = 0.0, fit.joints[j]
            continue
        c = children[0]
        coords[j] = coords[c]
        offset[j] = offset[c] + fit.scale * heading @ (rest[j] - rest[c])
        offset[j, 1] += floor - float(coords[j] @ np.asarray(scan_vertices)[:, 1] + offset[j, 1])
    return coords, offset


def rig_scan(scan, fit, model, *, method="harmonic", throw=True) -> Rig:
    """Carry the fitted model's skeleton and weights onto the scan.

    Joints by eq. 6 (mean-value coordinates of M' interpolated on the scan; a joint outside the
    body, the Root on the floor, under its child: :func:`outside_joint_coordinates`); weights by eq. 7
    (harmonic interpolation on the scan, every scan vertex with a compatible point on M' paired:
    ``harmonic_weights(..., pairing="scan")``) or one of the baselines: ``method="barycentric"``
    (closest triangle of M') or ``"boneheat"`` (Baran & Popović 2007, from the scan and its
    bones alone; :func:`scapekit.rig.bone_heat_weights`).
    A fit that failed its quality check raises :class:`~scapekit.errors.QualityError` under
    ``throw=True`` (the default); ``throw=False`` rigs it anyway (``--force``).

    Under clothing (the fit's ``scan_labels`` mark garment or hair): eq. 6 takes each garment
    or hair vertex at the body point under it, since a garment's surface is not the body's (a
    skirt's would pull the knees together); a joint whose coordinates lie mostly under
    clothing takes M''s own joint instead, blended by its share on the skin
    (:func:`clothed_joint_coordinates`). The
    harmonic weights pin garment and hair vertices only where the body is under them
    (:func:`scapekit.rig.harmonic_weights`' ``scan_labels``).
    """
    from .boneheat import bone_heat_weights
    from .harmonic import harmonic_weights
    from .transfer import barycentric_weights, closest_triangle_barycentrics, transfer_joint_coordinates

    if throw:
        fit.raise_if_failed("the scan is not rigged")
    if method not in ("harmonic", "barycentric", "boneheat"):
        raise ScapekitError(f"weights method must be 'harmonic', 'barycentric' or 'boneheat', got {method!r}")
    tic = time.perf_counter()
    V, F = np.asarray(scan.vertices, dtype=np.float64), np.asarray(scan.faces)
    faces = F if len(F) else None
    # each scan vertex's closest point on M', once: eq. 6, the cloth's body points and eq. 7 (or
    # the barycentric baseline) all start from it
    closest = closest_triangle_barycentrics(V, fit.vertices, model.faces)
    coords = transfer_joint_coordinates(V, faces, fit.vertices, model.faces, model.joint_regressor,
                                        closest=closest)
    # Where eq. 6 would put the joints on M' itself vs where the model puts them (its learned
    # correction and the skinning of the joints): carried over as a constant offset.
    offset = fit.joints - model.joint_regressor @ fit.vertices
    labels = getattr(fit, "scan_labels", None)
    labels = labels if labels is not None and len(labels) == len(V) and np.any(labels > 0) else None
    if labels is not None:
        cloth = np.flatnonzero(labels > 0)
        face_index, bary = closest[0][cloth], closest[1][cloth]
        body = np.einsum("bk,bkd->bd", bary, fit.vertices[model.faces[face_index]])
        coords, offset = clothed_joint_coordinates(coords, offset, labels, fit.joints, V, body)
    coords, offset = outside_joint_coordinates(coords, offset, fit, model, V)
    joints = coords @ V + offset
    joints_s = time.perf_counter() - tic

    R, t, rotations = fit.posed_bones(model)

    tic = time.perf_counter()
    if method == "harmonic" and faces is not None:
        head = [i for i, b in enumerate(model.bone_names) if b in ("head", "neck_01")]
        result = harmonic_weights(V, F, fit.vertices, model.faces, model.weights, pairing="scan",
                                  scan_labels=labels, head_joints=head, closest=closest)
        weights, report = result.weights, dict(result.report)
    elif method == "boneheat" and faces is not None:
        tails = bone_tails(fit, model, joints, R, t)
        result = bone_heat_weights(V, F, joints, tails, deform=np.asarray(model.weights).sum(axis=0) > 0,
                                   model_vertices=fit.vertices, model_faces=model.faces,
                                   model_weights=model.weights)
        weights, report = result.weights, dict(result.report)
    else:
        weights = barycentric_weights(V, fit.vertices, model.faces, model.weights, closest=closest)
        method, report = "barycentric", {}
    report.update(joints_s=joints_s, weights_s=time.perf_counter() - tic)
    return Rig(bone_names=tuple(model.bone_names), parents=np.asarray(model.parents), joints=joints,
               bone_rotations=rotations, coordinates=coords.astype(np.float32), joint_offset=offset,
               weights=np.asarray(weights, dtype=np.float32), method=method, report=report)
