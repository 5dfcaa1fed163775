"""Issue 18 item 1: damaged files load or are refused plainly — never an internal error.

Seeded byte mutations (``tests/fuzz_inputs.py``) of small valid files in every format the
scan loader reads, and of every stage file, then structured cases drawn by hypothesis:
headers declaring wrong counts, faces past the vertices, NaN and huge coordinates, degenerate
GLB accessors. The contract: a load whose result is sane (finite, faces in range, the first
step of fitting runs on it) or a :class:`~scapekit.errors.ScapekitError` of one line that
names the file and says what to do. ``bench/bench_fuzz.py`` runs the same at 5,000 cases.
"""

import contextlib
import io
import json
import struct
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fuzz_inputs as fz

PER_FORMAT = 36   # 8 formats x 36 = 288 seeded scan cases
PER_STAGE = 24    # 24 for each stage file and cache entry, 6 (one per mutation) for the model's
HYPOTHESIS = settings(max_examples=25, derandomize=True, deadline=None, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def originals():
    return fz.Originals()


@pytest.fixture(scope="module")
def stage_originals(database, template):
    """The stage files and cache entries, saved from values made with a model of the test
    database that keeps few components (a small file: each model case writes and reads one)."""
    from scapekit.model import build_model

    return fz.Originals(build_model(database, template=template, explained=0.8))


@pytest.fixture
def quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the loader's own warnings are not what is tested here
        yield


def _report(outcomes):
    return "\n".join(f"{o.case.name}: {o.detail}" for o in outcomes if o.kind == "other")


def test_the_originals_load_cleanly(originals, stage_originals, tmp_path):
    """Every undamaged file loads: the mutations start from valid files of each kind."""
    for kind in fz.FORMATS + fz.STAGES + fz.CACHED:
        source = originals if kind in fz.FORMATS else stage_originals
        path = fz.write(tmp_path / kind, source.files(kind))
        outcome = fz.check_load(fz.Case(kind, "none", 0), path, stage_originals.loaders())
        assert outcome.kind == "loaded", (kind, outcome.detail)


@pytest.mark.parametrize("kind", fz.FORMATS)
def test_mutated_scans_load_or_are_refused(kind, originals, tmp_path, quiet):
    outcomes = [fz.run_case(case, tmp_path, originals) for case in fz.cases(PER_FORMAT, (kind,), seed=1)]
    assert not _report(outcomes), _report(outcomes)
    kinds = {o.kind for o in outcomes}
    assert "refused" in kinds  # the mutations do damage: some are refused


@pytest.mark.parametrize("kind", fz.STAGES)
def test_mutated_stage_files_load_or_are_refused(kind, stage_originals, tmp_path, quiet):
    count = len(fz.MUTATIONS) if kind == "model" else PER_STAGE  # the model file is ~30 MB: one each
    outcomes = [fz.run_case(case, tmp_path, stage_originals) for case in fz.cases(count, (kind,), seed=1)]
    assert not _report(outcomes), _report(outcomes)
    assert "refused" in {o.kind for o in outcomes}


@pytest.mark.parametrize("kind", fz.CACHED)
def test_damaged_cache_entries_are_rebuilt(kind, stage_originals, tmp_path, quiet):
    """A damaged cached model or regression (the file or its record): the next load succeeds."""
    count = len(fz.MUTATIONS) if kind == "cached-model" else PER_STAGE
    loaders = stage_originals.loaders()
    outcomes = [fz.run_case(case, tmp_path, stage_originals, loaders) for case in fz.cases(count, (kind,), seed=1)]
    assert not _report(outcomes), _report(outcomes)
    assert {o.kind for o in outcomes} == {"loaded"}


def test_refusals_reach_the_user_as_one_line_and_exit_2(originals, tmp_path, monkeypatch, quiet):
    """Through the command line a damaged scan ends with exit code 2 and one error line (and
    nothing trimesh logs while it reads: its recovered failures are not the user's to read)."""
    import scapekit.model
    from scapekit.cli import main

    def unreachable(*args, **kwargs):
        raise AssertionError("a refused scan reached the model")

    monkeypatch.setattr(scapekit.model, "load_or_build_model", unreachable)
    checked = 0
    for case in fz.cases(48, fz.FORMATS, seed=2):
        folder = tmp_path / case.name
        path = fz.write(folder, fz.mutate(originals.files(case.kind), case))
        if fz.check_load(case, path).kind != "refused":
            continue
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["fit", str(path), "-o", str(folder / "out.glb")])
        lines = [line for line in err.getvalue().splitlines() if not line.startswith("scapekit: warning:")]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("scapekit: error: "), (case.name, lines)
        assert str(path) in lines[0] and not (folder / "out.glb").exists()
        checked += 1
    assert checked >= 20


