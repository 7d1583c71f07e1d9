"""Layering of our three packages, read from their source with ``ast`` (issue 15).

Every module under ``src/<package>/<package>/`` is parsed (nothing is imported) and its
imports are classified as *module-level* (run when the module is imported; class bodies and
``try``/``if`` blocks included), *type-checking* (under ``if TYPE_CHECKING:``, never run) or
*function-level* (inside a function body). Four rules:

(a) **no import cycle** among our modules, over the module-level imports (a package's
    ``__init__`` counts: importing ``a.b.c`` runs ``a.b`` first), nor once the allowed
    function-level imports are added (an allowed lazy import keeps a library out of a
    process; it must not be what hides a cycle);
(b) **no upward import** between packages: mbc_profiles → mbc_daq → mbc_plant only, in
    every kind of import;
(c) **no ROS under core/**: a ``core`` module (and each of :data:`ROS_FREE_MODULES`) imports
    no ROS module (``rclpy``, ``*_msgs``, ``*_srvs``, ``rosidl*``, ``rcl_interfaces``,
    ``ament_index_python``), neither itself nor through the module-level imports of our
    modules it imports;
(d) **no function-level import of our own modules** except the pairs in
    :data:`LAZY_IMPORTS_ALLOWED`, each with its reason (and no stale entry there).

The self-tests at the end feed each check a small synthetic tree with one violation of
each kind and expect the message that names the modules.
"""

from __future__ import annotations

import ast
import textwrap
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.foundation._support import PACKAGE_NAMES, REPO_ROOT

SRC = REPO_ROOT / "src"

LAZY_IMPORTS_ALLOWED: dict[tuple[str, str], str] = {
    # (importing module, imported module): why the import runs only when the function does.
    ("mbc_profiles.sweep_graph", "mbc_profiles.sweep.report"):
        "the report's matplotlib, only once the sweep is done: importing it adds 28 MB of "
        "peak RSS and 0.6 s to the sweep process (132 -> 160 MB, measured), held while the "
        "trials run otherwise",
    ("mbc_profiles.sweep.graph", "mbc_profiles.sweep.cluster"):
        "dask.distributed, only for a sweep with -p cluster:=…: importing it adds 20 MB of "
        "peak RSS and 0.5 s to every sweep process (129 -> 149 MB, measured), a jobs:=2 "
        "sweep's parent included",
    ("mbc_daq.analyze", "mbc_daq.report"):
        "the report's matplotlib, only with --report: importing it adds 30 MB of RSS and "
        "0.9 s to `ros2 run mbc_daq analyze` (127 -> 157 MB, 2.8 -> 3.7 s, measured)",
    ("mbc_daq.identify", "mbc_daq.identify_figure"):
        "the figure's matplotlib, only with --figure: the same cost as analyze's report "
        "(≈ 0.9 s and 30 MB for every identify otherwise)",
    ("mbc_daq.report.histories", "mbc_daq.bag"):
        "mbc_daq.bag imports rclpy (message classes, serialisation); a summary-only report "
        "(mbc_daq.report imported by the sweep's process or by analyze) must not load it",
    ("mbc_daq.report.histories", "mbc_daq.offline.bag_analysis"):
        "mbc_daq.offline imports mbc_daq.bag and so rclpy; same reason as mbc_daq.bag",
    ("mbc_daq.report.histories", "mbc_daq.offline.imu"):
        "the same package (its analysis and its sample decoding are two modules since "
        "offline.py was split); same reason as mbc_daq.bag",
    ("mbc_daq.report.histories", "mbc_plant.rig_topics"):
        "rig_topics imports rclpy.qos; only reading a bag's histories needs it",
    ("mbc_daq.report.render", "mbc_daq.offline.sweep_analysis"):
        "render_report_from_bags only: mbc_daq.offline loads rclpy, which rendering a report "
        "from summary.json must not",
}
"""Function-level imports of our own modules that are allowed, with the reason beside each."""

