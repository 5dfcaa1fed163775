"""The paper's six semantic attributes (§5.1) as landmark distances, with exact Jacobians.

Feng, Casas & Shapiro §5.1 drive reshaping by six attributes, each a distance between body
landmarks: height (top of head to the floor), "weight" (belly button to back), chest (back to
nipple), hip (left hip to right hip), leg length (top of leg to the bottom of the foot) and arm
length (top of shoulder to palm). Here they are measured in **centimetres** on any body in the
template's topology, and, through :func:`~scapekit.reshape.landmarks_on_scan`, on a scan.

They are sums of Euclidean distances between linear combinations of landmarks (and, for
height, a difference of up-coordinates: the head top above the mean of the four foot contact
points), so they are smooth in the vertices and :func:`attribute_jacobian` gives their exact
derivative. That smooth height is the paper's, kept for its figures and for the regression's
Jacobians on rest-pose bodies; stature as a stadiometer reads it — floor to crown, the floor
found from the surface — is :func:`scapekit.reshape.measure`'s, and what ``height`` means
everywhere a user names it. The tape-measure girths, body mass and BMI are
:mod:`scapekit.reshape.measurements`'.

Examples
--------
>>> from scapekit.assets import load_template
>>> a = measure_attributes(load_template().vertices)[0]
>>> bool(166.0 < a[0] < 167.0) and bool(75.0 < a[4] < 100.0)
True
"""

from __future__ import annotations

import numpy as np

from .._checks import as_choice, as_point_batch, as_points
from .landmarks import Landmarks, template_landmarks

__all__ = ["PAPER_ATTRIBUTES", "measure_attributes", "attribute_jacobian"]

#: The paper's six semantic attributes (§5.1), in the column order of
#: :func:`measure_attributes` and the row order of :func:`attribute_jacobian`.
PAPER_ATTRIBUTES = ("height", "weight", "chest", "hip", "leg_length", "arm_length")

CM = 100.0  # centimetres per metre
_ROWS = "the landmarks' vertex count"  # what fixes the vertex count, for input-check messages
_SIDES = ("l", "r")

# Each attribute is  Σ_terms coeff · ‖Σ_k c_k p_k‖  over landmark positions p_k (cm after CM).
# A term is (coeff, {landmark: c_k}). Height is linear instead; see _HEIGHT.
_DISTANCE_TERMS: dict[str, list[tuple[float, dict[str, float]]]] = {
    "weight": [(1.0, {"navel": 1.0, "navel_back": -1.0})],
    "chest": [(1.0, {"nipple_l": 0.5, "nipple_r": 0.5, "chest_back": -1.0})],
    "hip": [(1.0, {"hip_l": 1.0, "hip_r": -1.0})],
    "leg_length": [
        (0.5, {f"{a}_{s}": 1.0, f"{b}_{s}": -1.0})
        for s in _SIDES
        for a, b in (("hip_joint", "knee"), ("knee", "ankle"), ("ankle", "sole"))
    ],
    "arm_length": [
        (0.5, {f"{a}_{s}": 1.0, f"{b}_{s}": -1.0})
        for s in _SIDES
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "palm"))
    ],
}
# Height = up-coordinate of the head top minus the floor, the mean over the four contact points
# of the feet (not a min over all vertices, which would not be smooth).
_HEIGHT = {"head_top": 1.0, "heel_l": -0.25, "ball_l": -0.25, "heel_r": -0.25, "ball_r": -0.25}


def _attribute_gradients(P, landmarks: Landmarks, up: int):
    """Attribute values (cm) and their gradients w.r.t. landmark positions.

    Parameters
    ----------
    P : (n_bodies, n_landmarks, 3) float array, metres

    Returns
    -------
    values : (n_bodies, 6) float array
    grads : (n_bodies, 6, n_landmarks, 3) float array, cm per metre
    """
    n_bodies, n_landmarks, _ = P.shape
    values = np.zeros((n_bodies, len(PAPER_ATTRIBUTES)))
    grads = np.zeros((n_bodies, len(PAPER_ATTRIBUTES), n_landmarks, 3))

    def coefficients(combination):
        c = np.zeros(n_landmarks)
        for name, weight in combination.items():
            c[landmarks.index(name)] += weight
        return c

    c = coefficients(_HEIGHT)
    values[:, 0] = CM * (P[:, :, up] @ c)
    grads[:, 0, :, up] = CM * c
    for a, name in enumerate(PAPER_ATTRIBUTES[1:], start=1):
        for coeff, combination in _DISTANCE_TERMS[name]:
            c = coefficients(combination)
            r = np.einsum("k,bkd->bd", c, P)
            d = np.linalg.norm(r, axis=1)
            values[:, a] += CM * coeff * d
            unit = r / np.where(d > 0, d, 1.0)[:, None]
            grads[:, a] += CM * coeff * c[None, :, None] * unit[:, None, :]
    return values, grads


def measure_attributes(vertices_batch, landmarks: Landmarks | None = None, *, up: int = 1):
    """The six attributes of many bodies at once.

    Parameters
    ----------
    vertices_batch : (n_bodies, n_verts, 3) float array
        Bodies in the landmarks' topology, metres; a single (n_verts, 3) body is accepted too.
    landmarks : Landmarks, optional
        Defaults to :func:`template_landmarks`.
    up : int
        The vertical axis (0, 1 or 2) of the bodies' frame.

    Returns
    -------
    (n_bodies, 6) float array
        Centimetres, columns in the order of :data:`PAPER_ATTRIBUTES`.
    """
    landmarks = template_landmarks() if landmarks is None else landmarks
    V = as_point_batch(vertices_batch, "vertices_batch", landmarks.n_verts)
    up = int(as_choice(up, (0, 1, 2), "up"))  # the vertical axis
    n_bodies, n_verts, _ = V.shape
    flat = np.ascontiguousarray(V.transpose(1, 0, 2)).reshape(n_verts, n_bodies * 3)
    P = (landmarks.matrix @ flat).reshape(-1, n_bodies, 3).transpose(1, 0, 2)
    return _attribute_gradients(P, landmarks, up)[0]


def attribute_jacobian(vertices, landmarks: Landmarks | None = None, *, up: int = 1):
    """Analytic Jacobian of the six attributes w.r.t. the vertex coordinates.

    Each attribute is a sum of distances ‖Σ_k c_k L_k V‖ (gradient c_k · r/‖r‖ on landmark k)
    or, for height, a linear function of up-coordinates; the chain rule through the landmark
    matrix L gives ``J[a] = (Lᵀ G_a).ravel()`` with G_a the (n_landmarks, 3) gradient.

    Parameters
    ----------
    vertices : (n_verts, 3) float array, metres
    landmarks : Landmarks, optional
    up : int

    Returns
    -------
    (6, 3 * n_verts) float array
        cm per metre; columns point-major (x0, y0, z0, x1, ...), as ``vertices.ravel()``.
    """
    landmarks = template_landmarks() if landmarks is None else landmarks
    V = as_points(vertices, "vertices", n=landmarks.n_verts, rows=_ROWS)
    up = int(as_choice(up, (0, 1, 2), "up"))  # the vertical axis
    _, grads = _attribute_gradients((landmarks.matrix @ V)[None], landmarks, up)
    LT = landmarks.matrix.T.tocsr()
    return np.stack([(LT @ g).ravel() for g in grads[0]])