# ----------------------------------------------------------------------------- structured cases


def _load(tmp_path, files, kind):
    path = fz.write(tmp_path, files)
    return fz.check_load(fz.Case(kind, "structured", 0), path)


@HYPOTHESIS
@given(vertices=st.sampled_from([0, 1, 2, 99, 100, 777, 779, 1556, 2**31 - 1, 2**32 + 5, 10**15]),
       faces=st.sampled_from([0, 1, 99, 100, 1582, 1584, 3166, 2**31 - 1, 10**15]),
       encoding=st.sampled_from(["binary", "ascii"]))
def test_ply_headers_declaring_wrong_counts(originals, tmp_path, quiet, vertices, faces, encoding):
    import re

    data = originals.files(f"ply-{encoding}")["body.ply"]
    end = data.index(b"end_header")
    head = re.sub(rb"element vertex \d+", b"element vertex %d" % vertices, data[:end])
    head = re.sub(rb"element face \d+", b"element face %d" % faces, head)
    outcome = _load(tmp_path, {"body.ply": head + data[end:]}, f"ply-{encoding}")
    assert outcome.kind != "other", outcome.detail
    if (vertices, faces) != (778, 1583) and encoding == "binary":
        assert outcome.kind == "refused"  # a binary body that is not where its header says


@HYPOTHESIS
@given(count=st.sampled_from([0, 1, 2, 100, 777, 779, 2**31, 10**13]),
       which=st.sampled_from(["vertices", "faces"]))
def test_off_headers_declaring_wrong_counts(originals, tmp_path, quiet, count, which):
    lines = originals.files("off")["body.off"].split(b"\n")
    n_verts, n_faces, n_edges = lines[1].split()
    lines[1] = b" ".join([str(count).encode(), n_faces, n_edges] if which == "vertices"
                         else [n_verts, str(count).encode(), n_edges])
    outcome = _load(tmp_path, {"body.off": b"\n".join(lines)}, "off")
    assert outcome.kind != "other", outcome.detail


def _encode(kind, v, f):
    """``{name: bytes}`` of vertices ``v`` and faces ``f`` written by hand (exporters tidy NaN
    and bad indices away; these write exactly what they are given)."""
    v = np.asarray(v, dtype=np.float64)
    if kind == "ply-binary":
        header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\n"
                  f"property float y\nproperty float z\nelement face {len(f)}\n"
                  "property list uchar int vertex_indices\nend_header\n").encode()
        rows = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
        rows["n"], rows["i"] = 3, np.asarray(f, dtype=np.int64).astype(np.int32)
        return {"body.ply": header + v.astype("<f4").tobytes() + rows.tobytes()}
    if kind == "off":
        text = "OFF\n%d %d 0\n" % (len(v), len(f)) + "".join("%r %r %r\n" % tuple(p) for p in v) + \
            "".join("3 %d %d %d\n" % tuple(t) for t in f)
        return {"body.off": text.encode()}
    if kind == "obj":
        text = "".join("v %r %r %r\n" % tuple(p) for p in v) + "".join("f %d %d %d\n" % tuple(t + 1) for t in f)
        return {"body.obj": text.encode()}
    if kind == "stl-binary":
        rows = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        rows["v"] = v[np.asarray(f)]
        return {"body.stl": bytes(80) + struct.pack("<I", len(f)) + rows.tobytes()}
    return {"body.glb": _glb(v.astype(np.float32), np.asarray(f, dtype=np.int64).astype(np.uint32))}


