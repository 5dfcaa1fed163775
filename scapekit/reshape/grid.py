"""A stimulus grid, as the command line spells it: ``--grid bmi=-20%:+20%:10%``, ``--set``, ``--target``.

``name=a:b:step`` or ``name=v1,v2,…``: signed values and percentages are changes from the
scan's own value, unsigned values absolute targets (:func:`parse_grid`); several grids make
their product (:func:`grid_variants`); ``name=+5`` and ``name=180`` alone are one change or one
target (:func:`parse_change`, :func:`parse_target`). Names are the ISO measurement set's (or
the paper's, ``attributes="paper"``), checked with the valid ones listed.
"""

from __future__ import annotations

import itertools
import re
from typing import NamedTuple

import numpy as np

from ..errors import BadInputError
from .measurements import _ALIASES, resolve_name, unit_of

__all__ = ["MAX_VARIANTS", "Grid", "grid_variants", "parse_change", "parse_grid", "parse_target"]

#: a grid larger than this needs ``allow_many=True`` (``--yes`` on the command line).
MAX_VARIANTS = 100
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)"


_HINT = "e.g. stature=+5, mass=-3, bmi=+10%"


def parse_change(text: str, attributes: str = "iso") -> tuple[str, object]:
    """``"stature=+10"`` → ``("stature", 10.0)``; ``"bmi=+10%"`` → ``("bmi", "+10%")``.

    The value is in the measurement's unit (cm, kg, kg/m²) or a percentage of the scan's own
    value; the name is resolved (``height`` is ``stature``), an unknown one refused with the
    valid names and their units.
    """
    m = re.fullmatch(rf"\s*([A-Za-z_]+)\s*=\s*({_NUMBER})\s*(%?)\s*", text)
    if not m:
        raise BadInputError(f"{text!r}: expected NAME=VALUE in cm, kg or kg/m² (a change may be a percentage), "
                            f"{_HINT}")
    name = resolve_name(m.group(1), attributes)
    value = float(m.group(2))
    return name, (f"{value:+g}%" if m.group(3) else value)


def parse_target(text: str, attributes: str = "iso") -> tuple[str, float]:
    """``"stature=180"`` → ``("stature", 180.0)``: an absolute value in the measurement's unit
    (a percentage is refused: it is a change, ``--set``)."""
    name, value = parse_change(text, attributes)
    if isinstance(value, str):
        raise BadInputError(f"--target {text.strip()}: a target is an absolute value in {unit_of(name)}; "
                            f"a percentage is a change (--set {text.strip()})")
    return name, value


class Grid(NamedTuple):
    """One measurement's values in a stimulus grid: changes (signed, or percentages) or
    absolute targets (unsigned)."""

    name: str
    values: list
    kind: str = "change"


def parse_grid(text: str, attributes: str = "iso") -> Grid:
    """One ``--grid``: ``"bmi=-20%:+20%:10%"`` (a range of changes), ``"stature=-10:10:5"``,
    ``"hip_girth=-2,0,3.5"`` (listed changes) or ``"bmi=18.5,22,25,30"`` (absolute targets).

    Values written with a sign or a % are changes (a percentage of the scan's own value);
    unsigned values are targets in the measurement's unit (cm, kg, kg/m²).
    """
    m = re.fullmatch(r"\s*([A-Za-z_]+)\s*=\s*(.+?)\s*", text)
    usage = (f"{text!r}: expected NAME=START:STOP:STEP or NAME=V1,V2,... (a sign or % makes them changes), "
             "e.g. bmi=-20%:+20%:10% or bmi=18.5,22,25")
    if not m:
        raise BadInputError(usage)
    name, spec = resolve_name(m.group(1), attributes), m.group(2)
    item = rf"({_NUMBER})\s*(%?)"
    if re.fullmatch(rf"{item}\s*:\s*{item}\s*:\s*{item}", spec):
        parts = [p.strip() for p in spec.split(":")]
    elif re.fullmatch(rf"{item}(?:\s*,\s*{item})*", spec):
        parts = [p.strip() for p in spec.split(",")]
    else:
        raise BadInputError(usage)
    percent = [p.endswith("%") for p in parts]
    if any(percent) and not all(percent):
        raise BadInputError(f"{text!r}: give every value as a percentage or none (e.g. -20%:+20%:10%)")
    numbers = [float(p.rstrip("%")) for p in parts]
    is_range = ":" in spec
    signed = any(p[0] in "+-" for p in (parts[:2] if is_range else parts))
    kind = "change" if signed or all(percent) else "target"
    if is_range:
        start, stop, step = numbers
        if step <= 0 or stop < start:
            raise BadInputError(f"{text!r}: a range needs START <= STOP and a positive STEP")
        count = int(np.floor((stop - start) / step + 1e-9)) + 1
        if count > 10_000:
            raise BadInputError(f"{text!r}: {count} values in one range is too many")
        numbers = [round(start + i * step, 6) for i in range(count)]
    if kind == "target" and min(numbers) <= 0:
        raise BadInputError(f"{text!r}: unsigned values are absolute targets; write changes with a sign (+2, -1)")
    values = [f"{v:+g}%" for v in numbers] if all(percent) else numbers
    return Grid(name, values, kind)


def _grid(g) -> Grid:
    return g if isinstance(g, Grid) else Grid(*g)


def grid_variants(grids) -> list[dict[str, object]]:
    """Every combination of the grids' values, in a fixed order (the last grid varies fastest)."""
    grids = [_grid(g) for g in grids]
    names = [g.name for g in grids]
    same = [_ALIASES.get(n, n).replace("height", "stature") for n in names]   # height is stature
    if len(set(same)) != len(same):
        raise BadInputError("each measurement may have one --grid only")
    return [dict(zip(names, combo)) for combo in itertools.product(*[g.values for g in grids])]


def _split(variant: dict, kinds: dict) -> tuple[dict, dict]:
    """(changes, targets) of a variant."""
    return ({k: v for k, v in variant.items() if kinds[k] == "change"},
            {k: v for k, v in variant.items() if kinds[k] == "target"})


def _variant_name(index: int, change: dict, kinds: dict | None = None) -> str:
    kinds = kinds or {}
    parts = []
    for k, v in change.items():
        if kinds.get(k) == "target":
            parts.append(f"{k}={v:g}")
        elif isinstance(v, str):
            parts.append(f"{k}{v.replace('%', 'pct')}")
        else:
            parts.append(f"{k}{v:+g}")
    return f"{index:04d}_" + ("_".join(parts) if parts else "base")


def _unit_tag(name: str) -> str:
    return {"cm": "cm", "kg": "kg", "kg/m²": "kg_m2"}[unit_of(name)]
