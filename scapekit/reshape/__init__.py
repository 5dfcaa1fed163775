"""Reshaping (§5.1): semantic attributes, regression to shape coefficients, deformation transfer onto the scan."""

from .measure import ATTRIBUTES as ATTRIBUTES
from .measure import MEASUREMENTS as MEASUREMENTS
from .measure import Landmarks as Landmarks
from .measure import attribute_jacobian as attribute_jacobian
from .measure import landmarks_on_scan as landmarks_on_scan
from .measure import measure as measure
from .measure import measure_attributes as measure_attributes
from .measure import template_landmarks as template_landmarks
