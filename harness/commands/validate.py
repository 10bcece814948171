"""``hillbench validate FILE...``: check scenario files without running them."""

from __future__ import annotations

import sys

from harness.errors import BAD_INPUT, OK
from harness.estimate import estimate_suites
from harness.executors import default_jobs
from harness.plugins import load_registry
from harness.scenario import ScenarioError, load_suite


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check scenario files without running them")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument(
        "--no-estimate",
        action="store_true",
        help="skip the short calibration that estimates each file's cycles and wall time",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="workers to estimate for (default: cores)",
    )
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
        if not args.no_estimate:
            from harness.tables import Tables

            # pilots keep their tables in memory: validating writes nothing
            (estimate,), _ = estimate_suites(suite.trial_specs(), registry, Tables(cache_dir=False))
            print(f"  estimate: {estimate.line(args.jobs or default_jobs())}", flush=True)
    return BAD_INPUT if bad else OK
