"""Fitting (§4.3): the morphable model fitted to a raw scan with no landmarks.

Initial pose from the scan itself, nearest compatible pairs (a random tenth each round), and
the alternating pose / shape least squares of eq. 5 in JAX (optimistix, lineax).
"""

from .correspondences import Pairs as Pairs
from .correspondences import compatible_pairs as compatible_pairs
from .fit import FitOptions as FitOptions
from .fit import fit_points as fit_points
from .fit import fit_scan as fit_scan
from .solver import FitWeights as FitWeights
from .stage import Fit as Fit
from .stage import surface_distances as surface_distances
