"""Reshaping (§5.1): semantic attributes, regression to shape coefficients, deformation transfer onto the scan."""

from .measure import ATTRIBUTES as ATTRIBUTES
from .measure import MEASUREMENTS as MEASUREMENTS
from .measure import Landmarks as Landmarks
from .measure import attribute_jacobian as attribute_jacobian
from .measure import landmarks_on_scan as landmarks_on_scan
from .measure import measure as measure
from .measure import measure_attributes as measure_attributes
from .measure import template_landmarks as template_landmarks
from .regression import AttributeRegression as AttributeRegression
from .regression import build_regression as build_regression
from .regression import load_or_build_regression as load_or_build_regression
from .transfer import DeformationTransfer as DeformationTransfer
from .transfer import triangle_correspondence as triangle_correspondence
from .stage import PosedBody as PosedBody
from .stage import Reshape as Reshape
from .stage import Reshaper as Reshaper
from .stage import reshape_scan as reshape_scan
