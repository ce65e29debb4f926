"""The core stays a library: no web, no database, no service code, and ezc3d only in core/io."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {"fastapi", "starlette", "sqlalchemy", "app", "web", "uvicorn", "alembic", "pydantic"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_core_imports_no_service_code():
    files = sorted((ROOT / "core").rglob("*.py"))
    assert files, "core/ has no modules"
    offenders = {str(p.relative_to(ROOT)): sorted(_imports(p) & FORBIDDEN) for p in files}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_ezc3d_only_in_core_io():
    files = [p for p in (ROOT / "core").rglob("*.py") if "io" not in p.relative_to(ROOT / "core").parts]
    offenders = [str(p.relative_to(ROOT)) for p in files if "ezc3d" in _imports(p)]
    assert offenders == []


def test_boundary_check_detects_a_violation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from fastapi import FastAPI\nimport sqlalchemy.orm\n")
    assert _imports(bad) & FORBIDDEN == {"fastapi", "sqlalchemy"}
