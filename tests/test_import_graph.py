"""The import graph of ``telecosim`` obeys the layout of docs/design.md §1.1.

Imports run downwards only, through the layers (highest first)::

    api -> front -> split, campaign -> post -> fmi -> core -> fmus -> models -> telecosim (errors, paths)

and three rules keep the graph readable:

- no *upward* import (a module of a lower layer importing one of a higher layer, at any depth);
- no *private* name (``_x``) imported from another module: what another module needs is public;
- no *unexplained function-local* import of a project module: one inside a function carries a comment on its
  line (or the line just above) saying why -- lazy, for the start-up cost or an optional dependency; or the cycle
  it breaks and why that cannot be removed.

Run as a script (``python tests/test_import_graph.py``) it prints the figures: the cycles of the whole graph (module
level and function-local imports together), the upward imports, the function-local project imports (and how many
carry no reason) and the private names imported across modules.
"""
from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the import name's parts and their repository folders (setup.py's PARTS)
PARTS = {"telecosim": "telecosim", "telecosim.fmus": "fmus", "telecosim.models": "models",
         "telecosim.orchestrator": "orchestrator"}
# docs/design.md §1.1, highest first; a module's layer is that of its longest matching prefix. The FMI part
# has two layers: FMUs and SSPs out and SSPs in (export, ssp, ssp_read: they read and write scenarios) above
# the core, the loading of an FMU (both versions) below it: the core loads its units through it.
LAYERS = [("telecosim.api",),
          ("telecosim.orchestrator.front",),
          ("telecosim.orchestrator.split", "telecosim.orchestrator.campaign"),
          ("telecosim.orchestrator.post",),
          ("telecosim.orchestrator.fmi.export", "telecosim.orchestrator.fmi.ssp", "telecosim.orchestrator.fmi.ssp_read"),
          ("telecosim.orchestrator.core", "telecosim.orchestrator"),
          ("telecosim.orchestrator.fmi",),
          ("telecosim.fmus",),
          ("telecosim.models",),
          ("telecosim",)]


@dataclass(frozen=True)
class Import:
    source: str        # the importing module
    target: str        # the imported module (a package's __init__ is the package)
    names: tuple       # the names taken ``from`` it (empty for ``import x``)
    line: int
    local: bool        # inside a function
    reason: str        # the comment on the line or the line above ('' if none)


