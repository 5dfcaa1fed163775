"""Body measurements that match the tape: the ISO 7250-1 / ISO 8559-1 set, body mass and BMI.

One code path measures a scan, the model fitted to it and a reshaped avatar: the landmarks and
body parts are carried from the template (:mod:`.landmarks`), everything else is found on the
surface itself — the floor the soles stand on, the crown, the plane sections a tape follows,
the enclosed volume (:mod:`.girths`). The definitions (``docs/measurements.md`` has a figure):

``stature`` (cm) — ISO 7250-1 *stature*: vertical distance from the floor to the vertex (the
    crown), standing. The floor is the plane the soles rest on, found from the scan
    (:func:`~scapekit.reshape.girths.floor_plane`: a supporting plane of the lowest points,
    denoised, tilted only when the scan is); the crown the denoised top of the head above it.
    ``height`` means stature everywhere.
``mass`` (kg) — enclosed volume × density (default :data:`DEFAULT_DENSITY`, 1000 kg/m³, an
    option everywhere). A scan with holes is closed by the fitted body's triangles over them
    (and says so); a scan that is open with no fitted body to close it has no mass.
``bmi`` (kg/m²) — mass / stature².
``chest_girth`` (cm) — ISO 8559-1 *chest girth* / *bust girth* (women): horizontal girth at
    the level of the bust points, arms excluded.
``waist_girth`` (cm) — ISO 8559-1 / ISO 7250-1 *waist girth*: horizontal girth at the natural
    waist, midway between the lowest rib and the iliac crest (the template's narrowest torso
    level, carried as two lateral waist points).
``hip_girth`` (cm) — ISO 8559-1 *hip girth*: horizontal girth at the level of the greatest
    buttock protrusion, around both buttocks and thighs (hands excluded).
``thigh_girth`` (cm) — ISO 8559-1 *thigh girth*: horizontal girth of the thigh at its highest
    part, just below the gluteal fold (:data:`THIGH_DROP` below the crotch); the mean of both.
``upper_arm_girth`` (cm) — ISO 8559-1 *upper arm girth*: girth of the upper arm midway
    between the shoulder point (acromion) and the elbow, perpendicular to the arm; both arms'
    mean.
``neck_girth`` (cm) — ISO 8559-1 *neck girth*: girth of the neck just below the laryngeal
    prominence (a quarter of the way from the neck's base joint to the skull's), perpendicular
    to its axis.
``inseam`` (cm) — ISO 8559-1 *inside leg length*: height of the crotch above the floor, the
    lowest point between the legs on the body's mid-plane.
``arm_length`` (cm) — ISO 8559-1 *arm length*: shoulder point (acromion) over the elbow to the
    wrist, along the joints (so a bent arm measures as a straight one); both arms' mean.
``shoulder_breadth`` (cm) — ISO 7250-1 *biacromial breadth*: horizontal distance between the
    two shoulder points (acromia).

A girth is what a tape reads: the perimeter of the convex hull of the body part's section in
that plane (:func:`~scapekit.reshape.girths.convex_girth`), so it spans the concavities between
the breasts or buttocks and never dips into them; only the parts a girth is defined on are cut
(arms are kept out of the chest girth even where they touch the torso).

:class:`~scapekit.reshape.measurer.BodyMeasurer` is set up once for a mesh (its landmarks, parts and the faces near each
plane) and then measures moved copies of it in a few milliseconds — the reshaping sliders and
solver; :func:`measure` sets one up on the mesh itself, the reference every fast reading is
tested against.

Examples
--------
>>> from scapekit.assets import load_template
>>> t = load_template()
>>> m = measure(t.vertices, faces=t.faces)
>>> round(m["stature"], 1), bool(40 < m["mass"] < 90), bool(15 < m["bmi"] < 35)
(166.6, True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import BadInputError
from .landmarks import Landmarks

__all__ = ["Measurement", "MEASUREMENTS", "ISO_MEASUREMENTS", "PAPER_MEASUREMENTS", "DEFAULT_DENSITY",
           "Measurements", "measure", "resolve_name", "unit_of"]

#: Default whole-body density, kg/m³. Two-compartment densities (fat 900, fat-free mass
#: 1100 kg/m³; Siri 1961, Brožek et al. 1963) give 1040–1060 kg/m³ for 15–30 % body fat with
#: the lungs empty, as underwater weighing measures; a scan holds the lungs at normal
#: breathing (functional residual capacity, about 2.5–3 L, ~4 % of the body's volume), which
#: brings a scanned body to about 1000 kg/m³ (985 with a deep breath in, ~1010 breathing
#: out). Every entry point takes ``density=``.
DEFAULT_DENSITY = 1000.0
#: the thigh girth is taken this far (metres) below the crotch: just below the gluteal fold.
THIGH_DROP = 0.025
#: the neck girth's plane crosses the neck this far from its base joint (neck_01) to the skull's
#: (head): just below the laryngeal prominence, and below the jaw.
NECK_LEVEL = 0.25
#: the crotch is looked for this far (metres) from its landmark along the body's mid-plane.
CROTCH_RADIUS = 0.12
#: faces within this distance (metres) of a plane at set-up are the ones a reading re-cuts.
BAND = 0.03


@dataclass(frozen=True)
class Measurement:
    """One measurement's definition (for tables, error messages and the docs).

    Attributes
    ----------
    name : str
    unit : str
        ``cm``, ``kg`` or ``kg/m²``.
    standard : str
        The standard's name for it.
    definition : str
        One line, as a tape or stadiometer takes it.
    """

    name: str
    unit: str
    standard: str
    definition: str


MEASUREMENTS = {m.name: m for m in (
    Measurement("stature", "cm", "ISO 7250-1 stature",
                "floor to crown, standing; the floor is the plane the soles rest on"),
    Measurement("mass", "kg", "body mass", "enclosed volume x density (default 1000 kg/m3)"),
    Measurement("bmi", "kg/m²", "body mass index (WHO)", "mass / stature²"),
    Measurement("chest_girth", "cm", "ISO 8559-1 chest girth / bust girth",
                "horizontal girth at the bust points, arms excluded"),
    Measurement("waist_girth", "cm", "ISO 8559-1 waist girth",
                "horizontal girth at the natural waist (midway lowest rib - iliac crest)"),
    Measurement("hip_girth", "cm", "ISO 8559-1 hip girth",
                "horizontal girth at the greatest buttock protrusion"),
    Measurement("thigh_girth", "cm", "ISO 8559-1 thigh girth",
                "horizontal girth of the thigh just below the gluteal fold (mean of both)"),
    Measurement("upper_arm_girth", "cm", "ISO 8559-1 upper arm girth",
                "girth midway shoulder point - elbow, across the arm (mean of both)"),
    Measurement("neck_girth", "cm", "ISO 8559-1 neck girth",
                "girth just below the Adam's apple, across the neck"),
    Measurement("inseam", "cm", "ISO 8559-1 inside leg length", "crotch to floor"),
    Measurement("arm_length", "cm", "ISO 8559-1 arm length",
                "shoulder point over the elbow to the wrist (mean of both)"),
    Measurement("shoulder_breadth", "cm", "ISO 7250-1 biacromial breadth",
                "horizontal distance between the shoulder points"),
)}
#: The measurement set every user-facing table, label and manifest column uses, in order.
ISO_MEASUREMENTS = tuple(MEASUREMENTS)
#: The paper's six attributes (§5.1) as :class:`~scapekit.reshape.measurer.BodyMeasurer` reads them: ``height`` is
#: stature (floor to crown, as everywhere), the other five the paper's landmark distances
#: (:mod:`scapekit.reshape.attributes`), in centimetres.
PAPER_MEASUREMENTS = ("height", "weight", "chest", "hip", "leg_length", "arm_length")
_PAPER_DEFINITIONS = {
    "weight": "the paper's 'weight': belly button to back (a depth, cm)",
    "chest": "the paper's chest: back to the nipples (a depth, cm)",
    "hip": "the paper's hip: left to right hip (a breadth, cm)",
    "leg_length": "the paper's leg length: hip joint over knee and ankle to the sole (cm)",
    "arm_length": "the paper's arm length: shoulder top over elbow and wrist to the palm (cm)",
}
_ALIASES = {"height": "stature", "bust_girth": "chest_girth", "inside_leg": "inseam",
            "biacromial_breadth": "shoulder_breadth", "body_mass": "mass", "weight_kg": "mass"}


def unit_of(name: str) -> str:
    """The unit of a measurement or paper attribute (``cm``, ``kg`` or ``kg/m²``)."""
    return MEASUREMENTS[name].unit if name in MEASUREMENTS else "cm"


def resolve_name(name: str, attributes: str = "iso") -> str:
    """A measurement's canonical name in a set (``height`` → ``stature``), or a one-line
    :class:`BadInputError` listing the valid names with their units."""
    names = ISO_MEASUREMENTS if attributes == "iso" else PAPER_MEASUREMENTS
    key = _ALIASES.get(str(name).strip().lower(), str(name).strip().lower())
    if attributes != "iso" and key == "stature":
        key = "height"                                   # the paper's name for it
    if key in names:
        return key
    valid = ", ".join(f"{n} ({unit_of(n)})" for n in names)
    if attributes == "iso" and key in _PAPER_DEFINITIONS:
        hint = ("give mass (kg) or bmi (kg/m²); " if key == "weight" else "") + \
            f"{_PAPER_DEFINITIONS[key]} is --attributes paper"
        raise BadInputError(f"{name!r} is not an ISO measurement ({hint}); valid: {valid}")
    raise BadInputError(f"unknown measurement {name!r}; valid: {valid}")


class Measurements(dict):
    """Measurement name → value (units: :func:`unit_of`), with how they were taken.

    Attributes
    ----------
    notes : list of str
        What the reading had to work around (a scan closed by the fitted body, mass left out).
    volume_l : float or None
        The enclosed volume, litres (None when it could not be closed).
    floor : dict
        The floor plane: ``normal``, ``offset`` (metres), ``tilt_deg``.
    """

    def __init__(self, values=(), *, notes=(), volume_l=None, floor=None):
        super().__init__(values)
        self.notes = list(notes)
        self.volume_l = volume_l
        self.floor = dict(floor or {})

    def table(self) -> str:
        """One line per measurement: name, value and unit."""
        return "\n".join(f"{k:<17} {v:8.2f} {unit_of(k)}" for k, v in self.items())


def measure(vertices, landmarks: Landmarks | None = None, faces=None, *, parts=None, closing=None,
            up=(0.0, 1.0, 0.0), density: float = DEFAULT_DENSITY, attributes: str = "iso") -> Measurements:
    """The measurements of one body, by the definitions (module docstring).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        The body, metres: template topology, or a scan with landmarks from
        :func:`~scapekit.reshape.landmarks_on_scan` and parts from
        :func:`~scapekit.reshape.landmarks.face_parts_on_scan`.
    landmarks : Landmarks, optional
        Default: the template's.
    faces : (n_faces, 3) int array, optional
        Default: the template's faces (template topology).
    parts : (n_faces,) int array, optional
        Default: the template's.
    closing : (body_vertices, body_faces), optional
        The body fitted to it, to close its holes (see :func:`scapekit.reshape.closing.closing_faces`).
    up : (3,) float array
    density : float
        kg/m³ (default :data:`DEFAULT_DENSITY`).
    attributes : {"iso", "paper"}

    Returns
    -------
    Measurements
        ``stature`` (cm), ``mass`` (kg), ``bmi`` (kg/m²), the girths, ``inseam``,
        ``arm_length``, ``shoulder_breadth`` (cm), in the order of :data:`ISO_MEASUREMENTS`;
        ``notes`` says what was closed or left out (an open mesh with no ``closing`` has no
        mass or BMI).
    """
    if faces is None:
        from ..assets import load_template

        faces = load_template().faces
    from .measurer import BodyMeasurer

    return BodyMeasurer(vertices, faces, landmarks, parts, closing=closing, up=up, density=density,
                        attributes=attributes).measure(vertices)
