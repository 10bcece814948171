"""``hillbench plugins``: every registered name with its kind, plugin, distribution and version.

``--check`` runs the contract kit (:mod:`harness.testing`) on every registered plugin and
prints ``ok``, ``skip`` (an optional dependency is missing) or the precise failure for
each; the exit status is 1 when any plugin fails.
"""

from __future__ import annotations

import time

from harness.errors import OK, TRIAL_FAILED, HillbenchError
from harness.registry.registry import load_registry


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plugins", help="list the registered searchers, heuristics, simulators, worlds"
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="run the contract kit (harness.testing) on every plugin; exit 1 on any failure",
    )
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="NAME",
        help="list (with --check: check) only these names (repeatable)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    registry = load_registry(args.plugin)
    only = getattr(args, "only", [])
    unknown = _unknown(registry, only)
    if unknown:
        raise HillbenchError(
            f"--only names no plugin {', '.join(unknown)}; `hillbench plugins` lists them"
        )
    if getattr(args, "check", False):
        return check(registry, only)
    regs = [r for r in registry.all() if not only or r.name in only]
    rows = [("kind", "name", "plugin", "distribution", "version", "description")]
    for reg in regs:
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
    return OK


def _unknown(registry, only: list[str]) -> list[str]:
    return sorted(set(only) - {r.name for r in registry.all()})


def check(registry, only: list[str]) -> int:
    """Run the contract on each registration; print one verdict per plugin name."""
    from harness.testing import ContractSkipped, run_contract

    regs = [r for r in registry.all() if not only or r.name in only]
    width = max((len(f"{r.kind} {r.name}") for r in regs), default=0)
    failed = skipped = 0
    for reg in regs:
        head = f"{reg.kind} {reg.name}".ljust(width)
        t0 = time.perf_counter()
        try:
            failures = run_contract(reg, registry)
        except ContractSkipped as err:
            skipped += 1
            print(f"skip  {head}  {err}", flush=True)
            continue
        except Exception as err:  # the kit itself must not hide a plugin behind a crash
            failures = [f"the contract kit crashed: {type(err).__name__}: {err}"]
        took = time.perf_counter() - t0
        if failures:
            failed += 1
            print(f"FAIL  {head}  ({reg.origin})", flush=True)
            for f in failures:
                print(f"      {f}", flush=True)
        else:
            print(f"ok    {head}  {took:.1f} s", flush=True)
    passed = len(regs) - failed - skipped
    print(f"{passed} passed, {failed} failed, {skipped} skipped")
    return TRIAL_FAILED if failed else OK  # a plugin failing its contract, as a trial
