"""The pythreejs objects a :class:`~scapekit.viz.MeshViewer` is made of, built once.

Mesh (buffer geometry with ``position``, ``normal``, ``color``, ``index`` and optionally ``uv``
attributes, a standard material, optionally a texture map), skeleton (bone line segments and
joint points drawn over the mesh) and view (a group holding them shifted so the framed centre
is the origin, a camera carrying a key light, the scene, orbit controls, the renderer). Later
changes only assign new arrays to the buffer attributes (see :mod:`scapekit.viz._viewer`).

Stack notes (pythreejs 2.4.2, bundled three.js r97, ipywidgets 8):

* Vertex normals are computed in NumPy (:func:`scapekit.geometry.vertex_normals`) and sent as
  a ``normal`` attribute, because ``computeVertexNormals`` called through
  ``exec_three_obj_method`` throws in the browser and is not saved in the widget state.
* ``vertexColors='VertexColors'`` is the r97 spelling of per-vertex colour.
* pythreejs / traittypes warn about dtype coercion (float32 vs float64) when buffers are
  assigned. We always pass float32 / uint32 arrays and, in addition, silence those warnings
  locally around pythreejs calls (:func:`quiet_traits`) without touching the global warnings
  filters.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any, NamedTuple

import numpy as np

#: Default mesh colour (light warm grey), RGB in [0, 1].
DEFAULT_MESH_COLOR = (0.80, 0.76, 0.72)
#: Bone / joint colour: a saturated orange-red that contrasts with the mesh.
SKELETON_COLOR = "#e4572e"
#: Vertical field of view of the camera, degrees.
FOV = 35.0


@contextlib.contextmanager
def quiet_traits():
    """Silence the harmless dtype-coercion warnings of pythreejs/traittypes.

    The filter is installed only for the duration of the ``with`` block, so importing or
    using this module never changes global warning state.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=r"Given trait value dtype .* does not match required type"
        )
        warnings.filterwarnings(
            "ignore", message=r"64-bit data types not supported for WebGL"
        )
        yield


def mesh_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Float32 unit vertex normals of a checked mesh (zero where no face has area)."""
    from ..geometry.vertex_normals import _vertex_normals  # scipy.sparse: not at import

    return _vertex_normals(vertices, faces).astype(np.float32)


def bone_segments(joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Endpoints of one segment per non-root joint, parent first.

    Returns
    -------
    ndarray of float32, shape (2 * n_bones, 3)
        Rows ``2k`` and ``2k + 1`` are the parent and child of bone ``k``.
    """
    child = np.nonzero(parents >= 0)[0]
    seg = np.empty((2 * child.size, 3), dtype=np.float32)
    seg[0::2] = joints[parents[child]]
    seg[1::2] = joints[child]
    return seg


def frame_camera(points: np.ndarray, fov_deg: float, aspect: float):
    """Camera position/target framing ``points`` from the front (+Z).

    Returns ``(position, target, distance, radius)``.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    radius = max(float(np.linalg.norm(half)), 1e-6)
    tan_v = np.tan(np.radians(fov_deg) / 2.0)
    tan_h = tan_v * aspect
    # Distance from the box's front face so that both extents fit, + margin.
    dist = max(half[1] / tan_v, half[0] / tan_h, 1e-6) * 1.15 + half[2]
    dist = max(dist, radius * 0.5)
    position = center + np.array([0.0, 0.0, dist])
    return position, center, dist, radius


class MeshObjects(NamedTuple):
    """The mesh's buffer attributes, geometry, material and mesh object."""

    position: Any
    normal: Any
    color: Any
    index: Any
    geometry: Any
    material: Any
    mesh: Any