ROS_FREE_MODULES: dict[str, str] = {
    "mbc_plant.rig_cdr":
        "the CDR decoders: offline analysis reads bags with them without rclpy",
    "mbc_profiles.sweep.plan":
        "the trial types pickled to and from the pool and cluster workers, and what the "
        "server node imports of the sweep: plain data",
}

ORCHESTRATION = ("mbc_profiles.sweep.graph", "mbc_profiles.sweep.dispatch",
                 "mbc_profiles.sweep.inprocess", "mbc_profiles.sweep.pool",
                 "mbc_profiles.sweep.cluster", "mbc_profiles.sweep.worker_graph",
                 "mbc_profiles.sweep.runner", "mbc_profiles.sweep.options",
                 "mbc_profiles.sweep_graph")
NEVER_REACHES: dict[str, tuple[str, ...]] = {
    "mbc_profiles.server_node": ORCHESTRATION,
    "mbc_profiles.sweep.worker_graph": ("mbc_profiles.sweep.cluster",
                                        "mbc_profiles.sweep.graph"),
}
"""Modules that must not load these, through any chain of imports of any kind: the server node
is what the orchestration runs (it imports only the plain trial types of sweep.plan), and a
local pool worker must not load dask or the sweep's own orchestration."""
"""Modules outside core/ that rule (c) holds to as well, with the reason."""

ROS_PREFIXES = ("rclpy", "rcl_interfaces", "ament_index_python", "rosidl", "rosgraph_msgs",
                "rosbag2_py", "rmw")
ROS_SUFFIXES = ("_msgs", "_srvs", "_actions")

MODULE, TYPE_CHECKING, FUNCTION = "module", "type-checking", "function"


@dataclass(frozen=True)
class Import:
    """One imported name: which module imports what, where, and at which line."""

    importer: str
    target: str
    """Our module the import runs (resolved: ``from a import b`` is ``a.b`` if that is a
    module), or the external module's dotted name."""
    kind: str
    """MODULE, TYPE_CHECKING or FUNCTION."""
    line: int
    ours: bool

    def where(self, src: Path, modules: Mapping[str, Path]) -> str:
        return f"{modules[self.importer].relative_to(src)}:{self.line}"


def package_of(module: str) -> str:
    return module.split(".", 1)[0]


