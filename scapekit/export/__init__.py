"""Export: the avatar as a binary glTF 2.0 file (skinned mesh, skeleton, animations).

:func:`write_glb` writes one ``.glb`` that game engines and viewers load as a rigged
character; :func:`read_glb_skin` reads its mesh, skeleton and skin back for checking.
"""

from .gltf import read_glb_skin as read_glb_skin
from .gltf import write_glb as write_glb
from .animation import pose_clip, walk_cycle, walk_cycle_for_rig  # noqa: F401 (re-exports)
from ._avatar import AvatarParts as AvatarParts
from ._avatar import write_avatar as write_avatar
from ._avatar import write_fit as write_fit
from ._html import write_player_html as write_player_html
