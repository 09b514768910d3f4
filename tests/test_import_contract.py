"""The import contract of reforce_core: imports point one way, no cycles, no ROS.

The layer order is written once, in ``LAYERS`` (lowest first). A module may import modules of its own
layer or of a lower one; an import of a higher layer fails, and so does any cycle of imports (an
import of ``a.b.c`` also runs ``a/__init__`` and ``a/b/__init__``, so those count as imported). Every
``cli`` module sits on top. Function-local imports are allowed in CLI modules only, apart from the
optional heavy packages in ``LAZY_PACKAGES``, which any module may import where it needs them.
The imports are read with ``ast`` (nothing is imported), function-local ones included: a cycle
hidden by a local import is still a cycle.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = "reforce_core"
PACKAGE_DIR = Path(__file__).resolve().parents[1] / PACKAGE

# Lowest first. A module belongs to the layer of the longest entry that is it or a package above it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("reforce_core", "reforce_core.paths", "reforce_core.trajectory", "reforce_core.step_bound",
     "reforce_core.parallel", "reforce_core.recipes"),
    ("reforce_core.hand",),
    ("reforce_core.kinematics",),
    ("reforce_core.sim",),
    ("reforce_core.data",),
    ("reforce_core.tracker", "reforce_core.retarget", "reforce_core.human", "reforce_core.act"),
    ("reforce_core.controllers", "reforce_core.live_loop", "reforce_core.bags", "reforce_core.force_cap_presets"),
    ("reforce_core.evaluation",),
)
CLI_LAYER = len(LAYERS)          # every ``cli`` module, and reforce_core.cli, above everything
# Optional or heavy third-party packages a module may import inside a function (only where used).
LAZY_PACKAGES = {"ray", "torch", "matplotlib"}
# Nothing of ROS in the core: its client library, message packages, and the layers above.
ROS_PACKAGES = {"rclpy", "rosidl_runtime_py", "builtin_interfaces", "reforce_ros", "reforce_msgs_py"}


def is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in ROS_PACKAGES or top.endswith("_msgs") or top.endswith("_interfaces")


def module_files() -> dict[str, Path]:
    modules = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def is_cli(module: str) -> bool:
    return module.split(".")[-1] == "cli"


def layer_of(module: str) -> int:
    if is_cli(module):
        return CLI_LAYER
    best, best_length = None, -1
    for index, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best_length:
                best, best_length = index, len(name)
    if best is None:
        raise AssertionError(f"module {module} is in no layer: add it (or its package) to LAYERS in {__file__}")
    return best


def imports_of(path: Path) -> list[tuple[str, int, bool]]:
    """(imported name, line, whether inside a function) of every import in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []

    def visit(node, in_function: bool):
        for child in ast.iter_child_nodes(node):
            inside = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                found.extend((alias.name, child.lineno, in_function) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    raise AssertionError(f"{path}:{child.lineno}: relative import; write the absolute module")
                found.append((child.module, child.lineno, in_function))
                found.extend((f"{child.module}.{alias.name}", child.lineno, in_function) for alias in child.names)
            visit(child, inside)

    visit(tree, False)
    return found


def internal_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the reforce_core modules importing it runs (with the packages above them)."""
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        targets = set()
        for name, _, _ in imports_of(path):
            if name in modules:
                parts = name.split(".")
                targets.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
        # Its own packages run before it; they are not its imports.
        graph[module] = {t for t in targets if t in modules and t != module and not module.startswith(t + ".")}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_every_module_is_in_a_layer_and_imports_point_down():
    modules = module_files()
    graph = internal_graph(modules)
    upward = [f"{m} (layer {layer_of(m)}) imports {t} (layer {layer_of(t)})"
              for m, targets in sorted(graph.items()) for t in sorted(targets) if layer_of(t) > layer_of(m)]
    assert not upward, "imports that point up:\n" + "\n".join(upward)


def area_of(module: str) -> str:
    """The area (``reforce_core.<first name>``) a module belongs to: sim, data, tracker, ..."""
    return ".".join(module.split(".")[:2])


def area_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """Area -> the areas its modules import. An area's own ``cli`` module counts as part of it (a
    tracker CLI that reaches into evaluation ties the two areas together as much as any other module);
    only the top-level ``reforce_core.cli`` stands apart."""
    areas: dict[str, set[str]] = {}
    for module, targets in graph.items():
        if module == f"{PACKAGE}.cli":
            continue
        areas.setdefault(area_of(module), set()).update(area_of(t) for t in targets if area_of(t) != area_of(module)
                                                        and area_of(t) != PACKAGE)
    return areas


def test_there_is_no_import_cycle_between_modules_or_areas():
    graph = internal_graph(module_files())
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
    cycle = find_cycle(area_graph(graph))   # e.g. sim.scene_file -> data and data.generator -> sim
    assert cycle is None, "import cycle between areas: " + " -> ".join(cycle)


def test_function_local_imports_only_in_cli_modules_or_for_lazy_packages():
    offenders = [f"{path}:{line}: {name}" for module, path in module_files().items() if not is_cli(module)
                 for name, line, in_function in imports_of(path)
                 if in_function and name.split(".")[0] not in LAZY_PACKAGES]
    assert not offenders, "function-local imports outside CLI modules:\n" + "\n".join(sorted(set(offenders)))


def test_the_core_imports_nothing_of_ros():
    offenders = [f"{path}:{line}: {name}" for path in module_files().values()
                 for name, line, _ in imports_of(path) if is_ros(name)]
    assert not offenders, "ROS imports in reforce_core:\n" + "\n".join(offenders)


def test_the_checker_sees_an_upward_import_and_a_cycle(tmp_path):
    """The contract's own parts on a made-up graph: both kinds of violation are caught."""
    assert layer_of("reforce_core.sim.scene") < layer_of("reforce_core.data.generator")
    assert layer_of("reforce_core.tracker.cli") == CLI_LAYER
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
    two_areas = {"reforce_core.sim.scene_file": {"reforce_core.data.generator"},
                 "reforce_core.data.generator": {"reforce_core.sim.hand_sim"}, "reforce_core.sim.hand_sim": set()}
    assert find_cycle(two_areas) is None and find_cycle(area_graph(two_areas)) is not None
    sample = tmp_path / "sample.py"
    sample.write_text("import os\n\ndef f():\n    from reforce_core.data import storage\n")
    assert ("reforce_core.data.storage", 4, True) in imports_of(sample)
    assert ("os", 1, False) in imports_of(sample)


BLOCK_ROS_AND_IMPORT_ALL = """
import importlib, pkgutil, sys

class BlockRos:
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top in {ros!r} or top.endswith("_msgs") or top.endswith("_interfaces"):
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked: reforce_core must not need ROS)")
        return None

sys.meta_path.insert(0, BlockRos())
try:
    import rclpy  # noqa: F401
except ModuleNotFoundError:
    pass
else:
    raise SystemExit("the blocker let rclpy through")
import reforce_core
names = sorted(m.name for m in pkgutil.walk_packages(reforce_core.__path__, "reforce_core."))
for name in names:
    importlib.import_module(name)
print(len(names))
"""


def test_every_core_module_imports_with_ros_unimportable():
    script = BLOCK_ROS_AND_IMPORT_ALL.format(ros=sorted(ROS_PACKAGES))
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            cwd=PACKAGE_DIR.parent)
    assert result.returncode == 0, result.stderr[-3000:]
    assert int(result.stdout.split()[-1]) == len(module_files()) - 1   # all but reforce_core itself
