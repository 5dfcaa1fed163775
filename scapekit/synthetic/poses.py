"""Poses of a synthetic body: rest, T-pose or a random mild pose, applied by LBS on the body's
own skeleton."""

from __future__ import annotations

import numpy as np

from .._checks import as_array
from ..assets import Template, bone_frame
from ..errors import BadInputError

__all__ = ["random_mild_pose", "pose_body", "resolve_pose", "POSES"]

POSES = ("rest", "t-pose", "mild")

# Ranges of random_mild_pose, degrees: (bones, kind, max angle).
_MILD = (
    (("lowerarm_l", "lowerarm_r"), "flex", 40.0),
    (("calf_l", "calf_r"), "flex", 20.0),
    (("upperarm_l", "upperarm_r"), "any", 20.0),
    (("spine_01", "spine_02", "spine_03"), "any", 10.0 / 3.0),
    (("head",), "any", 15.0),
)


def random_mild_pose(rng: np.random.Generator, skeleton) -> np.ndarray:
    """A small random pose: bent elbows and knees, shoulders, spine and head a little turned.

    Elbows bend by up to 40° and knees by up to 20°, always forwards (positive rotation about
    the bone's local X axis, its flexion axis in MakeHuman's rigs); each upper arm turns by up
    to 20° and the head by up to 15° about a random axis; the three spine bones by up to 10/3°
    each (10° together). Fingers and everything else stay at rest.

    Parameters
    ----------
    rng : numpy.random.Generator
    skeleton : scapekit.assets.Skeleton
        The ``game_engine`` rig (bones are looked up by name).

    Returns
    -------
    (n_joints, 3) float array
        θ, axis-angle in each bone's rest frame, radians.
    """
    pose = np.zeros((skeleton.n_joints, 3))
    for bones, kind, degrees in _MILD:
        for bone in bones:
            angle = np.radians(degrees) * rng.uniform(0.0, 1.0)
            if kind == "flex":
                axis = np.array([1.0, 0.0, 0.0])
            else:
                axis = rng.normal(size=3)
                axis /= np.linalg.norm(axis)
            pose[skeleton.index(bone)] = angle * axis
    return pose


def pose_body(body_vertices: np.ndarray, heads: np.ndarray, tails: np.ndarray,
              pose: np.ndarray, template: Template,
              skeleton: str = "game_engine") -> tuple[np.ndarray, np.ndarray]:
    """Pose a body with LBS (eq. 2) on its own skeleton.

    The rest frames come from the body's own bone heads and tails
    (:func:`scapekit.assets.bone_frame`), the skin weights are the template's, and the
    bone transforms are :func:`scapekit.model.forward_kinematics`'s.

    Parameters
    ----------
    body_vertices : (n_verts, 3) float array
        The body at rest, metres, model frame.
    heads, tails : (n_joints, 3) float arrays
        Its bone ends (the joints are the heads).
    pose : (n_joints, 3) float array
        θ, axis-angle per bone in its rest frame.

    Returns
    -------
    posed_vertices : (n_verts, 3) float array
    posed_joints : (n_joints, 3) float array
    """
    import jax.numpy as jnp

    from ..geometry import linear_blend_skinning
    from ..model import axis_angle_to_matrix, forward_kinematics

    rig = template.skeleton(skeleton)
    frames = bone_frame(heads, tails, rig.roll)
    rotations, translations, posed = forward_kinematics(
        axis_angle_to_matrix(jnp.asarray(pose)), jnp.asarray(frames), jnp.asarray(heads),
        rig.parents,
    )
    rotations, translations = np.asarray(rotations, float), np.asarray(translations, float)
    vertices = linear_blend_skinning(body_vertices, rig.weights, rotations, translations)
    return vertices, np.asarray(posed, float)


def resolve_pose(pose, template: Template, rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """θ (n_joints, 3) for a pose name (:data:`POSES`; ``"mild"`` drawn from ``rng``) or an
    axis-angle array, and the pose's name (``"custom"`` for an array)."""
    rig = template.skeleton("game_engine")
    if isinstance(pose, str):
        if pose == "rest":
            return np.zeros((rig.n_joints, 3)), "rest"
        if pose == "t-pose":
            return template.pose_axis_angles("t-pose"), "t-pose"
        if pose == "mild":
            return random_mild_pose(rng, rig), "mild"
        raise BadInputError(f"pose should be one of {', '.join(POSES)} or an array, got {pose!r}")
    return as_array(pose, "pose", (rig.n_joints, 3)), "custom"
