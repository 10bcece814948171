"""``hillbench run [FILE...]``: run scenario suites into the results store, then report.

With no file it runs ``scenarios/quick.toml``: the README's first command. Finished trials
are committed to the SQLite store as they arrive, so a killed run loses only the trials in
flight; running the same command again skips every trial already stored (``resumed``) and
retries the failed ones.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections import defaultdict
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from harness import __version__
from harness.executors import (
    EXECUTORS,
    ExecutorError,
    WorkerConfig,
    WorkItem,
    make_executor,
    make_tasks,
    may_share_table,
    prime,
)
from harness.plugins import load_registry
from harness.progress import SuiteProgress
from harness.scenario import ScenarioError, load_suite
from harness.specs import TrialSpec
from harness.store import (
    DEFAULT_DIR,
    PlanEntry,
    ResultsStore,
    StoreError,
    cell_label,
    export_record,
)
from harness.summary import format_table

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"
DEFAULT_RECORDINGS = Path("recordings")


def _env_plugins() -> list[str]:
    """HILLBENCH_PLUGINS, read here so that workers elsewhere (Dask) get the same list."""
    raw = os.environ.get("HILLBENCH_PLUGINS", "")
    return [part.strip() for part in raw.split(",") if part.strip()]


class RunError(Exception):
    """A bad combination of options or a missing optional part; the message says the fix."""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run scenario suites (default: scenarios/quick.toml) into the results store",
        description="Run scenario suites. Finished trials are stored as they arrive; rerunning "
        "the same command resumes (skips stored trials, retries failed ones).",
    )
    p.add_argument("files", nargs="*", metavar="FILE", help="scenario TOML files")
    p.add_argument("--trials", type=int, help="trials per cell (overrides the file)")
    p.add_argument("--seed", type=int, help="suite seed (overrides the file)")
    p.add_argument(
        "--jsonl",
        metavar="PATH",
        help="write one JSON object per trial of the suites (resumed ones included)",
    )
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="where trials run (default: process, one worker per core)",
    )
    p.add_argument("--jobs", type=int, metavar="N", help="workers (default: one per core)")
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
        help=f"results directory: database and report (default: {DEFAULT_DIR})",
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
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        return _run(args)
    except (StoreError, ExecutorError, RunError) as err:
        print(f"hillbench: error: {err}", file=sys.stderr)
        return 2


def _live_mode(args) -> None:
    """``--live FILE`` is a bare ``--live`` followed by a scenario file."""
    from harness.recording.policy import LIVE_MODES

    if args.live is not None and args.live not in LIVE_MODES:
        if not Path(args.live).exists():
            raise RunError(f"--live {args.live}: expected one of {', '.join(LIVE_MODES)}")
        args.files.insert(0, args.live)
        args.live = "auto"


def _recording_policy(args, root: Path = DEFAULT_RECORDINGS):
    explicit = args.record is not None or args.live or args.connect
    mode = args.record or "first"
    if mode == "none":
        if args.live or args.connect:
            raise RunError("--live/--connect stream recordings: drop --record none")
        return None
    try:
        from harness.recording import RecordingPolicy
    except ImportError as err:
        if explicit:
            raise RunError(
                f"--record {mode} needs the recording layer (harness.recording), which cannot be "
                f"imported: {err}; reinstall hillbench (pip install -e .) or pass --record none"
            ) from err
        return "unavailable"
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
    """``kill PID`` (SIGTERM) stops a run like Ctrl-C: workers ended, the run marked interrupted.

    Returns the previous handler (None when this is not the main thread).
    """

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        return None


def _table_predicate(registry):
    """A cell's searchers share a cost table only if its heuristic cannot give its minimum."""

    def shares(spec) -> bool:
        if not may_share_table(spec):
            return False
        try:
            factory = registry.get("heuristic", spec.cell.heuristic.name).factory
        except Exception:
            return True
        return spec.cell.evaluation == "table" or not callable(
            getattr(factory, "global_minimum", None)
        )

    return shares


@dataclass
class _Plan:
    """Every trial of the suites, by identity: a cell two scenarios share is one identity."""

    entries: list[PlanEntry] = field(default_factory=list)  # in suite order, with names
    where: dict[str, list[tuple[str, tuple]]] = field(default_factory=lambda: defaultdict(list))
    unique: dict[str, TrialSpec] = field(default_factory=dict)  # identity -> first spec
    cells: dict[str, dict[tuple, list[int]]] = field(default_factory=dict)  # [total, stored]
    done: set[str] = field(default_factory=set)  # stored ok: resumed
    retry: set[str] = field(default_factory=set)  # stored failed: run again
    pending: list[WorkItem] = field(default_factory=list)


