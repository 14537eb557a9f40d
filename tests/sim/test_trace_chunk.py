"""`benchmarks/trace_chunk.py` attributes each kernel of a compiled program to the innermost
frame of the package on the stack that made it.  The reference is where the code is: a
kernel computed by a helper outside the package, called from a package function, must be
attributed to the line of that call (the parent frame), and one computed in the package
function itself to its own line.  This checks the reading of the HLO's stack-frame tables
(in particular that a printed parent_frame_id is the parent's id + 1)."""

import importlib
import os
import sys
import textwrap

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
from trace_chunk import hlo_frames, source_of  # noqa: E402


def test_kernels_are_attributed_to_the_package_frame_that_made_them(tmp_path, monkeypatch):
    (tmp_path / "fakepkg").mkdir()
    (tmp_path / "fakepkg" / "__init__.py").write_text("")
    (tmp_path / "outside_helper.py").write_text(textwrap.dedent("""\
        import jax.numpy as jnp
        def helper(x):
            return jnp.cos(x) * 3.0
        """))
    (tmp_path / "fakepkg" / "mod.py").write_text(textwrap.dedent("""\
        import jax.numpy as jnp
        import outside_helper
        def f(x):
            y = outside_helper.helper(x)
            return jnp.sum(jnp.exp(y))
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("fakepkg.mod")
    text = jax.jit(mod.f).lower(jnp.ones(64)).compile().as_text()
    instructions, frames = hlo_frames(text)
    assert frames and any(op == "exponential" for op, _ in instructions.values())
    kernels = {name: fid for name, (op, fid) in instructions.items() if fid is not None}
    lines = {source_of(fid, frames, "line", package="fakepkg") for fid in kernels.values()}
    # line 4: the call of the outside helper (its cos and multiply); line 5: exp and sum
    assert lines <= {"mod.py:4", "mod.py:5"} and "mod.py:4" in lines and "mod.py:5" in lines
    funcs = {source_of(fid, frames, "function", package="fakepkg") for fid in kernels.values()}
    assert funcs == {"mod.py f"}
    assert source_of(10**9, frames, "line", package="fakepkg") == "(outside the package)"
