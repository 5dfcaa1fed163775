"""scapekit: from a 3D body scan to an animatable, reshapeable avatar.

A reproduction of Feng, Casas & Shapiro, "Avatar Reshaping and Automatic Rigging Using a
Deformable Model", on the CC0 MakeHuman assets. The subpackages follow the pipeline:

- :mod:`scapekit.assets` — the template, its rigs and morph targets;
- :mod:`scapekit.database` — bodies in the template's topology;
- :mod:`scapekit.model` — the SCAPE-style morphable model M(θ, β) (eqs. 1–4);
- :mod:`scapekit.geometry` — shared kernels (deformation gradients, Poisson, MVC, LBS);
- :mod:`scapekit.viz` — pythreejs viewer and static figures.
"""

__version__ = "0.1.0"
