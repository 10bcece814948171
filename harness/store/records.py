"""The per-trial record, and the one writer of records as CSV, JSON lines or Parquet.

One object per stored trial (:func:`record`): ``identity``, ``status`` and every field of
:meth:`harness.results.TrialResult.to_json`, trace included. ``hillbench export`` and
``hillbench run --jsonl`` both write these records through :func:`write_records` (the
fields are documented in docs/results.md). CSV and Parquet are flat: the nested fields
(``cell``, ``searcher_options``, ``instance``, ``targets``, ``trace``, ``drive``) are JSON
text in their column. A trial that is not a drive has no ``drive``: a null in JSON lines
and Parquet, an empty cell in CSV (never the text ``null``).
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from harness.errors import HillbenchError
from harness.store.database import StoredTrial

FORMATS = ("csv", "jsonl", "parquet")
#: the columns, in order (the keys of one ``run --jsonl`` object)
FIELDS = (
    "identity",
    "status",
    "suite",
    "scenario",
    "cell",
    "searcher",
    "searcher_options",
    "trial",
    "seed",
    "n_config",
    "budget",
    "instance",
    "targets",
    "best_cost",
    "cycles",
    "distinct",
    "wall_s",
    "exhausted",
    "trace",
    "error",
    "drive",
    "run_length",
)
NESTED = ("cell", "searcher_options", "instance", "targets", "trace", "drive")
_INT64 = 2**63 - 1


def record(trial: StoredTrial) -> dict[str, Any]:
    """The per-trial object of ``run --jsonl`` and ``hillbench export`` (same fields in both)."""
    return {"identity": trial.identity, "status": trial.status, **trial.result.to_json()}


def _clean(obj: Any) -> Any:
    """NaN and infinities are not JSON: NaN becomes null, infinities stay as strings."""
    if isinstance(obj, float):
        if math.isnan(obj):
            return None
        if math.isinf(obj):
            return "inf" if obj > 0 else "-inf"
        return obj
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def _flat(value: Any, key: str) -> Any:
    """A nested field as JSON text; a missing one (a trial that is no drive) stays a null."""
    if key in NESTED and value is not None:
        return json.dumps(value, separators=(",", ":"))
    return value


def write_records(out: str | Path, records: Sequence[dict], fmt: str) -> None:
    """Write export records (from :func:`record`) in ``fmt``."""
    records = [_clean(r) for r in records]
    if fmt == "parquet":
        _write_parquet(out, records)
        return
    if str(out) == "-":
        _write_text(sys.stdout, records, fmt)
        return
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        _write_text(fh, records, fmt)


def _write_text(fh, records: Sequence[dict], fmt: str) -> None:
    if fmt == "jsonl":
        for r in records:
            fh.write(json.dumps(r) + "\n")
        return
    w = csv.writer(fh)
    w.writerow(FIELDS)
    for r in records:
        w.writerow(["" if r.get(k) is None else _cell_text(_flat(r.get(k), k)) for k in FIELDS])


#: what a spreadsheet reads as the start of a formula in a text cell (OWASP "CSV injection")
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def _cell_text(value: Any) -> Any:
    """A CSV cell: text that a spreadsheet would run as a formula (a plugin's name or error
    message starting with ``=``, say) gets a leading ``'``; numbers are left as they are."""
    if isinstance(value, str) and value.startswith(_FORMULA_START):
        return "'" + value
    return value


def _write_parquet(out: str | Path, records: Sequence[dict]) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:
        raise HillbenchError("--format parquet needs pyarrow: pip install pyarrow") from err
    if str(out) == "-":
        raise HillbenchError("--format parquet cannot go to stdout: pass --out FILE.parquet")
    columns: dict[str, list] = {k: [] for k in FIELDS}
    for r in records:
        for k in FIELDS:
            columns[k].append(_flat(r.get(k), k))
    # n_config can pass 64 bits (e.g. 1025**8): then the whole column is exact decimal text
    if any(abs(v) > _INT64 for v in columns["n_config"] if v is not None):
        columns["n_config"] = [str(v) for v in columns["n_config"]]
    types = {
        "trial": pa.int64(),
        "seed": pa.int64(),
        "budget": pa.int64(),
        "cycles": pa.int64(),
        "distinct": pa.int64(),
        "best_cost": pa.float64(),
        "wall_s": pa.float64(),
        "exhausted": pa.bool_(),
    }
    if not isinstance(columns["n_config"][0] if columns["n_config"] else 0, str):
        types["n_config"] = pa.int64()
    arrays = {k: pa.array(v, type=types.get(k, pa.string())) for k, v in columns.items()}
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(arrays), path)
