"""The architecture's rules, checked on the source (ast; nothing imported):

* import floors — physics ← sim/models ← analysis ← viz ← cli: a module imports only
  its own layer, the layers below it and the top-level modules (params, config, io,
  errors); physics imports no other layer at all, only params/errors of the top;
* numerics stay host-free — physics, models and the jitted sim modules never import
  h5py, matplotlib or tqdm (the host driver `sim.run` may use tqdm);
* size — no function over 80 lines, no module over 700 lines (issue 10);
* tests import no private (underscore) name of the package.
"""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "biofilm_jax"
LAYERS = {"physics": 0, "sim": 1, "models": 1, "analysis": 2, "fit": 2, "viz": 3, "cli": 4}
TOP = {"params", "config", "config_continuum", "io", "errors"}
HOST_LIBS = {"h5py", "matplotlib", "tqdm"}
HOST_OK = {"sim/run.py", "sim/sweep.py"}  # the host drivers (progress bars; run files through io)
MAX_FUNCTION, MAX_MODULE = 80, 700


def modules():
    return sorted(p for p in PKG.rglob("*.py"))


def layer_of(path: pathlib.Path):
    rel = path.relative_to(PKG).parts
    return rel[0] if len(rel) > 1 else None  # None: a top-level module


def imported(path: pathlib.Path):
    """(absolute dotted names under biofilm_jax, third-party top names) imported by a module."""
    tree = ast.parse(path.read_text())
    pkg_parts = ["biofilm_jax", *path.relative_to(PKG).parent.parts]
    ours, theirs = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                names = [mod] if node.module else [f"{mod}.{a.name}" for a in node.names]
                ours.update(names)
            elif node.module and node.module.startswith("biofilm_jax"):
                ours.add(node.module)
            elif node.module:
                theirs.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                (ours if a.name.startswith("biofilm_jax") else theirs).add(a.name.split(".")[0] if not a.name.startswith("biofilm_jax") else a.name)
    return ours, theirs


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_import_floors(path):
    me = layer_of(path)
    ours, _ = imported(path)
    for name in ours:
        parts = name.split(".")[1:]
        if not parts:
            continue
        target = parts[0]
        if target in TOP or target in ("__init__",):
            if me == "physics":
                assert target in ("params", "errors"), f"physics imports the host module {name}"
            continue
        if me is None:  # a top-level module: only params/errors, or lazily anything for config
            continue
        assert target in LAYERS, f"{name}: not a known layer"
        assert LAYERS[target] <= LAYERS[me], f"{path.relative_to(PKG)} imports {name}: up the layers"
        if me == "physics":
            assert target == "physics", f"physics imports {name}"


@pytest.mark.parametrize("path", [p for p in modules() if layer_of(p) in ("physics", "sim", "models")],
                         ids=lambda p: str(p.relative_to(PKG)))
def test_numerics_import_no_host_library(path):
    if str(path.relative_to(PKG)) in HOST_OK:
        return
    _, theirs = imported(path)
    assert not theirs & HOST_LIBS, f"{path.relative_to(PKG)} imports {theirs & HOST_LIBS}"


def test_no_long_functions_or_modules():
    long = []
    for path in modules():
        text = path.read_text()
        n = text.count("\n")
        if n > MAX_MODULE:
            long.append(f"{path.relative_to(PKG)}: module of {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                size = node.end_lineno - node.lineno + 1
                if size > MAX_FUNCTION:
                    long.append(f"{path.relative_to(PKG)}:{node.lineno} {node.name}: {size} lines")
    assert not long, "\n".join(long)


def test_tests_import_no_private_names():
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("biofilm_jax"):
                bad += [f"{path.name}: {node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
    assert not bad, bad
