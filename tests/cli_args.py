"""Command lines the suite-runner tests share."""

from __future__ import annotations

from pathlib import Path


def serial_run(scenario: Path, db: Path, *extra: str) -> list[str]:
    """``hillbench run`` in this process, nothing recorded, no report: a store-only run."""
    return [
        "run", str(scenario), "--db", str(db), "--executor", "serial",
        "--record", "none", "--no-report", *extra,
    ]  # fmt: skip
