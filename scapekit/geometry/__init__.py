"""Geometry kernels several stages share: one public function (or solver) per module.

NumPy / SciPy side of scapekit: triangle areas, normals and frames, vertex normals and areas,
a mesh's unique edges,
deformation gradients, sparse operators (gradient, cotangent Laplacian), the Poisson
reconstruction of eq. 1, mean-value coordinates (eq. 4), linear blend skinning (eq. 2), the
usable-triangle rule and SPD factorisation of the Laplacian solves, and rotation matrices as
quaternions.

Every public kernel checks its input first (:mod:`scapekit._checks`): a wrong shape or a face
index past the vertices is a one-line :class:`~scapekit.errors.BadInputError`. Loops inside
the package that call a kernel many times on arrays they checked once use the module's
private unchecked core (``_vertex_normals`` ...).
"""

from .cotangent_laplacian import cotangent_laplacian as cotangent_laplacian
from .deformation_gradients import deformation_gradients as deformation_gradients
from .gradient_operator import gradient_operator as gradient_operator
from .mesh_edges import mesh_edges as mesh_edges
from .mvc import mean_value_coordinates as mean_value_coordinates
from .poisson import PoissonReconstruction as PoissonReconstruction
from .quaternions import matrix_to_quaternion as matrix_to_quaternion
from .skinning import linear_blend_skinning as linear_blend_skinning
from .sparse_solve import spd_solver as spd_solver
from .triangle_areas import triangle_areas as triangle_areas
from .triangle_frames import triangle_frames as triangle_frames
from .triangle_normals import triangle_normals as triangle_normals
from .usable_faces import usable_faces as usable_faces
from .vertex_areas import vertex_areas as vertex_areas
from .vertex_components import vertex_components as vertex_components
from .vertex_normals import vertex_normals as vertex_normals
