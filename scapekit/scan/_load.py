"""Loading a 3D scan of a person and bringing it into the model frame.

The fitting stage (§4.3 of Feng et al., the scan Y = {Z, F}) wants the scan where the model
lives: metres, Y up, soles on y = 0, centred over the origin. Scan files come in any unit, with
Y or Z up, as scene graphs or skinned characters, standing on a floor or a plinth. So
:func:`load_scan` reads the file as a viewer draws it (:mod:`._formats`, :mod:`._gltf`,
:mod:`._collada`), checks and repairs what it can (:mod:`._hygiene`), finds the up axis,
removes what the person stands on (:mod:`._supports`), finds the unit from the body's height
(:mod:`._frame`, whose docstring says how) and records the one similarity transform it applies
as a :class:`ScanFrame`. The file's own mesh, texture and vertex colours are kept for export.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._units import UNIT_SCALES, UP_ROTATIONS
from ..errors import BadInputError
from ._formats import _check_declared_faces, _check_file, _missing_obj_files, read
from ._frame import _detect_up, model_frame, scale_and_units
from ._hygiene import (_FLIPPED, MIN_FACES, _check_figures, _check_geometry, _outwardness,
                       _shared_normals, _surface, _usable_texture, _vertex_areas, _weld)
from ._supports import find_support, floor_up
from ._types import RawMesh, Scan, Support

__all__ = ["load_scan"]

_HEIGHT_CM = (40.0, 260.0)  # a given stature outside this is a typo (metres, millimetres)


def _checked_options(units, up, max_faces, height_cm):
    """load_scan's options checked: (units, up, height_cm), or a one-line BadInputError."""
    units = _check_choice(units, UNIT_SCALES, "units")
    up = _check_choice(None if up is None else str(up).lower().lstrip("+"), UP_ROTATIONS, "up")
    if isinstance(max_faces, bool) or not isinstance(max_faces, (int, np.integer)) or max_faces < 1:
        raise BadInputError(f"max_faces must be a positive whole number, got {max_faces!r}")
    return units, up, _check_height(height_cm, units)


def _found_up(path, points, surface, cross, weights, figures, detected, find_supports):
    """The file's up axis when none is given: the floor's normal if it stands on one, else its
    longest axis, its sign from how the feet end and the head end spread (:func:`_detect_up`);
    ``detected`` records which."""
    up = floor_up(points, surface, cross) if find_supports else None
    if up is not None:
        detected["up"] = "floor"
        return up
    try:
        up, detected["end_spread_ratio"] = _detect_up(path, points, weights)
    except BadInputError:
        _check_figures(path, points, surface, *figures)  # two people say so first
        raise
    return up