def _faces_past(kind, originals, index, row):
    """The body in ``kind`` with one corner of face ``row`` set to ``index``."""
    v, f = originals.body
    f = f.copy()
    f[row % len(f), row % 3] = index
    return _encode(kind, v, f)


def _glb(vertices, faces, *, accessor=None):
    """A minimal GLB of one triangle mesh (float32 positions, uint32 indices); ``accessor``
    overrides fields of the position (``"POSITION"``) or index (``"indices"``) accessor."""
    positions = np.asarray(vertices, "<f4").tobytes()
    indices = np.asarray(faces, "<u4").tobytes()
    blob = indices + positions
    document = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(indices)},
                        {"buffer": 0, "byteOffset": len(indices), "byteLength": len(positions)}],
        "accessors": [{"bufferView": 0, "componentType": 5125, "count": int(np.size(faces)), "type": "SCALAR"},
                      {"bufferView": 1, "componentType": 5126, "count": len(vertices), "type": "VEC3",
                       "min": np.min(vertices, axis=0).tolist(), "max": np.max(vertices, axis=0).tolist()}],
    }
    for which, fields in (accessor or {}).items():
        document["accessors"][0 if which == "indices" else 1].update(fields)
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    blob += bytes(-len(blob) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\x00") + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


@HYPOTHESIS
@given(kind=st.sampled_from(["ply-binary", "off", "obj", "glb"]),
       index=st.one_of(st.integers(778, 2**31 - 1), st.integers(-2**31, -779)),
       row=st.integers(0, 10**6))
def test_faces_indexing_past_the_vertices_are_refused(originals, tmp_path, quiet, kind, index, row):
    outcome = _load(tmp_path, _faces_past(kind, originals, index, row), kind)
    assert outcome.kind != "other", outcome.detail
    if kind != "obj":  # OBJ's negative indices count back from the end; its reader may drop a face
        assert outcome.kind == "refused"


@HYPOTHESIS
@given(kind=st.sampled_from(["ply-binary", "off", "obj", "stl-binary", "glb"]),
       value=st.one_of(st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 3e38, 1e30, 1e-300]),
                       st.floats(allow_nan=True, allow_infinity=True, width=32)),
       vertex=st.integers(0, 777), axis=st.integers(0, 2), spread=st.booleans())
def test_nan_and_huge_coordinates(originals, tmp_path, quiet, kind, value, vertex, axis, spread):
    v, f = originals.body
    v = v.copy()
    rows = slice(None) if spread else vertex  # one vertex, or that coordinate of every vertex
    v[rows, axis] = value
    outcome = _load(tmp_path, _encode(kind, v, f), kind)
    assert outcome.kind != "other", outcome.detail
    if not np.isfinite(np.float32(value) if kind in ("ply-binary", "stl-binary", "glb") else value):
        assert outcome.kind == "refused"  # a NaN or infinite coordinate in the file


@HYPOTHESIS
@given(which=st.sampled_from(["indices", "POSITION"]),
       fields=st.fixed_dictionaries({}, optional={
           "count": st.sampled_from([0, 1, 2, 3, 777, 779, 4748, 4750, 2**32, -1]),
           "componentType": st.sampled_from([5120, 5121, 5122, 5123, 5125, 5126, 0]),
           "type": st.sampled_from(["SCALAR", "VEC2", "VEC3", "VEC4", "MAT4", "NONE"]),
           "byteOffset": st.sampled_from([0, 1, 2, 4, 12, 4096, 10**9, -4]),
           "bufferView": st.sampled_from([0, 1, 2, -1]),
           "normalized": st.booleans()}))
def test_degenerate_glb_accessors(originals, tmp_path, quiet, which, fields):
    v, f = originals.body
    outcome = _load(tmp_path, {"body.glb": _glb(v, f, accessor={which: fields})}, "glb")
    assert outcome.kind != "other", outcome.detail