def find_modules(src: Path, packages: Iterable[str] = PACKAGE_NAMES) -> dict[str, Path]:
    """Dotted name → file of every module of our packages (``src/<pkg>/<pkg>/**.py``)."""
    modules: dict[str, Path] = {}
    for package in packages:
        root = src / package
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def is_ros(module: str) -> bool:
    top = module.split(".", 1)[0]
    return top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _absolute(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module of ``from <level dots><name> import …`` inside ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


def _resolve(name: str, modules: Mapping[str, Path]) -> tuple[str, bool]:
    """(our module that ``name`` runs, True), or (name, False) for an external module."""
    parts = name.split(".")
    if parts[0] not in {package_of(m) for m in modules}:
        return name, False
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in modules:
            return candidate, True
    return name, True


def imports_of(module: str, path: Path, modules: Mapping[str, Path]) -> list[Import]:
    """Every import in one module, resolved and classified."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    found: list[Import] = []

    def add(name: str, kind: str, line: int) -> None:
        target, ours = _resolve(name, modules)
        found.append(Import(module, target, kind, line, ours))  # one per statement and target

    def visit(node: ast.AST, kind: str) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, kind, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, is_package, node.level, node.module)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                add(sub if sub in modules else base, kind, node.lineno)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for child in ast.iter_child_nodes(node):
                visit(child, FUNCTION)
        elif isinstance(node, ast.If) and _is_type_checking(node.test) and kind == MODULE:
            for child in node.body:
                visit(child, TYPE_CHECKING)
            for child in node.orelse:
                visit(child, kind)
        else:
            for child in ast.iter_child_nodes(node):
                visit(child, kind)

    visit(tree, MODULE)
    return list(dict.fromkeys(found))


def scan(src: Path) -> tuple[dict[str, Path], list[Import]]:
    modules = find_modules(src)
    found = [i for module, path in modules.items() for i in imports_of(module, path, modules)]
    return modules, found


def _ancestors(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:end]) for end in range(1, len(parts))]


def import_graph(modules: Mapping[str, Path], found: Iterable[Import],
                 extra: Iterable[Import] = ()) -> dict[str, set[str]]:
    """Our module → our modules its imports run (the target's packages included)."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for i in [*found, *extra]:
        if not i.ours or i.target not in modules:
            continue
        own = {i.importer, *_ancestors(i.importer)}
        for runs in [*_ancestors(i.target), i.target]:
            if runs in modules and runs not in own:
                graph[i.importer].add(runs)
    return graph


def find_cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """One cycle (a → … → a) per strongly connected component that has one (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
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
            if len(component) > 1 or v in graph[v]:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_cycle_in(graph, set(c), c[0]) for c in components]


def _cycle_in(graph: Mapping[str, set[str]], component: set[str], start: str) -> list[str]:
    """A shortest path start → … → start inside the component (breadth first)."""
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for v in frontier:
            for w in sorted(graph[v] & component):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [start, *reversed(path[:-1]), start] if v != start else [start, start]
                if w not in previous:
                    previous[w] = v
                    following.append(w)
        frontier = following
    raise AssertionError(f"{start} is on no cycle")


# --- the four checks: each returns its messages (empty when the tree keeps the rule) -------


def cycle_problems(src: Path, allowed: Mapping[tuple[str, str], str]) -> list[str]:
    modules, found = scan(src)
    problems = []
    module_level = [i for i in found if i.kind == MODULE]
    for cycle in find_cycles(import_graph(modules, module_level)):
        problems.append("import cycle (module-level imports): " + " -> ".join(cycle))
    lazy = [i for i in found if i.kind == FUNCTION and (i.importer, i.target) in allowed]
    if not problems:
        for cycle in find_cycles(import_graph(modules, module_level, lazy)):
            problems.append("import cycle through an allowed function-level import: "
                            + " -> ".join(cycle))
    return problems


def upward_problems(src: Path) -> list[str]:
    modules, found = scan(src)
    rank = {package: n for n, package in enumerate(PACKAGE_NAMES)}
    problems = []
    for i in found:
        low, high = package_of(i.importer), package_of(i.target)
        if i.ours and high in rank and rank[high] > rank[low]:
            problems.append(f"upward import ({i.kind}): {i.importer} imports {i.target} at "
                            f"{i.where(src, modules)}; {low} must not depend on {high} "
                            f"(allowed: {' -> '.join(reversed(PACKAGE_NAMES))})")
    return problems


def _is_core(module: str) -> bool:
    return "core" in module.split(".")[1:] or module in ROS_FREE_MODULES


def ros_in_core_problems(src: Path) -> list[str]:
    modules, found = scan(src)
    runtime = [i for i in found if i.kind == MODULE]
    graph = import_graph(modules, runtime)
    ros_by_module: dict[str, list[Import]] = {}
    for i in found:
        if not i.ours and is_ros(i.target) and (i.kind != FUNCTION or _is_core(i.importer)):
            ros_by_module.setdefault(i.importer, []).append(i)
    problems = []
    for core in sorted(m for m in modules if _is_core(m)):
        what = "a ROS-free module" if core in ROS_FREE_MODULES else "a core module"
        for i in ros_by_module.get(core, []):
            problems.append(f"ROS import in {what}: {core} imports {i.target} at "
                            f"{i.where(src, modules)}")
        # through our modules: breadth first over module-level imports, shortest chain
        previous: dict[str, str] = {core: ""}
        frontier = [core]
        while frontier:
            following = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w not in previous:
                        previous[w] = v
                        following.append(w)
            frontier = following
        for reached in sorted(previous):
            if reached == core:
                continue
            runtime_ros = [i for i in ros_by_module.get(reached, []) if i.kind == MODULE]
            if runtime_ros:
                chain = [reached]
                while chain[-1] != core:
                    chain.append(previous[chain[-1]])
                problems.append(
                    f"ROS import in {what}: {core} loads {runtime_ros[0].target} "
                    f"through {' -> '.join(reversed(chain))} "
                    f"({runtime_ros[0].where(src, modules)})")
    return problems


def lazy_import_problems(src: Path, allowed: Mapping[tuple[str, str], str]) -> list[str]:
    modules, found = scan(src)
    problems = []
    used = set()
    for i in found:
        if i.kind != FUNCTION or not i.ours:
            continue
        if (i.importer, i.target) in allowed:
            used.add((i.importer, i.target))
            continue
        problems.append(f"function-level import of our own module: {i.importer} imports "
                        f"{i.target} at {i.where(src, modules)}; import it at module level "
                        "(or add the pair to LAZY_IMPORTS_ALLOWED with its reason)")
    for pair in sorted(set(allowed) - used):
        problems.append(f"stale LAZY_IMPORTS_ALLOWED entry: {pair[0]} no longer imports "
                        f"{pair[1]} in a function; remove it")
    return problems


# --- the rules on our tree ---------------------------------------------------------------


def test_the_scan_sees_our_tree() -> None:
    modules, found = scan(SRC)
    assert {"mbc_plant.core.rig", "mbc_daq.core.analysis", "mbc_profiles.core.profiles",
            "mbc_profiles.sweep.graph"} <= set(modules)
    assert len(modules) > 60 and any(i.kind == MODULE and i.ours for i in found)


def test_no_import_cycle() -> None:
    problems = cycle_problems(SRC, LAZY_IMPORTS_ALLOWED)
    assert problems == [], "\n".join(problems)


def test_no_upward_import_between_packages() -> None:
    problems = upward_problems(SRC)
    assert problems == [], "\n".join(problems)


def test_no_ros_import_in_core() -> None:
    problems = ros_in_core_problems(SRC)
    assert problems == [], "\n".join(problems)


def test_no_function_level_import_of_our_modules() -> None:
    problems = lazy_import_problems(SRC, LAZY_IMPORTS_ALLOWED)
    assert problems == [], "\n".join(problems)


def reach_problems(src: Path, never: Mapping[str, tuple[str, ...]]) -> list[str]:
    """A module of ``never`` that loads one of its forbidden modules (any kind of import but
    type-checking ones, through our modules), with the chain."""
    modules, found = scan(src)
    graph = import_graph(modules, [i for i in found if i.kind != TYPE_CHECKING])
    problems = []
    for start, forbidden in never.items():
        previous: dict[str, str] = {start: ""}
        frontier = [start]
        while frontier:  # breadth first: the shortest chain to each module
            following = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w not in previous:
                        previous[w] = v
                        following.append(w)
            frontier = following
        for target in forbidden:
            if target in previous and target != start:
                chain = [target]
                while chain[-1] != start:
                    chain.append(previous[chain[-1]])
                problems.append(f"{start} must not load {target}, but does through "
                                + " -> ".join(reversed(chain)))
    return problems


def test_the_server_node_and_the_pool_worker_load_no_orchestration() -> None:
    problems = reach_problems(SRC, NEVER_REACHES)
    assert problems == [], "\n".join(problems)
    assert set(NEVER_REACHES) | {m for ms in NEVER_REACHES.values() for m in ms} <= set(
        find_modules(SRC))


def test_a_forbidden_reach_is_found_and_named(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_profiles/mbc_profiles/server_node.py": "from mbc_profiles import plan\n",
        "mbc_profiles/mbc_profiles/plan.py": "def f():\n    from mbc_profiles import graph\n",
        "mbc_profiles/mbc_profiles/graph.py": "",
    })
    never = {"mbc_profiles.server_node": ("mbc_profiles.graph",)}
    assert reach_problems(src, never) == [
        "mbc_profiles.server_node must not load mbc_profiles.graph, but does through "
        "mbc_profiles.server_node -> mbc_profiles.plan -> mbc_profiles.graph"]


def test_the_ros_free_modules_exist() -> None:
    assert set(ROS_FREE_MODULES) <= set(find_modules(SRC))


def test_every_allowed_lazy_import_says_why() -> None:
    for (importer, target), reason in LAZY_IMPORTS_ALLOWED.items():
        assert package_of(importer) in PACKAGE_NAMES and package_of(target) in PACKAGE_NAMES
        assert len(reason.split()) >= 6, f"{importer} -> {target}: write the reason"


# --- self-tests: each check fails on a tree that breaks its rule -------------------------


def _tree(root: Path, files: Mapping[str, str]) -> Path:
    """A src/ tree of the three packages (empty __init__ files) plus ``files``."""
    src = root / "src"
    for package in PACKAGE_NAMES:
        for folder in ("", "core"):
            init = src / package / package / folder / "__init__.py"
            init.parent.mkdir(parents=True, exist_ok=True)
            init.write_text("")
    for name, text in files.items():
        path = src / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return src


def test_a_clean_synthetic_tree_passes(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_plant/mbc_plant/core/rig.py": "import math\n",
        "mbc_plant/mbc_plant/node.py": "import rclpy\nfrom mbc_plant.core import rig\n",
        "mbc_daq/mbc_daq/core/filters.py": "from mbc_plant.core.rig import x\n",
        "mbc_daq/mbc_daq/node.py": """
            from typing import TYPE_CHECKING
            from mbc_plant import node
            from . import core
            from .core.filters import y
            if TYPE_CHECKING:
                from mbc_daq.other import Z
            """,
        "mbc_daq/mbc_daq/other.py": "from mbc_daq import node\n",
        "mbc_profiles/mbc_profiles/run.py": """
            def main():
                import matplotlib
                from mbc_daq import node
            """,
    })
    allowed = {("mbc_profiles.run", "mbc_daq.node"): "a reason of six words or more"}
    assert cycle_problems(src, allowed) == []
    assert upward_problems(src) == []
    assert ros_in_core_problems(src) == []
    assert lazy_import_problems(src, allowed) == []


def test_a_cycle_is_found_and_named(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_profiles/mbc_profiles/sweep/__init__.py": "",
        "mbc_profiles/mbc_profiles/sweep/graph.py": "from mbc_profiles.sweep.jobs import run\n",
        "mbc_profiles/mbc_profiles/sweep/jobs.py": "from . import worker\n",
        "mbc_profiles/mbc_profiles/sweep/worker.py": """
            try:
                from .graph import GraphRunner
            except ImportError:
                pass
            """,
    })
    assert cycle_problems(src, {}) == [
        "import cycle (module-level imports): mbc_profiles.sweep.graph -> "
        "mbc_profiles.sweep.jobs -> mbc_profiles.sweep.worker -> mbc_profiles.sweep.graph"]


def test_a_cycle_through_a_package_init_is_found(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_daq/mbc_daq/report/__init__.py": "from mbc_daq.report.data import D\n",
        "mbc_daq/mbc_daq/report/data.py": "from mbc_daq.offline import O\n",
        "mbc_daq/mbc_daq/offline.py": "import mbc_daq.report.tables\n",
        "mbc_daq/mbc_daq/report/tables.py": "",
    })
    assert cycle_problems(src, {}) == [
        "import cycle (module-level imports): mbc_daq.offline -> mbc_daq.report -> "
        "mbc_daq.report.data -> mbc_daq.offline"]


def test_an_allowed_lazy_import_must_not_hide_a_cycle(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_daq/mbc_daq/a.py": "from mbc_daq import b\n",
        "mbc_daq/mbc_daq/b.py": "def f():\n    from mbc_daq import a\n",
    })
    assert cycle_problems(src, {}) == []
    assert cycle_problems(src, {("mbc_daq.b", "mbc_daq.a"): "why"}) == [
        "import cycle through an allowed function-level import: mbc_daq.a -> mbc_daq.b -> "
        "mbc_daq.a"]


def test_type_checking_imports_make_no_cycle(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_daq/mbc_daq/a.py": "from mbc_daq import b\n",
        "mbc_daq/mbc_daq/b.py": "import typing\n"
                                "if typing.TYPE_CHECKING:\n    from mbc_daq import a\n",
    })
    assert cycle_problems(src, {}) == []


@pytest.mark.parametrize("kind, text", [
    ("module", "from mbc_daq.node import x\n"),
    ("type-checking", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                      "    import mbc_daq.node\n"),
    ("function", "def f():\n    from mbc_daq import node\n"),
])
def test_an_upward_import_is_found_and_named(tmp_path: Path, kind: str, text: str) -> None:
    src = _tree(tmp_path, {"mbc_plant/mbc_plant/low.py": text, "mbc_daq/mbc_daq/node.py": ""})
    line = 2 if kind == "function" else text.count("\n")
    assert upward_problems(src) == [
        f"upward import ({kind}): mbc_plant.low imports mbc_daq.node at "
        f"mbc_plant/mbc_plant/low.py:{line}; mbc_plant must not depend on mbc_daq "
        "(allowed: mbc_profiles -> mbc_daq -> mbc_plant)"]


@pytest.mark.parametrize("ros", ["rclpy.node", "sensor_msgs.msg", "std_srvs.srv",
                                 "rosidl_runtime_py", "rcl_interfaces.msg",
                                 "ament_index_python.packages"])
def test_a_ros_import_in_core_is_found_and_named(tmp_path: Path, ros: str) -> None:
    src = _tree(tmp_path, {"mbc_daq/mbc_daq/core/filters.py": f"def f():\n    import {ros}\n"})
    assert ros_in_core_problems(src) == [
        f"ROS import in a core module: mbc_daq.core.filters imports {ros} at "
        "mbc_daq/mbc_daq/core/filters.py:2"]


def test_a_ros_import_reached_from_core_is_found_and_named(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_plant/mbc_plant/core/rig.py": "from mbc_plant import topics\n",
        "mbc_plant/mbc_plant/topics.py": "from mbc_plant.qos import Q\n",
        "mbc_plant/mbc_plant/qos.py": "import math\nfrom rclpy.qos import QoSProfile\n",
        "mbc_plant/mbc_plant/lazy.py": "def f():\n    import rclpy\n",
        "mbc_plant/mbc_plant/core/ok.py": "from mbc_plant import lazy\n",
    })
    assert ros_in_core_problems(src) == [
        "ROS import in a core module: mbc_plant.core.rig loads rclpy.qos through "
        "mbc_plant.core.rig -> mbc_plant.topics -> mbc_plant.qos "
        "(mbc_plant/mbc_plant/qos.py:2)"]


def test_a_function_level_import_is_found_and_named(tmp_path: Path) -> None:
    src = _tree(tmp_path, {
        "mbc_profiles/mbc_profiles/sweep_graph.py": """
            import json

            class Node:
                def run(self):
                    import numpy
                    from .report import write
                    return write
            """,
        "mbc_profiles/mbc_profiles/report.py": "",
    })
    assert lazy_import_problems(src, {}) == [
        "function-level import of our own module: mbc_profiles.sweep_graph imports "
        "mbc_profiles.report at mbc_profiles/mbc_profiles/sweep_graph.py:7; import it at "
        "module level (or add the pair to LAZY_IMPORTS_ALLOWED with its reason)"]
    allowed = {("mbc_profiles.sweep_graph", "mbc_profiles.report"): "why",
               ("mbc_profiles.gone", "mbc_profiles.report"): "why"}
    assert lazy_import_problems(src, allowed) == [
        "stale LAZY_IMPORTS_ALLOWED entry: mbc_profiles.gone no longer imports "
        "mbc_profiles.report in a function; remove it"]
