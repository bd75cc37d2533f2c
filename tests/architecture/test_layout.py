"""The package layout holds: no import cycles between modules or packages, and the runtime's core packages
never reach into an entry point, a backend or the simulator."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("bat_deploy", "sim2sim", "export", "robot_configs")
CORE = ("core", "config", "policy", "observations", "switching", "safety", "operators", "runtime", "io",
        "analysis")
"""bat_deploy packages that must not import apps, backends or sim2sim."""


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """Module -> project modules it imports (at any depth in the file, lazy imports included)."""
    modules = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            deps.update(t for t in targets if t in modules and t != name)
        graph[name] = deps
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m):], m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def _package_of(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "bat_deploy" and len(parts) > 1 else parts[0]


def test_no_import_cycle_between_modules() -> None:
    graph = _imports()
    # package __init__ files are docstrings only, so a module-level cycle is a real one
    assert _cycle(graph) is None, f"import cycle: {' -> '.join(_cycle(graph) or [])}"


def test_no_import_cycle_between_packages() -> None:
    graph: dict[str, set[str]] = {}
    for mod, deps in _imports().items():
        pkg = _package_of(mod)
        graph.setdefault(pkg, set()).update(_package_of(d) for d in deps if _package_of(d) != pkg)
    # robot_configs builds its table on bat_deploy.core: count it as part of the core for this check
    merged = {k: {("bat_deploy.core" if d == "robot_configs" else d) for d in v} for k, v in graph.items()}
    merged["bat_deploy.core"] = merged.get("bat_deploy.core", set()) | merged.pop("robot_configs", set())
    for k in merged:
        merged[k].discard(k)
    cycle = _cycle(merged)
    assert cycle is None, f"package import cycle: {' -> '.join(cycle or [])}"


def test_core_packages_never_import_apps_backends_or_the_simulator() -> None:
    bad = []
    for mod, deps in _imports().items():
        parts = mod.split(".")
        if parts[0] != "bat_deploy" or len(parts) < 2 or parts[1] not in CORE:
            continue
        bad += [f"{mod} -> {d}" for d in deps
                if d.startswith(("bat_deploy.apps", "bat_deploy.backends", "sim2sim", "export"))]
    assert not bad, "core packages import entry points, backends or the simulator:\n" + "\n".join(bad)


def test_the_top_level_package_stays_small() -> None:
    top = [p.name for p in (ROOT / "bat_deploy").iterdir()
           if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and (p / "__init__.py").exists())]
    assert len(top) <= 12, f"bat_deploy/ has {len(top)} top-level modules/packages: {sorted(top)}"