def build_mesh(vertices, faces, colors, uv=None, image=None) -> MeshObjects:
    """The mesh: float32 (n_verts, 3) ``colors``; ``uv`` (n_verts, 2) float32 and ``image``
    (h, w, 4) uint8 RGBA, top row first, for a texture map."""
    import pythreejs as p3

    position = p3.BufferAttribute(array=vertices.astype(np.float32), normalized=False)
    normal = p3.BufferAttribute(array=mesh_normals(vertices, faces), normalized=False)
    color = p3.BufferAttribute(array=colors, normalized=False)
    index = p3.BufferAttribute(array=faces.astype(np.uint32).ravel(), normalized=False)
    attributes = {"position": position, "normal": normal, "color": color, "index": index}
    maps = {}
    if image is not None:
        attributes["uv"] = p3.BufferAttribute(array=uv, normalized=False)
        # three.js samples v upwards from the first row: flip the image rows
        maps["map"] = p3.DataTexture(data=np.ascontiguousarray(image[::-1]), format="RGBAFormat",
                                     type="UnsignedByteType", magFilter="LinearFilter",
                                     minFilter="LinearFilter")
    geometry = p3.BufferGeometry(attributes=attributes)
    material = p3.MeshStandardMaterial(vertexColors="VertexColors", roughness=0.8, metalness=0.0,
                                       side="DoubleSide", **maps)
    # frustumCulled=False: three.js caches the bounding sphere, so a mesh deformed far from
    # its first shape could be culled wrongly.
    mesh = p3.Mesh(geometry=geometry, material=material, frustumCulled=False)
    return MeshObjects(position, normal, color, index, geometry, material, mesh)


class SkeletonObjects(NamedTuple):
    """The skeleton's bone segments and joint dots, with their position attributes."""

    bone_position: Any
    bones: Any
    joint_position: Any
    joint_points: Any


def build_skeleton(joints, parents) -> SkeletonObjects:
    """Bone lines and joint dots, drawn over the mesh (no depth test)."""
    import pythreejs as p3

    bone_position = p3.BufferAttribute(array=bone_segments(joints, parents), normalized=False)
    bones = p3.LineSegments(
        geometry=p3.BufferGeometry(attributes={"position": bone_position}),
        material=p3.LineBasicMaterial(color=SKELETON_COLOR, linewidth=2, depthTest=False,
                                      depthWrite=False),
        renderOrder=1, frustumCulled=False)
    joint_position = p3.BufferAttribute(array=joints.astype(np.float32), normalized=False)
    joint_points = p3.Points(
        geometry=p3.BufferGeometry(attributes={"position": joint_position}),
        material=p3.PointsMaterial(color=SKELETON_COLOR, size=0.02, sizeAttenuation=True,
                                   depthTest=False, depthWrite=False),
        renderOrder=2, frustumCulled=False)
    return SkeletonObjects(bone_position, bones, joint_position, joint_points)


class View(NamedTuple):
    """The group holding the shown objects, the camera, scene, controls and renderer."""

    content: Any
    camera: Any
    scene: Any
    controls: Any
    renderer: Any


def build_view(objects, frame_points, width: int, height: int, background: str) -> View:
    """Camera, lights, scene and renderer framing ``frame_points`` from the front."""
    import pythreejs as p3

    pos, target, dist, radius = frame_camera(frame_points, FOV, width / height)
    # The scene is shifted so the framed centre is the origin: pythreejs' OrbitControls aims
    # the camera at the origin before its `target` reaches the browser, so a target elsewhere
    # showed the view tilted (the head out of frame) until touched.
    content = p3.Group(children=objects, position=[-float(x) for x in target])
    pos, target = pos - target, np.zeros(3)
    key = p3.DirectionalLight(color="white", intensity=0.6, position=[0.5 * radius, radius, 0.0])
    camera = p3.PerspectiveCamera(
        position=[float(x) for x in pos], fov=FOV, aspect=width / height,
        near=max(dist * 0.01, 1e-4), far=dist * 10.0 + radius * 10.0,
        children=[key])  # the light moves with the camera
    scene = p3.Scene(children=[content, camera, p3.AmbientLight(color="white", intensity=0.5)],
                     background=background)
    controls = p3.OrbitControls(controlling=camera, target=[float(x) for x in target])
    renderer = p3.Renderer(camera=camera, scene=scene, controls=[controls], width=width,
                           height=height, antialias=True)
    return View(content, camera, scene, controls, renderer)
