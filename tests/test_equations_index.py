"""The equation index docs/equations.md cannot rot.

(a) every S-number S1–S98 of the seed has exactly one row (ranges like S54–S55 count);
(b) every function path in it imports and resolves (importlib + getattr), and the models
    and analyses are named at package level, not through a submodule;
(c) every test reference names an existing file and a ``def test_…`` in it;
(d) every row names a function or says "not implemented — …" / "not needed — …", and a
    test or "none — …";
(e) every link into docs/errata.md points at one of its headings.

Nothing heavy is imported at module level: the library (and jax-md under it) is imported
inside the test that resolves the paths.
"""

from __future__ import annotations

import ast
import collections
import importlib
import re
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "docs" / "equations.md"
ERRATA = ROOT / "docs" / "errata.md"
N_EQUATIONS = 98

#: Packages whose public names are re-exported at package level (they are split into
#: private submodules): paths must go through the package, not a submodule.
PACKAGE_LEVEL = ("biofilm_jax.models.continuum", "biofilm_jax.models.stability",
                 "biofilm_jax.analysis")

_S_CELL = re.compile(r"^S(\d+)(?:\s*[–-]\s*S?(\d+))?$")
_FUNC = re.compile(r"`(biofilm_jax(?:\.[A-Za-z_]\w*)+)`")
_TEST = re.compile(r"`(tests/[\w/]+\.py)::(\w+)(?:::(\w+))?`")
_ERRATA_LINK = re.compile(r"\(errata\.md#([\w-]+)\)")


def _cells(line: str) -> list[str]:
    """Cells of a markdown table row; ``\\|`` inside a cell is not a separator."""
    parts = re.split(r"(?<!\\)\|", line.strip())
    return [c.strip() for c in parts[1:-1]]


def _rows():
    """(line number, cells) of every table row whose first cell is an S-number."""
    rows = []
    for k, line in enumerate(INDEX.read_text(encoding="utf-8").splitlines(), 1):
        if not line.lstrip().startswith("|"):
            continue
        cells = _cells(line)
        if cells and cells[0].startswith("S") and cells[0] != "S":
            rows.append((k, cells))
    return rows


ROWS = _rows()


def _numbers(cell: str) -> list[int]:
    m = _S_CELL.match(cell)
    assert m, f"first cell {cell!r} is not S<n> or S<a>–S<b>"
    a = int(m.group(1))
    b = int(m.group(2) or a)
    assert a <= b, f"{cell!r}: range runs backwards"
    return list(range(a, b + 1))


def test_index_has_rows_of_five_columns():
    assert len(ROWS) > 50
    for k, cells in ROWS:
        assert len(cells) == 5, f"docs/equations.md:{k}: {len(cells)} columns, want 5"


def test_every_equation_appears_exactly_once():
    count = collections.Counter(n for _, cells in ROWS for n in _numbers(cells[0]))
    missing = [n for n in range(1, N_EQUATIONS + 1) if count[n] == 0]
    twice = sorted(n for n, c in count.items() if c > 1)
    extra = sorted(n for n in count if not 1 <= n <= N_EQUATIONS)
    assert not (missing or twice or extra), (
        f"S-numbers without a row: {missing}; in more than one row: {twice}; "
        f"not in the seed: {extra}")


def test_every_row_names_a_function_or_a_reason_and_a_test_or_a_reason():
    for k, cells in ROWS:
        _, what, func, test, _ = cells
        assert what, f"docs/equations.md:{k}: empty 'what'"
        low = func.lower()
        assert _FUNC.search(func) or re.match(r"not (implemented|needed)\b.*—\s*\S", low), (
            f"docs/equations.md:{k}: no function path and no 'not implemented/needed — reason'")
        assert _TEST.search(test) or re.match(r"none\s*—\s*\S", test.lower()), (
            f"docs/equations.md:{k}: no test reference and no 'none — reason'")


