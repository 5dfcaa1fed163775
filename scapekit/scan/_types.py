"""The scan's value types: what a reader returns, the support under the feet, the scan itself."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RawMesh", "Scan", "ScanFrame", "Support"]


@dataclass(eq=False)
class RawMesh:
    """A file's geometry as its reader returns it, in the file's frame and units.

    Attributes
    ----------
    points : (n, 3) float array
        Vertices as a viewer places them (scene transforms, a skin's bind pose applied).
    faces : (n_faces, 3) int array
        Triangles into ``points``; (0, 3) for a point cloud.
    uvs : (n, 2) float array or None
        Texture coordinates, v up (origin bottom-left).
    colors : (n, 4) uint8 array or None
        RGBA vertex colours.
    texture : PIL.Image.Image or None
        The base-colour image (several parts' textures packed into one).
    is_point_cloud : bool
    warnings : list of str
        What the reader worked around.
    info : dict
        Reader facts (``"skinned"``: vertices taken through a skin; ``"unit_m"``: the unit the
        file declares, metres per unit; ``"up"``: the up axis it declares).
    mesh : trimesh geometry or None
        The reader's trimesh object when it made one (else built by the loader).
    """

    points: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    colors: np.ndarray | None = None
    texture: Any = None
    is_point_cloud: bool = False
    warnings: list = field(default_factory=list)
    info: dict = field(default_factory=dict)
    mesh: Any = None


@dataclass(frozen=True, eq=False)
class Support:
    """What the scan stood on (a floor, turntable, plinth or stand), removed from the body.

    Attributes
    ----------
    kind : {"floor", "turntable", "plinth"}
        From its shape: thinner than 1 % of the scan's height a floor; a round footprint a
        turntable; otherwise a plinth (a box, a stand).
    vertices : (n_support_verts, 3) float array
        Metres, model frame (the scan's frame: its top is about y = 0, where the soles are).
    faces : (n_support_faces, 3) int array
        Triangles into ``vertices``.
    uvs : (n_support_verts, 2) float array or None
    vertex_colors : (n_support_verts, 4) uint8 array or None
    source_index : (n_support_verts,) int array
        Each vertex's index in ``Scan.mesh.vertices`` (the file as read).
    top : float
        Height of its top surface in the model frame, metres.
    """

    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None
    vertex_colors: np.ndarray | None
    source_index: np.ndarray
    top: float

    @property
    def n_verts(self) -> int:
        return len(self.vertices)


@dataclass(frozen=True, eq=False)
class ScanFrame:
    """A similarity transform from a scan file's frame into the model frame.

    ``to_model(p) = scale * p @ rotation.T + translation``, with ``to_scan`` its inverse.

    Attributes
    ----------
    scale : float
        Metres per file unit (0.01 for a scan in centimetres).
    rotation : (3, 3) float array
        Proper rotation taking the file's up axis onto +Y; a signed permutation (yaw about
        the up axis is left for fitting to find).
    translation : (3,) float array
        Metres, applied after scaling and rotating: puts the scan's lowest point on y = 0 and
        its surface centroid over x = z = 0.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """The (4, 4) homogeneous matrix of ``to_model``."""
        out = np.eye(4)
        out[:3, :3] = self.scale * self.rotation
        out[:3, 3] = self.translation
        return out

    def to_model(self, points) -> np.ndarray:
        """File coordinates ``(..., 3)`` to model-frame metres ``(..., 3)``."""
        points = np.asarray(points, dtype=np.float64)
        return self.scale * (points @ self.rotation.T) + self.translation

    def to_scan(self, points) -> np.ndarray:
        """Model-frame metres ``(..., 3)`` back to file coordinates ``(..., 3)``."""
        points = np.asarray(points, dtype=np.float64)
        return ((points - self.translation) @ self.rotation) / self.scale


@dataclass(frozen=True, eq=False)
class Scan:
    """A body scan in the model frame (metres, Y up, soles on y = 0), with its file's mesh.

    Attributes
    ----------
    path : Path
        The file read.
    vertices : (n_scan_verts, 3) float array
        Metres, model frame: ``frame.to_model(mesh.vertices[source_index])`` — the file's
        vertices in their order, less a support removed (see ``support``).
    faces : (n_scan_faces, 3) int array
        Triangles as in the file (quads and polygons split), into ``vertices``; (0, 3) for a
        point cloud.
    normals : (n_scan_verts, 3) float array
        Unit vertex normals in the model frame, area-weighted from the faces; vertices at
        identical positions (UV seams, STL's one-vertex-per-corner) share one normal. A
        triangle repeated (in either winding) counts once, zero-area triangles not at all,
        and a mesh wound inside out gets its normals turned outward (see ``warnings``). Zero
        where no face touches a vertex, so all zero for a point cloud.
    frame : ScanFrame
        The one transform from the file's frame into the model frame.
    units : str
        The file's unit: ``"m"``, ``"cm"``, ``"mm"``, ``"dm"``, ``"in"`` or ``"km"``; with a
        given height (``load_scan(height_cm=...)``) or a declared unit, the named unit within
        10 % of the scale that set, else ``"scaled"`` (``frame.scale`` is the exact scale).
    up : str
        The file's axis that points up: ``"y"``, ``"-y"``, ``"z"``, ``"-z"``, ``"x"``, ``"-x"``.
    detected : dict
        How ``units`` and ``up`` were chosen: ``"units"`` and ``"up"`` are ``"detected"`` or
        ``"given"`` (``up`` also ``"floor"``: the normal of a floor sheet); ``"extents"`` the (x, y, z) extents in file units; ``"end_spread_ratio"``
        the head/feet cue (feet-end over head-end spread, > 1.1 when the sign of ``up`` was
        detected, None when ``up`` was given). ``"units"`` is ``"height"`` when a known
        stature set the scale, ``"file"`` when the file declared its unit (COLLADA).
    mesh : trimesh.Trimesh or trimesh.PointCloud
        The whole geometry as read, support included, in the file's own frame and units, as a
        viewer draws it (a glTF's node transforms and a skin's bind pose applied), with its
        visual. Never modified.
    uvs : (n_scan_verts, 2) float array or None
        Texture coordinates of a textured scan.
    vertex_colors : (n_scan_verts, 4) uint8 array or None
        RGBA colours of a scan coloured per vertex.
    texture : PIL.Image.Image or None
        The base-colour texture image of a textured scan.
    is_point_cloud : bool
        True when the file holds points and no faces.
    warnings : tuple of str
        One line per defect the loader found and worked around (the command line prints
        them): scanner dust (loose pieces), duplicate vertices or triangles, zero-area
        triangles, non-manifold edges, inside-out winding, a unit as unusual as kilometres,
        a texture or material file the OBJ names but that is missing, a skeleton already in
        the file (ignored), a point cloud (no faces), a support removed (with its vertex
        count). Empty for a clean mesh.
    support : Support or None
        The floor, turntable or plinth found under the feet and removed from the scan (its
        vertices are in no other array here), kept for an export that asks for it.
    source_index : (n_scan_verts,) int array or None
        Index of each scan vertex in ``mesh.vertices``; None when they are the same (no
        support removed).
    """

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    frame: ScanFrame
    units: str
    up: str
    detected: dict = field(repr=False)
    mesh: Any = field(repr=False)
    uvs: np.ndarray | None = field(repr=False, default=None)
    vertex_colors: np.ndarray | None = field(repr=False, default=None)
    texture: Any = field(repr=False, default=None)
    is_point_cloud: bool = False
    warnings: tuple[str, ...] = ()
    support: Support | None = field(repr=False, default=None)
    source_index: np.ndarray | None = field(repr=False, default=None)

    @property
    def n_scan_verts(self) -> int:
        return len(self.vertices)

    @property
    def n_scan_faces(self) -> int:
        return len(self.faces)

    @property
    def height(self) -> float:
        """Extent along Y in metres (the body's height when standing)."""
        return float(np.ptp(self.vertices[:, 1]))