def modules():
    """{module name: file} of every Python module of the import name."""
    found = {}
    for name, folder in PARTS.items():
        base = ROOT / folder
        for path in sorted(base.rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            rel = path.relative_to(base).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            found[".".join((name,) + rel)] = path
    return found


def layer(module):
    """The rank of a module's layer (0 = highest), by its longest matching prefix; a ``__main__`` is an entry
    point (``python -m ...``), which nothing imports: the front end's layer wherever it sits."""
    if module.endswith(".__main__"):
        return 1
    best, rank = -1, None
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    return rank


def _comment(lines, node):
    """The comment on an import's lines, or else on the line just above (a comment line of its own)."""
    for number in range(node.lineno, (node.end_lineno or node.lineno) + 1):
        text = lines[number - 1]
        if "#" in text:
            return text.split("#", 1)[1].strip()
    above = lines[node.lineno - 2].strip() if node.lineno >= 2 else ""
    return above[1:].strip() if above.startswith("#") else ""


def _absolute(module, is_package, node):
    """The absolute module an ImportFrom names (resolving a relative one)."""
    if not node.level:
        return node.module
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports_of(module, path, known):
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    lines = path.read_text(encoding="utf-8").splitlines()
    is_package = path.name == "__init__.py"
    found = []

    def visit(node, in_function):
        block_reason, block_end = "", -1      # a comment above a run of imports explains each of them
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                own = _comment(lines, child)
                block_reason = own or (block_reason if child.lineno == block_end + 1 else "")
                block_end = child.end_lineno or child.lineno
            reason = block_reason
            local = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name in known:
                        found.append(Import(module, alias.name, (), child.lineno, in_function, reason))
            elif isinstance(child, ast.ImportFrom):
                target = _absolute(module, is_package, child)
                if target not in known:
                    continue
                plain = []
                for alias in child.names:   # ``from package import submodule`` imports the submodule
                    sub = f"{target}.{alias.name}"
                    if sub in known:
                        found.append(Import(module, sub, (), child.lineno, in_function, reason))
                    else:
                        plain.append(alias.name)
                if plain:
                    found.append(Import(module, target, tuple(plain), child.lineno, in_function, reason))
            visit(child, local)

    visit(tree, False)
    return found


def imports():
    """Every import of a project module by a project module."""
    known = modules()
    return [imp for module, path in known.items() for imp in _imports_of(module, path, known)]


def cycles(edges):
    """The strongly connected components of more than one module (Tarjan), each a sorted tuple."""
    graph = {}
    for source, target in edges:
        if source != target:
            graph.setdefault(source, set()).add(target)
            graph.setdefault(target, set())
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(tuple(sorted(component)))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(found)


def _is_ancestor(package, module):
    """A package's __init__ importing its own submodules (or a submodule its package) is not layering."""
    return module.startswith(package + ".")


def upward(all_imports):
    return [imp for imp in all_imports
            if not _is_ancestor(imp.source, imp.target) and not _is_ancestor(imp.target, imp.source)
            and layer(imp.target) < layer(imp.source)]


def private_cross(all_imports):
    return [(imp, name) for imp in all_imports for name in imp.names
            if name.startswith("_") and not name.startswith("__")]


def local_imports(all_imports):
    return [imp for imp in all_imports if imp.local]


def _where(imp):
    return f"{imp.source}:{imp.line} -> {imp.target}"


def test_no_private_name_is_imported_across_modules():
    found = [f"{_where(imp)} ({name})" for imp, name in private_cross(imports())]
    assert not found, "private names imported from another module (make them public or move the code):\n" \
        + "\n".join(found)


def test_no_upward_import_between_the_layers():
    found = [f"{_where(imp)} (layer {layer(imp.source)} imports layer {layer(imp.target)})"
             for imp in upward(imports())]
    assert not found, "imports up the layers of docs/design.md §1.1:\n" + "\n".join(found)


# The function-local imports without a stated reason that are left (issue 25 began with 60 such pairs), as
# (importer, imported) without the ``telecosim.`` prefix: each is to be moved to its module's head by the owner of
# its module (neither a cycle nor a start-up cost keeps it local); none may be added.
UNEXPLAINED_LEFT = frozenset()


def test_every_function_local_project_import_states_its_reason():
    found = [_where(imp) for imp in local_imports(imports()) if not imp.reason
             and (imp.source.removeprefix("telecosim."), imp.target.removeprefix("telecosim.")) not in
             UNEXPLAINED_LEFT]
    assert not found, ("function-local imports of project modules without a comment saying why (lazy for "
                       "start-up cost, or the cycle they break and why it stays):\n" + "\n".join(found))


def test_the_list_of_unexplained_imports_holds_only_what_is_left():
    """A pair given its reason or moved leaves UNEXPLAINED_LEFT too, so that it cannot come back unexplained."""
    left = {(imp.source.removeprefix("telecosim."), imp.target.removeprefix("telecosim."))
            for imp in local_imports(imports()) if not imp.reason}
    stale = sorted(UNEXPLAINED_LEFT - left)
    assert not stale, f"explained or moved, to strike from UNEXPLAINED_LEFT: {stale}"


def test_the_graph_sees_the_project():
    """The rules above hold of a graph that is really there: the modules are found and their imports read."""
    known = modules()
    assert "telecosim.orchestrator.core.execution" in known and "telecosim.errors" in known
    found = imports()
    assert any(imp.target == "telecosim.errors" for imp in found)
    assert all(layer(module) is not None for module in known)


def test_the_core_checks_the_analyses_post_processing_computes():
    """resolve.py checks a summary against ANALYSIS_SIGNATURES without importing post/ (no upward import): the
    analyses and their signatures are keyed alike."""
    from telecosim.orchestrator.core.resolve import ANALYSIS_SIGNATURES
    from telecosim.orchestrator.post.analysis import ANALYSES
    assert ANALYSES.keys() == ANALYSIS_SIGNATURES.keys()


def report():
    found = imports()
    local = local_imports(found)
    every = cycles({(imp.source, imp.target) for imp in found})
    module_level = cycles({(imp.source, imp.target) for imp in found if not imp.local})
    print(f"modules: {len(modules())}, project imports: {len(found)}")
    print(f"cycles (all imports): {len(every)}; at module level only: {len(module_level)}")
    for component in every:
        print("   ", " ".join(m.replace("telecosim.", "") for m in component))
    print(f"upward imports: {len(upward(found))}")
    for imp in upward(found):
        print("   ", _where(imp))
    print(f"function-local project imports: {len(local)}, without a reason: {sum(not i.reason for i in local)}")
    for imp in local:
        print("   ", _where(imp), "|", imp.reason or "-")
    print(f"private names imported across modules: {len(private_cross(found))}")
    for imp, name in private_cross(found):
        print("   ", _where(imp), name)


if __name__ == "__main__":
    report()
