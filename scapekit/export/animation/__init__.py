"""The CC0 walk cycle, played from its Blender f-curves and retargeted onto any rig.

The walk (MakeHuman / MPFB2 ``walkcycles/crappy_experimental_female.json``, CC0) is a set of
Blender f-curves for the ``default_no_toes`` rig *with MPFB's IK helpers*: the legs and arms
are driven by IK targets (``left_foot_ik``, ``left_knee_ik``, ``left_hand_ik``,
``left_elbow_ik``, ...), the spine, neck, head, clavicles and toes by forward-kinematic Euler
angles, and the ``root`` bone (at the hips) carries the body forward. One cycle is 40 frames
(two steps); MPFB plays it repeated, adding each cycle's forward travel to the root and to
the foot, knee and elbow targets.

This package, in the order the data flows:

1. :mod:`.fcurves` evaluates the f-curves as Blender does (cubic Bézier segments in
   (frame, value) between keyframes, the seam keys' handles recomputed across the loop):
   :func:`sample_walk_cycle`;
2. :mod:`.source_pose` poses the template's ``default_no_toes`` skeleton with it: FK for the
   Euler-driven bones, an analytic two-bone IK per limb, and the corrections that fit the
   walk, keyed on another body, to the template;
3. :mod:`.retarget` carries it onto a rig by world-space rotation deltas, stride scaled by
   leg length, feet on the floor: :func:`walk_cycle`, :func:`walk_cycle_for_rig`;
4. :mod:`.playback` plays a clip on a rig, as a glTF viewer does: :func:`pose_clip` (bone
   frames and joints per key), :func:`skin_clip` (the skinned mesh per key).

Frames: the model frame (metres, +Y up, the template facing +Z).
"""

from .fcurves import sample_walk_cycle as sample_walk_cycle
from .playback import pose_clip as pose_clip
from .playback import skin_clip as skin_clip
from .retarget import BONE_MAPS as BONE_MAPS
from .retarget import HIPS as HIPS
from .retarget import walk_cycle as walk_cycle
from .retarget import walk_cycle_for_rig as walk_cycle_for_rig

__all__ = ["walk_cycle", "walk_cycle_for_rig", "pose_clip", "skin_clip", "sample_walk_cycle",
           "BONE_MAPS", "HIPS"]
