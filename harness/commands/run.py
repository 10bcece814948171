"""``hillbench run [FILE...]``: run scenario suites and print the paper's table."""

from __future__ import annotations

from pathlib import Path

from harness.plugins import load_registry
from harness.scenario import load_suite
from harness.suite import run_suite, write_jsonl
from harness.summary import format_table

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run scenario suites (default: scenarios/quick.toml)")
    p.add_argument("files", nargs="*", metavar="FILE", help="scenario TOML files")
    p.add_argument("--trials", type=int, help="trials per cell (overrides the file)")
    p.add_argument("--seed", type=int, help="suite seed (overrides the file)")
    p.add_argument("--jsonl", metavar="PATH", help="write one JSON object per trial to PATH")
    p.set_defaults(func=run)


def run(args) -> int:
    registry = load_registry(args.plugin)
    files = args.files or [str(DEFAULT_SCENARIO)]
    suites = [load_suite(f, registry, trials=args.trials, seed=args.seed) for f in files]
    all_results = []
    for suite in suites:
        results = run_suite(suite, registry)
        all_results.extend(results)
        print(f"# suite {suite.name} ({suite.path})")
        print(format_table(results))
        failed = [r for r in results if r.error]
        for r in failed[:10]:
            print(f"failed: {r.scenario} {r.cell} {r.searcher} trial {r.trial}: {r.error}")
    if args.jsonl:
        write_jsonl(args.jsonl, all_results)
        print(f"wrote {len(all_results)} trials to {args.jsonl}")
    return 0
