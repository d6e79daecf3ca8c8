"""Data flows one way (docs/architecture.md): a module of evl_bench imports only from its own package,
from packages to its left, and from the bottom layer; every import is checked, lazy ones included."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "evl_bench"
#: Left to right; a package may import from any package of a lower rank (and from its own).
RANK = {
    "taxonomy": 0, "loader": 0, "actions": 0, "world": 1, "perception": 2, "env": 3, "agents": 4,
    "challenge": 5, "runner": 6, "scoring": 7, "results": 8, "rl": 8, "test": 8, "report": 9, "quickstart": 9,
    "cli": 10,
}  # fmt: skip


def imported_packages(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        out.update(n.split(".")[1] for n in names if n.startswith("evl_bench.") and n.count(".") >= 1)
    return out


def test_every_package_has_a_rank():
    tops = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir() if p.suffix == ".py" or p.is_dir()}
    tops -= {"__init__", "__pycache__", "tasks"}
    assert tops - set(RANK) == set(), "give a new package its place in RANK (and docs/architecture.md)"


def test_no_import_runs_against_the_flow():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        own = rel.parts[0].removesuffix(".py")
        if own == "__init__":
            continue
        for dep in imported_packages(path):
            if dep != own and RANK.get(dep, 99) > RANK[own]:
                wrong.append(f"{rel} imports evl_bench.{dep}")
    assert wrong == []
