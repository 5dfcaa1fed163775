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

    root = Path(os.environ.get("SCAPEKIT_CACHE", Path.home() / ".cache" / "scapekit")) / "jax"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # a read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", str(root))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return root
