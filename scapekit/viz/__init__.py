"""Visualisation: interactive pythreejs viewer and static matplotlib figures.

``MeshViewer`` (Jupyter, pythreejs) builds a three.js scene once and then only
swaps buffer arrays on ``update`` / ``set_scalar``.  ``plot_bodies`` and
``save_figure`` make static PNGs without a browser or GUI backend.
"""

from ._figures import plot_bodies as plot_bodies
from ._figures import save_figure as save_figure
from ._viewer import MeshViewer as MeshViewer
from ._viewer import vertex_normals as vertex_normals
from ._html_export import save_html as save_html

__all__ = ["MeshViewer", "vertex_normals", "plot_bodies", "save_figure", "save_html"]
