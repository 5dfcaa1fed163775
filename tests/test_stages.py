"""Every stage file round-trips every field (issue 12 item 2): no hand list can drop one.

The values are made from each class's own field annotations (:func:`dataclasses.fields`), so a
field added to a stage is in the test the moment it is in the class; the comparison is by
value and type at every level (:func:`_stages.assert_same`).
"""

import dataclasses
import importlib
import pkgutil
import sys
import types
import typing

import numpy as np
import pytest

import scapekit
import scapekit.database
import scapekit.fit
import scapekit.model
import scapekit.reshape
import scapekit.reshape.regression  # (scapekit.reshape imports its names when first used)
import scapekit.reshape.stage
import scapekit.rig
import scapekit.synthetic
from _stages import assert_same, assert_same_stage
from scapekit._stage import Stage, stage_classes
from scapekit.errors import BadInputError

# the stage modules are imported above; test_every_saved_dataclass_is_a_stage finds any other
STAGES = stage_classes()
KNOWN = {"database", "model", "fit", "rig", "regression", "reshape", "synthetic_truth"}


def _rich_dict(tag: str) -> dict:
    """Every kind of value a header may hold, nested, arrays inside included."""
    return {
        "float": 0.1 + len(tag), "int": -3, "big": 2**70, "flag": True, "none": None, "text": f"é {tag}",
        "nan": float("nan"), "inf": float("-inf"), "float64": np.float64(2.5), "float32": np.float32(1.25),
        "int32": np.int32(-4), "bool_": np.bool_(True),
        "array": np.arange(6.0).reshape(2, 3), "uint8": np.arange(5, dtype=np.uint8), "empty": np.zeros((0, 3)),
        "strings": np.array(["a", "bc"]), "tuple": (1, "a", (2.0, np.ones(2, np.float32))),
        "nested": {"rotation": np.eye(3), "list": [np.ones(2), {"deep": (np.zeros(1, np.int16),)}, []]},
        "odd keys": {3: "int key", ("a", 1): "tuple key", "__array__": "a key that looks like a tag"},
        "a/b.c": np.full(2, 7),
    }


