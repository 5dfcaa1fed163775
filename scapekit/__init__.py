"""scapekit: from a 3D body scan to an animatable, reshapeable avatar.

A reproduction of Feng, Casas & Shapiro, "Avatar Reshaping and Automatic Rigging Using a
Deformable Model", on the CC0 MakeHuman assets. The subpackages follow the pipeline:

- :mod:`scapekit.assets` — the template, its rigs and morph targets;
- :mod:`scapekit.database` — bodies in the template's topology;
- :mod:`scapekit.model` — the SCAPE-style morphable model M(θ, β) (eqs. 1–4);
- :mod:`scapekit.geometry` — shared kernels (deformation gradients, Poisson, MVC, LBS);
- :mod:`scapekit.viz` — pythreejs viewer and static figures.
"""

import os as _os

__version__ = "0.1.0"

# XLA's CPU backend spreads small ops over a spinning thread pool; on a 2-core machine that is
# busy with anything else (a notebook kernel, a test runner) that made the fitting solves up to
# 20x slower in our measurements, while single-threaded they run as fast on an idle machine.
# Applied only if the user has not set XLA_FLAGS; SCAPEKIT_XLA_THREADS=multi keeps XLA's default.
if "XLA_FLAGS" not in _os.environ and _os.environ.get("SCAPEKIT_XLA_THREADS") != "multi":
    _os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
