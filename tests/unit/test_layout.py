"""The package's shape, read from its imports (ast, nothing run): the engine
(everycalc/simulate/) imports no design study, the studies reach the engine through its
public API only, and no two modules import each other, directly or around a circle."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "everycalc"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """The everycalc modules ``path`` imports, anywhere in it (a function's lazy import too)."""
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("everycalc")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("everycalc"):
                continue
            found.add(target)
            found |= {f"{target}.{a.name}" for a in node.names}  # from . import loop: a module
    return found


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: {t for t in imports(p) if t in modules and t != m} for m, p in modules.items()}


def test_the_engine_imports_no_study():
    offenders = {m: sorted(t for t in targets if t.startswith("everycalc.studies"))
                 for m, targets in graph().items() if m.startswith("everycalc.simulate")}
    assert not {m: t for m, t in offenders.items() if t}


def test_the_studies_use_the_engines_public_api():
    # The modules the studies' import statements name (``from ..simulate import steady_state``
    # names the package; its function shares a module's name, which is no reach inside).
    reach = {}
    for path in (PACKAGE / "studies").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 2 and (node.module or "").startswith("simulate."):
                reach.setdefault(path.name, []).append(node.module)
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("everycalc.simulate."):
                reach.setdefault(path.name, []).append(node.module)
    assert not reach, f"studies import from inside everycalc.simulate, not its public API: {reach}"


def test_no_circle_of_imports():
    # Imports at module level only: a function's lazy import breaks no load order, but the
    # rule here is stricter, every import counts, so the layer beneath never names the one above.
    g = graph()
    # A package imports its own submodules (its public API); that is containment, not a circle.
    g = {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in g.items()}
    seen, on_path, circles = set(), [], []

    def visit(m):
        if m in on_path:
            circles.append(on_path[on_path.index(m):] + [m])
            return
        if m in seen:
            return
        seen.add(m)
        on_path.append(m)
        for t in sorted(g.get(m, ())):
            visit(t)
        on_path.pop()
    for m in sorted(g):
        visit(m)
    assert not circles, circles[:5]