def _plan(suites, versions: dict[str, str], store: ResultsStore) -> _Plan:
    plan = _Plan()
    for suite in suites:
        plan.cells[suite.name] = {}
        for spec in suite.trial_specs():
            ident = spec.identity(versions)
            plan.entries.append(
                PlanEntry(suite.name, spec.cell.scenario, dict(spec.cell.cell), ident)
            )
            key = (spec.cell.scenario, spec.cell.label)
            plan.where[ident].append((suite.name, key))
            plan.cells[suite.name].setdefault(key, [0, 0])[0] += 1
            plan.unique.setdefault(ident, spec)
    plan.done = store.finished(plan.unique)
    plan.retry = store.failed(plan.unique)
    plan.pending = [WorkItem(s, i) for i, s in plan.unique.items() if i not in plan.done]
    for ident in plan.done:
        for suite_name, key in plan.where[ident]:
            plan.cells[suite_name][key][1] += 1
    return plan


def _run(args) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise RunError(f"--jobs {args.jobs}: must be >= 1")
    if args.dask_scheduler and args.executor != "dask":
        raise RunError("--dask-scheduler needs --executor dask")
    _live_mode(args)
    registry = load_registry(args.plugin)
    versions = registry.versions()
    files = args.files or [str(DEFAULT_SCENARIO)]
    suites = [load_suite(f, registry, trials=args.trials, seed=args.seed) for f in files]
    seen: dict[str, Path] = {}
    for suite in suites:
        if suite.name in seen:
            raise ScenarioError(
                f"{suite.path}: suite name {suite.name!r} is also used by {seen[suite.name]}; "
                f"give one of them another [suite] name"
            )
        seen[suite.name] = suite.path

    out_dir = Path(args.out) if args.out else DEFAULT_DIR
    db_path = Path(args.db) if args.db else out_dir / "results.sqlite"
    store = ResultsStore.open(db_path)  # fails here, before any work, if unusable
    try:
        return _run_with_store(args, registry, versions, suites, store, out_dir)
    finally:
        store.close()


def _run_with_store(args, registry, versions, suites, store, out_dir) -> int:
    # recordings belong to the run's results directory when one is given
    policy = _recording_policy(args, out_dir / "recordings" if args.out else DEFAULT_RECORDINGS)
    quiet = args.quiet
    say = (lambda *a, **k: None) if quiet else print
    if policy == "unavailable":
        say(
            "recordings: skipped (harness.recording is not available); "
            "pass --record none to silence this"
        )
        policy = None

    if policy is not None:
        from harness.recording import ViewerError

        try:  # before the run is begun: a viewer that cannot start is bad input, not an error
            policy.start()
        except ViewerError as err:
            raise RunError(str(err)) from err

    plan = _plan(suites, versions, store)
    executor_name = args.executor
    if not plan.pending:
        executor_name = "serial"  # nothing to run: do not start a pool for it
    executor = make_executor(executor_name, args.jobs, args.dask_scheduler)
    try:
        return _drive(args, registry, versions, suites, store, out_dir, policy, say, executor, plan)
    finally:
        executor.close()