def _sample(tp, name: str, rng):
    """A value of annotation ``tp`` for field ``name`` (never the field's default)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return _sample(next(a for a in args if a is not type(None)), name, rng)
    if tp is np.ndarray:
        dtypes = (np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_)
        dtype = dtypes[sum(map(ord, name)) % len(dtypes)]
        return (rng.normal(size=(4, 3)) * 5).astype(dtype)
    if tp is float:
        return float(rng.normal())
    if tp is int:
        return int(rng.integers(1, 1000))
    if tp is str:
        return f"{name}-value"
    if tp is bool:
        return True
    if tp is tuple or origin is tuple:
        return (f"{name}-a", f"{name}-b", f"{name}-c")
    if tp is dict or origin is dict:
        return _rich_dict(name)
    if tp is list or origin is list:
        return [_rich_dict(name), {"round": 2, "mean_mm": np.float64(1.5)}, 3.5]
    raise AssertionError(f"no sample for a field annotated {tp!r} ({name}): teach _sample it")


def sample_stage(cls, seed=0):
    rng = np.random.default_rng(seed)
    hints = typing.get_type_hints(cls)
    return cls(**{f.name: _sample(hints[f.name], f.name, rng) for f in dataclasses.fields(cls)})


def test_every_stage_is_tested():
    assert KNOWN <= set(STAGES), f"stage classes missing from the registry: {KNOWN - set(STAGES)}"


@pytest.mark.parametrize("name", sorted(STAGES))
def test_every_field_survives_save_and_load(name, tmp_path):
    cls = STAGES[name]
    value = sample_stage(cls)
    back = cls.load(value.save(tmp_path / f"{name}.npz"))
    assert_same_stage(value, back)
    # and the bytes are a function of the value: a second save is identical
    assert back.to_bytes() == value.to_bytes()


@pytest.mark.parametrize("name", sorted(STAGES))
def test_a_field_added_to_a_stage_is_saved_without_a_list(name, tmp_path):
    """A subclass with new fields (an array, a dict holding arrays, a tuple) round-trips them:
    the mechanism stores what :func:`dataclasses.fields` lists, not a hand list."""
    cls = STAGES[name]
    extended = dataclasses.make_dataclass(
        f"Extended{cls.__name__}",
        [("added_array", np.ndarray, dataclasses.field(default_factory=lambda: np.arange(3))),
         ("added_dict", dict, dataclasses.field(default_factory=dict)),
         ("added_tuple", tuple, ())],
        bases=(cls,), frozen=True)
    base = sample_stage(cls)
    value = extended(**{f.name: getattr(base, f.name) for f in dataclasses.fields(cls)},
                     added_array=np.linspace(0, 1, 5, dtype=np.float32),
                     added_dict={"frame": {"rotation": np.eye(3)}, "n": np.int64(4)},
                     added_tuple=("x", 1))
    back = extended.load(value.save(tmp_path / "extended.npz"))
    assert_same_stage(value, back)
    # the base class reads the same file (the added fields are extra to it)
    assert_same_stage(base, cls.load(tmp_path / "extended.npz"))


def test_the_comparison_catches_what_a_hand_written_save_lost():
    """The comparison fails for each way the old hand-written savers changed a value."""
    losses = [((1, 2), [1, 2]), (np.float32(1.5), 1.5), (np.float64(1.5), 1.5),
              (np.eye(3), np.eye(3).tolist()), (np.eye(3), np.eye(3, dtype=np.float32)),
              ({"a": 1, "b": 2}, {"a": 1}), ({3: "x"}, {"3": "x"}), (np.arange(3), np.arange(4)),
              ({"r": np.eye(2)}, {"r": [[1.0, 0.0], [0.0, 1.0]]}), (None, np.zeros(0))]
    for before, after in losses:
        with pytest.raises(AssertionError):
            assert_same(before, after)


def test_a_file_without_a_field_is_refused_by_name(tmp_path):
    """A file lacking a field (an older layout, a hand edit) is not filled in from defaults."""
    from scapekit._io import save_npz
    from scapekit.rig import Rig

    value = sample_stage(Rig)
    header, arrays = scapekit._stage.encode_fields(value)
    del header["report"]  # a field with a default: the old savers could drop it silently
    header.update(stage="rig", schema_version=Rig.schema_version)
    save_npz(tmp_path / "rig.npz", header, arrays)
    with pytest.raises(BadInputError, match=r"rig\.npz.*without report"):
        Rig.load(tmp_path / "rig.npz")


def test_a_stage_file_with_nan_in_an_array_field_is_refused(tmp_path):
    """A re-zipped file (valid CRCs) whose float array holds NaN is refused by name, not loaded."""
    from scapekit.rig import Rig

    value = sample_stage(Rig)
    bad = dataclasses.replace(value, bone_rotations=np.full((2, 3, 3), np.nan))
    with pytest.raises(BadInputError, match=r"rig\.npz: its bone_rotations holds NaN.*save it again"):
        Rig.load(bad.save(tmp_path / "rig.npz"))


def test_values_that_cannot_be_stored_fail_loudly(tmp_path):
    from scapekit.rig import Rig

    for bad in ({"s": {1, 2}}, {"p": tmp_path}, {"o": np.array([object()])}):
        value = dataclasses.replace(sample_stage(Rig), report=bad)
        with pytest.raises(TypeError, match="Rig.report"):
            value.save(tmp_path / "rig.npz")
    assert not (tmp_path / "rig.npz").exists()


def test_a_damaged_stage_file_is_one_line_naming_it(tmp_path):
    from scapekit.fit import Fit

    path = sample_stage(Fit).save(tmp_path / "fit.npz")
    data = path.read_bytes()
    for damaged in (data[: len(data) // 2], bytes(len(data)), b"PK\x03\x04" + data[4:100], b""):
        path.write_bytes(damaged)
        with pytest.raises(BadInputError) as info:
            Fit.load(path)
        message = str(info.value)
        assert str(path) in message and "\n" not in message and "again" in message


def test_a_stage_file_of_another_stage_or_schema_is_refused(tmp_path):
    from scapekit.fit import Fit
    from scapekit.rig import Rig

    path = sample_stage(Rig).save(tmp_path / "rig.npz")
    with pytest.raises(BadInputError, match="holds a 'rig' stage, expected 'fit'"):
        Fit.load(path)
    old = dataclasses.make_dataclass("OldRig", [], bases=(Rig,), frozen=True)
    old.schema_version = Rig.schema_version - 1
    with pytest.raises(BadInputError, match="schema version"):
        old.load(path)


def test_every_saved_dataclass_is_a_stage():
    """No hand-written save/load is left: every dataclass in scapekit with a ``save`` or a
    ``load`` is a :class:`Stage`, and every Stage is in the registry the round trip runs on."""
    for module in pkgutil.walk_packages(scapekit.__path__, "scapekit."):
        if not module.name.endswith("__main__"):
            importlib.import_module(module.name)
    hand_written = []
    for name, module in list(sys.modules.items()):
        if not name.startswith("scapekit"):
            continue
        for value in vars(module).values():
            if (isinstance(value, type) and dataclasses.is_dataclass(value) and value.__module__ == name
                    and any(hasattr(value, a) for a in ("save", "load"))):
                if not issubclass(value, Stage):
                    hand_written.append(f"{name}.{value.__qualname__}")
                elif value.__module__.startswith("scapekit"):
                    assert value.stage_name in STAGES, f"{value.__qualname__}: import its module in this test"
    assert not hand_written, f"dataclasses saving by hand: {hand_written}"


def test_synthetic_truth_files_of_schema_1_are_still_read(tmp_path):
    """bench/data's truth files were written by the hand-written saver (schema 1): load_truth
    reads them as it reads the new ones."""
    from scapekit._io import save_npz
    from scapekit.synthetic import SyntheticTruth, load_truth

    truth = sample_stage(SyntheticTruth)
    new = load_truth(truth.save(tmp_path / "new.truth.npz"))
    header = {"stage": "synthetic_truth", "schema_version": 1, "seed": truth.seed, "units": truth.units,
              "up": truth.up, "yaw": truth.yaw, "description": truth.description, "skeleton": truth.skeleton,
              "parameter_names": list(truth.parameter_names)}
    arrays = {k: getattr(truth, k) for k in ("true_vertices_model_frame", "true_joints", "pose", "body_rest",
                                             "rest_joints", "parameters")}
    old = load_truth(save_npz(tmp_path / "old.truth.npz", header, {**arrays, "yaw": np.float64(truth.yaw),
                                                                    "seed": np.int64(truth.seed)}))
    assert_same(new, old)
    assert set(new) == {f.name for f in dataclasses.fields(SyntheticTruth)}
    (tmp_path / "bad.truth.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(BadInputError, match="bad.truth.npz.*again"):
        load_truth(tmp_path / "bad.truth.npz")
