"""The layer rule: a module imports only the layers below its own, never the package root.

The order is the import-linter contract in ``pyproject.toml`` (``lint-imports``,
run by ``make lint``). Two independent checks read it from there:

- an AST walk of every module (imports at module level and inside functions;
  only ``if TYPE_CHECKING:`` blocks are exempt, as in the contract), tried
  first on a small planted package so that it cannot pass vacuously;
- ``lint-imports`` itself, on the package and on a copy with a planted
  upward import inside a function.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "frfdecouple"

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")


def _contract() -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contracts = config["tool"]["importlinter"]["contracts"]
    return next(c for c in contracts if c["type"] == "layers")


def _layers() -> list[list[str]]:
    """The layers from the top down, each a list of sibling names."""
    return [[name.strip() for name in layer.split("|")] for layer in _contract()["layers"]]


# -- the AST checker -------------------------------------------------------------------
def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement, at any depth, except those under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _targets(node: ast.Import | ast.ImportFrom, module: list[str], is_pkg: bool,
             root: str, pkg_dir: Path) -> list[list[str]]:
    """The imported modules as dotted parts (``from .. import x`` of a submodule: ``x``)."""
    if isinstance(node, ast.Import):
        return [alias.name.split(".") for alias in node.names]
    if node.level:
        here = module if is_pkg else module[:-1]
        base = here[: len(here) - (node.level - 1)]
    else:
        base = []
    base = base + (node.module.split(".") if node.module else [])
    out = []
    for alias in node.names:
        sub = base + [alias.name]
        path = pkg_dir.parent.joinpath(*sub)
        is_module = path.is_dir() or path.with_suffix(".py").exists()
        out.append(sub if is_module and sub[0] == root else base)
    return out


def upward_imports(pkg_dir: Path, layers: list[list[str]]) -> list[str]:
    """``"module -> imported"`` for every import the layer rule forbids.

    A child of the package may import a child of a lower layer only (not a
    sibling of its own layer); no module may import the package root itself.
    """
    root = pkg_dir.name
    rank = {name: i for i, layer in enumerate(layers) for name in layer}
    bad = []
    for path in sorted(pkg_dir.rglob("*.py")):
        rel = path.relative_to(pkg_dir.parent).with_suffix("")
        is_pkg = rel.name == "__init__"
        module = list(rel.parts[:-1] if is_pkg else rel.parts)
        if module == [root]:
            continue  # the root may import every layer
        own = module[1]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in _imports(tree):
            for target in _targets(node, module, is_pkg, root, pkg_dir):
                if not target or target[0] != root:
                    continue
                name = ".".join(module) + " -> " + ".".join(target)
                if len(target) == 1:
                    bad.append(name + " (the package root)")
                    continue
                other = target[1]
                if other == own:
                    continue
                if own not in rank or other not in rank:
                    bad.append(name + " (a module the contract does not list)")
                elif rank[other] <= rank[own]:
                    bad.append(name)
    return bad


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def _planted(tmp: Path) -> Path:
    """A package ``planted`` (low -> mid -> top) with one import of each kind."""
    pkg = tmp / "planted"
    _write(pkg / "__init__.py", "from . import top\n")
    _write(pkg / "_base.py", "X = 1\n")
    _write(pkg / "low" / "__init__.py", "from .._base import X\n")
    _write(pkg / "low" / "_a.py", (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from ..top import T  # annotations only: allowed\n"
        "def f():\n"
        "    from ..mid import g  # upward, inside a function\n"
        "    return g\n"))
    _write(pkg / "mid" / "__init__.py", "from ..low import _a\nfrom ..top import T\n")
    _write(pkg / "side" / "__init__.py", "from .. import X\nimport planted.mid\n")
    _write(pkg / "top" / "__init__.py", "T = 1\nfrom ..mid import _b\n")
    _write(pkg / "mid" / "_b.py", "from planted.low._a import f\n")
    return pkg


#: ``mid | side``: siblings that must not import each other.
PLANTED_LAYERS = [["top"], ["mid", "side"], ["low"], ["_base"]]


def test_checker_finds_each_planted_violation(tmp_path: Path) -> None:
    bad = upward_imports(_planted(tmp_path), PLANTED_LAYERS)
    assert bad == [
        "planted.low._a -> planted.mid",
        "planted.mid -> planted.top",
        "planted.side -> planted (the package root)",
        "planted.side -> planted.mid",
    ]


def test_checker_names_a_module_the_contract_omits(tmp_path: Path) -> None:
    pkg = _planted(tmp_path)
    _write(pkg / "extra.py", "from .low import _a\n")
    assert "planted.extra -> planted.low._a (a module the contract does not list)" in \
        upward_imports(pkg, PLANTED_LAYERS)


def test_the_package_follows_the_layer_order() -> None:
    layers = _layers()
    listed = {name for layer in layers for name in layer}
    children = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"} | {
        p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert children <= listed, f"add {sorted(children - listed)} to the layers contract"
    assert upward_imports(PACKAGE, layers) == []


def test_the_order_is_the_documented_one() -> None:
    assert _layers() == [
        ["__main__"], ["cli"], ["examples", "presentation"], ["analysis"], ["decoupling"],
        ["control"], ["interaction"], ["solver"], ["preprocessing"], ["io"], ["data"],
        ["_errors", "_scaling", "_version", "_html", "_linalg"],
    ]


# -- lint-imports ----------------------------------------------------------------------
def _lint_imports(cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess[str]:
    pytest.importorskip("importlinter")
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("lint-imports is not installed next to this Python")
    env = {"PATH": str(exe.parent), "PYTHONPATH": str(pythonpath), "PYTHONNOUSERSITE": "1"}
    return subprocess.run([str(exe), "--no-cache"], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_lint_imports_keeps_the_contracts() -> None:
    done = _lint_imports(ROOT, ROOT / "src")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_lint_imports_catches_an_upward_import_inside_a_function(tmp_path: Path) -> None:
    # a copy of the package under another name, so that the installed one cannot be found
    copy = tmp_path / "layercopy"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "_data"))
    with open(copy / "data" / "_frf.py", "a", encoding="utf-8") as fh:
        fh.write("\n\ndef _planted():\n    from ..decoupling import decouple\n\n"
                 "    return decouple\n")
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    section = text[text.index("[tool.importlinter]"):]
    _write(tmp_path / "pyproject.toml", section.replace("frfdecouple", "layercopy"))
    done = _lint_imports(tmp_path, tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "layercopy.data._frf -> layercopy.decoupling" in done.stdout
    assert "1 broken" in done.stdout
    # and an import of the package root, inside a function too: both contracts break
    with open(copy / "io" / "_tables.py", "a", encoding="utf-8") as fh:
        fh.write("\n\ndef _planted():\n    from .. import __version__\n\n"
                 "    return __version__\n")
    done = _lint_imports(tmp_path, tmp_path)
    assert "Illegal imports of protected package layercopy" in done.stdout
    assert "- layercopy.io._tables -> layercopy (l." in done.stdout
    assert "2 broken" in done.stdout


def _private_imports(path: Path) -> list[str]:
    """The ``from ..layer._module import ...`` imports of a CLI module (relative imports that
    reach into another layer's private module; the package's own bottom modules such as
    ``.._version`` and ``.._errors`` are the base every layer builds on)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level >= 2 and node.module:
            if any(part.startswith("_") for part in node.module.split(".")[1:]):
                found.append(f"{path.name}:{node.lineno}: from {'.' * node.level}{node.module}")
    return found


def test_the_command_line_uses_only_the_public_api(tmp_path: Path) -> None:
    """The CLI is a thin layer over the public API: no CLI module imports another layer's
    private module (it imported four, among them ``presentation._report``'s constant). The
    check is tried on a planted module first, so that it cannot pass vacuously."""
    planted = tmp_path / "planted.py"
    planted.write_text("def f():\n    from ..decoupling._result import build\n")
    assert _private_imports(planted) == ["planted.py:2: from ..decoupling._result"]
    found = [hit for p in sorted((PACKAGE / "cli").glob("*.py")) for hit in _private_imports(p)]
    assert found == []
