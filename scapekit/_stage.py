"""One save/load mechanism for every stage value: every dataclass field, nothing listed by hand.

A stage value (a database, the morphable model, a fit, a rig, a reshape, a regression ...) is
a frozen dataclass that also derives from :class:`Stage`, naming its stage and schema version::

    @dataclass(frozen=True)
    class Fit(Stage, stage="fit", schema=2):
        pose: np.ndarray
        scale: float
        stats: dict = field(default_factory=dict)

:meth:`Stage.save` stores **every** field from :func:`dataclasses.fields`, so a field added to
the class is saved and loaded without touching any list:

* a field holding a NumPy array is the ``.npz`` member of that name;
* every other field goes into the JSON header under its name, encoded so that it comes back
  as it was: arrays anywhere inside dicts, lists and tuples become members of their own
  (``scan_frame.rotation``), tuples stay tuples, NumPy scalars keep their dtype, dicts whose
  keys are not strings keep their keys.

A value of any other type (a set, a ``Path``, an object) makes :meth:`~Stage.save` raise
``TypeError`` naming the field, rather than being dropped or changed. Change a stage's file
content and you bump its ``schema``; a file of another schema is refused with a one-line
:class:`~scapekit.errors.BadInputError`, as is a damaged one.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ._io import atomic_write_bytes, load_npz, npz_bytes
from .errors import BadInputError

__all__ = ["Stage", "stage_classes", "encode_fields", "decode_fields"]

#: the header keys of the file itself, which no field may use.
RESERVED = ("stage", "schema_version")
_TAGS = ("__array__", "__scalar__", "__tuple__", "__dict__")
_PLAIN = (bool, int, float, str)
_NAME = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")

_REGISTRY: dict[str, type] = {}


def stage_classes() -> dict[str, type]:
    """Every :class:`Stage` class defined so far, by stage name (import a module to add its)."""
    return dict(_REGISTRY)


class Stage:
    """Mixin for a frozen dataclass stage value: ``save(path)``, ``load(path)``, ``to_bytes()``.

    Class keywords
    --------------
    stage : str
        The stage name written in the file and checked on load.
    schema : int
        The file's schema version; bump it when what the file holds changes.
    compress : bool, default True
        Deflate the members; ``False`` stores them as they are (bigger, loads faster).
    memory_map : bool, default False
        Load uncompressed members as read-only arrays on a memory map: only the pages a
        caller touches are read (the model: fitting never reads its feature-space PCA).
    """

    stage_name: ClassVar[str]
    schema_version: ClassVar[int]
    compress: ClassVar[bool] = True
    memory_map: ClassVar[bool] = False

    def __init_subclass__(cls, *, stage: str | None = None, schema: int | None = None,
                          compress: bool = True, memory_map: bool = False, **kwargs):
        super().__init_subclass__(**kwargs)
        if stage is None:  # a subclass of a stage class is that stage
            return
        if not isinstance(schema, int) or isinstance(schema, bool):
            raise TypeError(f"{cls.__name__}: give the stage's schema version, schema=<int>")
        if stage in _REGISTRY and _REGISTRY[stage].__qualname__ != cls.__qualname__:
            raise TypeError(f"{cls.__name__}: stage name {stage!r} is taken by {_REGISTRY[stage].__name__}")
        cls.stage_name, cls.schema_version = stage, schema
        cls.compress, cls.memory_map = compress, memory_map
        _REGISTRY[stage] = cls

    # ------------------------------------------------------------------ writing
    def to_bytes(self) -> bytes:
        """The stage file's bytes (deterministic: the same value gives the same bytes)."""
        header, arrays = encode_fields(self)
        header.update(stage=self.stage_name, schema_version=self.schema_version)
        return npz_bytes(header, arrays, compress=self.compress)

    def save(self, path: str | os.PathLike) -> Path:
        """Write this stage value to one ``.npz`` file (atomic: a temporary name, then a rename)."""
        return atomic_write_bytes(path, self.to_bytes())

    # ------------------------------------------------------------------ reading
    @classmethod
    def load(cls, path: str | os.PathLike):
        """Read a file written by :meth:`save`, checking its stage name and schema version.

        Raises
        ------
        BadInputError
            One line naming the file: missing, damaged, another stage, another schema, a field
            missing, or (unless memory-mapped) a real-valued array field with NaN or infinity.
        """
        header, arrays = load_npz(path, cls.stage_name, cls.schema_version, mmap=cls.memory_map)
        try:
            values = decode_fields(cls, header, arrays)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise BadInputError(f"{path}: a damaged {cls.stage_name} stage file ({type(exc).__name__}: "
                                f"{exc}); save or build it again") from None
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in values]
        if missing:
            raise BadInputError(f"{path}: a {cls.stage_name} stage file without {', '.join(missing)}; "
                                "save or build it again with this scapekit")
        if not cls.memory_map:  # (a memory-mapped stage is not read through: only what is used)
            for name, value in values.items():
                if type(value) is np.ndarray and value.dtype.kind in "fc" and not np.isfinite(value).all():
                    raise BadInputError(f"{path}: its {name} holds NaN or infinite values (the file is "
                                        "damaged, or was saved from a broken value); save it again")
        return cls(**values)


