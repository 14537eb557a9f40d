"""`threefry.unroll_threefry_on_cpu`: jax.random's draws on the CPU without a loop, same bits.

Checks, independent of the lowering under test:
* the known-answer vectors of Threefry-2x32-20 from the Random123 distribution
  (kat_vectors; Salmon et al. 2011), through a jitted `threefry_2x32`;
* the compiled program has no loop (else the registration did nothing);
* the draws of `growth.normal_by_id` and ``jax.random.uniform`` (the colony's two
  kinds) equal, bit for bit, those of a process that keeps JAX's default lowering
  (``BIOFILM_JAX_THREEFRY=rolled``), float32 and float64.
"""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np

from biofilm_jax.physics import growth  # noqa: F401  (registers the lowering)
from biofilm_jax.physics.threefry import ENV, unroll_threefry_on_cpu
from jax.extend.random import threefry_2x32

# (key0, key1, ctr0, ctr1) -> (out0, out1), Random123 kat_vectors, threefry2x32_20
KAT = [((0x00000000, 0x00000000, 0x00000000, 0x00000000), (0x6b200159, 0x99ba4efe)),
       ((0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff), (0x1cb996fc, 0xbb002be7)),
       ((0x13198a2e, 0x03707344, 0x243f6a88, 0x85a308d3), (0xc4923a9c, 0x483df7a0))]

DRAWS = """
import sys
import jax
import numpy as np
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
from biofilm_jax.physics.growth import normal_by_id
from biofilm_jax.physics.threefry import unroll_threefry_on_cpu
key = jax.random.PRNGKey(7)
ids = jnp.arange(0, 3000, 37)
out = {"unrolled": np.asarray(unroll_threefry_on_cpu())}
for dt in (jnp.float32, jnp.float64):
    out[f"n{jnp.dtype(dt).itemsize}"] = np.asarray(jax.jit(lambda i: normal_by_id(key, i, dt))(ids))
    out[f"u{jnp.dtype(dt).itemsize}"] = np.asarray(jax.jit(lambda k: jax.random.uniform(k, (64, 3), dt, -1.0, 1.0))(key))
np.savez(sys.argv[1], **out)
"""


def test_known_answer_vectors():
    assert unroll_threefry_on_cpu()
    f = jax.jit(threefry_2x32)
    for (k0, k1, c0, c1), want in KAT:
        got = f(np.array([k0, k1], np.uint32), np.array([c0, c1], np.uint32))
        assert [int(v) for v in got] == list(want)


def test_the_compiled_draw_has_no_loop():
    hlo = jax.jit(lambda k: jax.random.normal(k, (64,))).lower(jax.random.PRNGKey(0)).compile().as_text()
    assert " while(" not in hlo


def test_draws_equal_those_of_the_default_lowering(tmp_path):
    files = {}
    for mode in ("unrolled", "rolled"):
        env = dict(os.environ)
        env.pop(ENV, None)
        if mode == "rolled":
            env[ENV] = "rolled"
        files[mode] = tmp_path / f"{mode}.npz"
        subprocess.run([sys.executable, "-c", DRAWS, str(files[mode])], check=True, env=env, timeout=300)
    a, b = np.load(files["unrolled"]), np.load(files["rolled"])
    assert bool(a["unrolled"]) and not bool(b["unrolled"])
    for k in ("n4", "n8", "u4", "u8"):
        assert a[k].shape == b[k].shape and np.all(np.isfinite(a[k]))
        np.testing.assert_array_equal(a[k], b[k])
