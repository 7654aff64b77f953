"""The layers of docs/architecture.md, enforced: imports point down the list, and no module
imports itself back through others — every import counts: deferred ones inside functions, those
under ``if TYPE_CHECKING:`` (a cycle for the type checker is a cycle for a reader) and a
package's ``__init__``."""

import ast
from pathlib import Path

import networkx as nx
from helpers import ROOT

#: Lower layers first; a module may import its own layer's modules and any layer before it.
LAYERS = [
    "fmdp.errors",
    "fmdp.files",
    "fmdp.model",
    "fmdp.compile",
    "fmdp.deixis",
    "fmdp.formats",
    "fmdp.solve",
    "fmdp.render",
    "fmdp.env",
    "fmdp.plugins",
    "fmdp.cli",
    "fmdp",
    "inference",
    "domains",
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def runtime_imports(path: Path) -> set[str]:
    """Modules of this project that ``path`` imports, wherever the import stands."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return {m for m in found if m.split(".")[0] in ("fmdp", "inference", "domains")}


def modules() -> dict[str, Path]:
    return {module_name(p): p for top in ("fmdp", "inference", "domains") for p in (ROOT / top).rglob("*.py")}


def layer(name: str) -> int:
    """The index of the most specific layer containing module ``name``."""
    matches = [k for k, prefix in enumerate(LAYERS) if name == prefix or name.startswith(prefix + ".")]
    return max(matches, key=lambda k: len(LAYERS[k]))


def import_graph() -> nx.DiGraph:
    known = modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for name, path in known.items():
        for target in runtime_imports(path):
            while target and target not in known:  # `from pkg.mod import name`: the module is pkg.mod
                target = target.rpartition(".")[0]
            if target and target != name:
                graph.add_edge(name, target)
    return graph


def test_imports_point_down_the_layers():
    upward = [f"{a} -> {b}" for a, b in import_graph().edges if layer(b) > layer(a) and LAYERS[layer(a)] != "fmdp"]
    assert upward == []


def test_fmdp_imports_neither_inference_nor_domains():
    graph = import_graph()
    assert [f"{a} -> {b}" for a, b in graph.edges if a.startswith("fmdp") and not b.startswith("fmdp")] == []
    assert [f"{a} -> {b}" for a, b in graph.edges if a.startswith("inference") and b.startswith("domains")] == []


def test_there_is_no_import_cycle():
    assert list(nx.simple_cycles(import_graph())) == []


def test_importing_fmdp_does_not_import_the_command_line():
    import subprocess
    import sys

    code = "import sys, fmdp; print(sorted(m for m in sys.modules if m.startswith('fmdp.cli')))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stdout + run.stderr


def test_domains_hold_declarations_mechanisms_and_pictures_not_agents():
    """No numba in domains/: the agents' loops are the generic ones of inference.agents. The one
    exception is the benchmarks' hand-written reference loop of the game, which only the game's
    benchmarks (and its own test) import."""
    reference = "domains.deictic_game.reference"
    numba_users = [name for name, path in modules().items() if name.startswith("domains") and "numba" in runtime_imports_all(path)]
    assert numba_users == [reference]
    importers = sorted(a for a, b in import_graph().edges if b == reference)
    assert importers == ["domains.deictic_game.bench"]


def runtime_imports_all(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_no_module_imports_a_private_name_of_another_package():
    """A leading underscore means "this package's own": another package imports only public names
    (``from pkg.mod import public as _alias`` is a public name)."""
    found = []
    for name, path in modules().items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and not node.level
                and node.module.split(".")[0] in ("fmdp", "inference", "domains")
            ):
                source = node.module if (ROOT / node.module.replace(".", "/") / "__init__.py").exists() else node.module.rpartition(".")[0]
                private = [a.name for a in node.names if a.name.startswith("_")]
                if private and source != package:
                    found.append(f"{name} imports {', '.join(private)} from {node.module}")
    assert found == []