def _function_paths():
    return sorted({(k, m.group(1)) for k, cells in ROWS for c in cells
                   for m in _FUNC.finditer(c)}, key=lambda t: (t[1], t[0]))


def _resolve(path: str):
    """Import the longest importable module prefix of ``path``, getattr the rest."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        name = ".".join(parts[:i])
        try:
            obj = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name is not None and not name.startswith(e.name) and e.name != name:
                raise                      # a dependency is missing, not our prefix
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)       # AttributeError names the stale part
        return obj
    raise ModuleNotFoundError(path)


def test_every_function_path_resolves():
    bad = []
    for k, path in _function_paths():
        try:
            obj = _resolve(path)
        except (ImportError, AttributeError) as e:
            bad.append(f"docs/equations.md:{k}: `{path}`: {type(e).__name__}: {e}")
            continue
        if isinstance(obj, types.ModuleType):
            bad.append(f"docs/equations.md:{k}: `{path}` is a module, not a function")
    assert not bad, "\n".join(bad)


def test_models_and_analyses_are_named_at_package_level():
    bad = []
    for k, path in _function_paths():
        for pkg in PACKAGE_LEVEL:
            if not path.startswith(pkg + "."):
                continue
            first = path[len(pkg) + 1:].split(".")[0]
            try:
                obj = getattr(importlib.import_module(pkg), first)
            except (ImportError, AttributeError):
                continue                   # reported by test_every_function_path_resolves
            if isinstance(obj, types.ModuleType) or first.startswith("_"):
                bad.append(f"docs/equations.md:{k}: `{path}`: name it `{pkg}.<public name>`")
    assert not bad, "\n".join(bad)


def _test_names(file: Path) -> set[str]:
    """``test_x`` and ``TestC::test_x`` defined in a test file."""
    tree = ast.parse(file.read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test_"):
            names.add(node.name)
        if isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and sub.name.startswith("test_"):
                    names.add(f"{node.name}::{sub.name}")
    return names


def test_every_test_reference_exists():
    refs = sorted({(k, m.group(1), m.group(2) + (f"::{m.group(3)}" if m.group(3) else ""))
                   for k, cells in ROWS for c in cells for m in _TEST.finditer(c)})
    assert refs
    cache: dict[str, set[str]] = {}
    bad = []
    for k, file, name in refs:
        f = ROOT / file
        if not f.is_file():
            bad.append(f"docs/equations.md:{k}: {file} does not exist")
            continue
        names = cache.setdefault(file, _test_names(f))
        if name not in names:
            bad.append(f"docs/equations.md:{k}: no `def {name.split('::')[-1]}` in {file}")
    assert not bad, "\n".join(bad)


def _slug(heading: str) -> str:
    """GitHub's anchor for a markdown heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def test_errata_links_point_at_headings():
    anchors = {_slug(line.lstrip("#")) for line in ERRATA.read_text(encoding="utf-8").splitlines()
               if line.startswith("#")}
    links = set(_ERRATA_LINK.findall(INDEX.read_text(encoding="utf-8")))
    assert links
    missing = sorted(links - anchors)
    assert not missing, f"links to docs/errata.md without a heading: {missing}"


@pytest.mark.parametrize("doc", ["README.md", "docs/stability.md", "docs/continuum.md",
                                 "docs/analysis.md"])
def test_links_to_the_index_and_errata_resolve(doc):
    path = ROOT / doc
    if not path.is_file():
        pytest.skip(f"{doc} absent")
    text = path.read_text(encoding="utf-8")
    anchors = {_slug(line.lstrip("#")) for line in ERRATA.read_text(encoding="utf-8").splitlines()
               if line.startswith("#")}
    for target, anchor in re.findall(r"\]\((?:docs/)?(equations|errata)\.md(?:#([\w-]+))?\)", text):
        assert (ROOT / "docs" / f"{target}.md").is_file()
        if anchor and target == "errata":
            assert anchor in anchors, f"{doc}: errata.md#{anchor} is not a heading"
