"""`sim.hostmem`: the allocator's free pages go back to the system, once per new program.

The claim checked: glibc keeps freed heap pages that are not at the top of the heap
resident (they are reused, not returned); ``malloc_trim(0)`` returns them.  The test
makes such pages directly with libc's malloc/free: 1,600 blocks of 96 KB (below glibc's
mmap threshold, which starts at 128 KB and only rises, so on the heap), each written so
that its pages are resident, with a small block allocated after each; then the big
blocks are freed and the small ones kept, so that the freed pages are holes inside the
heap, which free() does not give back by itself.  It measures the resident set before
and after the release: 150 MB were freed, at least 100 MB must come back (without the
release: 334 → 334 MB, the assertion fails).
"""

import ctypes
import ctypes.util
import os
import sys

import jax.numpy as jnp
import pytest

from biofilm_jax.sim import hostmem
from biofilm_jax.sim import run as run_module


def resident_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.skipif(not (sys.platform.startswith("linux") and hostmem.available()), reason="malloc_trim is glibc's")
def test_freed_heap_pages_go_back_to_the_system():
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
    size, count = 96 * 1024, 1600
    blocks, pins = [], []
    for _ in range(count):
        p = libc.malloc(size)
        libc.memset(p, 1, size)
        blocks.append(p)
        pins.append(libc.malloc(1024))  # above each block: its pages become a hole when freed
    for p in blocks:
        libc.free(p)
    before = resident_mb()
    assert hostmem.release_free_memory() is True
    after = resident_mb()
    for p in pins:
        libc.free(p)
    assert before - after > 100.0, (before, after)


def test_release_is_called_once_per_new_chunk_program(monkeypatch):
    """`Run._called`, run after every chunk call: the first call of a signature compiled
    a program, so memory is released then, and not on later calls of the same one."""
    calls = []
    monkeypatch.setattr(run_module, "release_free_memory", lambda: calls.append(1) or True)
    from biofilm_jax.config import parse_config

    run = run_module.Run(parse_config({}))
    a = (jnp.zeros((64, 3), jnp.float32), jnp.zeros(64, bool))
    b = (jnp.zeros((256, 3), jnp.float32), jnp.zeros(256, bool))
    run._called(a, dict(n_steps=150))
    run._called(a, dict(n_steps=150))          # the same program again
    assert len(calls) == 1
    run._called(b, dict(n_steps=150))          # a new capacity
    run._called(a, dict(n_steps=1))           # a new static argument
    run._called(a, dict(n_steps=150))
    assert len(calls) == 3
