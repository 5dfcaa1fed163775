"""The CC0 MakeHuman template, its rigs and its morph targets, as scapekit uses them.

Everything comes from ``scapekit/data/mpfb2.npz``, written by ``tools/build_assets.py`` from
the MakeHuman / MPFB2 assets (CC0, see ``scapekit/data/PROVENANCE.md``). This module turns that
file into plain arrays in the **model frame**: metres, Y up, the body facing +Z, the template's
soles on the plane y = 0.

Axis names used throughout scapekit: ``n_verts`` (template body vertices, 13,380),
``n_faces`` (template triangles, 26,756), ``n_joints`` (bones of a skeleton; each bone's head
is its joint), ``n_points`` (the body plus the joint cubes and rig helper vertices, the
vertex set morph targets move).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from importlib import resources

import numpy as np
import scipy.sparse as sp

from ._checks import as_array
from .errors import BadInputError

DM = 0.1  # metres per MakeHuman unit (decimetre)

# Blender (Z up, front -Y) -> model frame (Y up, front +Z): (x, y, z) -> (x, z, -y).
BLENDER_TO_MODEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def bone_frame(head, tail, roll):
    """Rest orientation of bones, as Blender computes it (``vec_roll_to_mat3``).

    The bone's local Y axis runs from head to tail; ``roll`` turns the local X and Z axes
    about it. Rolls are defined in Blender's world (Z up), so the bone vector is taken there,
    the frame built, and the frame carried back into the model frame.

    Parameters
    ----------
    head, tail : (n_joints, 3) float arrays
        Bone ends in the model frame (one bone's ends may be given as (3,) arrays).
    roll : (n_joints,) float array
        Blender roll angles in radians (a number for one bone).

    Returns
    -------
    frames : (n_joints, 3, 3) float array
        Rotation matrices whose columns are the bone's local X, Y, Z axes in the model frame.
    """
    sizes = {}
    head = as_array(np.atleast_2d(head), "head", ("n_joints", 3), sizes)
    tail = as_array(np.atleast_2d(tail), "tail", ("n_joints", 3), sizes)
    roll = as_array(np.atleast_1d(roll), "roll", ("n_joints",), sizes)
    vec = (tail - head) @ BLENDER_TO_MODEL  # model -> Blender is the transpose
    length = np.linalg.norm(vec, axis=1, keepdims=True)
    if not np.all(length > 0):
        raise BadInputError(f"bone {int(np.flatnonzero(length <= 0)[0])} has its tail at its head; "
                            "a bone needs a length to have a direction")
    nor = vec / length
    frames = np.empty((len(nor), 3, 3))
    for j, (n, r) in enumerate(zip(nor, roll)):
        # Smallest rotation taking +Y onto the bone: I + K + K^2 / (1 + cos), K = [y x n]_x.
        k = np.cross([0.0, 1.0, 0.0], n)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        if 1.0 + n[1] > 1e-9:
            B = np.eye(3) + K + K @ K / (1.0 + n[1])
        else:  # bone pointing straight down -Y: Blender's fixed choice
            B = np.diag([-1.0, -1.0, 1.0])
        frames[j] = BLENDER_TO_MODEL @ axis_angle_matrix(n, r) @ B
    return frames


def axis_angle_matrix(axis, angle):
    """Rotation matrix about a unit ``axis`` by ``angle`` radians (Rodrigues)."""
    axis = np.asarray(axis, dtype=float)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def euler_xyz_matrix(angles):
    """Blender's ``XYZ`` Euler rotation: X first, then Y, then Z (R = Rz Ry Rx)."""
    x, y, z = angles
    cx, sx, cy, sy, cz, sz = np.cos(x), np.sin(x), np.cos(y), np.sin(y), np.cos(z), np.sin(z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Skeleton:
    """A MakeHuman rig: bone names, hierarchy, and the rules that place bone ends.

    Attributes
    ----------
    name : str
        ``"game_engine"``, ``"mixamo"`` or ``"default_no_toes"``.
    bone_names : tuple of str, length n_joints
        Parents always come before their children.
    parents : (n_joints,) int array
        Index of each bone's parent, -1 for the root.
    roll : (n_joints,) float array
        Blender roll of each bone, radians.
    head_regressor, tail_regressor : (n_joints, n_points) sparse matrices
        Each row averages the vertices (joint cube, listed vertices or one vertex) whose mean
        is that bone end, so ``head_regressor @ points`` gives the heads of any body in the
        template's topology.
    weights : (n_verts, n_joints) sparse matrix or None
        The artists' skin weights restricted to the body, rows summing to one.
    """

    name: str
    bone_names: tuple[str, ...]
    parents: np.ndarray
    roll: np.ndarray
    head_regressor: sp.csr_matrix
    tail_regressor: sp.csr_matrix
    weights: sp.csr_matrix | None = None

    @property
    def n_joints(self) -> int:
        return len(self.bone_names)

    def index(self, bone: str) -> int:
        try:
            return self.bone_names.index(bone)
        except ValueError:
            raise KeyError(f"skeleton {self.name!r} has no bone {bone!r}") from None

    def heads(self, points: np.ndarray) -> np.ndarray:
        """Bone heads (the joints) of a body given by its ``(n_points, 3)`` point set."""
        return self.head_regressor @ points

    def tails(self, points: np.ndarray) -> np.ndarray:
        """Bone tails of a body given by its ``(n_points, 3)`` point set."""
        return self.tail_regressor @ points

    def rest_frames(self, points: np.ndarray) -> np.ndarray:
        """The bones' rest orientations on a body given by its ``(n_points, 3)`` point set.

        :func:`bone_frame` of this body's heads, tails and the rig's rolls: ``(n_joints, 3,
        3)`` rotations whose columns are each bone's local X, Y (head to tail), Z axes in the
        model frame. ``skeleton.rest_frames(template.points)`` is the template's bind pose.
        """
        return bone_frame(self.heads(points), self.tails(points), self.roll)


@dataclass(frozen=True)
class MorphTargets:
    """MakeHuman morph targets: sparse offsets of the template's point set, in metres.

    Attributes
    ----------
    names : tuple of str, length n_targets
        Paths below ``targets/`` without the extension, e.g. ``"torso/torso-vshape-incr"``.
    offsets : (n_targets, 3 * n_points) sparse matrix
        Row ``t`` holds target ``t``'s offsets, point-major (x0, y0, z0, x1, ...); built by
        ``build`` when first read.
    modifiers : tuple of dict
        Pairs of opposite local targets (``name``, ``negative``, ``positive``), as MakeHuman's
        ``target.json`` groups them.
    """

    names: tuple[str, ...]
    #: builds :attr:`offsets` on first use: 20 million entries, ~1 s, which a process that only
    #: needs the template's rig or walk (``scapekit rig`` writing its walk cycle) never pays
    build: Callable[[], sp.csr_matrix] = field(repr=False, compare=False)
    modifiers: tuple[dict, ...] = ()

    @cached_property
    def offsets(self) -> sp.csr_matrix:
        return self.build()

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @cached_property
    def _dense(self) -> np.ndarray:
        # Dense BLAS is ~4x faster than the sparse product for batches of bodies.
        return self.offsets.toarray()

    def apply(self, base: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Bodies ``base + Σ_t weights[b, t] · target_t``.

        Parameters
        ----------
        base : (n_points, 3) float array
        weights : (n_bodies, n_targets) float array

        Returns
        -------
        (n_bodies, n_points, 3) float array
        """
        weights = np.atleast_2d(weights)
        delta = weights @ self._dense
        return base[None] + delta.reshape(len(weights), -1, 3)


@dataclass(frozen=True)
class Template:
    """The rigged template X = {V, P, B} of the paper (§4.1), in the model frame.

    Attributes
    ----------
    vertices : (n_verts, 3) float array
        Body vertices, metres, Y up, facing +Z, soles at y = 0.
    faces : (n_faces, 3) int array
        Triangles (the base mesh's quads split along one diagonal), outward winding.
    uvs : (n_uvs, 2) float array
        Texture coordinates.
    face_uvs : (n_faces, 3) int array
        Per-corner indices into ``uvs`` (UVs are face-varying, with seams).
    points : (n_points, 3) float array
        The body vertices followed by the joint cubes and rig helper vertices; the vertex set
        morph targets move and bone-end rules average.
    skeletons : dict of str -> Skeleton
    targets : MorphTargets
    groups : dict of str -> int array
        Vertex index sets: ``left``, ``mid``, ``right`` (sides of the body).
    poses : dict
        Named poses as per-bone XYZ Euler angles (``"t-pose"`` for ``game_engine``).
    walk_cycle : dict
        The CC0 walk cycle (Blender f-curves for ``default_no_toes``), as shipped.
    offset : (3,) float array
        What was added (after scaling to metres) to MakeHuman's coordinates.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    face_uvs: np.ndarray
    points: np.ndarray
    skeletons: dict[str, Skeleton]
    targets: MorphTargets
    groups: dict[str, np.ndarray]
    poses: dict = field(repr=False)
    walk_cycle: dict = field(repr=False)
    offset: np.ndarray = field(repr=False)
    source: dict = field(repr=False, default_factory=dict)

    @property
    def n_verts(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def pose_axis_angles(self, pose: str = "t-pose", skeleton: str = "game_engine") -> np.ndarray:
        """A named pose as the (n_joints, 3) axis-angle array the JAX model takes.

        Each bone's XYZ Euler angles (Blender's convention, in the bone's rest frame) become
        a rotation vector; bones the pose does not list stay at rest.
        """
        from scipy.spatial.transform import Rotation

        if pose not in self.poses:
            raise KeyError(f"no pose {pose!r}; choose one of {', '.join(self.poses)}")
        rig = self.skeleton(skeleton)
        if self.poses[pose]["skeleton"] != skeleton:
            raise KeyError(f"pose {pose!r} is for skeleton {self.poses[pose]['skeleton']!r}")
        out = np.zeros((rig.n_joints, 3))
        for bone, angles in self.poses[pose]["bone_rotations_euler_xyz"].items():
            out[rig.index(bone)] = Rotation.from_matrix(euler_xyz_matrix(angles)).as_rotvec()
        return out

    def skeleton(self, name: str = "game_engine") -> Skeleton:
        try:
            return self.skeletons[name]
        except KeyError:
            raise KeyError(
                f"no skeleton {name!r}; choose one of {', '.join(self.skeletons)}"
            ) from None


def _regressor(rules: list[list[int]], n_points: int) -> sp.csr_matrix:
    rows = np.repeat(np.arange(len(rules)), [len(r) for r in rules])
    cols = np.concatenate([np.asarray(r, dtype=np.int64) for r in rules])
    vals = np.concatenate([np.full(len(r), 1.0 / len(r)) for r in rules])
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(rules), n_points))


@lru_cache(maxsize=1)
def load_template() -> Template:
    """The packaged MakeHuman template (loaded once per process).

    Examples
    --------
    >>> from scapekit.assets import load_template
    >>> t = load_template()
    >>> t.vertices.shape, t.faces.shape
    ((13380, 3), (26756, 3))
    >>> bool(abs(t.vertices[:, 1].min()) < 1e-12)  # soles on the floor
    True
    """
    path = resources.files("scapekit") / "data" / "mpfb2.npz"
    with resources.as_file(path) as file, np.load(file, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(bytes(arrays["header"]).decode())
    n_body = header["n_body_verts"]

    points = arrays["vertices_dm"] * DM
    offset = np.array([0.0, -points[:n_body, 1].min(), 0.0])
    points = points + offset
    n_points = len(points)

    pointer, step = arrays["target_pointer"], header["dm_step"] * DM

    def offsets():
        steps = arrays["target_steps"].astype(np.float64) * step
        vertex = arrays["target_vertex"].astype(np.int64)
        rows = np.repeat(np.arange(len(pointer) - 1), np.diff(pointer))
        rows3 = np.repeat(rows, 3)
        cols3 = (3 * vertex[:, None] + np.arange(3)).ravel()
        return sp.csr_matrix((steps.ravel(), (rows3, cols3)), shape=(len(pointer) - 1, 3 * n_points))

    targets = MorphTargets(
        names=tuple(header["targets"]),
        build=offsets,
        modifiers=tuple(header["modifiers"]),
    )

    skeletons = {}
    for name, rig in header["rigs"].items():
        weights = None
        if f"weights_{name}_vertex" in arrays:
            weights = sp.csr_matrix(
                (
                    arrays[f"weights_{name}_value"].astype(np.float64),
                    (arrays[f"weights_{name}_vertex"], arrays[f"weights_{name}_bone"]),
                ),
                shape=(n_body, len(rig["bones"])),
            )
            weights = sp.diags(1.0 / np.asarray(weights.sum(axis=1)).ravel()) @ weights
        skeletons[name] = Skeleton(
            name=name,
            bone_names=tuple(rig["bones"]),
            parents=np.array(rig["parents"], dtype=np.int64),
            roll=np.array(rig["roll"], dtype=np.float64),
            head_regressor=_regressor(rig["head_rule"], n_points),
            tail_regressor=_regressor(rig["tail_rule"], n_points),
            weights=None if weights is None else weights.tocsr(),
        )

    return Template(
        vertices=points[:n_body].copy(),
        faces=arrays["faces"].astype(np.int64),
        uvs=arrays["uvs"].astype(np.float64),
        face_uvs=arrays["face_uvs"].astype(np.int64),
        points=points,
        skeletons=skeletons,
        targets=targets,
        groups={side: arrays[f"group_{side}"].astype(np.int64) for side in ("left", "mid", "right")},
        poses=header["poses"],
        walk_cycle=header["walk_cycle"],
        offset=offset,
        source=header["source"],
    )
