"""glTF 2.0 binary (GLB) export of a skinned avatar, and a reader to check what was written.

The exported file holds one mesh (positions, area-weighted normals, optional texture
coordinates and colours), one skin (the bone hierarchy as nodes, inverse bind matrices,
four influences per vertex) and optional animations, as the glTF 2.0 specification
(Khronos, 2017) lays them out. glTF's own frame is the model frame: metres, +Y up, +Z front,
so positions are written unchanged.

Layout of the file:

- nodes ``0 .. n_joints - 1`` are the bones, named after them, in the order given (parents
  first); node ``n_joints`` holds the mesh and the skin and sits at the scene root with an
  identity transform (glTF ignores a skinned mesh node's own transform); a skeleton with
  several roots gets one more, untransformed node above them (a skin needs a common root);
- joint ``j`` of the skin is node ``j``; its inverse bind matrix inverts the bone's world rest
  matrix ``[R_j | p_j]`` (rotation ``R_j``, head position ``p_j``);
- animation channels sample each bone node's local rotation / translation (LINEAR).

Modules: :mod:`.validate` (the inputs, checked before any work), :mod:`.buffer` (the binary
buffer, its views and accessors), :mod:`.write` (:func:`write_glb`), :mod:`.read`
(:func:`read_glb_skin`).
"""

from .read import read_glb_skin as read_glb_skin
from .write import write_glb as write_glb

__all__ = ["write_glb", "read_glb_skin"]
