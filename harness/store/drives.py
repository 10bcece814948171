"""The results store's closed-loop tables: one ``drives`` row per drive (a drive is a trial,
keyed by the trial's identity) and one ``drive_steps`` row per control step.

Design notes: docs/design-notes.md, `harness.store.drives`.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Sequence
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS drives (
    identity         TEXT PRIMARY KEY,
    cycles_per_step  INTEGER NOT NULL,
    execute_segments INTEGER NOT NULL,
    max_steps        INTEGER NOT NULL,
    stop             TEXT NOT NULL,
    reached          INTEGER NOT NULL,
    collisions       INTEGER NOT NULL,
    progress         REAL NOT NULL,
    end_distance     REAL NOT NULL,
    min_clearance    REAL,
    steps            INTEGER NOT NULL,
    cycles           INTEGER NOT NULL,
    wall_s_per_step  REAL NOT NULL,
    table_s          REAL NOT NULL,
    mean_regret      REAL,
    found_rate       REAL
);
CREATE TABLE IF NOT EXISTS drive_steps (
    identity          TEXT NOT NULL,
    step              INTEGER NOT NULL,
    pose              TEXT NOT NULL,
    plan              TEXT NOT NULL,
    control           TEXT NOT NULL,
    cycles            INTEGER NOT NULL,
    distinct_configs  INTEGER NOT NULL,
    best_cost         REAL NOT NULL,
    optimum           REAL,
    regret            REAL,
    found             INTEGER,
    cycles_to_optimum INTEGER,
    end_pose          TEXT NOT NULL,
    progress          REAL NOT NULL,
    clearance         REAL NOT NULL,
    collided          INTEGER NOT NULL,
    wall_s            REAL NOT NULL,
    table_s           REAL NOT NULL,
    PRIMARY KEY (identity, step)
);
CREATE TABLE IF NOT EXISTS drive_plants (
    identity    TEXT PRIMARY KEY,
    plant       TEXT NOT NULL,
    drift_mean  REAL,
    drift_max   REAL
);
CREATE TABLE IF NOT EXISTS drive_plant_steps (
    identity  TEXT NOT NULL,
    step      INTEGER NOT NULL,
    plan_end  TEXT NOT NULL,
    drift     REAL NOT NULL,
    PRIMARY KEY (identity, step)
);
"""

_DRIVE_COLS = (
    "stop",
    "reached",
    "collisions",
    "progress",
    "end",
    "min_clearance",
    "steps",
    "cycles",
    "wall_s_per_step",
    "table_s",
    "mean_regret",
    "found_rate",
)
_STEP_JSON = ("pose", "plan", "control", "end_pose")
_STEP_COLS = (
    "step",
    "pose",
    "plan",
    "control",
    "cycles",
    "distinct",
    "best_cost",
    "optimum",
    "regret",
    "found",
    "cycles_to_optimum",
    "end_pose",
    "progress",
    "clearance",
    "collided",
    "wall_s",
    "table_s",
)
_BOOLS = ("reached", "found", "collided")


def create(c: sqlite3.Connection) -> None:
    for statement in SCHEMA.split(";"):
        if statement.strip():
            c.execute(statement)


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def put(c: sqlite3.Connection, identity: str, drive: dict[str, Any] | None) -> None:
    """Replace the drive stored under ``identity`` (none: remove any old one)."""
    c.execute("DELETE FROM drives WHERE identity = ?", (identity,))
    c.execute("DELETE FROM drive_steps WHERE identity = ?", (identity,))
    if _has_plants(c):
        c.execute("DELETE FROM drive_plants WHERE identity = ?", (identity,))
        c.execute("DELETE FROM drive_plant_steps WHERE identity = ?", (identity,))
    if drive is None:
        return
    loop = drive["closed_loop"]
    c.execute(
        f"INSERT INTO drives VALUES ({','.join('?' * (4 + len(_DRIVE_COLS)))})",
        (
            identity,
            loop["cycles_per_step"],
            loop["execute_segments"],
            loop["max_steps"],
            *(int(drive[k]) if k in _BOOLS else _num(drive[k]) for k in _DRIVE_COLS),
        ),
    )
    rows = []
    for s in drive["step_records"]:
        rows.append(
            (
                identity,
                *(
                    json.dumps(s[k])
                    if k in _STEP_JSON
                    else (None if s[k] is None else int(s[k]))
                    if k in _BOOLS
                    else _num(s[k])
                    for k in _STEP_COLS
                ),
            )
        )
    c.executemany(f"INSERT INTO drive_steps VALUES ({','.join('?' * (1 + len(_STEP_COLS)))})", rows)
    if "plant" in drive:
        c.execute(
            "INSERT INTO drive_plants VALUES (?, ?, ?, ?)",
            (identity, drive["plant"], _num(drive["drift_mean"]), _num(drive["drift_max"])),
        )
        c.executemany(
            "INSERT INTO drive_plant_steps VALUES (?, ?, ?, ?)",
            [
                (identity, s["step"], json.dumps(s["plan_end"]), s["drift"])
                for s in drive["step_records"]
            ],
        )


def _has_plants(c: sqlite3.Connection) -> bool:
    return bool(c.execute("SELECT 1 FROM sqlite_master WHERE name = 'drive_plants'").fetchone())


def load(c: sqlite3.Connection, identities: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The drives stored under these identities (those that are drives), as
    :func:`harness.engine.drive.drive_record` made them."""
    out: dict[str, dict[str, Any]] = {}
    ids = list(identities)
    if not c.execute("SELECT 1 FROM sqlite_master WHERE name = 'drives'").fetchone():
        return out  # a store from before closed loops, opened read-only
    for i in range(0, len(ids), 500):
        chunk = ids[i : i + 500]
        marks = ",".join("?" * len(chunk))
        for row in c.execute(f"SELECT * FROM drives WHERE identity IN ({marks})", chunk):
            ident, cps, seg, steps_max, *vals = row
            d: dict[str, Any] = {
                "closed_loop": {
                    "cycles_per_step": cps,
                    "execute_segments": seg,
                    "max_steps": steps_max,
                }
            }
            for k, v in zip(_DRIVE_COLS, vals, strict=True):
                d[k] = bool(v) if k in _BOOLS else v
            d["step_records"] = []
            out[ident] = d
        if not out:
            continue
        q = f"SELECT * FROM drive_steps WHERE identity IN ({marks}) ORDER BY identity, step"
        for row in c.execute(q, chunk):
            ident, *vals = row
            s = {}
            for k, v in zip(_STEP_COLS, vals, strict=True):
                if k in _STEP_JSON:
                    v = json.loads(v)
                elif k in _BOOLS and v is not None:
                    v = bool(v)
                s[k] = v
            out[ident]["step_records"].append(s)
        if _has_plants(c):
            _load_plants(c, chunk, marks, out)
    return out


def _load_plants(c: sqlite3.Connection, chunk: list[str], marks: str, out: dict) -> None:
    """Add the plant, drift and per-step drift of the drives in ``chunk`` driven on one."""
    q = f"SELECT * FROM drive_plants WHERE identity IN ({marks})"
    for ident, plant, mean, peak in c.execute(q, chunk):
        if ident in out:
            out[ident].update(plant=plant, drift_mean=mean, drift_max=peak)
    q = f"SELECT * FROM drive_plant_steps WHERE identity IN ({marks}) ORDER BY identity, step"
    for ident, step, plan_end, drift in c.execute(q, chunk):
        records = out.get(ident, {}).get("step_records", [])
        if step < len(records) and records[step]["step"] == step:
            records[step].update(plan_end=json.loads(plan_end), drift=drift)
