"""Geometry kernels several stages share: one public function (or solver) per module.

NumPy / SciPy side of scapekit: triangle frames, deformation gradients, sparse operators, the
Poisson reconstruction of eq. 1, mean-value coordinates (eq. 4) and linear blend skinning
(eq. 2).
"""

from .deformation_gradients import deformation_gradients as deformation_gradients
from .mvc import mean_value_coordinates as mean_value_coordinates
from .operators import cotangent_laplacian as cotangent_laplacian
from .operators import gradient_operator as gradient_operator
from .operators import vertex_areas as vertex_areas
from .poisson import PoissonReconstruction as PoissonReconstruction
from .skinning import linear_blend_skinning as linear_blend_skinning
from .triangles import triangle_areas as triangle_areas
from .triangles import triangle_frames as triangle_frames
from .triangles import triangle_normals as triangle_normals
from .triangles import vertex_normals as vertex_normals