# ---------------------------------------------------------------------- encoding
def _fields(value) -> tuple[dataclasses.Field, ...]:
    if not dataclasses.is_dataclass(value):
        raise TypeError(f"{type(value).__name__} is not a dataclass; a Stage must be one")
    fields = dataclasses.fields(value)
    for f in fields:
        if f.name in RESERVED:
            raise TypeError(f"{type(value).__name__}.{f.name}: the field name is reserved for the file")
        if not f.init:
            raise TypeError(f"{type(value).__name__}.{f.name}: init=False fields cannot be loaded")
    return fields


def encode_fields(value) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Every field of a dataclass value as (JSON header entries, ``.npz`` members).

    A top-level array field is the member named as the field (and has no header entry);
    everything else is a header entry, with the arrays found inside it as members.
    """
    header: dict[str, Any] = {}
    arrays: dict[str, np.ndarray] = {}
    fields = _fields(value)
    taken = {f.name for f in fields}
    for f in fields:
        item = _as_numpy(getattr(value, f.name))
        if type(item) is np.ndarray:
            arrays[f.name] = _storable(item, f"{type(value).__name__}.{f.name}")
        else:
            header[f.name] = _encode(item, f.name, arrays, taken, f"{type(value).__name__}.{f.name}")
    return header, arrays


def _as_numpy(item):
    """A JAX (or other ``__array__``) array as the NumPy array it is saved and loaded as."""
    if type(item) is not np.ndarray and hasattr(item, "__array__") and not isinstance(item, np.generic) \
            and getattr(item, "shape", None) is not None:
        return np.asarray(item)
    return item


def _storable(array: np.ndarray, where: str) -> np.ndarray:
    if array.dtype.hasobject:
        raise TypeError(f"{where}: an object array cannot be stored; give it a numeric or string dtype")
    return array


def _member(name: str, arrays: dict, taken: set) -> str:
    """A member name for a nested array: its path, made unique."""
    candidate, n = name, 1
    while candidate in arrays or candidate in taken or candidate == "header":
        n += 1
        candidate = f"{name}~{n}"
    taken.add(candidate)
    return candidate


def _encode(item, name: str, arrays: dict, taken: set, where: str):
    item = _as_numpy(item)
    kind = type(item)
    if item is None or kind in _PLAIN:
        return item
    if kind is np.ndarray:
        key = _member(name, arrays, taken)
        arrays[key] = _storable(item, where)
        return {"__array__": key}
    if isinstance(item, np.generic):
        key = _member(name, arrays, taken)
        arrays[key] = _storable(np.asarray(item), where)
        return {"__scalar__": key}
    if kind is list:
        return [_encode(v, f"{name}.{i}", arrays, taken, f"{where}[{i}]") for i, v in enumerate(item)]
    if kind is tuple:
        return {"__tuple__": [_encode(v, f"{name}.{i}", arrays, taken, f"{where}[{i}]")
                              for i, v in enumerate(item)]}
    if kind is dict:
        plain = all(type(k) is str for k in item) and not set(item) & set(_TAGS)
        if plain:  # in sorted order, as the header's JSON is: the same bytes after a round trip
            return {k: _encode(item[k], f"{name}.{k}" if _NAME.match(k) else f"{name}.{i}", arrays, taken,
                               f"{where}[{k!r}]") for i, k in enumerate(sorted(item))}
        return {"__dict__": [[_encode(k, f"{name}.{i}.key", arrays, taken, f"{where} key {k!r}"),
                              _encode(v, f"{name}.{i}", arrays, taken, f"{where}[{k!r}]")]
                             for i, (k, v) in enumerate(item.items())]}
    raise TypeError(f"{where}: a {kind.__name__} cannot be stored in a stage file (use arrays, "
                    "numbers, strings, None, and lists, tuples and dicts of them)")


def decode_fields(cls, header: dict, arrays: dict) -> dict[str, Any]:
    """The fields of ``cls`` found in a file's header and members, decoded (inverse of
    :func:`encode_fields`); fields the file lacks are left out."""
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in header:
            values[f.name] = _decode(header[f.name], arrays)
        elif f.name in arrays:
            values[f.name] = arrays[f.name]
    return values


def _decode(item, arrays):
    if type(item) is list:
        return [_decode(v, arrays) for v in item]
    if type(item) is dict:
        if len(item) == 1:
            (tag, inner), = item.items()
            if tag == "__array__":
                return arrays[inner]
            if tag == "__scalar__":
                return arrays[inner][()]
            if tag == "__tuple__":
                return tuple(_decode(v, arrays) for v in inner)
            if tag == "__dict__":
                return {_decode(k, arrays): _decode(v, arrays) for k, v in inner}
        return {k: _decode(v, arrays) for k, v in item.items()}
    return item
