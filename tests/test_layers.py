"""The package's layers go one way: the CLI apps import the library, never the reverse."""

from __future__ import annotations

import ast
from pathlib import Path

import softlanding

SRC = Path(softlanding.__file__).parent
APPS = {"softlanding.lunar.app", "softlanding.lunar.divert_app", "softlanding.quadrotor.app"}


def _modules() -> dict[str, ast.Module]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        out[name] = ast.parse(path.read_text(), filename=str(path))
    return out


def _imports(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):  # module level and inside functions (lazy imports) alike
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_only_the_cli_imports_an_app():
    mods = _modules()
    assert set(mods) >= APPS
    offenders = {
        name: sorted(_imports(tree) & APPS)
        for name, tree in mods.items()
        if name != "softlanding.cli" and name not in APPS and _imports(tree) & APPS
    }
    assert not offenders, f"library modules importing an app module: {offenders}"


def test_library_code_never_selects_a_matplotlib_backend():
    for name, tree in _modules().items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                f = node.func
                if f.attr == "use" and isinstance(f.value, ast.Name) and f.value.id in (
                    "matplotlib",
                    "mpl",
                ):
                    raise AssertionError(f"{name} calls matplotlib.use (line {node.lineno})")
