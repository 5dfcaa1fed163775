"""JAX settings scapekit applies once per process.

Compiling the fitting solvers takes several seconds on a CPU; JAX's persistent compilation
cache keeps the compiled programs on disk (``$SCAPEKIT_CACHE/jax``, default
``~/.cache/scapekit/jax``), so later processes skip that. ``SCAPEKIT_JAX_CACHE=0`` turns it off.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def enable_compilation_cache() -> Path | None:
    if os.environ.get("SCAPEKIT_JAX_CACHE", "1") == "0":
        return None
    import jax

    from ._cache import cache_dir

    root = cache_dir() / "jax"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # a read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", str(root))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return root


# --------------------------------------------------------------------------- saved programs
@lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of every scapekit source file and the JAX stack's versions: what a traced
    program depends on besides its arguments' shapes."""
    import hashlib
    from importlib import metadata

    digest = hashlib.sha256()
    for name in ("jax", "jaxlib", "equinox", "optimistix", "lineax"):
        try:
            digest.update(f"{name}={metadata.version(name)};".encode())
        except metadata.PackageNotFoundError:
            digest.update(f"{name}=?;".encode())
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _read_program(path: Path):
    """A program saved by :class:`saved_program`; ``BadInputError`` when it cannot be read."""
    import jax

    from .errors import BadInputError

    try:
        return jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception as exc:  # noqa: BLE001 — whatever a damaged program raises
        raise BadInputError(f"{path}: not a readable saved JAX program ({type(exc).__name__})") from None


class saved_program:
    """Call an (equinox-)jitted function through a program traced once and kept on disk.

    Each new process pays for *tracing* a jitted function before JAX's persistent cache can
    hand it the compiled code: for optimistix's Levenberg–Marquardt that is ~1 s of Python,
    the largest single cost of a fresh ``scapekit fit``. This wrapper exports the traced
    program with :mod:`jax.export` (StableHLO, serialised) the first time it sees a set of
    argument shapes, stores it under ``$SCAPEKIT_CACHE/jax/programs`` as a cache entry
    (:func:`scapekit._cache.load_or_build`: size and hash recorded, checked when opened, a
    damaged one exported afresh with a warning), and later processes load it (milliseconds)
    and run it; XLA's compilation of it comes from the persistent
    cache as before. The key covers the function, the arguments' tree, shapes, dtypes and
    static values, the JAX stack's versions, the platform and a digest of scapekit's
    sources, so an edit or an upgrade traces afresh.

    Arguments are split as ``equinox.filter_jit`` splits them (arrays traced, everything else
    static). Inside another trace, with the cache off (``SCAPEKIT_JAX_CACHE=0``), or when
    export is not possible, it calls the function directly — results are identical.
    """

    def __init__(self, fn):
        self.fn = fn
        self.__wrapped__ = fn
        self.__doc__ = fn.__doc__
        self._loaded = {}

    def __call__(self, *args):
        import equinox as eqx
        import jax

        root = enable_compilation_cache()
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        if root is None or any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self.fn(*args)
        program = self._program(root, leaves, treedef, static)
        if program is None:
            return self.fn(*args)
        return program(*leaves)

    def _program(self, root, leaves, treedef, static):
        import hashlib

        import jax

        static_leaves, static_tree = jax.tree.flatten(static)
        spec = repr((getattr(self.fn, "__qualname__", repr(self.fn)), str(treedef), str(static_tree),
                     [repr(x) for x in static_leaves], [(x.shape, str(x.dtype)) for x in leaves],
                     jax.default_backend(), _source_digest()))
        key = hashlib.sha256(spec.encode()).hexdigest()[:32]
        if key in self._loaded:
            return self._loaded[key]
        from ._cache import load_or_build

        name = getattr(self.fn, "__qualname__", repr(self.fn))
        try:  # a damaged or foreign file is exported afresh over, with a warning
            program = load_or_build("jax-program", {"function": name, "spec": key},
                                    lambda: self._export(leaves, treedef, static), load=_read_program,
                                    dump=lambda exported: bytes(exported.serialize()),
                                    path=root / "programs" / f"{key}.bin", what=f"JAX program of {name}")
        except Exception:  # noqa: BLE001 — export impossible: it only costs the tracing time
            program = None
        # jit of the call: later calls dispatch on JAX's fast path (Exported.call re-enters
        # Python each time, ~20 ms a call on the pose step)
        self._loaded[key] = program = None if program is None else jax.jit(program.call)
        return program

    def _export(self, leaves, treedef, static):
        import re

        import equinox as eqx
        import jax

        def flat(*xs):
            return self.fn(*eqx.combine(jax.tree.unflatten(treedef, xs), static))

        jitted = jax.jit(flat)
        specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
        # LAPACK calls (the factorisations in both steps) carry no cross-version guarantee; the key pins the versions, so the program only ever runs on the jaxlib
        # that wrote it.
        targets = set(re.findall(r"custom_call @(\w+)", jitted.lower(*specs).as_text()))
        checks = [jax.export.DisabledSafetyCheck.custom_call(t) for t in sorted(targets)]
        return jax.export.export(jitted, disabled_checks=checks)(*specs)
