"""Alembic: the migrations create exactly the models' schema; the app refuses an outdated one."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from fastapi.testclient import TestClient

import app.models  # noqa: F401
from app.db import Base, make_engine
from app.main import create_app
from app.migrate import SchemaOutdatedError
from app.settings import Settings


def test_migrations_match_the_models(database_url: str) -> None:
    engine = make_engine(database_url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == []


def test_naming_convention_is_applied(database_url: str) -> None:
    names = {c.name for c in Base.metadata.tables["results"].constraints}
    assert "uq_results_trial_id_params_hash" in names and "pk_results" in names


def test_app_refuses_an_unmigrated_database(tmp_path: Path) -> None:
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'empty.sqlite3'}", workers=0)
    with pytest.raises(SchemaOutdatedError, match="gaitid db upgrade"):
        with TestClient(create_app(settings)):
            pass