def load_scan(path: str | os.PathLike, *, units: str | None = None, up: str | None = None,
              height_cm: float | None = None, find_supports: bool = True,
              max_faces: int = 3_000_000) -> Scan:
    """Read a scan (OBJ, PLY, STL, OFF, GLB, glTF or COLLADA) and bring it into the model frame.

    The file is opened read-only and read as a viewer shows it:

    - OBJ, PLY, STL, OFF by trimesh with ``process=False``: no vertex is merged, moved or
      dropped by processing. STL has one vertex per triangle corner; an OBJ vertex with
      several UVs is split into one vertex per UV along texture seams, and OBJ vertices no
      face uses are dropped.
    - GLB / glTF: the default scene's node tree (TRS and matrices) applied, every triangle
      primitive merged, a skinned mesh in the pose viewers draw (joint world matrices ×
      inverse bind matrices; the mesh node's own transform ignored, as glTF says), morph
      targets at their default weights.
    - COLLADA (``.dae``, needs pycollada): every mesh of the scene at its node's matrix,
      skinned meshes in their bind pose; a unit the file declares is used when it makes the
      body a human height.

    Several parts' textures are packed into one texture (each baked with its base-colour
    factor), their UVs remapped; point clouds beside meshes are left out.

    What can be worked around is, and said in ``Scan.warnings``: loose specks around the
    body (scanner dust; the fit's robust pairing down-weights them), duplicate vertices and
    triangles, zero-area triangles, non-manifold edges, a mesh wound inside out (its normals
    are turned outward; the file's faces are not touched), a scan in kilometres, an OBJ
    whose material or texture file is missing (loaded untextured), a skeleton already in the
    file (its drawn pose is taken; the mesh is rigged anew), and a floor, turntable or
    plinth under the feet (removed from the scan; ``Scan.support`` keeps it).

    Parameters
    ----------
    path : str or path-like
        The scan file. Names with spaces or non-ASCII characters are fine.
    units : {"m", "cm", "mm", "dm", "in", "km"}, optional
        The file's unit. Detected from the body's height (1.0–2.3 m) when omitted.
    up : {"y", "-y", "z", "-z", "x", "-x"}, optional
        The file axis pointing from the feet to the head. Detected when omitted: the longer
        of Y and Z, its sign from which end is compact (the head); see :mod:`._frame`.
    height_cm : float, optional
        The person's known height (stature) in centimetres, 40–260: sets the scale so the
        body (without its support) is that tall, whatever unit the file is in. Not with
        ``units``.
    find_supports : bool
        Look for a floor, turntable or plinth under the feet and remove it (see
        :mod:`._supports`); ``False`` keeps every vertex in the scan.
    max_faces : int
        Refuse meshes with more triangles than this (decimate them first). A PLY, OFF or
        binary STL header, or an OBJ's face lines, that declare more are refused before the
        file is parsed.

    Returns
    -------
    Scan
        ``vertices`` in metres, Y up, lowest body point on y = 0, surface centroid over
        x = z = 0; ``mesh`` untouched in the file's frame.

    Raises
    ------
    BadInputError
        One line naming the file: missing or empty file, unsupported type (an FBX, a Blender
        file ...: names the converter), content of another format than the name says (rename
        it), unreadable or truncated data, compressed glTF geometry, a broken skin, NaN /
        infinite coordinates, faces past the vertex array, fewer than 100 faces (or points),
        more than ``max_faces`` faces, several body-sized pieces side by side (two people), a
        height that is human in none of the units (pass ``units=`` or ``height_cm=``), or no
        clear head end (pass ``up=``).

    Examples
    --------
    >>> import tempfile, trimesh
    >>> from pathlib import Path
    >>> from scapekit.assets import load_template
    >>> t = load_template()
    >>> file = Path(tempfile.mkdtemp()) / "body.ply"
    >>> _ = trimesh.Trimesh(t.vertices * 100, t.faces, process=False).export(file)  # cm
    >>> scan = load_scan(file)
    >>> scan.units, scan.up, round(scan.height, 3)
    ('cm', 'y', 1.666)
    >>> bool(np.allclose(scan.frame.to_scan(scan.vertices), t.vertices * 100))
    True
    >>> round(load_scan(file, height_cm=180).height, 3)
    1.8
    """
    path = Path(path)
    units, up, height_cm = _checked_options(units, up, max_faces, height_cm)

    file_type = _check_file(path)
    _check_declared_faces(path, file_type, max_faces)
    raw = read(path, file_type)
    points, faces, is_point_cloud = raw.points, raw.faces, raw.is_point_cloud
    _check_geometry(path, points, faces, is_point_cloud, max_faces)
    uvs, texture, texture_warnings = _usable_texture(path, raw.uvs, raw.texture)
    colors = raw.colors
    welded = _weld(points)
    # STL has one vertex per corner, a textured mesh one per UV at seams: duplicates by design
    surface, cross, warnings, figures = _surface(path, points, faces, welded,
                                                 warn_duplicates=file_type != "stl" and uvs is None)
    warnings = list(raw.warnings) + warnings + texture_warnings
    if not is_point_cloud and len(surface) < MIN_FACES:
        raise BadInputError(
            f"{path}: only {len(surface)} of its {len(faces)} triangles have an area (the others "
            "are flat or repeats); that is no body surface: the file is corrupt, export the scan again"
        )
    if is_point_cloud:
        warnings.append(f"{path}: holds points and no faces: it can be fitted (without normals) "
                        "but not rigged or reshaped")
    weights = _vertex_areas(points, surface, cross)
    extents = np.ptp(points, axis=0)
    detected: dict[str, Any] = {
        "units": "given" if units else "detected",
        "up": "given" if up else "detected",
        "extents": tuple(float(e) for e in extents),
        "end_spread_ratio": None,
    }
    if up is None:
        up = _found_up(path, points, surface, cross, weights, figures, detected, find_supports)
    rotation = UP_ROTATIONS[up]
    outward = -1.0 if _outwardness(points, surface, cross, weights) < _FLIPPED else 1.0

    found = find_support(points @ rotation.T, surface, outward) if find_supports else None
    keep = None if found is None else np.flatnonzero(~found["vertices"])
    on_body = slice(None) if found is None else ~found["vertices"][surface].any(axis=1)
    pieces = figures[0][on_body]
    _check_figures(path, points, surface[on_body], pieces, np.intersect1d(figures[1], pieces))
    body = _Body(points, faces, surface, cross, weights, uvs, colors, welded, keep)
    if keep is not None and len(body.surface) < MIN_FACES:
        raise BadInputError(f"{path}: once the {found['kind']} under it is removed, only "
                            f"{len(body.surface)} triangles are left: no body on it; check that "
                            "this is the right file (or pass find_supports=False)")

    axis = "xyz".index(up[-1])
    body_height = float(np.ptp(body.points[:, axis]))
    scale, units, detected["units"] = scale_and_units(
        path, body_height, up, units=units, height_cm=height_cm,
        declared=None if detected["units"] == "given" else raw.info.get("unit_m"))
    if detected["units"] == "height":
        detected["height_cm"] = float(height_cm)
    if units == "km" and detected["units"] == "detected":
        warnings.append(f"{path}: the scan is in kilometres ({body_height:.4g} km tall), an "
                        "unusual unit; scaled to metres (pass units= if that is wrong)")
    if found is not None:  # the body's winding, not the support's (a big floor swings it)
        outward = -1.0 if _outwardness(body.points, body.surface, body.cross, body.weights) < _FLIPPED else 1.0
    frame = model_frame(body.points, body.weights, scale, up)
    vertices = frame.to_model(body.points)
    # a proper rotation and a positive scale turn file-frame face normals into model-frame ones
    normals = (np.zeros_like(vertices) if is_point_cloud
               else outward * _shared_normals(body.points, body.welded, body.surface, rotation))
    if outward < 0:
        warnings.append(f"{path}: the triangles are wound inside out (normals point into the body); "
                        "their normals were turned outward for fitting (the file is unchanged)")
    support = None if found is None else _support(path, found, raw, surface, uvs, colors, frame, warnings)

    if file_type == "obj":
        missing = _missing_obj_files(path)
        if missing:
            texture = None  # trimesh stands in a placeholder image
            warnings.extend(f"{path}: {what} is missing; the scan is loaded without its texture"
                            for what in missing)
    for array in (vertices, body.faces, normals, frame.rotation, frame.translation, body.uvs,
                  body.colors, keep):
        if array is not None:
            array.setflags(write=False)
    return Scan(path=path, vertices=vertices, faces=body.faces, normals=normals, frame=frame,
                units=units, up=up, detected=detected, mesh=_trimesh(raw, uvs, colors, texture),
                uvs=body.uvs, vertex_colors=body.colors, texture=texture,
                is_point_cloud=is_point_cloud, warnings=tuple(warnings), support=support,
                source_index=keep)


