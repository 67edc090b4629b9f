"""The layers of docs/architecture.md, checked on the source: every import of an explab module
by another, at module level or inside a function, read with ``ast``; no import cycles, and no
module importing from a layer above its own.

* An import under ``if TYPE_CHECKING:`` never runs, so it makes no cycle; it still names the
  other module's types, so it counts for the layers.
* A submodule's import of its own package (``from explab.envs import usable_cores`` in
  ``explab.envs.workers``) is left out: Python runs a package's ``__init__`` before any of its
  submodules, so that edge is there whatever the submodule writes, and a package whose
  ``__init__`` imports its submodules (to register them) would otherwise always be a cycle.
* ``registry.load_components`` imports the built-in components by name, through
  ``importlib.import_module`` strings: the registries reach up by design, at run time and not
  by an ``import`` statement, so that is no edge here.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "explab"

# the table of docs/architecture.md: the first part of a module's name below explab -> its layer
# (envs: a thin core, ``envs.{suite,probe,vector,workers}``, and a package per suite)
LAYERS = {
    "cli": 7, "demo": 7,
    "experiments": 6,
    "analysis": 5,
    "study": 4,
    "training": 3,
    "agents": 2, "intrinsic": 2,
    "envs": 1, "nets": 1, "core": 1, "config": 1, "registry": 1, "errors": 1,
}
# top-level entry points (``explab.load``, ``python -m explab``): above every layer
ENTRY_POINTS = {"explab", "explab.__main__"}
# edges that break the layer rule on purpose, each with why (keep this short)
KNOWN_EXCEPTIONS: dict[tuple[str, str], str] = {}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """The ids of the import nodes inside ``if TYPE_CHECKING:`` blocks."""
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING"):
            for stmt in node.body:
                ids.update(id(n) for n in ast.walk(stmt))
    return ids


def imports_of(name: str, path: Path, known: set[str]) -> dict[str, bool]:
    """The explab modules ``name`` imports anywhere in its source, each with whether it is
    imported only for type checking."""
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(), str(path))
    typing_only = _type_checking_nodes(tree)
    found: dict[str, bool] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, up level - 1 more
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_package else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from explab.x import y``: the submodule explab.x.y where y is one, else explab.x
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for target in targets:
            # ``import explab.x.y`` names the deepest explab module it reaches
            while target and target not in known:
                target = target.rpartition(".")[0]
            if not target or target.split(".")[0] != "explab" or name.startswith(target + ".") \
                    or target == name:
                continue  # not explab's, the module itself or its own package (see above)
            found[target] = found.get(target, True) and id(node) in typing_only
    return found


def import_graph(type_checking: bool = True) -> dict[str, set[str]]:
    """Module -> the explab modules it imports; ``type_checking=False``: those that run."""
    mods = modules()
    known = set(mods)
    graph = {}
    for name, path in mods.items():
        edges = imports_of(name, path, known)
        graph[name] = {m for m, typing_only in edges.items() if type_checking or not typing_only}
    return graph


def layer(name: str) -> int | None:
    if name in ENTRY_POINTS:
        return None
    return LAYERS[name.split(".")[1]]


def cycles(graph: dict[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """Every strongly connected component of more than one module (Tarjan): a shortest cycle
    through its first module, and all its modules."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [(cycle_through(graph, comp), comp) for comp in components]


