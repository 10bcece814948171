"""``hillbench run [FILE...]``: run scenario suites into the results store, then report.

With no file it runs ``scenarios/quick.toml``: the README's first command. The running
itself is :func:`harness.suite.run.run_suites` (the Python entry point does exactly this); this
module reads the flags, shows progress, prints the tables and writes the report.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

from harness import __version__
from harness.commands import at_least
from harness.errors import HillbenchError, run_status
from harness.paths import RECORDINGS_DIR, RESULTS_DB, RESULTS_DIR
from harness.registry.registry import load_registry
from harness.report.cost import report_seconds
from harness.report.text import format_table
from harness.scenario import ScenarioError, load_suite
from harness.specs import cell_label
from harness.store.database import ResultsStore
from harness.store.records import record, write_records
from harness.suite.estimate import (
    DEFAULT_STARTUP_S,
    EstimateCache,
    TimedTables,
    WorkModel,
    calibrate,
    calibrating_line,
    duration,
    from_cache,
    load_note,
    summarize_suites,
    uncached,
)
from harness.suite.executors import EXECUTORS, NO_ISOLATION
from harness.suite.pool import STOP, TrialTimedOut, WorkerDied, request_stop, run_isolated
from harness.suite.progress import SuiteProgress, process_start
from harness.suite.run import SuiteRun, run_suites

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"
SHOWN_FAILURES = 10


class RunError(HillbenchError):
    """A bad combination of options; the message says the fix."""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run scenario suites (default: scenarios/quick.toml) into the results store",
        description="Run scenario suites. Finished trials are stored as they arrive; rerunning "
        "the same command resumes (skips stored trials, retries failed ones).",
    )
    p.add_argument("files", nargs="*", metavar="FILE", help="scenario TOML files")
    p.add_argument(
        "--trials", type=at_least(1), metavar="N", help="trials per cell (overrides the file)"
    )
    p.add_argument("--seed", type=at_least(0), metavar="S", help="suite seed (overrides the file)")
    p.add_argument(
        "--trial-timeout",
        type=float,
        metavar="SECONDS",
        help="stop and fail a trial that runs longer (overrides the scenarios' trial_timeout)",
    )
    p.add_argument(
        "--jsonl",
        metavar="PATH",
        help="write one JSON object per trial of the suites (resumed ones included)",
    )
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="where trials run (default: process, one worker per core; a crashing plugin fails "
        f"its trial only); serial runs in this process with {NO_ISOLATION}",
    )
    p.add_argument("--jobs", type=at_least(1), metavar="N", help="workers (default: one per core)")
    p.add_argument(
        "--dask-scheduler",
        metavar="ADDRESS|local",
        default=None,
        help="with --executor dask: a scheduler address, or 'local' (default) for a "
        "LocalCluster on 127.0.0.1",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help=f"results directory: database and report (default: {RESULTS_DIR})",
    )
    p.add_argument(
        "--db", metavar="PATH", default=None, help="results database (default: DIR/results.sqlite)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress and no table; errors only")
    p.add_argument(
        "--record",
        default=None,
        metavar="none|first|all|N",
        help="Rerun recordings: none, the first trial of each cell and searcher "
        "(default), all, or the first N",
    )
    p.add_argument(
        "--record-cycles",
        type=int,
        default=20000,
        metavar="MAX",
        help="record the per-cycle data of at most MAX cycles a trial (0: no cap; default 20000)",
    )
    p.add_argument(
        "--live",
        nargs="?",
        const="auto",
        default=None,
        metavar="auto|native|web",
        help="stream recordings to a viewer while they run: native (a window), web (the web "
        "viewer, served on 127.0.0.1; open the printed URL), auto (default: native when there "
        "is a display, else web)",
    )
    p.add_argument("--port", type=int, help="with --live: the viewer's port (default: a free one)")
    p.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="with --live: the address the viewer listens on (default: %(default)s, this "
        "machine only)",
    )
    p.add_argument("--connect", metavar="URL", help="stream recordings to the Rerun viewer at URL")
    p.add_argument("--no-report", action="store_true", help="do not write the report")
    p.add_argument(
        "--no-estimate",
        action="store_true",
        help="start at once: no calibration of the cost (the ETA then follows the trial rate)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    if args.dask_scheduler and args.executor != "dask":
        raise RunError("--dask-scheduler needs --executor dask")
    if args.executor == "serial" and args.jobs not in (None, 1):
        raise RunError(
            f"--jobs {args.jobs} with --executor serial: the serial executor runs one trial at a "
            f"time in this process; drop --jobs, or use --executor process"
        )
    _live_mode(args)
    registry = load_registry(args.plugin)
    suites = _load_suites(args, registry)
    out_dir = Path(args.out) if args.out else RESULTS_DIR
    # recordings belong to the run's results directory when one is given
    policy = _recording_policy(args, out_dir / RECORDINGS_DIR if args.out else RECORDINGS_DIR)
    db_path = Path(args.db) if args.db else out_dir / RESULTS_DB.name
    say = (lambda *a, **k: None) if args.quiet else print
    with ResultsStore.open(db_path) as store:  # fails here, before any work, if unusable
        if policy is not None:  # before the run is begun: a viewer that cannot start is
            policy.start()  # bad input (ViewerError, exit 2), never a run stored as error
        previous = _terminate_as_interrupt()
        progress = SuiteProgress("quiet" if args.quiet else "auto", t0=process_start())
        try:
            done = run_suites(
                suites,
                registry,
                store,
                executor=args.executor,
                jobs=args.jobs,
                dask_scheduler=args.dask_scheduler,
                recording=policy,
                argv=["hillbench", *getattr(args, "argv", [])],
                progress=progress,
                on_start=lambda plan, ex: _start(
                    args, registry, suites, store, plan, ex, progress, policy
                ),
            )
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
        _print_suites(done, suites, args.quiet)
        if args.jsonl:
            write_records(args.jsonl, [record(t) for t in _all(done)], "jsonl")
        t_report = time.monotonic()
        report_paths = _write_report(args, store, out_dir, suites, db_path)
        report_s = time.monotonic() - t_report
    _say_done(say, args, done, db_path, report_paths, report_s, policy, suites)
    # every trial that could run is stored, but a script must still see that some failed
    return run_status(len(done.failed), len(policy.failures) if policy is not None else 0)


def _write_report(args, store: ResultsStore, out_dir: Path, suites, db_path: Path):
    """The report of the run's suites (None with --no-report); a folder that cannot take it
    is a RunError naming the way to write it later."""
    if args.no_report:
        return None
    from harness.report.document import build_report

    try:
        return build_report(store, out_dir, suites=[s.name for s in suites])
    except OSError as err:  # a full disk, a read-only folder: the results are stored
        raise RunError(
            f"{err.filename or out_dir}: cannot write the report: "
            f"{err.strerror or err}; the trials are stored in {db_path}: free space or "
            f"pass --out DIR, then `hillbench report --db {db_path} --out DIR`"
        ) from err


def _say_done(say, args, done: SuiteRun, db_path: Path, report_paths, report_s: float, policy,
              suites) -> None:  # fmt: skip
    """The closing lines: counts and times, where the results, report and recordings are."""
    say("")
    total = time.monotonic() - process_start()
    say(
        f"ran {done.ran} trials ({done.failed_now} failed; {done.plan.resumed} resumed from the "
        f"store) in {total:.1f} s: {max(0.0, total - done.wall_s - report_s):.1f} s start-up "
        f"and calibration, {done.wall_s:.1f} s of trials, {report_s:.1f} s report"
    )
    say(f"results:    {db_path}  (hillbench export --db {db_path} --format csv)")
    if args.jsonl:
        say(f"jsonl:      {args.jsonl}  ({len(_all(done))} trials)")
    if report_paths is not None:
        say(f"report:     {report_paths.html}  and  {report_paths.md}")
        say(f"figures:    {report_paths.figures}/ ({len(report_paths.images)} PNG + SVG)")
    if policy is not None:
        say(_recordings_line(policy, suites))
        for path, why in policy.failures:  # named whatever --quiet says: the status is 1
            print(f"recording not written: {path}: {why}", file=sys.stderr)


def _load_suites(args, registry):
    files = args.files or [str(DEFAULT_SCENARIO)]
    suites = [
        load_suite(
            f, registry, trials=args.trials, seed=args.seed, trial_timeout=args.trial_timeout
        )
        for f in files
    ]
    seen: dict[str, Path] = {}
    for suite in suites:
        if suite.name in seen:
            raise ScenarioError(
                f"{suite.path}: suite name {suite.name!r} is also used by {seen[suite.name]}; "
                f"give one of them another [suite] name"
            )
        seen[suite.name] = suite.path
        for note in suite.notes:
            print(f"hillbench: note: {note}", file=sys.stderr)
    return suites


def _live_mode(args) -> None:
    """``--live FILE`` is a bare ``--live`` followed by a scenario file."""
    from harness.recording.policy import LIVE_MODES

    if args.live is not None and args.live not in LIVE_MODES:
        if not Path(args.live).exists():
            raise RunError(f"--live {args.live}: expected one of {', '.join(LIVE_MODES)}")
        args.files.insert(0, args.live)
        args.live = "auto"


def _recording_policy(args, root: Path = RECORDINGS_DIR):
    from harness.recording import RecordingPolicy

    mode = args.record or "first"
    if mode == "none":
        if args.live or args.connect:
            raise RunError("--live/--connect stream recordings: drop --record none")
        return None
    try:
        policy = RecordingPolicy(
            mode=mode,
            max_cycles=args.record_cycles,
            root=str(root),
            live=args.live or False,
            connect=args.connect,
            port=args.port,
            bind=args.bind,
        )
    except ValueError as err:
        raise RunError(str(err)) from err
    return policy if policy.enabled else None


def _terminate_as_interrupt():
    """``kill PID`` (SIGTERM) stops a run in order: a flag the executors watch (they end their
    workers and return), the run marked interrupted, what finished kept. A second SIGTERM
    stops at once (as Ctrl-C does).

    Returns the previous handler (None when this is not the main thread).
    """
    STOP.clear()

    def handler(signum, frame):
        if STOP.is_set():
            raise KeyboardInterrupt
        request_stop()

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        return None


def _start(args, registry, suites, store, plan, executor, progress, policy=None) -> None:
    """Before the first trial: the counts, then (unless --no-estimate) what the work will cost
    on this machine, from a short calibration that also plans the progress's ETA."""
    say = (lambda *a, **k: None) if args.quiet else print
    say(_header(suites, store, plan, executor))
    note = (
        policy.live_note([i.spec for i in plan.pending], [s.name for s in suites])
        if policy
        else None
    )
    if note:
        print(note, file=sys.stderr, flush=True)
    if not plan.pending or args.no_estimate:
        return
    specs = [item.spec for item in plan.pending]
    cache = EstimateCache()
    cal = from_cache(specs, registry, cache)  # resumed: nothing to pilot, no process to start
    if cal is None:
        cal = _calibrate(say, registry, specs, cache)
        if cal is None:
            return
    worker_start = (cache.get_fixed("startup") or DEFAULT_STARTUP_S) + cal.warmup_s
    estimates = summarize_suites(specs, cal, policy, report_seconds)
    jobs = executor.jobs
    report = not args.no_report
    if len(estimates) == 1:
        say(f"estimate: {estimates[0].line(jobs, worker_start, report)}", flush=True)
    else:
        for estimate in estimates:
            say(f"estimate: {estimate.line(jobs)}", flush=True)
        trials = sum(e.trial_wall(jobs) for e in estimates)
        report_s = report_seconds(specs) if report else 0.0
        total = trials + worker_start + report_s
        say(
            f"estimate: in all ~{duration(trials)} of trials + ~{duration(worker_start)} worker "
            f"start-up"
            + (f" + ~{duration(report_s)} report" if report else "")
            + f" = ~{duration(total)} from now",
            flush=True,
        )
    for estimate in estimates:
        for failure in estimate.failed:
            say(f"estimate: warning: {failure}", flush=True)
    if len(estimates) == 1:
        total = estimates[0].total(jobs, worker_start, report)
    note = load_note(jobs, seconds=total)
    if note:
        say(f"estimate: {note}", flush=True)
    progress.set_work(WorkModel(specs, cal.groups, jobs, recording=policy))


