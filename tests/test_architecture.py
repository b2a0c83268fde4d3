"""The package's architecture, read from its source with `ast` (docs/ARCHITECTURE.md):

- layers: a module imports only from its own layer or below (lazy imports inside functions count);
- no function or method longer than 80 lines.

Each rule has an explicit allow-list of what the issue-21 branches still had to fix when this test was
written; the lists only shrink (an entry that no longer fails is itself an error, so it gets deleted).
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "dronevla_cli"
MAX_FUNCTION_LINES = 80

# Lowest first. A module's layer: its longest matching prefix here.
LAYERS: dict[str, int] = {
    "dronevla_cli.types": 1,
    "dronevla_cli.geometry": 1,
    "dronevla_cli.clock": 1,
    "dronevla_cli.yaml_load": 1,
    "dronevla_cli.config": 1,
    "dronevla_cli.resources": 1,
    "dronevla_cli.feasibility": 1,
    "dronevla_cli.airframe": 1,
    "dronevla_cli.errors": 1,
    "dronevla_cli.sim": 2,
    "dronevla_cli.vehicle": 2,
    "dronevla_cli.cameras": 2,
    "dronevla_cli.perception": 2,
    "dronevla_cli.planning": 2,
    "dronevla_cli.control": 2,
    "dronevla_cli.vla": 2,
    "dronevla_cli.record": 2,
    "dronevla_cli.mocap": 2,
    "dronevla_cli.backends": 3,
    "dronevla_cli.intent": 3,
    "dronevla_cli.mission": 4,
    "dronevla_cli.eval": 4,
    # the composition root: command lines and the one place that wires components
    "dronevla_cli": 5,
    "dronevla_cli.cli": 5,
    "dronevla_cli.__main__": 5,
    "dronevla_cli.ui": 5,
    "dronevla_cli.intent_cli": 5,
    "dronevla_cli.mavlink_cli": 5,
    "dronevla_cli.mocap_cli": 5,
    "dronevla_cli.mission.launch": 5,
    "dronevla_cli.eval.batch": 5,  # flies trials through launch, like `dronevla run`
    "dronevla_cli.record.export_cli": 5,
    "dronevla_cli.vla.commands": 5,
}

# (importer, imported) pairs allowed to climb a layer: none (keep it so).
LAYER_ALLOWED: set[tuple[str, str]] = set()

# Functions allowed to be longer than 80 lines: none (keep it so).
LONG_ALLOWED: set[str] = set()


@cache
def parse(text: str) -> ast.Module:
    return ast.parse(text)


def layer_of(module: str) -> int:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in LAYERS:
            return LAYERS[prefix]
    raise KeyError(f"{module}: in no layer; add it to LAYERS")


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        out[name] = path
    return out


def imports_of(module: str, tree: ast.AST) -> set[str]:
    """Every dronevla_cli module `module` imports, at the top or inside a function."""
    is_package = (PACKAGE.parent / module.replace(".", "/") / "__init__.py").exists()
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.add(name)
            # `from dronevla_cli.record import topics`: the submodule is what is imported
            found |= {f"{name}.{a.name}" for a in node.names if f"{name}.{a.name}" in MODULES}
    return {m for m in found if m == "dronevla_cli" or m.startswith("dronevla_cli.")}


def layer_climbs(sources: dict[str, str]) -> set[tuple[str, str]]:
    climbs = set()
    for module, text in sources.items():
        mine = layer_of(module)
        for imported in imports_of(module, parse(text)):
            if imported != "dronevla_cli" and layer_of(imported) > mine:
                climbs.add((module, imported))
    return climbs


def long_functions(sources: dict[str, str], max_lines: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """{"module:Class.method": lines} for every function longer than `max_lines` (decorators excluded)."""
    found = {}

    def visit(node: ast.AST, module: str, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, module, f"{prefix}{child.name}.")
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                n = child.end_lineno - child.lineno + 1
                if n > max_lines:
                    found[f"{module}:{prefix}{child.name}"] = n
                visit(child, module, f"{prefix}{child.name}.")

    for module, text in sources.items():
        visit(parse(text), module, "")
    return found


MODULES = modules()
SOURCES = {name: path.read_text() for name, path in MODULES.items()}


def test_every_module_is_in_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_module_imports_from_a_higher_layer():
    climbs = layer_climbs(SOURCES)
    new = sorted(climbs - LAYER_ALLOWED)
    assert not new, "imports from a higher layer (docs/ARCHITECTURE.md):\n" + "\n".join(
        f"{a} -> {b}" for a, b in new
    )
    fixed = sorted(LAYER_ALLOWED - climbs)
    assert not fixed, "fixed: delete from LAYER_ALLOWED:\n" + "\n".join(f"{a} -> {b}" for a, b in fixed)


def test_no_leaf_imports_the_mission_or_eval():
    """The issue's hard rule, with no allow-list beyond LAYER_ALLOWED's."""
    leaves = ("sim", "vehicle", "perception", "cameras", "planning", "control", "vla", "record", "geometry")
    climbs = {
        (a, b)
        for a, b in layer_climbs(SOURCES) - LAYER_ALLOWED
        if a.split(".")[1] in leaves and b.split(".")[1] in ("mission", "eval")
    }
    assert not climbs


def test_no_function_is_longer_than_80_lines():
    found = long_functions(SOURCES)
    new = {k: v for k, v in found.items() if k not in LONG_ALLOWED}
    assert not new, "longer than 80 lines:\n" + "\n".join(f"{k}: {v}" for k, v in sorted(new.items()))
    fixed = sorted(LONG_ALLOWED - set(found))
    assert not fixed, "now short enough: delete from LONG_ALLOWED:\n" + "\n".join(fixed)


# The checkers themselves, on injected faults.
def test_the_layer_check_catches_a_climb_and_a_lazy_one():
    src = {
        "dronevla_cli.sim.fake": "from dronevla_cli.geometry import Pose\n"
        "def f():\n    from dronevla_cli.mission.runner import MissionRunner\n",
        "dronevla_cli.record.fake": "from ..eval import batch\nimport dronevla_cli.types\n",
        "dronevla_cli.mission.fake": "from dronevla_cli.sim import simulation\n",
    }
    assert layer_climbs(src) == {
        ("dronevla_cli.sim.fake", "dronevla_cli.mission.runner"),
        ("dronevla_cli.record.fake", "dronevla_cli.eval"),
        ("dronevla_cli.record.fake", "dronevla_cli.eval.batch"),
    }


def test_the_length_check_counts_methods_and_nested_functions():
    def body(indent: int, n: int) -> str:
        return "".join(f"{' ' * indent}x{i} = {i}\n" for i in range(n))

    src = {
        "dronevla_cli.m": f"class A:\n    def ok(self):\n{body(8, 79)}    def long(self):\n{body(8, 80)}"
        f"def outer():\n    def inner():\n{body(8, 80)}    return inner\n"
    }
    assert long_functions(src) == {
        "dronevla_cli.m:A.long": 81,
        "dronevla_cli.m:outer": 83,
        "dronevla_cli.m:outer.inner": 81,
    }


def test_a_module_takes_the_layer_of_its_longest_listed_prefix():
    assert layer_of("dronevla_cli.sim.new_module") == 2
    assert layer_of("dronevla_cli.mission.launch") == 5 and layer_of("dronevla_cli.mission.runner") == 4
    with pytest.raises(KeyError, match="in no layer"):
        layer_of("elsewhere.module")


def test_the_log_reader_stands_alone():
    """record/reader.py reads a mission log with mcap alone: the replay, reports and exports build on it."""
    mine = imports_of("dronevla_cli.record.reader", parse(SOURCES["dronevla_cli.record.reader"]))
    assert mine <= {"dronevla_cli.record", "dronevla_cli.record.topics", "dronevla_cli.record.reader"}
