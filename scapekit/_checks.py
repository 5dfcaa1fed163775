"""The package's one input checker.

Every public entry point that takes arrays from a user calls these first (in the manner of
trimesh's ``util.is_shape`` and potpourri3d's ``validate_mesh``): each returns a clean,
contiguous array of the documented dtype or raises :class:`~scapekit.errors.BadInputError`
with one line that names the argument, the shape it should have and the shape it has.
Axis names follow the package's vocabulary (``n_verts``, ``n_faces``, ``n_joints`` ...).

Examples
--------
>>> import numpy as np
>>> from scapekit._checks import as_mesh
>>> V, F = as_mesh(np.eye(3), [[0, 1, 2]])
>>> V.dtype, F.dtype
(dtype('float64'), dtype('int64'))
>>> as_mesh(np.eye(3), [[0, 1, 3]])
Traceback (most recent call last):
...
scapekit.errors.BadInputError: faces index vertices outside 0..2 (min 0, max 3)
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping

import numpy as np

from .errors import BadInputError

__all__ = ["as_points", "as_point_batch", "as_point_stack", "as_faces", "as_mesh", "as_parents", "as_array",
           "as_weights", "as_colors", "as_rotations", "as_choice", "as_positive"]


def _shape(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _asarray(value: Any, name: str, expected: str) -> np.ndarray:
    try:
        return np.asarray(value)
    except (TypeError, ValueError):
        raise BadInputError(f"{name} should be {expected}; could not make an array of it") from None


def _finite(arr: np.ndarray, name: str, what: str = "coordinates") -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        rows = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1) if arr.ndim > 1 else ~np.isfinite(arr)
        count = int(rows.sum())
        more = f"; {count} rows in all" if count > 1 else ""
        raise BadInputError(f"{name} contain non-finite {what} (NaN or infinity in row "
                            f"{int(np.flatnonzero(rows)[0])}{more})")
    return arr


def as_points(value: Any, name: str = "points", *, n: int | None = None, axis: str = "n",
              rows: str = "") -> np.ndarray:
    """``value`` as a finite, C-contiguous ``(n, 3)`` float64 array.

    Parameters
    ----------
    value : array_like
    name : str
        The argument's name, as the error message gives it.
    n : int, optional
        The number of rows it must have.
    axis : str
        The name of its first axis in messages (``"n_verts"``, ``"n_scan_verts"`` ...).
    rows : str
        What fixes ``n``, for the message ("the template's vertex count").
    """
    expected = f"an ({axis if n is None else n}, 3) float array"
    arr = _asarray(value, name, expected)
    if arr.dtype.kind not in "iuf" or arr.ndim != 2 or arr.shape[1] != 3:
        hint = f"; for a single point pass {name}.reshape(1, 3)" if arr.shape == (3,) else ""
        raise BadInputError(f"{name} should be {expected}, got shape {_shape(arr.shape)} and "
                            f"dtype {arr.dtype}{hint}")
    if n is not None and len(arr) != n:
        raise BadInputError(f"{name} should have {n} rows{f' ({rows})' if rows else ''}, "
                            f"got {len(arr)}")
    return _finite(np.ascontiguousarray(arr, dtype=np.float64), name)


def as_point_batch(value: Any, name: str, n: int) -> np.ndarray:
    """``value`` as a finite ``(n_bodies, n, 3)`` float64 array; one ``(n, 3)`` array is a
    batch of one."""
    arr = _asarray(value, name, f"an (n_bodies, {n}, 3) float array")
    if arr.ndim == 2:
        arr = arr[None]
    if arr.dtype.kind not in "iuf" or arr.ndim != 3 or arr.shape[1:] != (n, 3):
        raise BadInputError(f"{name} should be an (n_bodies, {n}, 3) float array, got shape "
                            f"{_shape(arr.shape)} and dtype {arr.dtype}")
    return _finite(np.ascontiguousarray(arr, dtype=np.float64), name)


def as_point_stack(value: Any, name: str = "vertices", *, n: int | None = None) -> np.ndarray:
    """``value`` as a finite ``(..., n, 3)`` float array: one mesh's points or a stack of them.

    Unlike :func:`as_points` the float dtype is kept (a float32 stack stays float32: the model
    build measures batches of bodies in float32); integers become float64. No copy is made of
    an array that already fits.
    """
    expected = f"an (..., {'n_verts' if n is None else n}, 3) float array"
    arr = _asarray(value, name, expected)
    if arr.dtype.kind not in "iuf" or arr.ndim < 2 or arr.shape[-1] != 3 \
            or (n is not None and arr.shape[-2] != n):
        raise BadInputError(f"{name} should be {expected}, got shape {_shape(arr.shape)} and "
                            f"dtype {arr.dtype}")
    if arr.dtype.kind != "f":
        arr = arr.astype(np.float64)
    _finite(arr.reshape(-1, 3), name)
    return arr


def _integers(arr: np.ndarray, name: str, expected: str) -> np.ndarray:
    """Integer arrays as int64; float arrays holding whole numbers are accepted too."""
    if arr.dtype.kind in "iu":
        return np.ascontiguousarray(arr, dtype=np.int64)
    if arr.size == 0 or (arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))):
        return np.ascontiguousarray(arr, dtype=np.int64)
    raise BadInputError(f"{name} should be {expected}, got dtype {arr.dtype}")


def as_faces(value: Any, n_verts: int, name: str = "faces", *, allow_empty: bool = False) -> np.ndarray:
    """``value`` as a C-contiguous ``(n_faces, 3)`` int64 array of indices into ``n_verts``
    vertices; with ``allow_empty``, any empty value (``[]`` too) is ``(0, 3)``."""
    expected = "an (n_faces, 3) integer array"
    arr = _asarray(value, name, expected)
    if allow_empty and arr.size == 0:
        return np.zeros((0, 3), np.int64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise BadInputError(f"{name} should be {expected}, got shape {_shape(arr.shape)}")
    arr = _integers(arr, name, expected)
    if len(arr) == 0:
        if allow_empty:
            return arr
        raise BadInputError(f"{name} is empty; a surface needs at least one triangle")
    lo, hi = int(arr.min()), int(arr.max())
    if lo < 0 or hi >= n_verts:
        raise BadInputError(f"{name} index vertices outside 0..{n_verts - 1} (min {lo}, max {hi})")
    return arr


def as_mesh(vertices: Any, faces: Any, *, names: tuple[str, str] = ("vertices", "faces"),
            n_verts: int | None = None, allow_empty: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` as ``(n_verts, 3)`` float64 and ``(n_faces, 3)`` int64 arrays."""
    V = as_points(vertices, names[0], n=n_verts, axis="n_verts")
    return V, as_faces(faces, len(V), names[1], allow_empty=allow_empty)


