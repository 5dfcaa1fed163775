"""What the stage-file tests share: a field-by-field comparison by value *and* type."""

import dataclasses
import math

import numpy as np


def assert_same(a, b, where="value"):
    """``b`` is ``a``: same type at every level (a tuple stays a tuple, a float32 a float32),
    same dtype and shape for arrays, equal values (NaN equal to NaN)."""
    assert type(a) is type(b), f"{where}: a {type(a).__name__} came back as a {type(b).__name__}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} -> {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), f"{where}: values differ"
    elif isinstance(a, np.generic):
        assert a.dtype == b.dtype, f"{where}: {a.dtype} -> {b.dtype}"
        assert a == b or (np.isnan(a) and np.isnan(b)), f"{where}: {a!r} -> {b!r}"
    elif isinstance(a, dict):
        assert list(sorted(map(repr, a))) == list(sorted(map(repr, b))), f"{where}: keys {list(a)} -> {list(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: {len(a)} items -> {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert a == b or (math.isnan(a) and math.isnan(b)), f"{where}: {a!r} -> {b!r}"
    else:
        assert a == b, f"{where}: {a!r} -> {b!r}"


def assert_same_stage(a, b):
    """Every dataclass field of ``b`` is the same as ``a``'s (the fields from
    :func:`dataclasses.fields`, so a field added to a stage is compared too)."""
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        assert_same(getattr(a, f.name), getattr(b, f.name), f"{type(a).__name__}.{f.name}")
