"""The start-up savers of a fresh process: saved JAX programs and memory-mapped stage files."""

import json
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from scapekit import _jax
from scapekit._cache import CacheWarning
from scapekit._io import load_npz, save_npz


@eqx.filter_jit
def _solve(a, b, steps: int, label: str):
    # a LAPACK call (Cholesky) and static arguments, as the fit's solvers have
    x = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a @ a.T + jnp.eye(len(a))), b)
    return {"x": x * steps, "norm": jnp.linalg.norm(x)}, len(label)


@pytest.fixture
def programs(tmp_path, monkeypatch):
    monkeypatch.setattr(_jax, "enable_compilation_cache", lambda: tmp_path)
    return tmp_path / "programs"


def test_saved_program_matches_the_function_and_is_reused(programs, rng):
    a, b = jnp.asarray(rng.normal(size=(5, 5))), jnp.asarray(rng.normal(size=5))
    direct = _solve(a, b, 3, "pose")
    saved = _jax.saved_program(_solve)
    first = saved(a, b, 3, "pose")
    assert len(list(programs.glob("*.bin"))) == 1
    np.testing.assert_allclose(first[0]["x"], direct[0]["x"], rtol=1e-12)
    assert first[1] == direct[1] == 4
    # a new wrapper (a new process, in effect) loads the file instead of tracing
    again = _jax.saved_program(_solve)
    np.testing.assert_allclose(again(a, b, 3, "pose")[0]["norm"], direct[0]["norm"], rtol=1e-12)
    assert len(list(programs.glob("*.bin"))) == 1
    # another static value or shape is another program
    saved(a, b, 4, "pose")
    saved(a[:4, :4], b[:4], 3, "pose")
    assert len(list(programs.glob("*.bin"))) == 3


def test_saved_program_passes_through_inside_a_trace(programs, rng):
    saved = _jax.saved_program(_solve)
    a, b = jnp.asarray(rng.normal(size=(4, 4))), jnp.asarray(rng.normal(size=4))
    grad = jax.grad(lambda b: saved(a, b, 2, "x")[0]["norm"])(b)
    assert np.all(np.isfinite(grad))
    assert not programs.exists()  # nothing saved for a traced call


def test_saved_program_survives_a_corrupt_file(programs, rng):
    a, b = jnp.asarray(rng.normal(size=(3, 3))), jnp.asarray(rng.normal(size=3))
    _jax.saved_program(_solve)(a, b, 1, "y")
    (path,) = programs.glob("*.bin")
    path.write_bytes(b"not a program")
    with pytest.warns(CacheWarning, match="JAX program of _solve.*unusable"):
        out = _jax.saved_program(_solve)(a, b, 1, "y")  # exports afresh over the bad file
    np.testing.assert_allclose(out[0]["x"], _solve(a, b, 1, "y")[0]["x"], rtol=1e-12)
    assert path.read_bytes() != b"not a program"


def test_memory_mapped_npz_equals_np_load(tmp_path, rng):
    arrays = {"f64": rng.normal(size=(7, 3)), "i64": np.arange(12).reshape(3, 4),
              "f32": rng.normal(size=(2, 5)).astype(np.float32), "empty": np.zeros((0, 3)),
              "fortran": np.asfortranarray(rng.normal(size=(4, 6))), "scalar": np.array(2.5)}
    for compress in (False, True):
        path = save_npz(tmp_path / f"x{compress}.npz", {"stage": "t", "schema_version": 1}, arrays,
                        compress=compress)
        header, mapped = load_npz(path, "t", 1, mmap=True)
        assert header["stage"] == "t"
        for key, value in arrays.items():
            assert mapped[key].dtype == value.dtype and mapped[key].shape == value.shape
            np.testing.assert_array_equal(mapped[key], value)
        if not compress:
            assert not mapped["f64"].flags.writeable  # a read-only view of the file


# A fresh process: the function counts its own tracings (its Python body runs only when traced).
PROCESS = textwrap.dedent("""
    import json
    import equinox as eqx, jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from scapekit import _jax

    TRACES = 0

    @eqx.filter_jit
    def _solve(a, b, steps: int):
        global TRACES
        TRACES += 1
        x = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a @ a.T + jnp.eye(len(a))), b)
        return x * steps

    a, b = jnp.asarray(np.arange(16.0).reshape(4, 4) / 10), jnp.linspace(0.0, 1.0, 4)
    x = _jax.saved_program(_solve)(a, b, 3)
    print(json.dumps({"traces": TRACES, "x": np.asarray(x).tolist()}))
""")


def test_a_second_process_loads_the_program_instead_of_tracing(tmp_path):
    script = tmp_path / "job.py"
    script.write_text(PROCESS)
    env = {**os.environ, "SCAPEKIT_CACHE": str(tmp_path / "cache"), "SCAPEKIT_JAX_CACHE": "1"}
    runs = []
    for _ in range(2):
        r = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    programs = list((tmp_path / "cache" / "jax" / "programs").glob("*.bin"))
    # (two programs would mean two keys: scapekit's sources were edited between the runs)
    assert len(programs) == 1, programs
    assert runs[0]["traces"] >= 1  # the first process traced (and exported) it
    assert runs[1]["traces"] == 0  # the second ran the saved program: never traced
    np.testing.assert_array_equal(runs[1]["x"], runs[0]["x"])
