"""Scan loading: a body scan file read as a viewer shows it, checked, its support removed, and
brought into the model frame.

One module per concern: ``_types`` (the values), ``_formats`` (which files, one reader per
format), ``_gltf`` (scene graph and skins), ``_collada``, ``_textures`` (several parts' colours
made one), ``_hygiene`` (checks and repairs), ``_frame`` (up axis, unit, the one similarity),
``_supports`` (floors and plinths), ``_load`` (:func:`load_scan`, composing them).
"""

from ._formats import CONVERTERS as CONVERTERS, SUPPORTED_SUFFIXES as SUPPORTED_SUFFIXES
from ._load import load_scan as load_scan
from ._types import Scan as Scan, ScanFrame as ScanFrame, Support as Support
