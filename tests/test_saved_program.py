"""The start-up savers of a fresh process: saved JAX programs and memory-mapped stage files."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from scapekit import _jax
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
    out = _jax.saved_program(_solve)(a, b, 1, "y")  # exports afresh over the bad file
    np.testing.assert_allclose(out[0]["x"], _solve(a, b, 1, "y")[0]["x"], rtol=1e-12)
    assert path.read_bytes() != b"not a program"


def test_memory_mapped_npz_equals_np_load(tmp_path, rng):
    arrays = {"f64": rng.normal(size=(7, 3)), "i64": np.arange(12).reshape(3, 4),
              "f32": rng.normal(size=(2, 5)).astype(np.float32), "empty": np.zeros((0, 3)),
              "fortran": np.asfortranarray(rng.normal(size=(4, 6)))}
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
