"""The results store (:mod:`~harness.store.database`, SQLite with resume), the drive tables
beside it (:mod:`~harness.store.drives`), and what it writes for other tools: CSV, JSONL and
Parquet records (:mod:`~harness.store.records`), COCO and IOHprofiler runs
(:mod:`~harness.store.field_formats`)."""

from harness.store.database import (
    DEFAULT_DB,
    DEFAULT_DIR,
    SCHEMA_VERSION,
    PlanEntry,
    ResultsStore,
    StoredTrial,
    StoreError,
)

__all__ = [
    "DEFAULT_DB",
    "DEFAULT_DIR",
    "SCHEMA_VERSION",
    "PlanEntry",
    "ResultsStore",
    "StoreError",
    "StoredTrial",
]


def __getattr__(name: str):
    # harness.store was one module until hillbench 0.2: its other names are the database's
    from harness.store import database

    return getattr(database, name)