def _calibrate(say, registry, specs: list, cache: EstimateCache):
    """Pilot the groups not in ``cache`` in a worker process (None when the pilots fail)."""
    n = uncached(specs, registry, cache)
    say(f"estimate: {calibrating_line(n)}", flush=True)
    # the pilots run plugin code: in a worker process of their own, so that a plugin that
    # crashes or hangs costs the estimate, not the run (its trials then fail in the pool)
    limits = [s.cell.trial_timeout for s in specs if s.cell.trial_timeout]
    limit = min([ESTIMATE_TIMEOUT_S, *(2 * t for t in limits[:1] and [max(limits)])])
    try:
        return run_isolated(
            _estimate, (tuple(registry.modules), specs, time.monotonic(), cache.root), limit
        )
    except (WorkerDied, TrialTimedOut, RuntimeError) as err:
        say(f"estimate: skipped (the pilot trials failed: {err})", flush=True)
        return None


#: the time-estimate's pilot trials are given up after this long
ESTIMATE_TIMEOUT_S = 120.0


def _estimate(plugins: tuple[str, ...], specs, called: float, cache_root):
    """The pilots, in the worker process :func:`harness.suite.pool.run_isolated` starts; also how
    long a worker takes to start (this process's start and its plugins' loading)."""
    from harness.suite.executors import _registry

    registry = _registry(plugins)
    cache = EstimateCache(cache_root)  # the driver's (a fork server may hold an older env)
    cache.put_fixed(startup=time.monotonic() - called)  # at once: a kill may come any time
    # the workers' table cache: what the pilots tabulate, the trials then load
    return calibrate(specs, registry, TimedTables(), cache=cache)


