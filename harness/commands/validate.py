"""``hillbench validate FILE...``: check scenario files without running them."""

from __future__ import annotations

import sys

from harness.errors import BAD_INPUT, OK
from harness.plugins import load_registry
from harness.scenario import ScenarioError, load_suite


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check scenario files without running them")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.set_defaults(func=run)


def run(args) -> int:
    registry = load_registry(args.plugin)
    bad = 0
    for path in args.files:
        try:
            suite = load_suite(path, registry)
        except ScenarioError as err:
            print(f"hillbench: error: {err}", file=sys.stderr)
            bad += 1
            continue
        n_trials = len(suite.trial_specs())
        print(f"{path}: ok: suite {suite.name!r}, {len(suite.cells)} cells, {n_trials} trials")
    return BAD_INPUT if bad else OK
