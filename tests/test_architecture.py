"""The package's shape: a one-way layer graph, no module cycles, short modules and functions.

docs/design.md orders the layers, lowest first; a module may import its own layer and lower
ones only — every import, also those inside functions. The generic packages (safety, train,
verify) name no environment: what they need comes from the environment's profile.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "ltlsafe"

#: Lowest first. ``ltlsafe`` itself (``__version__``) sits at the bottom.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("ltlsafe", "errors", "yamlfile", "limits"),
    ("atomic",),
    ("rundir",),
    ("stats",),
    ("pictures",),
    ("logic",),
    ("envs",),
    ("safety",),
    ("config", "learners"),
    ("rollout",),
    ("train",),
    ("mdp",),
    ("verify",),
    ("report",),
    ("experiments",),
    ("cli", "testing"),
)
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}
GENERIC = ("safety", "config", "rollout", "train", "mdp", "verify")
#: Words that would name one environment in generic code.
ENVIRONMENT_WORDS = {
    "serving",
    "nuclear",
    "collision",
    "exceed",
    "served",
    "battery_used",
    "radiation",
}
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 100
#: Modules and sub-packages at the top level of any package (beyond that, group by stage).
MAX_PACKAGE_ENTRIES = 15


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``ltlsafe`` import in the file (functions included)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            # ``from ltlsafe.x import y`` may import the submodule ``ltlsafe.x.y``
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return [(line, name) for line, name in found if name.split(".")[0] == "ltlsafe"]


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "ltlsafe"


def test_every_top_level_module_has_a_layer() -> None:
    assert {_layer(m) for m in MODULES} - {"configs"} <= set(RANK)


def test_imports_go_down_the_layers_only() -> None:
    wrong = []
    for module, path in MODULES.items():
        own = RANK[_layer(module)]
        for line, target in _imports(path):
            if target in MODULES and RANK[_layer(target)] > own:
                wrong.append(f"{path.relative_to(PACKAGE)}:{line} imports {target}")
    assert not wrong, "imports up the layers:\n" + "\n".join(wrong)


def test_no_module_import_cycles() -> None:
    graph = {m: {t for _, t in _imports(p) if t in MODULES and t != m} for m, p in MODULES.items()}
    # A package's __init__ is imported with each of its submodules; importing one's own
    # package from a submodule is therefore not a cycle of files, only of names.
    for module, targets in graph.items():
        targets -= {m for m in targets if module.startswith(m + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            pytest.fail("import cycle: " + " -> ".join(cycle))


def test_generic_packages_name_no_environment() -> None:
    found = []
    for module, path in MODULES.items():
        if _layer(module) not in GENERIC:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        # A string that is a whole statement is documentation (docstrings, field docs).
        docstrings = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Expr)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                if id(node) in docstrings:
                    continue
                words = set(node.value.replace('"', " ").split()) | {node.value}
                if words & ENVIRONMENT_WORDS:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.value!r}")
    # The one allowed: the default of TrainConfig.env, the product's first environment.
    assert [f.split(":")[0] + f.split(" ", 1)[1] for f in found] == ["config.py'serving'"], found


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_and_functions_are_short(module: str) -> None:
    path = MODULES[module]
    text = path.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_MODULE_LINES, f"{path}: over {MAX_MODULE_LINES} lines"
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for node in ast.walk(ast.parse(text))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"{path}: functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_no_package_has_more_than_fifteen_entries() -> None:
    crowded = []
    # The root holds the layers themselves, which LAYERS lists one by one.
    for init in PACKAGE.rglob("*/__init__.py"):
        folder = init.parent
        entries = [p for p in folder.iterdir() if p.suffix == ".py" and p.name != "__init__.py"]
        entries += [p for p in folder.iterdir() if (p / "__init__.py").is_file()]
        if len(entries) > MAX_PACKAGE_ENTRIES:
            crowded.append(f"{folder.relative_to(PACKAGE.parent)}: {len(entries)}")
    assert not crowded, f"packages over {MAX_PACKAGE_ENTRIES} modules: {crowded}"


def test_verify_is_grouped_by_stage() -> None:
    verify = PACKAGE / "verify"
    stages = {p.name for p in verify.iterdir() if (p / "__init__.py").is_file()}
    assert {"model", "build", "properties", "check", "sampling"} <= stages