def cycle_through(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """A shortest cycle from the component's first module back to itself."""
    members, start = set(comp), comp[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(comp)  # pragma: no cover - a component always has a cycle


def test_every_module_has_a_layer():
    missing = [m for m in modules() if m not in ENTRY_POINTS and m.split(".")[1] not in LAYERS]
    assert not missing, f"modules outside the layer table of docs/architecture.md: {missing}"


def test_the_graph_sees_lazy_and_from_imports():
    graph = import_graph()
    assert "explab.registry" in graph["explab.config.schema"]  # module level
    assert "explab.training.loading" in graph["explab"]  # inside a function
    assert "explab.envs.minigrid" in graph["explab.envs"]  # ``from explab.envs import minigrid``
    assert "explab.config" in graph["explab.envs.suite"]  # under TYPE_CHECKING: a layer edge,
    assert "explab.config" not in import_graph(type_checking=False)["explab.envs.suite"]  # no cycle
    assert "explab.envs" not in graph["explab.envs.workers"]  # its own package
    assert "explab.envs.doom.env" in graph["explab.envs.lab3d.env"]  # a suite package's module


# envs/: the core, and the suites (a package, or gym's one module); a suite imports the core
# and none of the others but those it builds on
ENVS_CORE = {"explab.envs.suite", "explab.envs.probe", "explab.envs.vector", "explab.envs.workers"}
SUITE_HOMES = {"minigrid": "explab.envs.minigrid", "vizdoom": "explab.envs.doom", "lab3d": "explab.envs.lab3d",
               "arm": "explab.envs.arm", "gym": "explab.envs.gym"}
SUITE_BUILDS_ON = {"explab.envs.lab3d": {"explab.envs.doom"}}  # lab3d's env is a ViZDoom env
# where a suite may be named outside its home: the registries (registry.py, and envs/__init__,
# which imports the built-in suites to register them), and the layers above training: catalogues of studies on
# named suites (presets, studies, their pages, the demo)
NAMING_SUITES = ("explab.registry", "explab.envs", "explab.experiments", "explab.analysis",
                 "explab.demo")  # modules, packages
# suite names the core keeps on purpose, each with why (keep this short)
KNOWN_SUITE_MENTIONS: dict[tuple[str, str], str] = {
    ("explab.core.safe_pickle", "explab.envs.minigrid.envpool_backend"):
        "the unpickler's denylist, which must hold whichever suite's allowlist admits explab.envs",
}


def home_of(module: str) -> str | None:
    """The suite home (``SUITE_HOMES``) that ``module`` lies in, or None."""
    return next((h for h in SUITE_HOMES.values() if module == h or module.startswith(h + ".")), None)


def test_the_suite_homes_are_the_registered_suites():
    from explab.registry import SUITES, load_components

    load_components()
    assert {n: home_of(c.__module__) for n, c in SUITES.items()} == SUITE_HOMES


def test_the_envs_core_imports_no_suite_and_suites_only_what_they_build_on():
    bad = []
    for src, targets in import_graph().items():
        if src in ENVS_CORE:
            bad += [f"{src} (the envs core) imports {t}" for t in sorted(targets) if home_of(t)]
        own = home_of(src)
        if own is not None:
            bad += [f"{src} ({own}) imports {t}" for t in sorted(targets)
                    if home_of(t) not in (None, own, *SUITE_BUILDS_ON.get(own, ()))]
    assert not bad, "\n".join(bad)


def suite_mentions(name: str, path: Path) -> set[str]:
    """What in ``name``'s source names a suite: an import of a suite's module, a string that is
    a suite's name or a suite module's dotted name (``cfg.get("minigrid")``, ``sys.modules[...]``),
    an attribute named after a suite (``cfg.minigrid``). Words inside longer text (an error
    message's ``minigrid.obs=rgb``) are not counted."""
    names, homes = set(SUITE_HOMES), set(SUITE_HOMES.values())
    found = {t for t in imports_of(name, path, set(modules())) if home_of(t)}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if node.value in names or any(node.value == h or node.value.startswith(h + ".") for h in homes):
                found.add(node.value)
        elif isinstance(node, ast.Attribute) and node.attr in names:
            found.add(node.attr)
    return found


def test_no_suite_is_named_outside_its_package_and_the_registry():
    bad, used = [], set()
    for name, path in modules().items():
        if home_of(name) or name in ENTRY_POINTS or name in NAMING_SUITES[:2] \
                or any(name == n or name.startswith(n + ".") for n in NAMING_SUITES[2:]):
            continue
        for what in sorted(suite_mentions(name, path)):
            if (name, what) in KNOWN_SUITE_MENTIONS:
                used.add((name, what))
            else:
                bad.append(f"{name} names the suite '{what}'")
    assert not bad, "suite knowledge outside the suite (make it a Suite hook):\n" + "\n".join(bad)
    assert used == set(KNOWN_SUITE_MENTIONS), f"no longer needed: {set(KNOWN_SUITE_MENTIONS) - used}"


def test_config_is_the_ground_floor():
    """The config's modules stand on the registry, the errors and the core alone: the envs'
    id scheme is the registry's, so config and envs do not reach each other; and the range
    checks are a leaf that the components import at module level."""
    graph = import_graph()
    below = ("explab.config", "explab.registry", "explab.errors", "explab.core")
    for name, targets in graph.items():
        if name == "explab.config" or name.startswith("explab.config."):
            up = sorted(t for t in targets if not t.startswith(below))
            assert not up, f"{name} imports {up}, above the config's floor"
    assert graph["explab.config.checks"] <= {"explab.errors"}
    for path in (p for part in ("agents", "intrinsic", "envs", "nets") for p in (PACKAGE / part).rglob("*.py")):
        text = path.read_text()
        assert "    from explab.config import check_" not in text, f"{path}: import the checks at module level"
    for component in ("explab.intrinsic.rnd", "explab.agents.ppo"):
        assert "explab.config.checks" in graph[component]


def test_no_import_cycles():
    found = cycles(import_graph(type_checking=False))
    assert not found, "import cycles:\n" + "\n".join(
        " -> ".join(cycle) + (f"  (in a circle of {', '.join(comp)})" if len(comp) + 1 > len(cycle) else "")
        for cycle, comp in found)


def test_layers_hold():
    bad = []
    for src, targets in import_graph().items():
        if layer(src) is None:
            continue
        for dst in sorted(targets):
            if layer(dst) is not None and layer(dst) > layer(src) \
                    and (src, dst) not in KNOWN_EXCEPTIONS:
                bad.append(f"{src} (layer {layer(src)}) imports {dst} (layer {layer(dst)})")
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def test_known_exceptions_are_still_needed():
    graph = import_graph()
    stale = [edge for edge in KNOWN_EXCEPTIONS if edge[1] not in graph.get(edge[0], set())]
    assert not stale, f"known layer exceptions that no longer exist: {stale}"


def test_tests_share_through_helpers_not_each_other():
    """What test files share lives in conftest.py, helpers.py and processes.py: a test file
    imported by another would run its tests' module code twice and tie them together."""
    tests = SRC.parent / "tests"
    bad = []
    for path in tests.rglob("test_*.py"):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad += [f"{path.relative_to(tests)} imports {n}" for n in names if n.split(".")[0].startswith("test_")]
    assert not bad, bad
    assert not list(tests.glob("test_*/")), "a folder of tests is named for its package, not test_*"
