"""Rig transfer (§5.2): the fitted model's skeleton and skin weights carried onto the scan.

Joints by interpolated mean-value coordinates (eq. 6), skin weights by harmonic
interpolation (eq. 7), with the barycentric projection (Fig. 6, left) as baseline and as the
fallback for scan islands that the model does not touch.
"""

from .boneheat import BoneHeatSolver as BoneHeatSolver
from .boneheat import bone_heat_weights as bone_heat_weights
from .harmonic import HarmonicSolver as HarmonicSolver
from .harmonic import HarmonicWeights as HarmonicWeights
from .harmonic import compatible_boundary as compatible_boundary
from .harmonic import harmonic_weights as harmonic_weights
from .transfer import barycentric_weights as barycentric_weights
from .transfer import closest_triangle_barycentrics as closest_triangle_barycentrics
from .transfer import interpolation_matrix as interpolation_matrix
from .transfer import transfer_joint_coordinates as transfer_joint_coordinates
from .stage import Rig as Rig
from .stage import rig_scan as rig_scan
from .posing import limb_pose as limb_pose
from .posing import pose_rig as pose_rig