def as_parents(value: Any, n_joints: int | None = None, name: str = "parents", *,
               topological: bool = False, bone_names: Iterable[str] | None = None) -> np.ndarray:
    """A skeleton's parent indices as a ``(n_joints,)`` int64 array, ``-1`` for a root.

    ``topological=True`` also requires each bone's parent to come before it (the order
    forward kinematics and glTF writers walk).
    """
    expected = f"an ({'n_joints' if n_joints is None else n_joints},) integer array (one parent per " \
               "joint, -1 for a root)"
    arr = _asarray(value, name, expected)
    if arr.ndim != 1 or (n_joints is not None and len(arr) != n_joints):
        raise BadInputError(f"{name} should be {expected}, got shape {_shape(arr.shape)}")
    arr = _integers(arr, name, expected)
    n = len(arr)
    index = np.arange(n)
    bad = np.flatnonzero((arr < -1) | (arr >= n) | (arr == index)
                         | ((arr >= index) if topological else False))
    if bad.size:
        j = int(bad[0])
        label = f"bone {j}" + (f" ({list(bone_names)[j]!r})" if bone_names is not None else "")
        rule = "list each bone's parent before it" if topological else f"hold joint indices in [-1, {n - 1}]"
        raise BadInputError(f"{name} should {rule}, and no bone is its own parent; {label} has "
                            f"parent {int(arr[j])}")
    return arr


