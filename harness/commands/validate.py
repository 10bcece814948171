"""``hillbench validate FILE...``: check scenario files without running them."""

from __future__ import annotations

import sys

from harness.commands import at_least
from harness.errors import BAD_INPUT, OK, TRIAL_FAILED, message
from harness.recording import RecordingPolicy
from harness.registry.registry import load_registry
from harness.report.cost import report_seconds
from harness.scenario import ScenarioError, load_suite
from harness.suite.estimate import (
    DEFAULT_STARTUP_S,
    EstimateCache,
    calibrating_line,
    load_note,
    summarize_suites,
    uncached,
)
from harness.suite.executors import EstimateFailed, default_jobs, isolated_estimate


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
        type=at_least(1),
        default=None,
        metavar="N",
        help="workers to estimate for (default: cores)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    registry = load_registry(args.plugin)
    bad = failed = 0
    jobs = args.jobs or default_jobs()
    for path in args.files:
        try:
            suite = load_suite(path, registry)
        except ScenarioError as err:
            print(message(err), file=sys.stderr)  # and go on with the next file
            bad += 1
            continue
        specs = suite.trial_specs()
        print(f"{path}: ok: suite {suite.name!r}, {len(suite.cells)} cells, {len(specs)} trials")
        for note in suite.notes:
            print(f"  note: {note}")
        if not args.no_estimate:
            say = lambda text: print(f"  estimate: {text}", flush=True)  # noqa: E731
            # the pilots run plugin code: in a process of their own, with a time limit, as
            # `run`'s do (a plugin that crashes, exits, hangs or cannot allocate costs the
            # estimate, not the command); they keep their tables in memory and read the
            # estimate cache only: validating writes nothing
            cache = EstimateCache(write=False)
            n = uncached(specs, registry, cache)
            if n:
                say(calibrating_line(n))
            try:
                _, cal = isolated_estimate(registry, specs, cache=False)
            except EstimateFailed as err:
                say(f"skipped ({err})")
                continue
            # what `hillbench run FILE` costs: it records the first trial of every group
            (estimate,) = summarize_suites(specs, cal, RecordingPolicy(), report_seconds)
            startup = cal.warmup_s + (cache.get_fixed("startup") or DEFAULT_STARTUP_S)
            say(estimate.line(jobs, startup))
            for failure in estimate.failed:
                say(f"warning: {failure}")
                failed += 1
            note = load_note(jobs, own=1.0, seconds=estimate.total(jobs, startup))
            if note:
                say(note)
    if bad:
        return BAD_INPUT
    return TRIAL_FAILED if failed else OK