def _drive(args, registry, versions, suites, store, out_dir, policy, say, executor, plan) -> int:
    quiet = args.quiet
    entries, where, unique, cells = plan.entries, plan.where, plan.unique, plan.cells
    done, retry, pending = plan.done, plan.retry, plan.pending
    run_id = store.begin_run(
        sys.argv,
        executor.name,
        executor.jobs,
        versions,
        str(policy.root) if policy is not None else None,
        __version__,
    )
    store.plan(run_id, entries)

    n_total = len(entries)
    n_stored = sum(len(where[i]) for i in done)
    say(
        f"hillbench {__version__}: {len(suites)} suite(s), {n_total} trials; {n_stored} already "
        f"stored in {store.path} (resumed), {len(pending)} to run on {executor.describe()}"
        + (f"; {len(retry)} failed before and are retried" if retry else "")
    )

    progress = SuiteProgress("quiet" if quiet else "auto")
    for suite in suites:
        sc = cells[suite.name]
        progress.add_suite(
            suite.name,
            sum(v[0] for v in sc.values()),
            sum(v[1] for v in sc.values()),
            {key: (f"{key[0]} {key[1]}", v[0], v[1]) for key, v in sc.items()},
        )
    plugins = tuple([*args.plugin, *_env_plugins()])
    prime(plugins, registry)  # the serial executor runs here: no second registry load
    config = WorkerConfig(plugins=plugins, versions=versions, recording=policy)
    t0 = time.perf_counter()
    ran = failed_now = 0
    status = "error"
    previous = _terminate_as_interrupt()
    try:
        tasks = make_tasks(pending, executor.jobs, shares_table=_table_predicate(registry))
        for results in executor.run(tasks, config):
            if not results:
                progress.tick()
                continue
            store.put(((ident, unique[ident], r) for ident, r in results), run_id)
            for ident, r in results:
                ran += 1
                failed_now += r.error is not None
                for suite_name, key in where[ident]:
                    progress.advance(suite_name, key)
        status = "done"
    except BrokenProcessPool as err:
        raise RunError(
            f"a worker process died ({err}); perhaps out of memory: try fewer --jobs. The "
            f"{ran} trials finished this run are stored in {store.path}: rerun to resume"
        ) from err
    except KeyboardInterrupt:
        status = "interrupted"
        executor.abort()  # workers stop now, not after their current task
        progress.close()
        print(
            f"hillbench: interrupted: {ran} trials finished this run and are stored in "
            f"{store.path}; run the same command again to resume",
            file=sys.stderr,
        )
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        progress.close()
        if policy is not None:
            try:
                policy.close()
            except Exception as err:  # the results are safe; say what went wrong with the files
                print(f"hillbench: warning: closing the recordings failed: {err}", file=sys.stderr)
        store.end_run(run_id, status)
    wall = time.perf_counter() - t0

    all_trials = []
    n_failed = 0
    for suite in suites:
        trials = store.load_plan(run_id, suite.name)
        all_trials.extend(trials)
        if not quiet:
            print(f"\n# suite {suite.name} ({suite.path})")
            print(format_table([t.result for t in trials]))
        bad = [t for t in trials if not t.ok]
        n_failed += len(bad)
        for t in bad[:10]:
            r = t.result
            print(
                f"failed: {r.scenario} {cell_label(r.cell)} {t.searcher_label} trial {r.trial}: "
                f"{r.error}",
                file=sys.stderr,
            )
        if len(bad) > 10:
            print(
                f"failed: ... and {len(bad) - 10} more (hillbench export lists them)",
                file=sys.stderr,
            )
        if bad:
            print(
                f"{len(bad)} failed trial(s) in suite {suite.name} are stored as failed, left out "
                f"of the statistics, and retried when you run it again",
                file=sys.stderr,
            )

    if args.jsonl:
        from harness.commands.export import write_records

        write_records(args.jsonl, [export_record(t) for t in all_trials], "jsonl")

    report_paths = None
    if not args.no_report:
        from harness.report import build_report

        report_paths = build_report(store, out_dir, suites=[s.name for s in suites])

    say("")
    say(
        f"ran {ran} trials in {wall:.1f} s ({failed_now} failed); {n_stored} resumed from the store"
    )
    say(f"results:    {store.path}  (hillbench export --db {store.path} --format csv)")
    if args.jsonl:
        say(f"jsonl:      {args.jsonl}  ({len(all_trials)} trials)")
    if report_paths is not None:
        say(f"report:     {report_paths.html}  and  {report_paths.md}")
        say(f"figures:    {report_paths.figures}/ ({len(report_paths.images)} PNG + SVG)")
    if policy is not None:
        from harness.recording import safe_name

        dirs = [policy.root / safe_name(s.name) for s in suites]
        rrds = [f for d in dirs for f in d.glob("**/*.rrd")]
        where_txt = dirs[0] if len(dirs) == 1 else policy.root
        root = "" if policy.root == DEFAULT_RECORDINGS else f" {policy.root}"
        say(
            f"recordings: {where_txt}/  ({len(rrds)} .rrd files; `hillbench recordings{root}` "
            f"lists them, `hillbench view{' --root' + root if root else ''} --latest` opens "
            f"the newest)"
        )
    # every trial that could run is stored, but a script must still see that some failed
    return 1 if n_failed else 0
