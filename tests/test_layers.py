"""The package's layers: lower modules never import higher ones, and nothing imports in a circle.

Layers, bottom to top (a module may import its own layer and the ones below, nothing above,
not even inside a function):

0. conventions and plumbing: geometry, encoding, io, config, gripper, pose, predictions,
   runtime, extras (optional dependencies);
1. data, model, and what training and inference share: metric, decoding, checkpoint, the
   shipped models (pretrained);
2. training and inference: train, detect;
3. applications built on both: demo, sim, the service and its client, the labeller;
4. commands (argument parsing only: no command imports another, nor the CLI);
5. the CLI.

A new module must be given a layer here. Found by reading the source (``ast``), so imports
inside functions count.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LAYERS = [
    ["sgdn", "sgdn.geometry", "sgdn.encoding", "sgdn.io", "sgdn.config", "sgdn.gripper",
     "sgdn.pose", "sgdn.predictions", "sgdn.runtime", "sgdn.extras"],
    ["sgdn.data", "sgdn.model", "sgdn.metric", "sgdn.decoding", "sgdn.checkpoint",
     "sgdn.pretrained"],
    ["sgdn.train", "sgdn.detect"],
    ["sgdn.demo", "sgdn.sim", "sgdn.serve", "sgdn.client", "sgdn.label"],
    ["sgdn.commands"],
    ["sgdn.cli", "sgdn.__main__"],
]  # fmt: skip


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((SRC / "sgdn").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """The sgdn modules a file imports (``from sgdn.x import y``: ``sgdn.x.y`` when that is a
    module, else ``sgdn.x``)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "sgdn")
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "sgdn":
                continue
            for alias in node.names:  # a submodule counts as itself, a name as its module
                submodule = f"{node.module}.{alias.name}"
                found.add(submodule if submodule in MODULES else node.module)
    return {name for name in found if name in MODULES}


GRAPH = {name: _imports(path) for name, path in MODULES.items()}


def layer_of(module: str) -> int:
    """The layer of the longest prefix of ``module`` named in :data:`LAYERS`."""
    best, depth = None, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and prefix.count(".") > depth:
                best, depth = index, prefix.count(".")
    if best is None:
        raise AssertionError(f"{module} has no layer: add it to LAYERS in {__file__}")
    return best


def _unit(module: str) -> str:
    """The top-level unit of a module: ``sgdn.data.synth`` -> ``sgdn.data``."""
    return ".".join(module.split(".")[:2])


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (a list of nodes, first == last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_a_higher_layer(module):
    higher = sorted(m for m in GRAPH[module] if layer_of(m) > layer_of(module))
    assert not higher, f"{module} (layer {layer_of(module)}) imports higher layers: {higher}"


def test_no_import_cycles_between_modules():
    graph = {m: {d for d in deps if d != m} for m, deps in GRAPH.items()}
    cycle = _cycle(graph)
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def test_no_import_cycles_between_packages():
    """E.g. train and detect: what both need lives below both."""
    graph: dict[str, set[str]] = {}
    for module, deps in GRAPH.items():
        graph.setdefault(_unit(module), set()).update(
            _unit(d) for d in deps if _unit(d) != _unit(module) and d != "sgdn"
        )
    cycle = _cycle(graph)
    assert cycle is None, f"import cycle between packages: {' -> '.join(cycle)}"


def test_commands_import_library_code_only():
    for module, deps in GRAPH.items():
        if not module.startswith("sgdn.commands."):
            continue
        name = module.rsplit(".", 1)[1]
        others = sorted(
            d for d in deps
            if d == "sgdn.cli"
            or (d.startswith("sgdn.commands.") and not d.rsplit(".", 1)[1].startswith("_"))
        )  # fmt: skip
        assert not others, f"command {name} imports {others}: move shared code into the library"


def test_the_checker_finds_a_planted_violation(tmp_path):
    """The rules above can fail: a cycle and an upward import are found."""
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
    assert layer_of("sgdn.geometry") < layer_of("sgdn.detect.detector") < layer_of("sgdn.cli")
    planted = tmp_path / "m.py"
    planted.write_text("def f():\n    from sgdn.detect.detector import GraspDetector\n")
    assert "sgdn.detect.detector" in _imports(planted)