def _header(suites, store, plan, executor) -> str:
    """The first line: the same counts the progress lines then show, suite by suite."""
    distinct = len(plan.pending)
    return (
        f"hillbench {__version__}: {len(suites)} suite(s), {plan.listed} trials; "
        f"{plan.resumed} already stored in {store.path} (resumed), {plan.to_run} to run on "
        f"{executor.describe()}"
        + (f" ({distinct} distinct: scenarios share cells)" if distinct != plan.to_run else "")
        + (f"; {len(plan.retry)} failed before and are retried" if plan.retry else "")
        + (
            f"; {len(plan.elsewhere)} are being run by another run on this store "
            f"(run {', '.join(map(str, sorted(set(plan.elsewhere.values()))))}) and left to it"
            if plan.elsewhere
            else ""
        )
    )


def _all(done: SuiteRun):
    return [t for trials in done.trials.values() for t in trials]


def _print_suites(done: SuiteRun, suites, quiet: bool) -> None:
    """Each suite's table, and its failed trials (the first few, then a count)."""
    for suite in suites:
        trials = done.trials[suite.name]
        if not quiet:
            print(f"\n# suite {suite.name} ({suite.path})")
            print(format_table([t.result for t in trials]))
        bad = [t for t in trials if not t.ok]
        for t in bad[:SHOWN_FAILURES]:
            r = t.result
            print(
                f"failed: {r.scenario} {cell_label(r.cell)} {t.searcher_label} trial {r.trial}: "
                f"{r.error}",
                file=sys.stderr,
            )
        if len(bad) > SHOWN_FAILURES:
            print(
                f"failed: ... and {len(bad) - SHOWN_FAILURES} more (hillbench export lists them)",
                file=sys.stderr,
            )
        if bad:
            print(
                f"{len(bad)} failed trial(s) in suite {suite.name} are stored as failed, left out "
                f"of the statistics, and retried when you run it again",
                file=sys.stderr,
            )


def _recordings_line(policy, suites) -> str:
    from harness.recording import safe_name

    dirs = [policy.root / safe_name(s.name) for s in suites]
    rrds = [f for d in dirs for f in d.glob("**/*.rrd")]
    where = dirs[0] if len(dirs) == 1 else policy.root
    root = "" if policy.root == RECORDINGS_DIR else f" {policy.root}"
    bad = {path for path, _ in policy.failures}
    good = [f for f in rrds if str(f) not in bad]
    failed = f", {len(bad)} of this run's could not be written (below)" if bad else ""
    return (
        f"recordings: {where}/  ({len(good)} .rrd files{failed}; "
        f"`hillbench recordings{root}` lists "
        f"them, `hillbench view{' --root' + root if root else ''} --latest` opens the newest)"
    )
