"""The cache heals (issue 18 item 2): a damaged, truncated, zeroed, foreign or stale cached
artefact is rebuilt with a one-line warning and the call succeeds; processes racing on one
empty cache build once and all succeed; ``cache_info`` / ``clear_cache`` show and clear it."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from scapekit import _cache
from scapekit._cache import CacheWarning, cache_info, check_entry, clear_cache, entry_path, load_or_build
from scapekit.errors import BadInputError

SIZE = 3_000_000  # past the 2 MiB the open check hashes at the ends, so the spread blocks count


@pytest.fixture
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("SCAPEKIT_CACHE", str(root))
    return root


class Artefact:
    """A cheap artefact: SIZE bytes, loaded back only if they are what was built."""

    def __init__(self):
        self.builds = 0

    def build(self):
        self.builds += 1
        return bytes(np.random.default_rng(self.builds).integers(1, 256, SIZE, dtype=np.uint8))

    @staticmethod
    def load(path):
        data = path.read_bytes()
        if 0 in data[:16]:
            raise BadInputError(f"{path}: not an artefact")
        return data

    def get(self, key=None, **kwargs):
        return load_or_build("thing", key or {"n": 1}, self.build, load=self.load, dump=bytes, **kwargs)


def test_built_once_then_loaded_with_a_record(cache):
    art, said = Artefact(), []
    first = art.get(progress=said.append)
    second = art.get(progress=said.append)
    assert first == second and art.builds == 1
    path = entry_path("thing", {"n": 1})
    record = json.loads(path.with_name(path.name + ".json").read_text())
    assert record["kind"] == "thing" and record["key"] == {"n": 1} and record["size"] == SIZE
    assert check_entry(path, kind="thing", key={"n": 1}) is None
    assert any(s.startswith("cached thing at") for s in said) and any(s.startswith("loading cached thing") for s in said)


def _zero(data, start, stop):
    return data[:start] + bytes(stop - start) + data[stop:]


DAMAGE = {
    "truncated": lambda d: d[: len(d) // 2],
    "zeroed": lambda d: bytes(len(d)),
    "zeroed run of 1/40 mid-file": lambda d: _zero(d, len(d) // 2, len(d) // 2 + len(d) // 40),
    "foreign file": lambda d: b"ply\nformat ascii 1.0\n" + b"1 2 3\n" * 1000,
    "grown": lambda d: d + b"\0" * 10,
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_entry_is_rebuilt_with_one_warning(cache, damage):
    art = Artefact()
    art.get()
    path = entry_path("thing", {"n": 1})
    path.write_bytes(DAMAGE[damage](path.read_bytes()))
    assert check_entry(path, kind="thing", key={"n": 1}) is not None
    with pytest.warns(CacheWarning, match="unusable.*rebuilding") as caught:
        value = art.get()
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    assert art.builds == 2 and value == path.read_bytes() and check_entry(path, kind="thing", key={"n": 1}) is None


def test_a_stale_or_unrecorded_entry_is_rebuilt(cache):
    art = Artefact()
    art.get()
    path = entry_path("thing", {"n": 1})
    record = path.with_name(path.name + ".json")
    # stale: the record says it was built for other settings
    record.write_text(record.read_text().replace('"n": 1', '"n": 2'))
    with pytest.warns(CacheWarning, match="other build settings"):
        art.get()
    # no record (an interrupted write, or left by an older scapekit)
    record.unlink()
    with pytest.warns(CacheWarning, match="no readable record"):
        art.get()
    assert art.builds == 3 and record.is_file()


def test_an_entry_its_loader_refuses_is_rebuilt(cache):
    art = Artefact()
    art.get()
    path = entry_path("thing", {"n": 1})
    # record and content match (so the open check passes), but the loader cannot read it
    _cache.write_entry(path, bytes(SIZE), kind="thing", key={"n": 1})
    with pytest.warns(CacheWarning, match="not an artefact"):
        value = art.get()
    assert art.builds == 2 and value[0] != 0


def test_no_cache_and_an_unwritable_cache(tmp_path, monkeypatch):
    art = Artefact()
    monkeypatch.setenv("SCAPEKIT_CACHE", str(tmp_path / "cache"))
    art.get(cache=False)
    assert not (tmp_path / "cache").exists()
    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setenv("SCAPEKIT_CACHE", str(tmp_path / "file" / "cache"))
    with pytest.warns(CacheWarning, match="without caching"):
        assert len(art.get()) == SIZE
    assert art.builds == 2


def test_cache_info_and_clear(cache):
    art = Artefact()
    art.get({"n": 1})
    art.get({"n": 2})
    (cache / "notes.txt").write_text("mine")
    (cache / ".thing-0123456789abcdef.npz.x1.tmp").write_bytes(b"half")
    programs = cache / "jax" / "programs"
    programs.mkdir(parents=True)
    (cache / "jax" / "jit_f-abc-cache").write_bytes(b"x" * 10)
    ok, damaged = entry_path("thing", {"n": 1}), entry_path("thing", {"n": 2})
    data = bytearray(damaged.read_bytes())
    data[SIZE * 32 // 64 + _cache._BLOCK + 77] ^= 0xFF  # one flipped byte, between the sampled blocks
    damaged.write_bytes(bytes(data))

    info = {e.path.name: e for e in cache_info()}
    assert info[ok.name].ok and info[ok.name].kind == "thing" and info[ok.name].key == {"n": 1}
    assert info[ok.name].size == SIZE
    assert info[damaged.name].ok  # the open check samples: a lone flipped byte passes it ...
    assert not {e.path.name: e for e in cache_info(verify=True)}[damaged.name].ok  # ... verify does not
    assert info["notes.txt"].kind == "unknown" and not info["notes.txt"].ok
    assert info[".thing-0123456789abcdef.npz.x1.tmp"].kind == "partial"
    assert info["jax"].kind == "xla" and info["jax"].size == 10
    assert "thing" in _cache.format_cache_info()

    removed = clear_cache()
    assert ok in removed and damaged in removed
    assert sorted(p.name for p in cache.iterdir()) == ["notes.txt"]  # what is not scapekit's stays
    assert [e.kind for e in cache_info()] == ["unknown"]


# ---------------------------------------------------------------------------------- the model
@pytest.fixture(scope="module")
def pristine_model(tmp_path_factory):
    """A 2-body model built into a private cache: (its file's bytes, its record's text)."""
    from scapekit.model import load_or_build_model

    root = tmp_path_factory.mktemp("model-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SCAPEKIT_CACHE", str(root))
        load_or_build_model(n_bodies=2)
    (path,) = root.glob("model-*.npz")
    return path.name, path.read_bytes(), path.with_name(path.name + ".json").read_text()


@pytest.mark.parametrize("damage", ["truncated", "zeroed", "foreign file", "stale"])
def test_a_damaged_cached_model_is_rebuilt_and_the_call_succeeds(cache, pristine_model, damage, rng):
    from scapekit.model import ShapeModel, load_or_build_model

    name, data, record = pristine_model
    cache.mkdir()
    if damage == "stale":  # a sound model built for other settings, under this key's name
        target = json.loads(record)["key"] | {"seed": 1}
        path = entry_path("model", target)
        path.write_bytes(data)
        path.with_name(path.name + ".json").write_text(record)
        seed = 1
    else:
        path, seed = cache / name, 0
        path.with_name(name + ".json").write_text(record)
        path.write_bytes({"truncated": data[: len(data) // 2], "zeroed": bytes(len(data)),
                          "foreign file": rng.integers(0, 256, len(data), dtype=np.uint8).tobytes()}[damage])
    with pytest.warns(CacheWarning, match=f"cached model {path}.*rebuilding"):
        model = load_or_build_model(n_bodies=2, seed=seed)
    assert isinstance(model, ShapeModel) and model.info["n_bodies"] == 2 and model.info["database_seed"] == seed
    assert check_entry(path, kind="model") is None
    assert np.array_equal(ShapeModel.load(path).mean_vertices, model.mean_vertices)


def test_a_damaged_cached_regression_is_rebuilt(cache, model):
    from scapekit.reshape import load_or_build_regression

    first = load_or_build_regression(model)
    (path,) = cache.glob("regression-*.npz")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.warns(CacheWarning, match="cached regression.*truncated"):
        again = load_or_build_regression(model)
    np.testing.assert_array_equal(again.table, first.table)
    np.testing.assert_array_equal(again.betas, first.betas)
    assert check_entry(path, kind="regression") is None


RACER = textwrap.dedent('''
    import sys, time
    from pathlib import Path
    from scapekit.model import load_or_build_model

    go = Path(sys.argv[1])
    print("ready", flush=True)
    while not go.exists():
        time.sleep(0.005)
    model = load_or_build_model(n_bodies=2, progress=lambda s: print(s, flush=True))
    print("done", model.n_components, flush=True)
''')


@pytest.mark.parametrize("n_processes", [2])  # 4 and more: bench/bench_cache.py --racers
def test_processes_racing_on_an_empty_cache_build_one_model(tmp_path, n_processes):
    script, go = tmp_path / "racer.py", tmp_path / "go"
    script.write_text(RACER)
    env = {**os.environ, "SCAPEKIT_CACHE": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, str(script), str(go)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(n_processes)]
    for p in procs:  # all imported and waiting: then they start together
        assert p.stdout.readline().strip() == "ready", p.stderr.read()[-2000:]
    go.touch()
    outputs = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
        outputs.append(out)
    assert all("done" in out for out in outputs)
    built = [out for out in outputs if "synthesizing" in out]
    assert len(built) == 1, outputs  # one built, under the lock; the others loaded its file
    assert sum("loading cached model" in out for out in outputs) == n_processes - 1
    files = sorted(p.name for p in (tmp_path / "cache").iterdir())
    (model,) = [f for f in files if f.endswith(".npz")]
    assert files == [model, model + ".json", model + ".lock"], files  # no temporary left behind
    assert check_entry(tmp_path / "cache" / model, kind="model") is None
