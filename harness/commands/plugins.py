"""``hillbench plugins``: every registered name with its kind, plugin, distribution and version."""

from __future__ import annotations

from harness.plugins import load_registry


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plugins", help="list the registered searchers, heuristics, simulators, worlds"
    )
    p.set_defaults(func=run)


def run(args) -> int:
    registry = load_registry(args.plugin)
    rows = [("kind", "name", "plugin", "distribution", "version", "description")]
    for reg in registry.all():
        rows.append(
            (
                reg.kind,
                reg.name,
                reg.plugin,
                reg.distribution or "-",
                reg.version or "-",
                reg.description,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:5], widths, strict=True)) + "  " + row[5])
    return 0
