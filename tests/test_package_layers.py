"""The package's layering: packages import each other one way, no module reaches into another's
private names, and every module imports on its own.

Read from the installed package's sources (the modules the other tests import), with ``ast``: every
import statement counts, those inside functions too.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import hairusd

ROOT = Path(hairusd.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, str | None, int]]:
    """(module imported from, name imported or None, line) of every import of hairusd in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names if a.name.split(".")[0] == "hairusd"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "hairusd":
            out += [(node.module, a.name, node.lineno) for a in node.names]
    return out


def _target(module: str, name: str | None) -> str:
    """The module an import statement loads (``from a import b`` loads a.b where that is a module)."""
    if name is not None and f"{module}.{name}" in MODULES:
        return f"{module}.{name}"
    return module


def _layer(module: str) -> str:
    """The unit of layering: a subpackage of hairusd, or a top-level module."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "hairusd"


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_packages_import_each_other_one_way():
    edges: dict[str, set[str]] = {}
    why: dict[tuple[str, str], str] = {}
    for module, path in MODULES.items():
        src = _layer(module)
        for imported, name, line in _imports(path):
            dst = _layer(_target(imported, name))
            if dst != src and dst not in ("hairusd", "_core"):
                edges.setdefault(src, set()).add(dst)
                why.setdefault((src, dst), f"{path.relative_to(ROOT.parent)}:{line} imports {imported}")
    cycles = _cycles(edges)
    detail = [why[(a, b)] for comp in cycles for a in comp for b in comp if (a, b) in why]
    assert not cycles, f"package import cycles {cycles}: " + "; ".join(detail)


def test_the_records_scene_and_stage_layers():
    # the prim records sit below both; the stage reader fills them and the scene's filters read them
    layers = {module: {_layer(_target(m, n)) for m, n, _ in _imports(path)} for module, path in MODULES.items()}
    assert not {"scene", "stage", "render"} & layers["hairusd.prims"]
    assert not {"scene", "render", "bake"} & set().union(*(v for k, v in layers.items() if k.startswith("hairusd.stage")))


def test_no_module_uses_another_modules_private_names():
    found = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        aliases = {}  # local name -> hairusd module it is bound to
        for imported, name, line in _imports(path):
            target = _target(imported, name)
            if name is None:
                continue
            if target != imported:  # `from a import b`, b a module
                aliases[name] = target
            elif name.startswith("_") and not name.startswith("__") and name != "_core" and imported != module:
                found.append(f"{path.relative_to(ROOT.parent)}:{line} imports {imported}.{name}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname and a.name in MODULES:
                        aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                    and aliases[node.value.id] != module):
                found.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} uses "
                             f"{aliases[node.value.id]}.{node.attr}")
    assert not found, "; ".join(found)


def test_every_module_imports_on_its_own():
    # each module first in a process of its own, as far as hairusd goes: the package's Python modules
    # are dropped from sys.modules before each (the compiled core stays: it imports nothing of ours)
    names = [m for m in MODULES if m != "hairusd"]
    script = (
        "import importlib, sys\n"
        "failed = []\n"
        "for name in sys.argv[1:]:\n"
        "    for loaded in [m for m in sys.modules if m.split('.')[0] == 'hairusd' and m != 'hairusd._core']:\n"
        "        del sys.modules[loaded]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        failed.append(f'{name}: {type(exc).__name__}: {exc}')\n"
        "print('\\n'.join(failed))\n"
        "sys.exit(1 if failed else 0)\n")
    run = subprocess.run([sys.executable, "-c", script, *names], capture_output=True, text=True, cwd=ROOT.parent.parent,
                         timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
