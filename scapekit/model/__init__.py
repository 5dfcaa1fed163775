"""Model building: PCA of deformation gradients, Poisson body (eq. 1), LBS (eq. 2), MVC joints (eq. 4)."""

from .build import build_model as build_model
from .build import load_or_build_model as load_or_build_model
from .jax_model import MorphableModel as MorphableModel
from .jax_model import axis_angle_to_matrix as axis_angle_to_matrix
from .jax_model import forward_kinematics as forward_kinematics
from .jax_model import pose_skeleton as pose_skeleton
from .shape_model import ShapeModel as ShapeModel
