"""``hillbench validate FILE...``: check scenario files without running them."""

from __future__ import annotations

import sys

from harness.errors import BAD_INPUT, OK
from harness.executors import EstimateFailed, default_jobs, isolated_estimate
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
        for note in suite.notes:
            print(f"  note: {note}")
        if not args.no_estimate:
            # the pilots run plugin code: in a process of their own, with a time limit, as
            # `run`'s do (a plugin that crashes, exits, hangs or cannot allocate costs the
            # estimate, not the command); their tables stay in memory: validating writes nothing
            try:
                (estimate,), _ = isolated_estimate(registry, suite.trial_specs(), cache=False)
            except EstimateFailed as err:
                print(f"  estimate: skipped ({err})", flush=True)
                continue
            print(f"  estimate: {estimate.line(args.jobs or default_jobs())}", flush=True)
    return BAD_INPUT if bad else OK
