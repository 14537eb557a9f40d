"""Host memory of a run: giving the memory the XLA compiler freed back to the system.

Compiling a chunk program (`colony.run_chunk`) takes ~360 MB of host memory on XLA:CPU
whatever the capacity (measured at 28,672 and 131,072 slots: +358 and +369 MB of resident
memory).  The compiler frees it when it is done, but glibc's allocator keeps the freed
pages of its per-thread arenas, so the process stays that much larger for the rest of
the run — at 10⁵ cells a third of the resident memory.  ``malloc_trim(0)`` hands those
pages back (−332 MB measured after one compile).  It is called once after each call that
compiled a new program (`run.Run`), not per step: the step's own temporaries are allocated
and freed on every call and gain nothing from it.

Only glibc (Linux) has ``malloc_trim``; elsewhere this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["available", "release_free_memory"]


@functools.cache
def _libc():
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
    except OSError:
        return None
    return libc if libc is not None and hasattr(libc, "malloc_trim") else None


def available() -> bool:
    """True where `release_free_memory` can do something (glibc's ``malloc_trim`` found)."""
    return _libc() is not None


def release_free_memory() -> bool:
    """Return the allocator's free pages to the system (glibc ``malloc_trim(0)``).

    Returns True if memory was released, False if none was or there is no glibc.
    """
    libc = _libc()
    return bool(libc.malloc_trim(0)) if libc is not None else False
