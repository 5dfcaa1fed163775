"""The model frame: a scan's up axis and unit found, and the one similarity recorded.

How the up axis is found
------------------------
1. The long axis. A standing person is taller than wide or deep, so the up axis is Y or Z,
   whichever has the larger extent. X is not compared with them: in a T-pose the arm span
   along X is about the body's height (often a few per cent more), and every common scanner
   convention (Y up or Z up) puts the arms along X. X is taken only when its extent is over
   1.3 times both others (a body lying along X).
2. The sign: the head end is the compact end. The slab of the last 10 % of the long axis at
   the head end holds one blob, the top of the head (about 8 cm RMS about its centre); the
   slab at the feet end holds two feet, apart and each a foot long. The ratio of the two
   slabs' horizontal spreads (area-weighted RMS distance from the slab's centre; points
   weigh alike in a point cloud) says which end is the head. Measured feet-end / head-end
   ratios: template 3.1, 30 synthetic bodies 2.5-3.0, template with 1 cm noise 3.4, as a
   30 % point subsample 3.5, with a 10x denser head 3.5, T-posed 2.0, feet pulled together
   1.4, cropped above the ankles 2.7, the knees 2.0, mid-thigh 1.9, below the head 1.7,
   below the neck 1.5; the same with Y up, Z up and either upside down.
   Limits: arms raised so the hands are level with the head fool it (1 / 1.4: the top slab
   holds hands and head; arms straight up pass again at 1.7); a floor patch wider than the
   body is tall makes a horizontal axis the longest; sitting or kneeling people and stray
   points far from the body are untested. Within 10 % of a tie :func:`load_scan` refuses to
   guess. Pass ``up=`` in all these cases.

How the unit is found
---------------------
The body's extent along the up axis must be a human height, 1.0–2.3 m (a cropped or kneeling
scan can be 1.0 m). The first of m, cm, mm, dm, in (inches) and km (a warning: an exporter's
scale gone wrong) that makes it one is taken;
the ranges do not overlap, so at most one fits. Children under 1.0 m need ``units=``.
"""

from __future__ import annotations

import numpy as np

from .._units import UNIT_SCALES, UP_ROTATIONS
from ..errors import BadInputError
from ._types import ScanFrame

HUMAN_HEIGHT_M = (1.0, 2.3)
_END_SLAB = 0.10  # fraction of the long axis in each end slab of the head/feet cue
_TIE = 1.10  # spread ratios closer to 1 than this are refused as a guess
_X_DOMINANCE = 1.3  # X is the long axis only when this much longer than Y and Z


def _end_spread(points, weights, axis, inside):
    """Area-weighted RMS distance from their centre of the slab's points, across ``axis``."""
    across = np.delete(points[inside], axis, axis=1)
    w = weights[inside]
    if w.sum() <= 0:
        return 0.0
    centre = w @ across / w.sum()
    return float(np.sqrt(w @ np.sum((across - centre) ** 2, axis=1) / w.sum()))


def _detect_up(path, points, weights):
    """The file's up axis and the feet-end / head-end spread ratio that chose its sign."""
    extents = np.ptp(points, axis=0)
    if extents[0] > _X_DOMINANCE * max(extents[1], extents[2]):
        axis = 0
    else:
        axis = 1 if extents[1] >= extents[2] else 2
    height = points[:, axis]
    low, high = height.min(), height.max()
    slab = _END_SLAB * (high - low)
    spread_low = _end_spread(points, weights, axis, height <= low + slab)
    spread_high = _end_spread(points, weights, axis, height >= high - slab)
    name = "xyz"[axis]
    small, large = sorted((spread_low, spread_high))
    if small <= 0 or large < _TIE * small:
        raise BadInputError(
            f"{path}: cannot tell the head end from the feet end along {name} (end spreads "
            f"{spread_low:.3g} and {spread_high:.3g} file units); pass up='{name}' or up='-{name}'"
        )
    ratio = spread_low / spread_high
    return (name if ratio > 1 else f"-{name}"), float(max(ratio, 1 / ratio))


def _detect_units(path, height, up):
    lo, hi = HUMAN_HEIGHT_M
    for unit, scale in UNIT_SCALES.items():
        if lo <= height * scale <= hi:
            return unit
    raise BadInputError(
        f"{path}: the body is {height:.4g} units tall along {up}, which is no human height "
        f"({lo:.1f}-{hi:.1f} m) in {', '.join(UNIT_SCALES)}; pass units= (--units) or the person's "
        f"known height height_cm= (--height CM) (or up= if {up} is not up)"
    )


def nearest_unit(scale: float) -> str:
    """The named unit (``UNIT_SCALES``) within 10 % of ``scale`` metres per file unit, else
    ``"scaled"`` (a file in no unit: ``ScanFrame.scale`` says how many metres a unit is)."""
    unit = min(UNIT_SCALES, key=lambda u: abs(np.log(UNIT_SCALES[u] / scale)))
    return unit if abs(np.log(UNIT_SCALES[unit] / scale)) < np.log(1.1) else "scaled"


def scale_and_units(path, height, up, *, units=None, height_cm=None, declared=None):
    """``(scale, units, how)``: metres per file unit, its name, and how it was chosen.

    ``height`` is the body's extent along ``up`` in file units. A known stature
    (``height_cm``) sets the scale exactly (``how="height"``); a given unit is used as given;
    a unit the file declares (``declared``, metres per unit: COLLADA's ``<unit>``) is used
    when it makes the body a human height (``how="file"``); else the unit is detected.
    """
    if height_cm is not None:
        scale = height_cm / 100.0 / height
        return scale, nearest_unit(scale), "height"
    if units is not None:
        return UNIT_SCALES[units], units, "given"
    lo, hi = HUMAN_HEIGHT_M
    if declared is not None and lo <= height * declared <= hi:
        return declared, nearest_unit(declared), "file"
    units = _detect_units(path, height, up)
    return UNIT_SCALES[units], units, "detected"


def model_frame(points, weights, scale, up) -> ScanFrame:
    """The similarity taking file points into the model frame: scaled to metres, ``up`` turned
    onto +Y, the lowest point on y = 0 and the surface centroid (``weights``: vertex areas)
    over x = z = 0."""
    rotation = UP_ROTATIONS[up]
    rotated = scale * (points @ rotation.T)
    centre = weights @ rotated / weights.sum()
    translation = np.array([-centre[0], -rotated[:, 1].min(), -centre[2]])
    return ScanFrame(scale=float(scale), rotation=rotation.copy(), translation=translation)
