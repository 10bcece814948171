"""Record a varied set of trials, and compare two such sets row by row.

    python benchmarks/compare_recordings.py write DIR     # record every trial of SUITE into DIR
    python benchmarks/compare_recordings.py diff DIR_A DIR_B

A change to the recorder that should not change what a recording shows (a faster path, a
cache) is checked so: ``write`` with the code before, ``write`` with the code after, ``diff``.
The set covers the robot (the 4-D diff-drive in the wide corridor: table and direct
evaluation) and Eq. 1 in 1, 2, 3 and 5 dimensions (table and direct), a dozen searchers,
capped and uncapped recordings, reached and unreached targets.

``diff`` compares, for each file, the recording store and the blueprint store: every chunk's
schema (field names, Arrow types, field metadata, the chunk's metadata but its id), and every
row of every entity in the order it was logged (static rows and rows on the ``cycle``
timeline), all values included. What differs from one run of the same code to the next is left
out: chunk ids, row ids (their order is kept), the recording's start time, and the blueprint's
view and container ids (named by what they hold). Chunk boundaries are not compared: rerun batches
static rows into chunks by the time they were logged. Exit status 1 when anything differs.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
import tempfile
import textwrap
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SEARCHERS = [
    "rrhc",
    "grid-refinement",
    "random",
    "annealing",
    "tabu",
    "coordinate-descent",
    "hooke-jeeves",
    "first-improvement",
    "stochastic-hc",
    "cross-entropy",
    "mppi",
]

SUITE = """
[suite]
name = "compare"
trials = 2
seed = 7

[[scenario]]
name = "robot-table"
space = {{ ndim = 4, ndiv = 5, low = -2.1, high = 2.1 }}
simulator = "diff-drive"
heuristic = "path-clearance"
world = {{ name = "perlin-corridor", preset = "wide" }}
targets = ["global", 0.0]
budget = 3000
stop = "budget"
evaluation = "auto"
searchers = {searchers}

[[scenario]]
name = "robot-direct"
space = {{ ndim = 4, ndiv = 5, low = -2.1, high = 2.1 }}
simulator = "diff-drive"
heuristic = "path-clearance"
world = {{ name = "perlin-corridor", preset = "wide" }}
targets = [0.0]
budget = 1200
stop = "budget"
evaluation = "direct"
searchers = ["rrhc", "grid-refinement", "random", "tabu"]

[[scenario]]
name = "eq1-table"
space = {{ ndim = 2, ndiv = 3, low = 0.0, high = 1.0 }}
simulator = "identity"
heuristic = {{ name = "bowl-cosine", f = 6 }}
targets = [0.0, 0.05]
budget = 1500
evaluation = "table"
searchers = {searchers}
sweep = {{ "space.ndim" = [1, 2, 3, 5] }}

