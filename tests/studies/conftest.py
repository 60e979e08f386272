"""Fixtures for the studies tests: a real, migrated SQLite file per test."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session

from gelloforce.studies.db import make_engine, session_factory, upgrade_database
from gelloforce.studies.models import Study
from gelloforce.studies.schemas import ConditionSpec, StudySpec
from gelloforce.studies.service import create_study


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "studies.sqlite3"


@pytest.fixture
def db_url(db_path: Path) -> str:
    url = f"sqlite:///{db_path}"
    upgrade_database(url)
    return url


@pytest.fixture
def session(db_url: str) -> Iterator[Session]:
    engine = make_engine(db_url)
    with session_factory(engine)() as s:
        yield s
    engine.dispose()


def _make_spec(name: str = "door-fp", **overrides: object) -> StudySpec:
    """A valid study definition; keyword arguments override fields."""
    fields: dict[str, object] = dict(
        name=name,
        task="door_opening",
        conditions=(
            ConditionSpec("A", "Controller A", "none", 0.0),
            ConditionSpec("B", "Controller B", "fp", 0.3),
        ),
        allocation_seed=12345,
    )
    fields.update(overrides)
    return StudySpec(**fields)  # type: ignore[arg-type]


@pytest.fixture
def make_spec() -> Callable[..., StudySpec]:
    """Build a valid study definition: ``make_spec("name", block_size=2)``."""
    return _make_spec


@pytest.fixture
def study(session: Session) -> Study:
    return create_study(session, _make_spec())


@pytest.fixture
def ratings() -> dict[str, int]:
    """A valid set of six TLX ratings."""
    return {
        "mental": 55,
        "physical": 40,
        "temporal": 30,
        "performance": 20,
        "effort": 50,
        "frustration": 25,
    }
