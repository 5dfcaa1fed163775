"""Synthetic raw scans with ground truth, for tests and the fitting benchmark.

A synthetic scan is what a scanner would hand over for a body whose every parameter is known:
a MakeHuman body (:func:`scapekit.database.synthesize_bodies`) posed with linear blend skinning
on its own skeleton (:mod:`.poses`), then turned into a mesh that shares nothing with the
template but the surface it lies on — different vertices, different connectivity, a different
resolution (:mod:`.retopology`) — and finally degraded the way real scans are (noise, holes,
cut-off soles: :mod:`.degradation`) and written in a file's own frame (turned about the
vertical, Z up or Y up, metres or millimetres: :mod:`.scan`, which also holds the result,
:class:`SyntheticScan`, and the one-shot :func:`make_synthetic_scan`).

Seeds: the model's database is ``synthesize_bodies(1000, seed=0)``; use seeds of 1000 and
above for bodies that must be held out of it.
"""

from .degradation import degrade as degrade
from .poses import pose_body as pose_body
from .poses import random_mild_pose as random_mild_pose
from .retopology import flip_edges as flip_edges
from .retopology import jitter_on_surface as jitter_on_surface
from .retopology import refine_to as refine_to
from .retopology import retopologise as retopologise
from .scan import SyntheticScan as SyntheticScan
from .scan import SyntheticTruth as SyntheticTruth
from .scan import file_to_model as file_to_model
from .scan import load_truth as load_truth
from .scan import make_synthetic_scan as make_synthetic_scan
from .scan import model_to_file as model_to_file

__all__ = [
    "SyntheticScan", "SyntheticTruth", "make_synthetic_scan", "random_mild_pose", "load_truth",
    "pose_body",
    "model_to_file", "file_to_model", "retopologise", "degrade", "refine_to",
    "jitter_on_surface", "flip_edges",
]