[[scenario]]
name = "eq1-direct"
space = {{ ndim = 2, ndiv = 5, low = 0.0, high = 1.0 }}
simulator = "identity"
heuristic = {{ name = "bowl-cosine", f = 6 }}
targets = [0.0, 0.05]
budget = 2500
evaluation = "direct"
searchers = ["rrhc", "grid-refinement", "random", "annealing"]
sweep = {{ "space.ndim" = [2, 3, 5] }}
"""

#: per-cycle data capped at this many cycles in every other trial (the rest uncapped)
CAP = 1000


def write(out: Path) -> int:
    from harness import load_registry
    from harness.engine.tables import Tables
    from harness.engine.trial import run_trial
    from harness.recording import TrialRecorder, safe_name
    from harness.scenario import load_suite

    registry = load_registry()
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "compare.toml"
        text = SUITE.format(searchers="[" + ", ".join(f'"{s}"' for s in SEARCHERS) + "]")
        path.write_text(textwrap.dedent(text))
        tables = Tables(cache_dir=False)
        n = 0
        for k, spec in enumerate(load_suite(path, registry).trial_specs()):
            cap = CAP if k % 2 else 0
            name = safe_name(f"{spec.cell.scenario}-{spec.cell.label}-{spec.searcher.label}")
            file = out / f"{k:03d}-{name}-t{spec.trial}.rrd"
            recorder = TrialRecorder(file, spec.identity(), max_cycles=cap)
            result = run_trial(spec, registry, listener=recorder, tables=tables)
            if recorder.error is not None or result.error:
                print(f"{file.name}: {recorder.error or result.error}", file=sys.stderr)
                return 1
            n += 1
    print(f"{n} recordings in {out}")
    return 0


# --- reading -------------------------------------------------------------------------------

_UUID = re.compile(r"[0-9a-f]{8}-?[0-9a-f]{4}-?[0-9a-f]{4}-?[0-9a-f]{4}-?[0-9a-f]{12}")
_SKIP_FIELDS = {"rerun.controls.RowId", "RecordingInfo:start_time", "log_time"}


def _named_ids(rows: dict[str, list]) -> dict[str, list]:
    """A blueprint's store with its random view and container ids replaced by names made
    from what they hold (their rows, their children's names), so two blueprints of one layout
    read the same whatever ids they were given."""
    ids = set()
    for entity, items in rows.items():
        ids.update(_UUID.findall(entity))
        for _schema, row in items:
            ids.update(_UUID.findall(row))
    names: dict[str, str] = {}
    while len(names) < len(ids):
        progress = False
        for uid in sorted(ids - set(names)):
            mine = sorted(
                (e.replace(uid, "<self>"), r.replace(uid, "<self>"))
                for e, items in rows.items()
                if uid in e
                for _, r in items
            )
            text = repr(mine)
            if any(other in text for other in ids - set(names) if other != uid):
                continue  # a child not named yet
            for other, name in names.items():
                text = text.replace(other, name)
            names[uid] = "<" + hashlib.sha256(text.encode()).hexdigest()[:10] + ">"
            progress = True
        if not progress:  # a cycle: name the rest by order (never seen in practice)
            for k, uid in enumerate(sorted(ids - set(names))):
                names[uid] = f"<cycle{k}>"

    def sub(text: str) -> str:
        return _UUID.sub(lambda m: names.get(m.group(0), m.group(0)), text)

    return {sub(e): [(sub(s), sub(r)) for s, r in items] for e, items in rows.items()}


def _store_rows(reader, store) -> dict[str, list]:
    """entity -> [schemas..., rows...] of one store, in the order rows were logged."""
    import pyarrow as pa

    per_entity: dict[str, list] = {}
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        entity = chunk.entity_path
        meta = {k: v for k, v in (batch.schema.metadata or {}).items() if k != b"rerun:id"}
        fields = []
        columns = {}
        for i, field in enumerate(batch.schema):
            fields.append((field.name, str(field.type), sorted((field.metadata or {}).items())))
            if field.name not in _SKIP_FIELDS:
                columns[field.name] = batch.column(i).to_pylist()
            if field.name.endswith(":root_container"):  # a container id as 16 bytes
                columns[field.name] = [
                    None if v is None else [str(uuid.UUID(bytes=bytes(x))) for x in v]
                    for v in columns[field.name]
                ]
        row_ids = batch.column(batch.schema.get_field_index("rerun.controls.RowId"))
        row_ids = pa.array(row_ids).to_pylist()
        schema = repr((sorted(meta.items()), fields))
        rows = per_entity.setdefault(entity, [])
        for r in range(batch.num_rows):
            row = repr(sorted((name, col[r]) for name, col in columns.items()))
            rows.append((row_ids[r], schema, row))
    # rows in the order they were logged (row ids grow), the ids themselves dropped
    return {
        e: [(s, r) for _, s, r in sorted(rows, key=lambda x: x[0])]
        for e, rows in per_entity.items()
    }


def read(path: Path) -> dict[str, dict[str, list]]:
    """A recording as ``{"recording": {entity: rows}, "blueprint": {entity: rows}}``."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    out = {"recording": _store_rows(reader, None)}
    blueprints = reader.blueprints()
    out["blueprint"] = {}
    for bp in blueprints:
        out["blueprint"].update(_named_ids(_store_rows(reader, bp)))
    out["stores"] = {
        "ids": [
            [(s.kind, s.application_id) for s in reader.recordings()],
            [(s.kind, s.application_id) for s in blueprints],
        ]
    }
    return out


def _digest(rows: list) -> str:
    h = hashlib.sha256()
    for schema, row in rows:
        h.update(schema.encode())
        h.update(row.encode())
    return h.hexdigest()[:16]


def diff(a: Path, b: Path) -> int:
    names_a = sorted(p.name for p in a.glob("*.rrd"))
    names_b = sorted(p.name for p in b.glob("*.rrd"))
    bad = 0
    if names_a != names_b:
        print(
            f"different files: only in {a}: {sorted(set(names_a) - set(names_b))}; "
            f"only in {b}: {sorted(set(names_b) - set(names_a))}"
        )
        bad += 1
    rows_total = 0
    for name in sorted(set(names_a) & set(names_b)):
        ra, rb = read(a / name), read(b / name)
        for store in ("recording", "blueprint", "stores"):
            ea, eb = ra[store], rb[store]
            if sorted(ea) != sorted(eb):
                print(f"{name} {store}: entities differ: {sorted(set(ea) ^ set(eb))}")
                bad += 1
                continue
            for entity in sorted(ea):
                rows_total += len(ea[entity])
                if ea[entity] == eb[entity]:
                    continue
                bad += 1
                xa, xb = ea[entity], eb[entity]
                first = next(
                    (i for i, (p, q) in enumerate(zip(xa, xb, strict=False)) if p != q),
                    min(len(xa), len(xb)),
                )
                print(
                    f"{name} {store} {entity}: {len(xa)} vs {len(xb)} rows, first "
                    f"difference at row {first}"
                )
                if first < min(len(xa), len(xb)):
                    for label, x in (("a", xa[first]), ("b", xb[first])):
                        print(f"  {label}: {x[0][:300]}\n     {x[1][:600]}")
    print(
        f"{len(names_a)} vs {len(names_b)} recordings, {rows_total} rows compared: "
        f"{'no difference' if not bad else f'{bad} differences'}"
    )
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("dir", type=Path)
    d = sub.add_parser("diff")
    d.add_argument("a", type=Path)
    d.add_argument("b", type=Path)
    args = ap.parse_args()
    if args.cmd == "write":
        return write(args.dir)
    return diff(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
