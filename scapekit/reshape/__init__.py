"""Reshaping (§5.1): measurements that match the tape, regression to shape coefficients,
deformation transfer onto the scan, stimulus sets.

Modules, in the order data flows: :mod:`.landmarks` (landmarks and body parts found on the
template, carried to a scan), :mod:`.girths` (plane sections, tape girths, enclosed volume,
floor and crown), :mod:`.measurements` (the ISO 7250-1 / 8559-1 set, mass and BMI),
:mod:`.attributes` (the paper's six, with Jacobians), :mod:`.regression` (f(γ) = β over the
database), :mod:`.transfer` (deformation transfer onto the scan), :mod:`.stage` (the
:class:`Reshaper` and its :class:`Reshape` value), :mod:`.stimuli` (batches of variants).
"""

from .attributes import PAPER_ATTRIBUTES as PAPER_ATTRIBUTES
from .attributes import attribute_jacobian as attribute_jacobian
from .attributes import measure_attributes as measure_attributes
from .landmarks import PARTS as PARTS
from .landmarks import Landmarks as Landmarks
from .landmarks import face_parts_on_scan as face_parts_on_scan
from .landmarks import landmarks_on_scan as landmarks_on_scan
from .landmarks import template_face_parts as template_face_parts
from .landmarks import template_landmarks as template_landmarks
from .measurements import DEFAULT_DENSITY as DEFAULT_DENSITY
from .measurements import ISO_MEASUREMENTS as ISO_MEASUREMENTS
from .measurements import MEASUREMENTS as MEASUREMENTS
from .measurements import PAPER_MEASUREMENTS as PAPER_MEASUREMENTS
from .measurer import BodyMeasurer as BodyMeasurer
from .measurements import Measurements as Measurements
from .measurements import measure as measure
from .measurements import resolve_name as resolve_name
from .measurements import unit_of as unit_of
from .regression import AttributeRegression as AttributeRegression
from .regression import build_regression as build_regression
from .regression import load_or_build_regression as load_or_build_regression
from .transfer import DeformationTransfer as DeformationTransfer
from .transfer import triangle_correspondence as triangle_correspondence
from .stage import PosedBody as PosedBody
from .stage import Reshape as Reshape
from .stage import Reshaper as Reshaper
from .stage import reshape_scan as reshape_scan

#: The measurements a reshape reports and takes by default (the ISO set), kept under the name
#: the package used for the paper's six.
ATTRIBUTES = ISO_MEASUREMENTS