class _Body:
    """The scan's arrays less the support's vertices (all of them when ``keep`` is None)."""

    def __init__(self, points, faces, surface, cross, weights, uvs, colors, welded, keep):
        if keep is None:
            self.points, self.faces, self.surface, self.weights = points, faces, surface, weights
            self.uvs, self.colors, self.welded, self.cross = uvs, colors, welded, cross
            return
        new = np.full(len(points), -1, dtype=np.int64)
        new[keep] = np.arange(len(keep))
        whole = (new[faces] >= 0).all(axis=1)
        kept = (new[surface] >= 0).all(axis=1)
        self.points = points[keep]
        self.faces = new[faces[whole]]
        self.surface = new[surface[kept]]
        self.cross = cross[kept]
        self.weights = _vertex_areas(self.points, self.surface, self.cross)
        self.uvs = None if uvs is None else uvs[keep]
        self.colors = None if colors is None else colors[keep]
        self.welded = _weld(self.points)


def _support(path, found, raw: RawMesh, surface, uvs, colors, frame, warnings) -> Support:
    """The removed support as its own mesh in the model frame (with the rim it shares with the
    feet, so a kept support shows whole), and the warning that says so.

    ``found["faces"]`` masks ``surface`` (the usable triangles :func:`find_support` searched),
    not the file's faces: the two differ where the file has flat or repeated triangles."""
    faces = surface[found["faces"]]
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    top = float(frame.scale * found["top"] + frame.translation[1])
    n_removed = int(found["vertices"].sum())
    warnings.append(f"{path}: a {found['kind']} under the feet ({n_removed:,} vertices) is not "
                    "part of the body: it is left out of the fit and the avatar (keep_support / "
                    "--keep-support keeps it in the avatar, unskinned)")
    arrays = [frame.to_model(raw.points[used]), inverse.reshape(-1, 3),
              None if uvs is None else uvs[used], None if colors is None else colors[used], used]
    for array in arrays:
        if array is not None:
            array.setflags(write=False)
    return Support(kind=found["kind"], vertices=arrays[0], faces=arrays[1], uvs=arrays[2],
                   vertex_colors=arrays[3], source_index=arrays[4], top=top)


def _trimesh(raw: RawMesh, uvs, colors, texture):
    """The reader's trimesh geometry, or one built from its arrays (glTF, COLLADA, merged parts)."""
    if raw.mesh is not None:
        return raw.mesh
    import trimesh

    if raw.is_point_cloud:
        return trimesh.PointCloud(raw.points, colors=colors)
    if uvs is not None:
        visual = trimesh.visual.TextureVisuals(uv=uvs, image=texture)
    else:
        visual = trimesh.visual.ColorVisuals(vertex_colors=colors) if colors is not None else None
    return trimesh.Trimesh(raw.points, raw.faces, visual=visual, process=False)


def _check_choice(value, choices, name):
    if value is None:
        return None
    key = str(value).lower()
    if key not in choices:
        raise BadInputError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return key


def _check_height(height_cm, units):
    if height_cm is None:
        return None
    lo, hi = _HEIGHT_CM
    if isinstance(height_cm, bool) or not isinstance(height_cm, (int, float, np.integer, np.floating)) \
            or not np.isfinite(height_cm) or not lo <= height_cm <= hi:
        raise BadInputError(f"height_cm is the person's height in centimetres, {lo:.0f} to {hi:.0f}; "
                            f"got {height_cm!r}")
    if units is not None:
        raise BadInputError("pass units or height_cm, not both: a known height sets the scale itself")
    return float(height_cm)
