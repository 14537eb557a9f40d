"""What several commands share (host side)."""

from __future__ import annotations

import os


def compilation_cache():
    """Persist compiled XLA programs between runs (a rerun skips most compile time), in
    ``$BIOFILM_JAX_CACHE`` (default ``~/.cache/biofilm_jax``; set it empty to turn the cache off)."""
    import jax

    path = os.environ.get("BIOFILM_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "biofilm_jax"))
    if not path:
        return
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # the small ones add up
    except Exception:  # a read-only home: just compile
        pass
