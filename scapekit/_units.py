"""Units and up axes: the one table of how a file's frame maps to the model frame.

The model frame is metres, Y up, facing +Z (the MakeHuman template's). A file in unit ``u``
with up axis ``a`` maps to it by ``model = UNIT_SCALES[u] * (UP_ROTATIONS[a] @ file)``; the
scan loader reads files with it and the synthetic scans are written with its inverse.
"""

from __future__ import annotations

import numpy as np

__all__ = ["UNIT_SCALES", "UP_ROTATIONS"]

#: Metres per unit, in the order the scan loader's unit detector tries them.
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "dm": 0.1, "in": 0.0254, "km": 1000.0}

#: Rotations taking each file axis onto the model's +Y (proper rotations, exact entries):
#: about X for ±Y and ±Z (so Z up, front -Y, as in Blender, lands facing +Z), about Z for ±X.
#: ``UP_ROTATIONS["z"].T`` takes the model frame to a Z-up file: (x, y, z) -> (x, -z, y).
UP_ROTATIONS = {
    "y": np.eye(3),
    "-y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}
for _rotation in UP_ROTATIONS.values():
    _rotation.setflags(write=False)
del _rotation
