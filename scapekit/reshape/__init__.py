"""Reshaping (§5.1): measurements that match the tape, regression to shape coefficients,
deformation transfer onto the scan, stimulus sets.

Modules, in the order data flows: :mod:`.landmarks` (landmarks and body parts found on the
template, carried to a scan), :mod:`.girths` (plane sections, tape girths, enclosed volume,
floor and crown), :mod:`.measurements` (the ISO 7250-1 / 8559-1 set, mass and BMI),
:mod:`.attributes` (the paper's six, with Jacobians), :mod:`.regression` (f(γ) = β over the
database), :mod:`.transfer` (deformation transfer onto the scan), :mod:`.stage` (the
:class:`Reshaper` and its :class:`Reshape` value), :mod:`.stimuli` (batches of variants).
"""

# The names are imported when first used (PEP 562), so `import scapekit.reshape` — and the CLI's
# parser, which reads DEFAULT_DENSITY — does not load numba, the regression and the solver.
from importlib import import_module as _import_module

_EXPORTS = {
    "PAPER_ATTRIBUTES": "attributes",
    "attribute_jacobian": "attributes",
    "measure_attributes": "attributes",
    "PARTS": "landmarks",
    "Landmarks": "landmarks",
    "face_parts_on_scan": "landmarks",
    "landmarks_on_scan": "landmarks",
    "template_face_parts": "landmarks",
    "template_landmarks": "landmarks",
    "DEFAULT_DENSITY": "measurements",
    "ISO_MEASUREMENTS": "measurements",
    "MEASUREMENTS": "measurements",
    "PAPER_MEASUREMENTS": "measurements",
    "BodyMeasurer": "measurer",
    "Measurements": "measurements",
    "measure": "measurements",
    "resolve_name": "measurements",
    "unit_of": "measurements",
    "AttributeRegression": "regression",
    "build_regression": "regression",
    "load_or_build_regression": "regression",
    "DeformationTransfer": "transfer",
    "triangle_correspondence": "transfer",
    "PosedBody": "stage",
    "Reshape": "stage",
    "Reshaper": "stage",
    "reshape_scan": "stage",
}
#: The measurements a reshape reports and takes by default (the ISO set), kept under the name
#: the package used for the paper's six.
_ALIASES = {"ATTRIBUTES": ("measurements", "ISO_MEASUREMENTS")}

__all__ = [*_EXPORTS, *_ALIASES]


def __getattr__(name):
    module, attribute = _ALIASES.get(name, (_EXPORTS.get(name), name))
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_import_module(f".{module}", __name__), attribute)
    globals()[name] = value
    return value


def __dir__():
    return sorted({*globals(), *__all__})