def as_array(value: Any, name: str, axes: tuple, sizes: dict | None = None, *,
             integer: bool = False, finite: bool = True) -> np.ndarray:
    """``value`` as an array whose shape matches ``axes``.

    Each axis is an int (that exact length) or a name: a name seen before in ``sizes`` must
    have the same length, a new one is recorded there, so several arguments can be checked
    against each other (``as_array(w, "weights", ("n_verts", "n_joints"), sizes)``).
    """
    sizes = {} if sizes is None else sizes
    expected = _shape(axes) + " " + ("integer" if integer else "float") + " array"
    arr = _asarray(value, name, "a numeric array")
    if arr.dtype.kind not in "iufb":
        raise BadInputError(f"{name} should be an {expected}, got dtype {arr.dtype}")
    if arr.ndim != len(axes):
        raise BadInputError(f"{name} should be an {expected}, got shape {_shape(arr.shape)}")
    for ax, n in zip(axes, arr.shape):
        if isinstance(ax, int) and n != ax or isinstance(ax, str) and sizes.get(ax, n) != n:
            known = ", ".join(f"{k} = {v}" for k, v in sizes.items() if k in axes)
            raise BadInputError(f"{name} should be an {expected}" + (f" ({known})" if known else "")
                                + f", got shape {_shape(arr.shape)}")
        if isinstance(ax, str):
            sizes[ax] = n
    if integer:
        return _integers(arr, name, f"an {expected}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    return _finite(arr, name, "values") if finite else arr


def as_weights(value: Any, n_verts: int, name: str = "weights", *, n_joints: int | None = None,
               keep_sparse: bool = False):
    """Skin weights as a finite dense ``(n_verts, n_joints)`` float64 array (sparse accepted).

    ``keep_sparse=True`` returns a sparse matrix as it is, once its shape and stored values are
    checked (linear blend skinning multiplies by it without densifying).
    """
    import scipy.sparse as sp

    axes = (n_verts, "n_joints" if n_joints is None else n_joints)
    if sp.issparse(value):
        if not keep_sparse:
            return as_array(value.toarray(), name, axes)
        if value.ndim != 2 or value.shape[0] != n_verts or n_joints is not None and value.shape[1] != n_joints:
            raise BadInputError(f"{name} should be an {_shape(axes)} float array, got a sparse "
                                f"matrix of shape {_shape(value.shape)}")
        if not np.all(np.isfinite(value.data)):
            raise BadInputError(f"{name} contain non-finite values (NaN or infinity)")
        return value
    return as_array(value, name, axes)


def as_colors(value: Any, n_verts: int, name: str = "colors") -> np.ndarray:
    """Per-vertex RGB colours in [0, 1] as float32 ``(n_verts, 3)``; one RGB triple is
    broadcast to every vertex, an alpha column dropped."""
    arr = _asarray(value, name, "an (n_verts, 3) RGB float array in [0, 1]")
    if arr.dtype.kind not in "iuf":
        raise BadInputError(f"{name} should be an (n_verts, 3) RGB float array in [0, 1], got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.shape == (3,):
        arr = np.broadcast_to(arr, (n_verts, 3))
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise BadInputError(f"{name} should be an (n_verts, 3) RGB float array in [0, 1] (or a single "
                            f"RGB triple), got shape {_shape(arr.shape)}")
    if arr.shape[0] != n_verts:
        raise BadInputError(f"{name} should have one row per vertex ({n_verts}), got {arr.shape[0]}")
    arr = _finite(arr[:, :3], name, "values")
    if arr.min() < 0.0 or arr.max() > 1.0:
        hint = " (they look like 0-255 values: divide by 255)" if arr.max() > 1.0 else ""
        raise BadInputError(f"{name} should be in [0, 1], got values in [{arr.min():g}, {arr.max():g}]{hint}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def as_rotations(value: Any, name: str = "rotations", *, n: int | None = None,
                 tolerance: float = 1e-4) -> np.ndarray:
    """A stack of rotation matrices, ``(n, 3, 3)``, snapped to the nearest exact rotations.

    Matrices further than ``tolerance`` from orthonormal, or with determinant ≤ 0, are refused.
    """
    arr = as_array(value, name, ("n" if n is None else n, 3, 3))
    gram = np.einsum("nij,nik->njk", arr, arr)
    bad = np.flatnonzero((np.abs(gram - np.eye(3)).max(axis=(1, 2)) > tolerance)
                         | (np.linalg.det(arr) <= 0))
    if bad.size:
        raise BadInputError(f"{name}[{bad[0]}] is not a rotation matrix (orthonormal, determinant +1); "
                            f"{bad.size} matrix(es) affected")
    u, _, vt = np.linalg.svd(arr)
    return u @ vt


def as_choice(value: Any, choices: Iterable | Mapping, name: str) -> Any:
    """``value`` if it is one of ``choices``, else an error listing them."""
    options = list(choices)
    if value not in options:
        raise BadInputError(f"{name} should be one of {', '.join(map(repr, options))}, got {value!r}")
    return value


def as_positive(value: Any, name: str, *, integer: bool = False, allow_zero: bool = False) -> float | int:
    """A finite positive number (``allow_zero``: non-negative), as float or int."""
    kind = "integer" if integer else "number"
    try:
        number = int(value) if integer else float(value)
        if integer and number != value:
            raise ValueError
    except (TypeError, ValueError):
        raise BadInputError(f"{name} should be a positive {kind}, got {value!r}") from None
    if not np.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        raise BadInputError(f"{name} should be a {'non-negative' if allow_zero else 'positive'} "
                            f"{kind}, got {value!r}")
    return number
